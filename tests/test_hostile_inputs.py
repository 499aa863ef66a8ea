"""Hostile inputs: what a file or a flag says about its own size is checked before the work.

A result file's arrays are checked from their ``.npy`` headers before any is read; its
metadata's size and nesting, its values and a Pinocchio record's counts and axes before use.
Every refusal is one ``fjrobots: error:`` line, exit 2, nothing written.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fjrobots.cli import main


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def _npy(a) -> bytes:
    b = io.BytesIO()
    np.save(b, np.asarray(a), allow_pickle=True)
    return b.getvalue()


def _header(shape, descr: str = "<f8") -> bytes:
    b = io.BytesIO()
    np.lib.format.write_array_header_1_0(b, {"descr": descr, "fortran_order": False,
                                             "shape": shape})  # fmt: skip
    return b.getvalue()


def _write(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, v)
    return path


def _one_row(members: dict[str, bytes], n: int) -> dict[str, bytes]:
    """The arrays of a one-sample result of ``n`` joints (zeros)."""
    from fjrobots.simulation.result import SERIES

    out = {k: v for k, v in members.items() if k.removesuffix(".npy") not in SERIES}
    out["t.npy"] = _npy(np.zeros(1))
    out.update({f"{k}.npy": _npy(np.zeros((1, w * n))) for k, w in SERIES.items()})
    return out


def _meta(members: dict[str, bytes]) -> dict:
    return json.loads(str(np.load(io.BytesIO(members["metadata.npy"]))))


def _with(members: dict[str, bytes], **arrays) -> dict[str, bytes]:
    return {**members, **{f"{k}.npy": v for k, v in arrays.items()}}


#: Each case: (members of the good file) -> members of a hostile one; True where the refusal
#: must come from the headers alone (no array read at all).
def _cases():
    deep = "[" * 100_000 + "]" * 100_000
    return {
        "a header claiming 2 TiB": (lambda m: _with(m, t=_header((2**38,)) + bytes(64)), True),
        "a member holding more than its header says": (
            lambda m: _with(m, q=m["q.npy"] + bytes(2**20)), True),
        "a member over the size limit": (lambda m: _with(m, junk=_npy(np.zeros(2**21))), True),
        "10 000 joints": (lambda m: _one_row(m, 10_000), True),
        "numbers as text": (lambda m: _with(m, q=_npy(np.load(io.BytesIO(m["q.npy"])).astype(
            str))), True),
        "pickled objects": (lambda m: _with(m, q=_npy(np.array([None] * 3, object))), True),
        "too many members": (lambda m: {**m, **{f"x{i}.npy": _npy(0.0) for i in range(80)}},
                             True),
        "a NaN in a series": (lambda m: _with(m, v=_npy(np.full_like(
            np.load(io.BytesIO(m["v.npy"])), np.nan))), False),
        "an infinite time": (lambda m: _with(m, t=_npy(np.r_[np.load(io.BytesIO(m["t.npy"]))[
            :-1], np.inf])), False),
        "deeply nested metadata": (lambda m: _with(m, metadata=_npy(np.array(
            json.dumps({**_meta(m), "x": 1})[:-1] + ', "y": ' + deep + "}"))), False),
        "metadata nested 40 deep": (lambda m: _with(m, metadata=_npy(np.array(json.dumps(
            {**_meta(m), "x": json.loads("[" * 40 + "]" * 40)})))), False),
        "a 5000-digit integer": (lambda m: _with(m, metadata=_npy(np.array(
            json.dumps(_meta(m))[:-1] + ', "x": ' + "9" * 5000 + "}"))), False),
    }


@pytest.mark.parametrize("case", list(_cases()))
def test_hostile_result_files_are_refused_before_they_are_read(
        case, tmp_path, short_result_path, capsys, monkeypatch):  # fmt: skip
    import fjrobots.simulation.result as result_module

    monkeypatch.setattr(result_module, "MAX_ARRAY_BYTES", 2**23)  # "over the limit": 16 MB
    make, headers_only = _cases()[case]
    bad = _write(tmp_path / "bad.npz", make(_members(short_result_path)))
    reads = []
    real_read = np.lib.format.read_array
    monkeypatch.setattr(np.lib.format, "read_array",
                        lambda *a, **k: reads.append(1) or real_read(*a, **k))  # fmt: skip
    out = tmp_path / "out"
    for argv in (["plot", str(bad), "--out", str(out)],
                 ["play", str(bad), "--html", str(out / "p.html")],
                 ["compare", str(bad), str(short_result_path), "--out", str(out)]):  # fmt: skip
        reads.clear()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"fjrobots: error: {bad}"), err
        assert len(err) < 400, err
        assert not (headers_only and reads), f"{argv}: an array was read before the check"
    assert not out.exists()


def test_the_good_file_of_those_cases_loads(short_result_path):
    """The control: the file the cases are made from, rewritten the same way, loads."""
    import fjrobots as fj

    back = fj.SimulationResult.load(short_result_path)
    assert back.q.shape[1] == 3 and np.all(np.isfinite(back.q))


def _record(n_joints: int, axis=(0.0, 0.0, 1.0), n_visuals: int = 1) -> dict:
    import pinocchio as pin

    from fjrobots.model.loading import kinematic_record

    model = pin.Model()
    for j in range(n_joints):
        model.addJoint(j, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.0, 1.0])),
                       pin.SE3.Identity(), f"joint{j + 1}")  # fmt: skip
        model.appendBodyToJoint(j + 1, pin.Inertia.Random(), pin.SE3.Identity())
    rec = kinematic_record(model)
    rec["joints"][-1]["axis"] = list(axis)
    sphere = {"name": "s", "joint": 1, "frame": 0, "placement": np.eye(4).tolist(),
              "shape": {"type": "sphere", "radius": 0.1}, "mesh": "", "scale": [1, 1, 1],
              "color": [1, 1, 1, 1], "override_material": False}  # fmt: skip
    return {"kinematics": rec, "visuals": [sphere] * n_visuals}


@pytest.mark.parametrize(("what", "record", "message"), [
    ("a NaN axis", lambda: _record(3, (np.nan, 0, 0)), "finite unit vector"),
    ("a zero axis", lambda: _record(3, (0, 0, 0)), "finite unit vector"),
    ("a long axis", lambda: _record(3, (0, 0, 2)), "finite unit vector"),
    ("201 joints", lambda: _record(201), "201 joints; at most 200"),
    ("2001 visuals", lambda: _record(2, n_visuals=2001), "2001 visuals; at most 2000"),
])  # fmt: skip
def test_a_pinocchio_record_is_counted_and_its_axes_checked(what, record, message):
    from fjrobots.exceptions import ModelLoadError
    from fjrobots.model.loading import model_from_record

    model_from_record(_record(3))  # the control
    with pytest.raises(ModelLoadError, match=message) as e:
        model_from_record(record())
    assert "\n" not in str(e.value) and len(str(e.value)) < 300


# ------------------------------------------------------------------------------- outputs


@pytest.mark.parametrize("name", ["playback.html", "fig4_tracking.png", "result.npz"])
def test_a_folder_where_an_output_file_goes_is_refused_before_the_run(
        name, tmp_path, capsys, monkeypatch):  # fmt: skip
    import fjrobots.simulation.runner as runner

    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    (out / "fig5_tracking_errors.png").write_bytes(b"old")
    monkeypatch.setattr(runner, "run", lambda *a, **k: pytest.fail("the run started"))
    assert main(["simulate", "paper", "--t-final", "0.01", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out / name} is a folder" in err, err
    assert sorted(p.name for p in out.iterdir()) == sorted([name, "fig5_tracking_errors.png"])
    assert (out / "fig5_tracking_errors.png").read_bytes() == b"old"


def test_the_move_into_out_is_all_or_nothing(tmp_path):
    from fjrobots._io import staged_dir
    from fjrobots.exceptions import InvalidParameterError

    out = tmp_path / "out"
    (out / "b.txt").mkdir(parents=True)
    (out / "a.txt").write_text("old")
    with pytest.raises(InvalidParameterError, match="b.txt is a folder"):
        with staged_dir(out) as tmp:
            (tmp / "a.txt").write_text("new")
            (tmp / "b.txt").write_text("new")
    assert (out / "a.txt").read_text() == "old" and (out / "b.txt").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder left


def test_a_staging_folder_of_a_killed_command_is_removed_by_the_next(tmp_path):
    """A SIGKILLed command cannot clean up its staging folder; the next one into the same
    --out removes it (its process is gone), not one of a command still running."""
    import os

    from fjrobots._io import staged_dir

    out = tmp_path / "run"
    dead = tmp_path / ".run.999999999.abc.tmp"  # beyond any pid (Linux's pid_max is 2**22)
    alive = tmp_path / f".run.{os.getppid()}.abc.tmp"
    for d in (dead, alive):
        (d / "fig1.png").parent.mkdir()
        (d / "fig1.png").write_bytes(b"x")
    with staged_dir(out) as tmp:
        (tmp / "m.json").write_text("{}")
    assert not dead.exists() and alive.exists() and (out / "m.json").exists()


# --------------------------------------------------- limits from what the input says of itself


def _one_line(argv, capsys, *needles) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fjrobots: error: "), err
    assert all(n in err for n in needles), err
    return err


@pytest.mark.parametrize("params", [["-p", "gains.k1=100:200:100000000"],
                                    ["-p", "gains.k1=100:200:1000", "-p", "gains.l1=1:2:1000"],
                                    ["-p", "gains.k1=100:200", "--random", "1000000000"],
                                    ["-p", "gains.k1=" + ",".join(["100"] * 100_001)]])
def test_a_sweep_counts_its_runs_before_it_makes_them(params, tmp_path, capsys):
    import tracemalloc

    out = tmp_path / "s.csv"
    tracemalloc.start()
    try:
        _one_line(["sweep", *params, "--out", str(out)], capsys, "more than 100,000",
                  "--max-runs")  # fmt: skip
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20 and not out.exists()


@pytest.mark.parametrize("command", [["sweep", "-p", "gains.k1=100,200"], ["tune", "paper"]])
def test_workers_are_bounded_by_the_cores(command, tmp_path, capsys):
    import os

    too_many = max(2, len(os.sched_getaffinity(0))) + 1
    out = tmp_path / ("o.toml" if command[0] == "tune" else "o.csv")
    _one_line([*command, "--workers", str(too_many), "--out", str(out)], capsys,
              f"--workers is {too_many}")  # fmt: skip
    assert not out.exists()


@pytest.mark.parametrize(("span", "flags", "needle"), [
    (None, ["--fps", "inf", "--html", "p.html"], "at most 1000"),
    (None, ["--fps", "1e7"], "at most 1000"),  # the live viewer: refused before it starts
    (1e9, ["--html", "p.html"], "Lower --fps"),
])  # fmt: skip
def test_playback_frames_are_counted_before_they_are_made(
        span, flags, needle, tmp_path, short_result_path, capsys, monkeypatch):  # fmt: skip
    pytest.importorskip("meshcat")
    import fjrobots.viz.playback as playback

    path = short_result_path
    if span is not None:
        m = _members(short_result_path)
        t = np.load(io.BytesIO(m["t.npy"]))
        path = _write(tmp_path / "long.npz", _with(m, t=_npy(np.r_[t[:-1], span])))
    monkeypatch.setattr(playback, "robot_geometry", lambda *a, **k: pytest.fail("drawn"))
    monkeypatch.chdir(tmp_path)
    _one_line(["play", str(path), *flags], capsys, needle)
    assert not (tmp_path / "p.html").exists()


def _binary_stl(faces_claimed: int, faces: int = 1) -> bytes:
    import struct

    tri = struct.pack("<12fH", *([0.0] * 3 + [0, 0, 0, 1, 0, 0, 0, 1, 0]), 0)
    return b"\0" * 80 + struct.pack("<I", faces_claimed) + tri * faces


@pytest.mark.parametrize(("name", "data"), [
    ("big.stl", _binary_stl(2_000_000)),
    ("big.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                b"element face 2000000\nproperty list uchar int vertex_indices\nend_header\n"),
    ("long.obj", b"v 0 0 0\n" * 40_000),  # over the (lowered) byte limit
])  # fmt: skip
def test_a_mesh_too_big_to_load_is_left_out_before_any_loader_reads_it(
        name, data, tmp_path, monkeypatch):  # fmt: skip
    import fjrobots.model.meshes as meshes

    monkeypatch.setattr(meshes, "MAX_MESH_BYTES", 2**18)
    small = tmp_path / "small.stl"
    small.write_bytes(_binary_stl(1))
    assert meshes.safe_mesh(small) == small  # the control
    big = tmp_path / name
    big.write_bytes(data)
    with pytest.warns(UserWarning, match=r"is not drawn: (its header says 2,000,000 triangles|"
                                         r"it has 320,000 bytes)"):  # fmt: skip
        assert meshes.safe_mesh(big) is None


# ------------------------------------------------------------------------------- the viewer


@pytest.mark.parametrize(("web_host", "header", "allowed"), [
    ("127.1", "evil.example:7000", False),  # 127.1 is loopback: the check stays on
    ("2130706433", "evil.example", False),
    ("0x7f.0.0.1", "evil.example", False),
    ("127.0.0.1", "127.1:7000", True),
    ("127.0.0.1", "0177.0.0.1", True),
    ("127.0.0.1", "127.0.0.1 evil.example", False),
    ("127.0.0.1", "128.1", False),
    ("0.0.0.0", "evil.example", True),  # shared on purpose
])  # fmt: skip
def test_the_host_check_reads_addresses_as_the_c_library_does(web_host, header, allowed):
    from fjrobots.viz.meshcat_bridge import host_allowed

    assert host_allowed(header, web_host) is allowed


@pytest.mark.parametrize(("host", "needle"), [("no-such-host.invalid", "cannot be resolved"),
                                              ("192.0.2.1", "not an address of this machine")])
def test_a_host_the_viewer_cannot_listen_on_is_one_line_at_once(host, needle, tmp_path,
                                                                capsys, monkeypatch):  # fmt: skip
    pytest.importorskip("meshcat")
    import fjrobots.viz.playback as playback

    monkeypatch.setattr(playback.subprocess, "Popen", lambda *a, **k: pytest.fail("started"))
    monkeypatch.setattr(playback, "robot_geometry", lambda *a, **k: pytest.fail("drawn"))
    _one_line(["play", str(tmp_path / "r.npz"), "--host", host], capsys, f"--host {host}",
              needle)  # fmt: skip


def test_the_command_socket_answers_only_its_token():
    """Another local user can reach 127.0.0.1: without this viewer's token the command socket
    does not answer (the viewer's own client, with it, does)."""
    pytest.importorskip("meshcat")
    import zmq

    from fjrobots.viz.playback import MeshcatServer

    with MeshcatServer() as server:
        assert server.url.startswith("http://127.0.0.1:")  # asked over the socket: the control
        ctx = zmq.Context.instance()
        for password in (None, b"guess"):
            sock = ctx.socket(zmq.REQ)
            sock.linger = 0
            if password is not None:
                sock.plain_username, sock.plain_password = b"fjrobots", password
            sock.connect(server.zmq_url)
            sock.send(b"url")
            answered = sock.poll(1500, zmq.POLLIN)
            sock.close()
            assert not answered, f"the command socket answered a client with {password!r}"


# ------------------------------------------------------------- C++ messages reduced to a line

BROKEN_MESHES = {
    "bad.dae": b'<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASch'
               b'ema" version="1.4.1"><library_geometries><geometry id="g"><mesh><source id="s">'
               b'<float_array id="a" count="9">0 0 0 1</float_array></source></mesh></geometry>'
               b"</library_geometries></COLLADA>",
    "bad.stl": b"solid x\nfacet normal 0 0 1\n outer loop\n vertex 0 0 0\nendsolid\n",
}


@pytest.mark.parametrize("name", list(BROKEN_MESHES))
def test_a_broken_mesh_is_one_line_naming_it_and_why(name, tmp_path, short_result_path,
                                                     capsys):  # fmt: skip
    pytest.importorskip("meshcat")
    from fjrobots.model import paper_urdf_path

    (tmp_path / name).write_bytes(BROKEN_MESHES[name])
    urdf = tmp_path / "arm.urdf"
    text = paper_urdf_path().read_text()
    urdf.write_text(text.replace("<cylinder", f'<mesh filename="{name}"/><!--', 1).replace(
        "/></geometry>", "--></geometry>", 1))  # fmt: skip
    assert f'<mesh filename="{name}"/>' in urdf.read_text()
    err = _one_line(["play", str(short_result_path), "--urdf", str(urdf), "--html",
                     str(tmp_path / "p.html"), "--mesh-faces", "0"], capsys,
                    f"Could not load resource {tmp_path / name}: ")  # fmt: skip
    assert "fjrobots-meshes" not in err and "in function" not in err and "Hint" not in err


def test_first_line_keeps_what_a_cpp_message_says():
    from fjrobots.exceptions import first_line

    cpp = RuntimeError("From file: /src/assimp.cpp\nin function: void load()\nat line: 91\n"
                       "message: Could not load resource m.dae\nBad float_array.\n"
                       "Hint: the mesh directory may be wrong.")  # fmt: skip
    assert first_line(cpp) == "Could not load resource m.dae: Bad float_array."
    boost = TypeError("Python argument types in\n    Frame.__init__(Frame, str, int)\n"
                      "did not match C++ signature:\n    __init__(_object* self, ...)")
    assert first_line(boost) == "wrong argument types for Frame.__init__(Frame, str, int)"
    assert first_line(ValueError("x" * 1000)).endswith("...")
    assert len(first_line(ValueError("x" * 1000))) == 300


def test_a_xacro_mesh_under_find_is_its_package_path(tmp_path):
    """The folder rule reaches a --package-dir folder by package://NAME/ only; a xacro's
    ``$(find NAME)/m.stl`` is written so, and so is drawn."""
    pytest.importorskip("xacro")
    from fjrobots.model.meshes import MeshRoots, resolve_mesh
    from fjrobots.model.urdf import expand_xacro

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.stl").write_bytes(b"solid m\nendsolid m\n")
    x = tmp_path / "robot" / "r.urdf.xacro"
    x.parent.mkdir()
    x.write_text('<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="r"><link name="a">'
                 '<visual><geometry><mesh filename="$(find p)/m.stl"/></geometry></visual>'
                 "</link></robot>")  # fmt: skip
    text = expand_xacro(x, {"p": str(pkg)})
    assert 'filename="package://p/m.stl"' in text
    roots = MeshRoots.for_urdf(x, {"p": pkg})
    assert resolve_mesh("package://p/m.stl", roots) == pkg / "m.stl"
    from fjrobots.exceptions import ModelLoadError

    with pytest.raises(ModelLoadError, match="outside the folders"):
        resolve_mesh(str(pkg / "m.stl"), roots)  # the absolute path: refused
