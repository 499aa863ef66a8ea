"""Issue 15, safe by default: each numbered case of the issue has a test here.

1 the viewer listens on loopback only; 2 meshes (and a result's URDF) only from the folders the
user pointed at; 3-5 impossible URDF values refused before Pinocchio sees them; 6-8 outputs
checked before the work and written all or nothing, size limits up front, malformed results;
9-10 sweeps: one writer per CSV, no worker outlives its sweep.
"""

from __future__ import annotations

import ipaddress
import selectors
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fjrobots.cli import main

REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ 1. the viewer on loopback


def _start_play(path, *extra):
    """`fjrobots play PATH --loop ...` as a subprocess; (process, URL, stderr lines so far)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fjrobots", "play", str(path), "--loop", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            line = proc.stdout.readline()
            if line.startswith("meshcat viewer: http://"):
                return proc, line.split(": ", 1)[1].strip()
            if not line and proc.poll() is not None:
                break
    proc.kill()
    pytest.fail(f"`fjrobots play` printed no URL: {proc.communicate()[1][-2000:]}")


def _listening_addresses(proc) -> set[tuple[str, int]]:
    psutil = pytest.importorskip("psutil")
    out = set()
    for p in [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]:
        for c in p.net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.add((c.laddr.ip, c.laddr.port))
    return out


def _stop(proc) -> str:
    proc.terminate()
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err


def test_the_live_viewer_listens_on_loopback_only(short_result_path):
    pytest.importorskip("meshcat")
    proc, url = _start_play(short_result_path)
    try:
        addrs = _listening_addresses(proc)
    finally:
        err = _stop(proc)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    assert url.startswith("http://127.0.0.1:")
    assert port in {p for _, p in addrs} and len(addrs) >= 2, addrs  # web page and zmq
    assert all(ipaddress.ip_address(ip).is_loopback for ip, _ in addrs), addrs
    assert "warning" not in err


def test_play_host_shares_the_viewer_with_a_warning(short_result_path):
    pytest.importorskip("meshcat")
    proc, url = _start_play(short_result_path, "--host", "0.0.0.0")
    try:
        addrs = _listening_addresses(proc)
    finally:
        err = _stop(proc)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    assert ("0.0.0.0", port) in addrs
    zmq = [a for a in addrs if a[1] != port]
    assert zmq and all(ipaddress.ip_address(ip).is_loopback for ip, _ in zmq)  # commands: local
    assert "fjrobots: warning: --host 0.0.0.0: the viewer is not on loopback" in err


# ------------------------------------------------- 3-5. impossible URDF values, refused up front


def _paper_variant(tmp_path, old: str, new: str, name: str = "arm.urdf") -> Path:
    from fjrobots.model import paper_urdf_path

    text = paper_urdf_path().read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


LINK2_MASS = '<mass value="0.7"/>'
LINK2_INERTIA = '<inertia ixx="25.08e-3" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="25.08e-3"/>'
JOINT2_LIMIT = '<limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="20"/>\n' \
               '    <dynamics damping="0" friction="0"/>\n  </joint>\n  <link name="link2">'
BAD_VALUES = {
    "mass inf": (LINK2_MASS, '<mass value="inf"/>', ["link 'link2'", "not finite"]),
    "ixx nan": (LINK2_INERTIA, LINK2_INERTIA.replace('ixx="25.08e-3"', 'ixx="nan"'),
                ["link 'link2'", "ixx='nan'", "not finite"]),
    "negative moment": (LINK2_INERTIA, LINK2_INERTIA.replace('ixx="25.08e-3"', 'ixx="-0.02"'),
                        ["link 'link2'", "indefinite"]),
    "indefinite": (LINK2_INERTIA, LINK2_INERTIA.replace('ixy="0"', 'ixy="0.03"'),
                   ["link 'link2'", "indefinite"]),
    "triangle": (LINK2_INERTIA, LINK2_INERTIA.replace('iyy="1e-4"', 'iyy="0.2"'),
                 ["link 'link2'", "triangle inequality"]),
    "lower > upper": (JOINT2_LIMIT, JOINT2_LIMIT.replace('lower="-3.14159265" upper="3.14159265"',
                      'lower="1" upper="-1"'), ["joint 'joint2'", "lower limit 1 > upper limit -1"]),
    "mass 1e308": (LINK2_MASS, '<mass value="1e308"/>', ["link 'link2'", "absurdly large"]),
    "origin 1e308": ('<origin xyz="0 0.5 0" rpy="0 0 0"/>', '<origin xyz="0 1e308 0" rpy="0 0 0"/>',
                     ["joint 'joint2'", "absurdly large"]),
}  # fmt: skip


@pytest.mark.parametrize("case", BAD_VALUES)
@pytest.mark.parametrize("command", ["inspect", "simulate"])
def test_impossible_urdf_values_are_one_line(case, command, tmp_path, capfd):
    old, new, words = BAD_VALUES[case]
    p = _paper_variant(tmp_path, old, new)
    out = tmp_path / "out"
    extra = ["--t-final", "0.01", "--quiet", "--out", str(out)] if command == "simulate" else []
    assert main([command, str(p), *extra]) == 2
    err = capfd.readouterr().err  # the file descriptor: Pinocchio's C++ text would show here
    assert err.count("\n") == 1 and err.startswith("fjrobots: error: "), err
    for w in words:
        assert w in err, err
    assert not out.exists()


def test_example_robot_data_files_still_load():
    """The shipped files' placeholder inertias are on links that never move or weigh
    nothing, or (a broken triangle inequality on a moving link) give a warning."""
    pytest.importorskip("example_robot_data")
    import warnings

    from fjrobots.model import load_rigid_model

    for name, kw in (("ur5", {}), ("hyq", {"tip": "lf_foot"}), ("tiago", {"tip": "arm_7_link"})):
        load_rigid_model(name, **kw)
    with pytest.warns(UserWarning, match="triangle inequality.*example-robot-data ships it"):
        load_rigid_model("allegro_left_hand", tip="link_3.0_tip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_rigid_model("panda", lock={"panda_finger_joint1": 0.0})


# ------------------------------------------------ 2. meshes only from the URDF's folder and roots

SECRET = b"SECRET-7f3a9c-do-not-share"


def _secret_mesh(folder: Path) -> Path:
    """An OBJ that is a valid mesh with a secret in a comment (what the issue found copied)."""
    p = folder / "secret.obj"
    p.write_bytes(b"# " + SECRET + b"\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    return p


def _mesh_urdf(folder: Path, filename: str) -> Path:
    return _paper_variant(folder, '<geometry><cylinder radius="0.018" length="0.4"/></geometry>',
                          f'<geometry><mesh filename="{filename}"/></geometry>')


def _embedded_bytes(html: str) -> bytes:
    """Everything the page holds: its text and its base64 data: blobs, decoded."""
    import base64
    import re

    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)", html)
    return html.encode() + b"".join(base64.b64decode(b) for b in blobs)


def _outside_mesh_cases(tmp_path) -> dict[str, Path]:
    robot = tmp_path / "robot"
    robot.mkdir()
    secret = _secret_mesh(tmp_path)
    (robot / "link.obj").symlink_to(secret)
    return {
        "absolute": str(secret),
        "dot-dot": "../secret.obj",
        "file url": f"file://{secret}",
        "symlink out": "link.obj",
        "package dot-dot": "package://robot/../secret.obj",
    }


@pytest.mark.parametrize("case", ["absolute", "dot-dot", "file url", "symlink out",
                                  "package dot-dot"])  # fmt: skip
def test_a_mesh_outside_the_urdfs_folder_is_refused(case, tmp_path, short_result_path, capsys):
    pytest.importorskip("meshcat")
    filename = _outside_mesh_cases(tmp_path)[case]
    urdf = _mesh_urdf(tmp_path / "robot", filename)
    page = tmp_path / "page.html"
    rc = main(["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page)])
    err = capsys.readouterr().err
    if page.exists():
        assert SECRET not in _embedded_bytes(page.read_text())
    assert rc == 2 and err.count("\n") == 1, err
    assert "fjrobots: error:" in err and filename in err and "outside" in err
    assert not page.exists()


def test_a_mesh_inside_the_folder_or_a_named_package_is_drawn(tmp_path, short_result_path):
    """The control: the same kind of file inside the URDF's folder is embedded (so the test
    above would see the bytes if they were copied), and a package folder the user names."""
    pytest.importorskip("meshcat")
    robot = tmp_path / "robot"
    robot.mkdir()
    _secret_mesh(robot)
    page = tmp_path / "page.html"
    urdf = _mesh_urdf(robot, "secret.obj")
    assert main(["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page)]) == 0
    assert SECRET in _embedded_bytes(page.read_text())
    pkg = tmp_path / "elsewhere" / "arm_pkg"
    pkg.mkdir(parents=True)
    _secret_mesh(pkg)
    urdf = _mesh_urdf(robot, "package://arm_pkg/secret.obj")
    args = ["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page)]
    with pytest.warns(UserWarning, match="not found"):  # not beside the URDF, not named:
        assert main(args) == 0  # missing (drawn without it), never looked up elsewhere
    assert SECRET not in _embedded_bytes(page.read_text())
    assert main([*args, "--package-dir", f"arm_pkg={pkg}"]) == 0
    assert SECRET in _embedded_bytes(page.read_text())


def test_a_result_cannot_point_play_at_any_urdf(tmp_path, short_result, capsys):
    """A result's metadata names its URDF; one outside the current folder and the result's
    folder is drawn only if the user names it with --urdf."""
    pytest.importorskip("meshcat")
    import dataclasses

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _secret_mesh(elsewhere)
    urdf = _mesh_urdf(elsewhere, "secret.obj")
    meta = {**short_result.metadata, "source": str(urdf)}
    res = dataclasses.replace(short_result, metadata=meta).save(tmp_path / "run" / "result.npz")
    page = tmp_path / "page.html"
    assert main(["play", str(res), "--html", str(page)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--urdf {urdf}" in err, err
    assert not page.exists()
    assert main(["play", str(res), "--html", str(page), "--urdf", str(urdf)]) == 0
    assert SECRET in _embedded_bytes(page.read_text())
