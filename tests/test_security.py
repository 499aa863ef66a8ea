"""Issue 15, safe by default: each numbered case of the issue has a test here.

1 the viewer listens on loopback only; 2 meshes (and a result's URDF) only from the folders the
user pointed at; 3-5 impossible URDF values refused before Pinocchio sees them; 6-8 outputs
checked before the work and written all or nothing, size limits up front, malformed results;
9-10 sweeps: one writer per CSV, no worker outlives its sweep.
"""

from __future__ import annotations

import contextlib
import ipaddress
import subprocess
import sys
import time
from pathlib import Path

import pytest

from playback_support import start_play

from fjrobots.cli import main

REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ 1. the viewer on loopback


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
    proc, url = start_play(short_result_path, "--loop")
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
    proc, url = start_play(short_result_path, "--loop", "--host", "0.0.0.0")
    try:
        addrs = _listening_addresses(proc)
    finally:
        err = _stop(proc)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    assert ("0.0.0.0", port) in addrs
    zmq = [a for a in addrs if a[1] != port]
    assert zmq and all(ipaddress.ip_address(ip).is_loopback for ip, _ in zmq)  # commands: local
    assert "fjrobots: warning: --host 0.0.0.0: the viewer is not on loopback" in err


def test_the_viewer_answers_only_loopback_host_names():
    """DNS rebinding: a page of evil.example whose name resolves to 127.0.0.1 must not read
    the scene; the server refuses a Host that is not a loopback name."""
    pytest.importorskip("meshcat")
    import http.client
    import urllib.parse

    from fjrobots.viz.playback import MeshcatServer

    def status(url, host: str) -> int:
        u = urllib.parse.urlparse(url)
        c = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
        c.putrequest("GET", "/static/", skip_host=True)
        c.putheader("Host", host)
        c.endheaders()
        try:
            return c.getresponse().status
        finally:
            c.close()

    with MeshcatServer() as server:
        port = urllib.parse.urlparse(server.url).port
        assert status(server.url, f"127.0.0.1:{port}") == 200
        assert status(server.url, "localhost") == 200
        assert status(server.url, f"[::1]:{port}") == 200
        assert status(server.url, f"evil.example:{port}") == 403
        assert status(server.url, "127.0.0.1.evil.example") == 403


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
JOINT2_LIMIT = (
    '<limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="20"/>\n'
    '    <dynamics damping="0" friction="0"/>\n  </joint>\n  <link name="link2">'
)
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
                                                         'lower="1" upper="-1"'),
                      ["joint 'joint2'", "lower limit 1 > upper limit -1"]),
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

#: Pages made with the mesh files embedded as they are (no simplification), so that a file
#: that was read would show its bytes in the page.
RAW = ["--mesh-faces", "0"]
SECRET = b"SECRET-7f3a9c-do-not-share"


def _secret_mesh(folder: Path) -> Path:
    """An OBJ that is a valid mesh with a secret in a comment (what the issue found copied)."""
    p = folder / "secret.obj"
    p.write_bytes(b"# " + SECRET + b"\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    return p


def _mesh_urdf(folder: Path, filename: str) -> Path:
    return _paper_variant(
        folder,
        '<geometry><cylinder radius="0.018" length="0.4"/></geometry>',
        f'<geometry><mesh filename="{filename}"/></geometry>',
    )


def _embedded_bytes(html: str) -> bytes:
    """Everything the page holds: its text, its base64 data: blobs decoded, and its scene
    (a gzipped, base64 script of msgpack commands that carry the mesh files' bytes) unpacked."""
    import base64
    import gzip
    import re

    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)", html)
    scenes = re.findall(r'<script id="fjrobots-scene"[^>]*>\s*([^<]+)</script>', html)
    assert scenes, "the page's scene script was not found: the test would see nothing"
    return (html.encode() + b"".join(base64.b64decode(b) for b in blobs)
            + b"".join(gzip.decompress(base64.b64decode(x.strip())) for x in scenes))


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
    rc = main(["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page), *RAW])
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
    assert main(["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page),
                 *RAW]) == 0
    assert SECRET in _embedded_bytes(page.read_text())
    pkg = tmp_path / "elsewhere" / "arm_pkg"
    pkg.mkdir(parents=True)
    _secret_mesh(pkg)
    urdf = _mesh_urdf(robot, "package://arm_pkg/secret.obj")
    args = ["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page), *RAW]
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
    page = tmp_path / "page.html"
    spec = {"source": str(urdf), "urdf": str(urdf), "lock": {}, "root": None, "tip": None}
    for i, changes in enumerate(({"source": str(urdf), "robot_spec": None},  # the URDF named
                                 {"robot_spec": spec})):  # the loader's record  # fmt: skip
        meta = {**short_result.metadata, **changes}
        res = dataclasses.replace(short_result, metadata=meta).save(
            tmp_path / f"run{i}" / "result.npz")  # fmt: skip
        assert main(["play", str(res), "--html", str(page), *RAW]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--urdf {urdf}" in err, err
        assert not page.exists()
    assert main(["play", str(res), "--html", str(page), "--urdf", str(urdf), *RAW]) == 0
    assert SECRET in _embedded_bytes(page.read_text())


# ------------------------------------------- 6. outputs checked before the work; 8. all or none


def _read_only_place(tmp_path) -> Path:
    """A folder this process cannot write into (root ignores permission bits: use /sys)."""
    import os

    if os.geteuid() == 0:
        return Path("/sys/fs/fjrobots-test-out")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return ro / "out"


def _no_work(monkeypatch):
    """Make every long step fail loudly: the checks must come before them."""
    from importlib import import_module

    def boom(*a, **k):
        raise AssertionError("the work started before the output was checked")

    for module, name in (("fjrobots.simulation.ideal", "simulate_ideal"),
                         ("fjrobots.cli.gains", "load_robot"),
                         ("fjrobots.studies.compare_controllers", "compare_controllers"),
                         ("fjrobots.studies.sweep", "run_one")):  # fmt: skip
        monkeypatch.setattr(import_module(module), name, boom)


def _output_cases(tmp_path) -> dict[str, tuple[list[str], str]]:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    ro = str(_read_only_place(tmp_path))
    return {
        "simulate --out file": (["simulate", "ur5", "--t-final", "0.01", "--out", str(a_file)],
                                "is a file"),
        "simulate --out read-only": (["simulate", "ur5", "--t-final", "0.01", "--out", ro],
                                     "cannot write"),
        "paper --out under a file": (["paper", "--out", str(a_file / "sub")], "is a file"),
        "gains --json dir": (["gains", "ur5", "--json", str(a_dir)], "is a folder"),
        "gains --json read-only": (["gains", "ur5", "--json", ro + ".json"], "cannot write"),
        "sweep --out dir": (["sweep", "-p", "gains.k1=100", "--workers", "0", "--out",
                             str(a_dir)], "is a folder"),
        "compare-controllers --out file": (["compare-controllers", "--out", str(a_file)],
                                           "is a file"),
        "compare-controllers --out read-only": (["compare-controllers", "--out", ro],
                                                "cannot write"),
    }  # fmt: skip


CASES_6 = ["simulate --out file", "simulate --out read-only", "paper --out under a file",
           "gains --json dir", "gains --json read-only", "sweep --out dir",
           "compare-controllers --out file", "compare-controllers --out read-only"]  # fmt: skip


@pytest.mark.parametrize("case", CASES_6)
def test_bad_outputs_are_one_line_before_the_work(case, tmp_path, monkeypatch, capsys):
    argv, words = _output_cases(tmp_path)[case]
    _no_work(monkeypatch)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fjrobots: error: ") and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_failing_simulate_writes_nothing(tmp_path, capsys):
    """The page is refused (a mesh outside the URDF's folder) after the run: result.npz,
    metrics.json and the figures must not be left behind, nor the folders made for them."""
    pytest.importorskip("meshcat")
    robot = tmp_path / "robot"
    robot.mkdir()
    _secret_mesh(tmp_path)
    urdf = _mesh_urdf(robot, "../secret.obj")
    out = tmp_path / "runs" / "deep" / "out"
    assert main(["simulate", str(urdf), "--t-final", "0.01", "--quiet", "--out", str(out)]) == 2
    assert "secret.obj" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_plot_and_compare_of_bad_results_leave_nothing(tmp_path, short_result):
    import dataclasses

    import numpy as np

    t = short_result.t.copy()
    t[3] = np.nan
    bad = dataclasses.replace(short_result, t=t).save(tmp_path / "bad" / "result.npz")
    good = short_result.save(tmp_path / "good" / "result.npz")
    out = tmp_path / "new" / "figs"
    assert main(["plot", str(bad), "--out", str(out)]) == 2
    assert main(["compare", str(good), str(bad), "--out", str(out)]) == 2
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in (tmp_path / "bad").iterdir()) == ["result.npz"]


def test_staged_dir_moves_everything_or_nothing(tmp_path):
    from fjrobots._io import staged_dir

    out = tmp_path / "a" / "b" / "out"
    with pytest.raises(RuntimeError), staged_dir(out) as tmp:
        (tmp / "result.npz").write_text("1")
        raise RuntimeError("the last step failed")
    assert list(tmp_path.iterdir()) == []  # not even the parent folders made for it
    with staged_dir(out) as tmp:
        (tmp / "x.json").write_text("1")
    import os

    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # an ordinary folder's mode
    (out / "keep.txt").write_text("mine")
    with staged_dir(out) as tmp:
        (tmp / "x.json").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt", "x.json"]
    assert (out / "x.json").read_text() == "2"
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]  # no temporary folder left


# ---------------------------------------------------- 7. size limits up front, malformed results


def _chain_urdf(tmp_path, n: int) -> Path:
    from fjrobots.model import write_serial_chain_urdf

    return write_serial_chain_urdf(tmp_path / f"chain{n}.urdf", n)


SIZE_CASES = {
    "301 joints": (lambda tp: ["inspect", str(_chain_urdf(tp, 301))], "301 moving joints"),
    "t_final 1e9": (lambda tp: ["simulate", "ur5", "--t-final", "1e9"], "GiB"),
    "sweep t_final 1e9": (lambda tp: ["sweep", "-p", "gains.k1=100", "--workers", "0",
                                      "--t-final", "1e9", "--out", str(tp / "s.csv")], "GiB"),
}  # fmt: skip


@pytest.mark.parametrize("case", SIZE_CASES)
def test_sizes_are_checked_up_front(case, tmp_path, capsys):
    make, words = SIZE_CASES[case]
    assert main(make(tmp_path)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fjrobots: error: ") and words in err, err


def test_output_dt_1e12_is_refused_with_its_size(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    from fjrobots.model import paper_urdf_path

    scenario.write_text(f't_final = 1.0\n[robot]\nsource = "{paper_urdf_path()}"\n'
                        '[output]\ndt = 1e-12\n')  # fmt: skip
    rc = main(["simulate", str(scenario), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "GiB" in err, err


def test_a_csv_reference_of_1e308_is_one_line(tmp_path):
    from fjrobots.exceptions import ScenarioError
    from fjrobots.reference import SplineReference

    p = tmp_path / "ref.csv"
    p.write_text("t,q1\n0,0\n1,1e308\n2,0\n")
    with pytest.raises(ScenarioError, match=r"waypoint 2 .*1e\+308.*absurdly large"):
        SplineReference.from_csv(p)


def _tamper(path: Path, out: Path, **changes) -> Path:
    """Rewrite a result archive with some entries replaced (the metadata as JSON text)."""
    import json

    import numpy as np

    with np.load(path, allow_pickle=False) as data:
        contents = {k: data[k] for k in data.files}
    for k, v in changes.items():
        contents[k] = np.array(json.dumps(v)) if k == "metadata" else v
    np.savez(out, **contents)
    return out


def _malformed(tmp_path, short_result_path) -> dict[str, Path]:
    import json

    import numpy as np

    with np.load(short_result_path, allow_pickle=False) as data:
        meta = json.loads(str(data["metadata"]))
        t, q = data["t"], data["q"]
    p = short_result_path
    return {
        "metadata a list": _tamper(p, tmp_path / "a.npz", metadata=[1, 2]),
        "bad robot spec": _tamper(p, tmp_path / "b.npz", metadata={
            **meta, "metadata": {**meta["metadata"], "robot_spec": {"source": 5}}}),
        "2-D t": _tamper(p, tmp_path / "c.npz", t=np.stack([t, t], axis=1)),
        "NaN t": _tamper(p, tmp_path / "d.npz", t=np.where(np.arange(t.size) == 2, np.nan, t)),
        "zero rows": _tamper(p, tmp_path / "e.npz", t=t[:0], **{
            k: v[:0] for k, v in np.load(p).items() if k not in ("t", "metadata")}),
        "q as strings": _tamper(p, tmp_path / "f.npz", q=q.astype(str)),
    }  # fmt: skip


@pytest.mark.parametrize("case", ["metadata a list", "bad robot spec", "2-D t", "NaN t",
                                  "zero rows", "q as strings"])  # fmt: skip
def test_malformed_results_are_one_line(case, tmp_path, short_result_path, capsys):
    pytest.importorskip("meshcat")
    path = _malformed(tmp_path, short_result_path)[case]
    for argv in (["plot", str(path), "--out", str(tmp_path / "figs")],
                 ["play", str(path), "--html", str(tmp_path / "p.html")]):  # fmt: skip
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("fjrobots: error: "), err
    assert not (tmp_path / "figs").exists() and not (tmp_path / "p.html").exists()


# --------------------------------------------------- 9-10. sweeps: one writer, no orphan worker

SWEEP = ["-p", "gains.k1=100:200:24", "--t-final", "1.0", "--settle", "0.5", "--quiet"]


def _start_sweep(out: Path, workers: int = 1):
    """A real `fjrobots sweep` process, returned once its first row is written."""
    cmd = [sys.executable, "-m", "fjrobots", "sweep", *SWEEP, "--workers", str(workers),
           "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(out.read_text().splitlines()) >= 2:  # header + a row
            return proc
        time.sleep(0.05)
    _kill_group(proc)
    pytest.fail(f"the sweep wrote no row: {proc.stderr.read().decode()[-2000:]}")


def _kill_group(proc) -> None:
    import os
    import signal

    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep's group, started by the test
    proc.wait(timeout=30)


def _descendants(proc):
    psutil = pytest.importorskip("psutil")
    return psutil.Process(proc.pid).children(recursive=True)


def test_a_second_sweep_on_the_same_table_is_refused(tmp_path, capsys):
    import csv

    out = tmp_path / "s.csv"
    proc = _start_sweep(out)
    try:
        assert main(["sweep", *SWEEP, "--workers", "0", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "being written by another sweep" in err, err
    finally:
        _kill_group(proc)
    lines = out.read_text().splitlines()
    assert sum(line.startswith("key,") for line in lines) == 1  # one header
    keys = [r[0] for r in csv.reader(lines[1:]) if r]
    assert len(keys) == len(set(keys))  # no run twice


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_no_worker_outlives_its_sweep(how, tmp_path):
    pytest.importorskip("psutil")
    proc = _start_sweep(tmp_path / "s.csv", workers=2)
    kids = _descendants(proc)
    assert len(kids) >= 2 or _kill_group(proc), [k.cmdline() for k in kids]  # + the tracker
    _signal_and_check_no_child_survives(proc, kids, how)


def _signal_and_check_no_child_survives(proc, kids, how: str) -> None:
    """Send ``how`` to ``proc`` alone (not its process group): none of ``kids`` may survive
    it, and after SIGTERM it exits 130 (interrupted) without a traceback."""
    import signal

    psutil = pytest.importorskip("psutil")
    try:
        proc.send_signal(getattr(signal, how))
        rc = proc.wait(timeout=60)
        _, alive = psutil.wait_procs(kids, timeout=15)
    finally:
        _kill_group(proc)
        for k in kids:  # the test's own grandchildren, if the check below fails
            with contextlib.suppress(psutil.NoSuchProcess):
                k.kill()
    assert alive == [], [k.cmdline() for k in alive]
    if how == "SIGTERM":
        err = proc.stderr.read().decode()
        assert rc == 130 and "Traceback" not in err, err


def test_a_saved_pinocchio_record_cannot_name_an_outside_mesh(tmp_path, capsys):
    """A result of a robot given as Pinocchio objects records its visuals' mesh files; a
    tampered record naming a file elsewhere is refused like a URDF elsewhere."""
    pytest.importorskip("meshcat")
    import json

    import numpy as np
    import pinocchio as pin

    from fjrobots.model import load_robot, paper_urdf_path
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.runner import simulate

    robot = load_robot(pin.RobotWrapper.BuildFromURDF(str(paper_urdf_path())))
    saved = simulate(default_scenario(robot, t_final=0.01)).save(tmp_path / "run" / "r.npz")
    secret = _secret_mesh(tmp_path)
    with np.load(saved, allow_pickle=False) as data:
        contents = {k: data[k] for k in data.files}
    meta = json.loads(str(contents["metadata"]))
    vis = meta["metadata"]["pinocchio_robot"]["visuals"][1]
    vis.update(shape=None, mesh=str(secret))
    contents["metadata"] = np.array(json.dumps(meta))
    np.savez(saved, **contents)
    page = tmp_path / "page.html"
    rc = main(["play", str(saved), "--html", str(page), *RAW])
    err = capsys.readouterr().err
    if page.exists():
        assert SECRET not in _embedded_bytes(page.read_text())
    assert rc == 2 and err.count("\n") == 1 and "mesh" in err and str(secret) in err, err


def test_simulate_refuses_an_outside_mesh_before_the_run(tmp_path, monkeypatch, capsys):
    robot = tmp_path / "robot"
    robot.mkdir()
    _secret_mesh(tmp_path)
    urdf = _mesh_urdf(robot, "../secret.obj")
    _no_work(monkeypatch)
    out = tmp_path / "out"
    assert main(["simulate", str(urdf), "--t-final", "0.01", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "../secret.obj" in err and "outside" in err, err
    assert not out.exists()


def _saved_pinocchio_run(tmp_path):
    """A saved result of the paper arm given as Pinocchio objects, and its npz contents."""
    import json

    import numpy as np
    import pinocchio as pin

    from fjrobots.model import load_robot, paper_urdf_path
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.runner import simulate

    robot = load_robot(pin.RobotWrapper.BuildFromURDF(str(paper_urdf_path())))
    saved = simulate(default_scenario(robot, t_final=0.01)).save(tmp_path / "run" / "r.npz")
    with np.load(saved, allow_pickle=False) as data:
        contents = {k: data[k] for k in data.files}
    return saved, contents, json.loads(str(contents["metadata"]))


@pytest.mark.parametrize("tamper", ["old archive", "free-flyer joint", "parent ahead",
                                    "bad rotation", "frame index"])  # fmt: skip
def test_a_saved_pinocchio_record_is_plain_data_checked_before_use(tmp_path, capsys, tamper):
    """The record of a Pinocchio-object robot is plain numbers and names (no Boost archive
    deserialised from a file); a tampered record ends in one line, exit 2, no page."""
    pytest.importorskip("meshcat")
    import json

    import numpy as np

    saved, contents, meta = _saved_pinocchio_run(tmp_path)
    rec = meta["metadata"]["pinocchio_robot"]
    kin = rec["kinematics"]
    if tamper == "old archive":
        rec.pop("kinematics")
        rec["model"] = "22 serialization::archive 19 0 0 ..."
    elif tamper == "free-flyer joint":
        kin["joints"][0]["type"] = "JointModelFreeFlyer"
    elif tamper == "parent ahead":
        kin["joints"][1]["parent"] = 3
    elif tamper == "bad rotation":
        kin["joints"][0]["placement"][0][0] = 2.0
    else:
        rec["visuals"][0]["frame"] = 10_000
    contents["metadata"] = np.array(json.dumps(meta))
    np.savez(saved, **contents)
    page = tmp_path / "page.html"
    rc = main(["play", str(saved), "--html", str(page), *RAW])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "record" in err and ("--urdf" in err or "robot=" in err), err
    assert not page.exists()


def test_the_kinematic_record_rebuilds_the_same_model():
    """Round trip through JSON: same joints, frames, forward kinematics and inverse dynamics,
    unaligned axes included."""
    import json

    import numpy as np
    import pinocchio as pin

    from fjrobots.model.loading import kinematic_record, model_from_record

    m = pin.Model()
    axis = np.array([0.0, 0.6, 0.8])
    j1 = m.addJoint(0, pin.JointModelRevoluteUnaligned(axis), pin.SE3.Random(), "a")
    j2 = m.addJoint(j1, pin.JointModelPY(), pin.SE3.Random(), "b")
    j3 = m.addJoint(j2, pin.JointModelRZ(), pin.SE3.Random(), "c")
    for j in (j1, j2, j3):
        m.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
        m.addFrame(pin.Frame(f"body{j}", j, 0, pin.SE3.Random(), pin.FrameType.BODY))
    rec = json.loads(json.dumps({"kinematics": kinematic_record(m), "visuals": []}))
    m2, _, dropped = model_from_record(rec)
    assert dropped == [] and list(m2.names) == list(m.names)
    assert [f.name for f in m2.frames] == [f.name for f in m.frames]
    rng = np.random.default_rng(0)
    q, v, a = (rng.normal(size=3) for _ in range(3))
    d, d2 = m.createData(), m2.createData()
    assert np.allclose(pin.rnea(m, d, q, v, a), pin.rnea(m2, d2, q, v, a), atol=1e-12)
    pin.framesForwardKinematics(m, d, q)
    pin.framesForwardKinematics(m2, d2, q)
    for f in range(m.nframes):
        assert np.allclose(d.oMf[f].homogeneous, d2.oMf[f].homogeneous, atol=1e-12)


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_no_figure_worker_outlives_its_command(how, tmp_path):
    """`fjrobots paper` starts its figure workers before the run: stopped during the run,
    it leaves no worker behind and (SIGTERM) nothing in --out."""
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "fjrobots", "paper", "--t-final", "30", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # fmt: skip
    deadline, kids = time.monotonic() + 60, []
    while time.monotonic() < deadline and not kids and proc.poll() is None:
        time.sleep(0.05)
        with contextlib.suppress(psutil.Error):  # one may end while it is listed
            kids = [k for k in _descendants(proc)
                    if any("fjrobots.viz.figure_pool" in a for a in k.cmdline())]
    assert len(kids) == 1 or _kill_group(proc), "no figure worker was started"
    _signal_and_check_no_child_survives(proc, kids, how)
    if how == "SIGTERM":
        assert not out.exists() or not any(out.iterdir())
