"""Playback without a browser: geometry from the run's URDF, bad input, the server's lifetime.

The Ctrl-C test runs `fjrobots play ... --loop` as a subprocess, waits for the URL, sends
SIGINT, and checks that no meshcat server (its child) survives and that the ports are free.
"""

from __future__ import annotations

import dataclasses
import re
import signal
import socket
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from playback_support import T_SHORT, start_play

pytest.importorskip("meshcat", reason='playback needs meshcat: pip install "fjrobots[viz]"')
psutil = pytest.importorskip("psutil")

import fjrobots as fj
from fjrobots import ModelLoadError
from fjrobots.cli import main
from fjrobots.model import paper_urdf_path
from fjrobots.viz.playback import MeshcatServer, frame_times, play, robot_geometry


def _urdf_variant(tmp_path, name, **replacements):
    text = paper_urdf_path().read_text()
    for old, new in replacements.items():
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p


TWO_LINK = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <joint name="a" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01"
    iyz="0" izz="0.01"/></inertial></link>
  <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.5 0"/>
    <axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01"
    iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


# ---------------------------------------------------------------- geometry, chosen and checked


def test_geometry_comes_from_the_runs_urdf(short_result):
    g = robot_geometry(short_result)
    assert g.source == short_result.metadata["source"]
    assert g.model.nq == 3
    assert [o.name for o in g.visual_model.geometryObjects] == ["link1_0", "link2_0", "link3_0"]


def test_analytic_run_is_drawn_with_the_bundled_arm(short_result):
    meta = {**short_result.metadata, "backend": "analytic", "source": ""}
    g = robot_geometry(dataclasses.replace(short_result, metadata=meta))
    assert g.source == str(paper_urdf_path())


def test_a_vanished_urdf_falls_back_with_a_warning(short_result):
    meta = {**short_result.metadata, "source": "/nonexistent/arm.urdf", "robot_spec": None}
    with pytest.warns(UserWarning, match="is gone"):
        g = robot_geometry(dataclasses.replace(short_result, metadata=meta))
    assert g.source == str(paper_urdf_path())


def test_a_urdf_of_another_robot_is_refused(short_result, tmp_path):
    two = tmp_path / "two_link.urdf"
    two.write_text(TWO_LINK)
    with pytest.raises(ModelLoadError, match="different robot"):
        robot_geometry(short_result, urdf=two)
    renamed = _urdf_variant(tmp_path, "renamed.urdf", **{'"joint3"': '"wrist"'})
    with pytest.raises(ModelLoadError, match=r"different robot.*wrist"):
        robot_geometry(short_result, urdf=renamed)


def test_a_run_of_unknown_robot_asks_for_its_urdf(short_result):
    for spec in (None, short_result.metadata["robot_spec"]):  # no record; a record of 3 joints
        meta = {**short_result.metadata, "source": "", "n": 2, "robot_spec": spec}
        two = dataclasses.replace(short_result, q=short_result.q[:, :2], metadata=meta)
        with pytest.raises(ModelLoadError, match="--urdf"):
            robot_geometry(two)


def test_missing_mesh_warns_and_keeps_the_primitives(short_result, tmp_path):
    p = _urdf_variant(tmp_path, "mesh.urdf", **{
        '<geometry><cylinder radius="0.018" length="0.4"/></geometry>':
        '<geometry><mesh filename="package://arm/meshes/link2.stl"/></geometry>'})  # fmt: skip
    with pytest.warns(UserWarning, match="link2.stl"):
        g = robot_geometry(short_result, urdf=p)
    assert [o.name for o in g.visual_model.geometryObjects] == ["link1_0", "link3_0"]
    assert g.dropped_meshes == ("package://arm/meshes/link2.stl",)


def test_missing_meshes_warn_in_one_short_line(short_result, tmp_path):
    """Every link's mesh missing (a URDF copied without its package): the warning counts them
    and names their files, not every full package path."""
    subs = {f'<cylinder radius="{r}" length="{L}"/>':
            f'<mesh filename="package://some_long_package_name_description/meshes/visual/'
            f'link{i}_with_a_long_name.dae"/>'
            for i, (r, L) in enumerate((("0.02", "0.5"), ("0.018", "0.4"), ("0.016", "0.3")))}
    p = _urdf_variant(tmp_path, "meshes.urdf", **subs)
    with pytest.warns(UserWarning) as caught:
        robot_geometry(short_result, urdf=p)
    text = str(caught[0].message)
    assert "3 mesh file(s) (link0_with_a_long_name.dae, link1_with" in text
    assert "package://some_long" not in text and "\n" not in text


def test_meshes_are_found_through_package_urls(short_result, tmp_path):
    pkg = tmp_path / "arm_description"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    tri = "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 0.1 0 0\n  vertex 0 0.1 0\n"
    (pkg / "meshes" / "link2.stl").write_text(f"solid t\n{tri} endloop\nendfacet\nendsolid t\n")
    text = paper_urdf_path().read_text().replace(
        '<geometry><cylinder radius="0.018" length="0.4"/></geometry>',
        '<geometry><mesh filename="package://arm_description/meshes/link2.stl"/></geometry>')
    (pkg / "urdf" / "arm.urdf").write_text(text)
    with pytest.warns(UserWarning, match="link2.stl"):  # the package's folder is not named
        robot_geometry(short_result, urdf=pkg / "urdf" / "arm.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = robot_geometry(short_result, urdf=pkg / "urdf" / "arm.urdf",
                           package_dirs={"arm_description": pkg})
    objs = g.visual_model.geometryObjects
    assert [o.name for o in objs] == ["link1_0", "link2_0", "link3_0"] and not g.dropped_meshes
    assert objs[1].meshPath == str(pkg / "meshes" / "link2.stl")


def test_frame_times_cover_the_run(short_result):
    t = frame_times(short_result, 30.0)
    assert t[0] == 0.0 and len(t) == int(T_SHORT * 30) + 1
    np.testing.assert_allclose(np.diff(t), 1 / 30)
    assert t[-1] <= short_result.t[-1] + 1e-12


# ---------------------------------------------------------------- bad input at the CLI


def _one_line_error(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("fjrobots: error: "), err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("command", ["play", "plot"])
def test_cli_missing_result_is_one_line(capsys, tmp_path, command):
    err = _one_line_error(capsys, [command, str(tmp_path / "none.npz")])
    assert "No result file" in err


def test_cli_corrupt_result_is_one_line(capsys, tmp_path, short_result_path):
    bad = tmp_path / "result.npz"
    bad.write_bytes(short_result_path.read_bytes()[:2000])  # a truncated copy
    err = _one_line_error(capsys, ["play", str(bad), "--html", str(tmp_path / "x.html")])
    assert "not a readable result" in err
    assert not (tmp_path / "x.html").exists()
    _one_line_error(capsys, ["compare", str(bad), str(short_result_path)])


def test_cli_urdf_of_another_robot_is_one_line(capsys, tmp_path, short_result_path):
    two = tmp_path / "two_link.urdf"
    two.write_text(TWO_LINK)
    out = tmp_path / "x.html"
    err = _one_line_error(capsys, ["play", str(short_result_path), "--urdf", str(two),
                                   "--html", str(out)])  # fmt: skip
    assert "different robot" in err and "['a', 'b']" in err
    assert list(tmp_path.iterdir()) == [two]  # nothing half-written


def test_cli_unwritable_outputs_are_one_line(capsys, tmp_path, short_result_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    err = _one_line_error(capsys, ["play", str(short_result_path), "--html", str(tmp_path)])
    assert "is a directory" in err
    err = _one_line_error(capsys, ["play", str(short_result_path), "--html",
                                   str(blocker / "x.html")])  # fmt: skip
    assert "is a file, not a folder" in err
    err = _one_line_error(capsys, ["plot", str(short_result_path), "--out", str(blocker / "d")])
    assert "is a file, not a folder" in err


def test_cli_play_html_writes_the_file(capsys, tmp_path, short_result_path):
    out = tmp_path / "sub" / "p.html"
    assert main(["play", str(short_result_path), "--html", str(out), "--show-motor"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    text = out.read_text()
    assert "new MeshCat.Viewer" in text and out.stat().st_size > 100_000
    assert [p.name for p in out.parent.iterdir()] == ["p.html"]  # no temporary left


# ---------------------------------------------------------------- the server's lifetime


def _listening_ports(proc: psutil.Process) -> set[int]:
    return {c.laddr.port for c in proc.net_connections(kind="inet") if c.status == "LISTEN"}


def _port_is_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _servers_of(proc) -> list[psutil.Process]:
    kids = psutil.Process(proc.pid).children(recursive=True)
    servers = [k for k in kids if "meshcat_bridge" in " ".join(k.cmdline())]
    assert servers, f"no meshcat server among the children {[k.cmdline() for k in kids]}"
    return servers


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_playback_leaves_no_server(short_result_path, sig):
    proc, url = start_play(short_result_path, "--loop")
    try:
        servers = _servers_of(proc)
        ports = set().union(*(_listening_ports(s) for s in servers))
        web_port = int(url.rsplit(":", 1)[1].split("/")[0])
        assert web_port in ports and len(ports) >= 2  # the web port and the zmq port
        time.sleep(0.5)  # let it play a few frames
        proc.send_signal(sig)
        rc = proc.wait(timeout=30)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, err
    assert "fjrobots: interrupted" in err and "Traceback" not in err
    _, alive = psutil.wait_procs(servers, timeout=10)
    assert alive == []
    assert all(_port_is_free(p) for p in ports), ports


def test_server_dies_with_a_killed_parent(short_result_path):
    proc, _ = start_play(short_result_path, "--loop")
    servers = _servers_of(proc)
    proc.kill()  # SIGKILL: no Python cleanup runs; the kernel's parent-death signal must
    proc.wait(timeout=30)
    _, alive = psutil.wait_procs(servers, timeout=10)
    for p in alive:
        p.kill()
    assert alive == []


def test_play_from_python_closes_its_server(short_result):
    urls = []
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    t0 = time.monotonic()
    play(short_result, speed=5.0, on_url=urls.append)
    wall = time.monotonic() - t0
    assert urls and urls[0].startswith("http://127.0.0.1:")
    assert wall >= T_SHORT / 5.0  # it played in (scaled) real time, not instantly
    left = {p.pid for p in psutil.Process().children(recursive=True)} - before
    assert not [p for p in left if psutil.pid_exists(p) and
                psutil.Process(p).status() != psutil.STATUS_ZOMBIE]  # fmt: skip


def test_server_context_manager_terminates_on_error():
    with pytest.raises(RuntimeError, match="boom"), MeshcatServer() as server:
        pid = server.pid
        assert psutil.pid_exists(pid)
        raise RuntimeError("boom")
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


# ---------------------------------------------------------------- fjrobots paper writes the HTML


def test_paper_writes_playback_html_unless_told_not_to(tmp_path):
    args = ["paper", "--t-final", "0.1", "--quiet", "--no-figures"]
    assert main([*args, "--out", str(tmp_path / "with")]) == 0
    assert (tmp_path / "with" / "playback.html").stat().st_size > 100_000
    assert main([*args, "--out", str(tmp_path / "without"), "--no-html"]) == 0
    assert not (tmp_path / "without" / "playback.html").exists()
    assert (tmp_path / "without" / "result.npz").exists()


def test_without_meshcat_the_html_is_skipped_with_a_warning(short_result, tmp_path, capsys,
                                                            monkeypatch):  # fmt: skip
    import fjrobots.viz.playback as pb
    from fjrobots.cli.paper import write_outputs
    from fjrobots.exceptions import OptionalDependencyError

    def no_meshcat():
        raise OptionalDependencyError(f"Playback needs meshcat; {pb.INSTALL_HINT}.")

    monkeypatch.setattr(pb, "_require_meshcat", no_meshcat)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_outputs(short_result, tmp_path, figures=False, html=True)
    err = capsys.readouterr().err
    assert "playback.html skipped" in err and "fjrobots[viz]" in err
    assert (tmp_path / "metrics.json").exists() and not (tmp_path / "playback.html").exists()


def test_geometry_of_a_loaded_robot_is_the_simulated_model():
    """A run of the Panda with its fingers locked replays on the same 7-joint model, rebuilt
    from the loader's record in the result (not from the raw 9-joint URDF)."""
    from fjrobots.viz.playback import robot_geometry

    robot = fj.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    r = fj.simulate(fj.default_scenario(robot, t_final=0.02, warn_limits=False))
    back = fj.SimulationResult.load(r.save(Path(tempfile.mkdtemp()) / "r.npz"))
    g = robot_geometry(back)
    assert g.model.nq == 7 and list(g.model.names[1:]) == back.joint_names
    assert len(g.visual_model.geometryObjects) > 0


def _page_commands(html: str) -> list[dict]:
    """The msgpack commands a playback page replays (base64, gzip, length-prefixed)."""
    import base64
    import gzip
    import struct

    import umsgpack

    text = re.search(r'<script id="fjrobots-scene"[^>]*>\s*([^<]+)</script>', html).group(1)
    buf = gzip.decompress(base64.b64decode(text.strip()))
    out, off = [], 0
    while off < len(buf):
        (n,) = struct.unpack_from("<I", buf, off)
        out.append(umsgpack.unpackb(buf[off + 4:off + 4 + n]))
        off += 4 + n
    return out


def _blob_refs(obj) -> list[int]:
    if isinstance(obj, dict):
        if set(obj) == {"fjrobots_blob"}:
            return [obj["fjrobots_blob"]]
        return [i for v in obj.values() for i in _blob_refs(v)]
    if isinstance(obj, list):
        return [i for v in obj for i in _blob_refs(v)]
    return []


@pytest.fixture(scope="module")
def mesh_arm(tmp_path_factory):
    """The paper arm with link 2 drawn from a 5120-triangle STL mesh (a package:// URL)."""
    import trimesh

    pkg = tmp_path_factory.mktemp("meshes") / "arm_description"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    trimesh.creation.icosphere(subdivisions=4, radius=0.05).export(pkg / "meshes" / "link2.stl")
    text = paper_urdf_path().read_text().replace(
        '<geometry><cylinder radius="0.018" length="0.4"/></geometry>',
        '<geometry><mesh filename="package://arm_description/meshes/link2.stl"/></geometry>')
    (pkg / "urdf" / "arm.urdf").write_text(text)
    return pkg / "urdf" / "arm.urdf"


@pytest.mark.parametrize("max_faces", [None, 300])
def test_page_stores_each_mesh_once_for_all_three_copies(short_result, mesh_arm, max_faces):
    from fjrobots.viz.playback import playback_html

    pkg = {"arm_description": mesh_arm.parents[1]}  # package:// roots are named, not guessed
    html = playback_html(short_result, urdf=mesh_arm, show_motor=True, max_faces=max_faces,
                         package_dirs=pkg)
    cmds = _page_commands(html)
    blobs = {c["index"]: c["data"] for c in cmds if c["type"] == "fjrobots_blob"}
    mesh_objects = [c for c in cmds if c["type"] == "set_object" and "link2_0" in c["path"]]
    assert len(mesh_objects) == 3  # robot, reference ghost, motor ghost
    refs = [sorted(_blob_refs(c)) for c in mesh_objects]
    assert refs[0] and refs[0] == refs[1] == refs[2]  # the same stored payloads, once
    assert len(blobs) == len(refs[0])
    if max_faces is None:  # the STL file itself, stored once
        (data,) = blobs.values()
        assert len(data.data) == (mesh_arm.parents[1] / "meshes" / "link2.stl").stat().st_size
    else:  # simplified: at most max_faces triangles (uint32 index array), positions once
        sizes = sorted(len(b.data) for b in blobs.values())
        assert 0 < sizes[0] and max(sizes) <= 4 * 3 * max_faces
    # the three copies cost one mesh: the page barely grows with the ghosts
    single = playback_html(short_result, urdf=mesh_arm, show_motor=False, max_faces=max_faces,
                           package_dirs=pkg)
    assert len(html) < 1.1 * len(single)


def test_simplified_mesh_keeps_the_shape(mesh_arm):
    import trimesh

    from fjrobots.viz.playback import simplified_mesh

    path = mesh_arm.parents[1] / "meshes" / "link2.stl"
    v, f = simplified_mesh(path, 500)
    assert v.dtype == np.float32 and f.dtype == np.uint32 and 100 < len(f) <= 500
    r = np.linalg.norm(v, axis=1)  # an icosphere of radius 5 cm stays one
    np.testing.assert_allclose(r, 0.05, atol=2e-3)
    assert trimesh.Trimesh(v, f).is_watertight


def test_recorded_keyframes_are_meshcats_own_transforms(short_result):
    """``RobotScene.record`` stores each placement as meshcat's ``set_transform`` would
    (position, and the same rotation as a quaternion [x, y, z, w]) without its conversion."""
    import meshcat
    import pinocchio as pin

    from fjrobots.viz.playback import RobotScene, _SceneRecorder

    geometry = robot_geometry(short_result)
    scene = RobotScene(meshcat.Visualizer(window=_SceneRecorder()), geometry, show_motor=True)
    rng = np.random.default_rng(3)
    frames = {name: rng.uniform(-2, 2, (4, 3)) for name in scene.copies}
    mine = {p.lower(): c.lower() for p, c in scene.record(frames, 30.0).clips.items()}
    ref = meshcat.animation.Animation(default_framerate=30.0)  # meshcat's way, per keyframe
    for name, viz in scene.copies.items():
        gm, gd = viz.visual_model, viz.visual_data
        for k, q in enumerate(frames[name]):
            pin.forwardKinematics(viz.model, viz.data, q)
            pin.updateGeometryPlacements(viz.model, viz.data, gm, gd)
            with ref.at_frame(scene.visualizer, k) as frame:
                for g, placement in zip(gm.geometryObjects, gd.oMg):
                    node = viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                    frame[node].set_transform(placement.homogeneous)
    theirs = {p.lower(): c.lower() for p, c in ref.clips.items()}
    assert mine.keys() == theirs.keys() and len(mine) == 9  # 3 links x 3 copies
    for path, clip in theirs.items():
        tracks = {t["name"]: t for t in mine[path]["tracks"]}
        for track in clip["tracks"]:
            got = tracks[track["name"]]
            assert got["type"] == track["type"]
            assert [k["time"] for k in got["keys"]] == [k["time"] for k in track["keys"]]
            a = np.array([k["value"] for k in got["keys"]])
            b = np.array([k["value"] for k in track["keys"]])
            if track["name"] == ".quaternion":  # q and -q are the same rotation
                b *= np.sign(np.sum(a * b, axis=1, keepdims=True))
            np.testing.assert_allclose(a, b, atol=1e-12, err_msg=f"{path} {track['name']}")


def test_the_camera_frames_the_robot_in_any_pose(tmp_path):
    """The paper arm keeps CAMERA_POSITION; a 12-link chain (2.4 m) moves the camera
    out along the same direction; for both, every frame's distance from the origin (FK at
    random poses) stays within the camera distance / 1.6."""
    import pinocchio as pin

    from fjrobots.model.chains import write_serial_chain_urdf
    from fjrobots.model.loading import load_rigid_model
    from fjrobots.model.urdf import paper_urdf_path
    from fjrobots.viz.playback import CAMERA_POSITION, camera_position

    arm = load_rigid_model(paper_urdf_path()).model
    np.testing.assert_allclose(camera_position(arm), CAMERA_POSITION)
    chain = load_rigid_model(write_serial_chain_urdf(tmp_path / "c.urdf", 12)).model
    c = camera_position(chain)
    assert np.linalg.norm(c) > 1.4 * np.linalg.norm(CAMERA_POSITION)
    np.testing.assert_allclose(np.cross(c, CAMERA_POSITION), 0.0, atol=1e-12)
    rng = np.random.default_rng(5)
    for model in (arm, chain):
        data, far = model.createData(), np.linalg.norm(camera_position(model)) / 1.6
        for _ in range(20):
            pin.framesForwardKinematics(model, data, rng.uniform(-np.pi, np.pi, model.nq))
            assert max(np.linalg.norm(M.translation) for M in data.oMf) <= far + 1e-12
