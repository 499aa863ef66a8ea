"""Safe by default: each promise of docs/security.md has a test here.

1 the viewer listens on loopback only; 2 meshes, the files they name (and a result's URDF)
only from the folders the user pointed at; 3-5 impossible URDF values refused before Pinocchio
sees them; 6-8 outputs checked before the work and written all or nothing, size limits up
front, malformed results; 9-10 sweeps: one writer per CSV, no worker outlives its sweep.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import subprocess
import sys
import time
import warnings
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
    page.unlink()
    for name in (str(pkg / "secret.obj"), f"file://{pkg / 'secret.obj'}"):  # only package://
        urdf = _mesh_urdf(robot, name)
        argv = ["play", str(short_result_path), "--urdf", str(urdf), "--html", str(page), *RAW]
        assert main([*argv, "--package-dir", f"arm_pkg={pkg}"]) == 2
        assert not page.exists()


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


# ------------------------------------- 2. the files a mesh names, held to the mesh's folders

#: In every file outside the robot's folder that a hostile mesh names: it must be in no page.
#: 36 bytes: a glTF buffer of one triangle holds all of it.
TOKEN = b"TOKEN-5d1e9-outside-the-robot-folder"
#: In the files inside the folder that the meshes name: the control (the test sees them).
INSIDE = b"INSIDE-8c2b4-a-file-in-robot-folders"
#: inotify's "opened" and "read" events.
IN_ACCESS, IN_OPEN = 0x1, 0x20


class _Opened:
    """Which of ``paths`` any process opens or reads while it is watching (Linux inotify):
    the C++ loaders inside Pinocchio (assimp) too, not only Python's ``open``."""

    def __init__(self, paths) -> None:
        import ctypes

        if not sys.platform.startswith("linux"):
            pytest.skip("watching which files are opened needs Linux's inotify")
        self.libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self.libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if self.fd < 0:
            pytest.skip("inotify is not available here")
        self.names = {self.libc.inotify_add_watch(self.fd, str(p).encode(), IN_OPEN | IN_ACCESS):
                      p.name for p in paths}  # fmt: skip
        assert all(wd >= 0 for wd in self.names)

    def names_opened(self) -> set[str]:
        """The names of the watched files opened or read since the watch began (it ends)."""
        import struct

        out: set[str] = set()
        while True:
            try:
                buf = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            off = 0
            while off < len(buf):
                wd, mask, _, n = struct.unpack_from("iIII", buf, off)
                off += 16 + n
                if mask & (IN_OPEN | IN_ACCESS):
                    out.add(self.names.get(wd, "?"))
        os.close(self.fd)
        return out


def _layers(data: bytes, depth: int = 0) -> list[bytes]:
    """``data`` and every layer inside it: each base64 run decoded (at each of its four
    alignments: a run may start with a byte of the msgpack around it), each gzip stream
    unpacked, to four levels."""
    import base64
    import re
    import zlib

    out = [data]
    if depth >= 4:
        return out
    for run in re.findall(rb"[A-Za-z0-9+/]{24,}={0,2}", data):
        for k in range(4):
            s = run[k:].rstrip(b"=")
            s = s[: len(s) - len(s) % 4] if len(s) % 4 == 1 else s
            try:
                out += _layers(base64.b64decode(s + b"=" * (-len(s) % 4)), depth + 1)
            except ValueError:
                pass
    at = data.find(b"\x1f\x8b\x08")
    while at >= 0:
        try:
            out += _layers(zlib.decompressobj(16 + zlib.MAX_WBITS).decompress(data[at:]),
                           depth + 1)  # fmt: skip
        except zlib.error:
            pass
        at = data.find(b"\x1f\x8b\x08", at + 1)
    return out


def _holds(data: bytes, token: bytes) -> bool:
    return any(token in layer for layer in _layers(data))


def _dae(images: list[str], extra: str = "") -> str:
    """A COLLADA triangle with a texture per entry of ``images`` (each an ``<init_from>``'s
    content) and ``extra`` inside its node."""
    imgs = "".join(f'<image id="i{k}"><init_from>{p}</init_from></image>'
                   for k, p in enumerate(images))  # fmt: skip
    return f"""<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
 <asset><unit meter="1"/><up_axis>Z_UP</up_axis></asset>
 <library_images>{imgs}</library_images>
 <library_effects><effect id="e"><profile_COMMON>
  <newparam sid="s"><surface type="2D"><init_from>i0</init_from></surface></newparam>
  <newparam sid="p"><sampler2D><source>s</source></sampler2D></newparam>
  <technique sid="c"><lambert><diffuse><texture texture="p" texcoord="uv"/></diffuse></lambert>
  </technique></profile_COMMON></effect></library_effects>
 <library_materials><material id="m"><instance_effect url="#e"/></material></library_materials>
 <library_geometries><geometry id="g"><mesh>
  <source id="x"><float_array id="xa" count="9">0 0 0 0.1 0 0 0 0.1 0</float_array>
   <technique_common><accessor source="#xa" count="3" stride="3"><param name="X" type="float"/>
   <param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common>
  </source>
  <vertices id="v"><input semantic="POSITION" source="#x"/></vertices>
  <triangles material="m" count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1 2</p>
  </triangles></mesh></geometry></library_geometries>
 <library_visual_scenes><visual_scene id="vs"><node id="n"><instance_geometry url="#g">
  <bind_material><technique_common><instance_material symbol="m" target="#m"/>
  </technique_common></bind_material></instance_geometry>{extra}</node></visual_scene>
 </library_visual_scenes>
 <scene><instance_visual_scene url="#vs"/></scene>
</COLLADA>
"""


def _gltf(buffer: str, images: list[str]) -> str:
    """A glTF of the triangles in ``buffer`` (36 bytes: 3 float vertices) textured by
    ``images``."""
    import json

    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
           "buffers": [{"uri": buffer, "byteLength": 36}],
           "bufferViews": [{"buffer": 0, "byteLength": 36}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [-1e38] * 3, "max": [1e38] * 3}],
           "images": [{"uri": u} for u in images],
           "textures": [{"source": k} for k in range(len(images))],
           "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]}
    return json.dumps(doc)


def _hostile_robot(tmp_path: Path, fmt: str, kind: str):
    """The paper arm in ``tmp_path/robot`` with link 2 drawn by a ``fmt`` mesh that names
    files outside the folder, and files inside it (the control). ``kind`` "plain": the names
    a loader left alone would read (an absolute path, ``../``, a symlink out; the mesh loads
    without the guard, so a test sees what the guard stops); "tricks": every other spelling
    (``file://`` URLs, percent-encoding, backslashes, text split by an element) and construct
    (another COLLADA document, ``xml:base``, an OBJ ``mtllib`` in a comment or over two lines,
    ``call``, an MTL's ``spectral`` file, a glTF buffer outside).
    Returns (URDF, the outside files, the inside files)."""
    from urllib.parse import quote

    robot = tmp_path / "robot"
    robot.mkdir()
    secret = tmp_path / "secret.png"
    secret.write_bytes(TOKEN * 4)
    (tmp_path / "other.dae").write_text(_dae([]).replace("<asset>", f"<!-- {TOKEN.decode()} -->"
                                                                    "<asset>"))  # fmt: skip
    (tmp_path / "evil.mtl").write_text(f"# {TOKEN.decode()}\nnewmtl m\nmap_Kd secret.png\n")
    (tmp_path / "buf.bin").write_bytes(TOKEN)
    (robot / "inside.png").write_bytes(INSIDE * 4)
    (robot / "inside.bin").write_bytes(INSIDE)
    (robot / "link.png").symlink_to(secret)
    plain = [str(secret), "../secret.png", "link.png"]
    tricks = [f"file://{secret}", quote("../secret.png", safe=""), "..\\secret.png",
              f"file://localhost{quote(str(secret))}", f"FILE:{secret}"]  # fmt: skip
    tri = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3\n"
    mesh = f"m.{fmt}"
    if (fmt, kind) == ("dae", "plain"):
        (robot / mesh).write_text(_dae(["inside.png", *plain]))
    elif fmt == "dae":
        (robot / mesh).write_text(_dae(["inside.png", *tricks, "../<b/>secret.png"],
                                       '<instance_node url="../other.dae#n"/><skeleton>'
                                       "../other.dae#n</skeleton>").replace(
            "<node ", '<node xml:base="/" '))  # fmt: skip
    elif fmt == "obj":
        maps = "".join(f"map_Kd {n}\n" for n in (plain if kind == "plain" else tricks))
        extra = ("map_bump -bm 1 ../secret.png\nKd spectral ../secret.png\n"
                 if kind == "tricks" else "")  # fmt: skip
        (robot / "ok.mtl").write_text(f"newmtl m\nKd 1 1 1\nmap_Ka inside.png\n{maps}{extra}")
        head = ("mtllib ../evil.mtl\n" if kind == "plain" else
                "# mtllib ../evil.mtl\nmtllib \\\n ../evil.mtl\ncall ../evil.mtl\n")  # fmt: skip
        (robot / mesh).write_text(f"{head}mtllib ok.mtl\n{tri}")
    elif kind == "plain":
        (robot / mesh).write_text(_gltf("inside.bin", ["inside.png", *plain]))
        (robot / "n.gltf").write_text(_gltf("../buf.bin", ["inside.png"]))
    else:
        (robot / mesh).write_text(_gltf("inside.bin", ["inside.png", *tricks]))
        (robot / "n.gltf").write_text(_gltf(f"file://{tmp_path / 'buf.bin'}", ["inside.png"]))
    text = _paper_variant(robot, "", "").read_text()
    text = text.replace('<cylinder radius="0.018" length="0.4"/>', f'<mesh filename="{mesh}"/>')
    if fmt == "gltf":  # link 3: a glTF whose buffer is outside
        text = text.replace('<cylinder radius="0.016" length="0.3"/>', '<mesh filename="n.gltf"/>')
    urdf = robot / "arm.urdf"
    urdf.write_text(text)
    outside = [secret, tmp_path / "other.dae", tmp_path / "evil.mtl", tmp_path / "buf.bin"]
    return urdf, outside, [robot / "inside.png", robot / "inside.bin"]


class _Window:
    """A meshcat "window" that keeps every message the live viewer's server would get (the
    msgpack bytes meshcat sends it)."""

    def __init__(self) -> None:
        self.messages: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.messages.append(umsgpack.packb(command.lower()))


class _Server:
    def __init__(self) -> None:
        import meshcat

        self.window = _Window()
        self.visualizer = meshcat.Visualizer(window=self.window)
        self.url = "http://127.0.0.1:7000/static/"


def _draw(how: str, urdf: Path, result_path: Path, tmp_path: Path) -> bytes:
    """Everything ``how`` ("full page", "simplified page", "live viewer") makes of the run
    drawn with ``urdf``: the page, or the messages to the viewer."""
    if how == "live viewer":
        from fjrobots import SimulationResult
        from fjrobots.viz.playback import play

        server = _Server()
        play(SimulationResult.load(result_path), urdf=urdf, server=server, speed=1e6,
             on_url=None)  # fmt: skip
        assert len(server.window.messages) > 10
        return b"".join(server.window.messages)
    page = tmp_path / "page.html"
    faces = RAW if how == "full page" else []
    assert main(["play", str(result_path), "--urdf", str(urdf), "--html", str(page),
                 *faces]) == 0  # fmt: skip
    return page.read_bytes()


@pytest.mark.parametrize("how", ["full page", "simplified page", "live viewer"])
@pytest.mark.parametrize("kind", ["plain", "tricks"])
@pytest.mark.parametrize("fmt", ["dae", "obj", "gltf"])
def test_the_files_a_mesh_names_are_read_only_from_its_folders(fmt, kind, how, tmp_path,
                                                               short_result_path):  # fmt: skip
    """A mesh's textures, material libraries, buffers and other documents are held to the
    URDF's folders (:func:`_hostile_robot`): those outside are never opened, by any process,
    and in no layer of the page or the viewer's messages; the mesh is still drawn with the
    files inside (the control), and one warning per mesh names what was left out."""
    pytest.importorskip("meshcat")
    urdf, outside, inside = _hostile_robot(tmp_path, fmt, kind)
    watch = _Opened(outside + inside)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        drawn = _draw(how, urdf, short_result_path, tmp_path)
    opened = watch.names_opened()
    assert not _holds(drawn, TOKEN), "a file outside the robot's folder is in what was drawn"
    assert not opened & {p.name for p in outside}, opened
    notes = [str(w.message) for w in caught if "left out" in str(w.message)
             or "not drawn" in str(w.message)]  # fmt: skip
    assert notes and all("\n" not in n and TOKEN.decode() not in n for n in notes), notes
    assert any(f"(m.{fmt}) names files that are left out, unread: " in n for n in notes), notes
    if kind == "plain":
        assert any("'../secret.png' (outside the folders the URDF may read from)" in n
                   for n in notes), notes  # fmt: skip
    # The control: the files inside were read, and drawn where the loaders embed them.
    assert "inside.png" in opened
    if how != "simplified page" and fmt == "dae":  # the texture (the simplified page: none)
        assert _holds(drawn, INSIDE)
    if fmt == "gltf":  # the triangle of the buffer inside; the one of the buffer outside: none
        assert "inside.bin" in opened
        assert how == "simplified page" or _holds(drawn, INSIDE)
        assert any("(n.gltf) is not drawn: it names the buffer " in n for n in notes), notes


@pytest.mark.parametrize("how", ["full page", "live viewer"])
def test_a_saved_records_mesh_names_files_only_beside_it(how, tmp_path):
    """The meshes of a saved Pinocchio record (a robot given as Pinocchio objects) are held
    to their own folder the same way: a texture outside is not opened and in no layer."""
    pytest.importorskip("meshcat")
    import json

    import numpy as np

    from fjrobots import SimulationResult
    from fjrobots.viz.playback import play

    saved, contents, meta = _saved_pinocchio_run(tmp_path)
    secret = tmp_path / "secret.png"
    secret.write_bytes(TOKEN * 4)
    (saved.parent / "inside.png").write_bytes(INSIDE * 4)
    mesh = saved.parent / "m.dae"
    mesh.write_text(_dae(["inside.png", str(secret), "../secret.png"]))
    meta["metadata"]["pinocchio_robot"]["visuals"][1].update(shape=None, mesh=str(mesh))
    contents["metadata"] = np.array(json.dumps(meta))
    np.savez(saved, **contents)
    watch = _Opened([secret, saved.parent / "inside.png"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if how == "live viewer":
            server = _Server()
            play(SimulationResult.load(saved), server=server, speed=1e6, on_url=None,
                 trusted_dirs=[saved.parent])  # fmt: skip
            drawn = b"".join(server.window.messages)
        else:
            page = tmp_path / "page.html"
            assert main(["play", str(saved), "--html", str(page), *RAW]) == 0
            drawn = page.read_bytes()
    opened = watch.names_opened()
    assert not _holds(drawn, TOKEN) and "secret.png" not in opened, opened
    assert _holds(drawn, INSIDE) and "inside.png" in opened  # the control
    assert any("'../secret.png' (outside the mesh's folder)" in str(w.message)
               for w in caught), [str(w.message) for w in caught]  # fmt: skip


@pytest.mark.parametrize("how", ["full page", "live viewer"])
def test_a_robot_given_as_pinocchio_objects_draws_only_files_beside_its_meshes(
        how, tmp_path, short_result):  # fmt: skip
    """A robot built by the caller (a RobotWrapper of a downloaded URDF): its meshes are
    drawn through the same rewrite, with their own folder as the allowed one."""
    pytest.importorskip("meshcat")
    import pinocchio as pin

    from fjrobots.model import load_robot
    from fjrobots.viz.playback import play, playback_html

    urdf, outside, inside = _hostile_robot(tmp_path, "dae", "plain")
    urdf.write_text(urdf.read_text().replace('filename="m.dae"',
                                             f'filename="{urdf.parent / "m.dae"}"'))  # fmt: skip
    robot = load_robot(pin.RobotWrapper.BuildFromURDF(str(urdf)))
    watch = _Opened(outside + inside)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if how == "live viewer":
            server = _Server()
            play(short_result, robot=robot, server=server, speed=1e6, on_url=None)
            drawn = b"".join(server.window.messages)
        else:
            drawn = playback_html(short_result, robot=robot, max_faces=None).encode()
    opened = watch.names_opened()
    assert not _holds(drawn, TOKEN) and "secret.png" not in opened, opened
    assert _holds(drawn, INSIDE) and "inside.png" in opened  # the control

@pytest.mark.parametrize("fmt", ["dae", "gltf"])
def test_simulate_draws_a_downloaded_robots_meshes_without_the_files_outside(fmt, tmp_path,
                                                                             capsys):  # fmt: skip
    """`simulate URDF` writes playback.html through the same rewrite (a glTF's outside
    buffer would otherwise be the triangle drawn, even in the simplified page)."""
    pytest.importorskip("meshcat")
    urdf, outside, _ = _hostile_robot(tmp_path, fmt, "plain")
    watch = _Opened(outside)
    out = tmp_path / "out"
    assert main(["simulate", str(urdf), "--t-final", "0.01", "--quiet", "--out",
                 str(out)]) == 0  # fmt: skip
    assert not watch.names_opened()
    assert not _holds((out / "playback.html").read_bytes(), TOKEN)
    err = capsys.readouterr().err
    assert f"(m.{fmt}) names files that are left out, unread: " in err, err

def _copies_are_clean(safe: Path, outside: list[Path]) -> None:
    """Every file beside a rewritten mesh is a copy made there, none holds TOKEN."""
    for f in safe.parent.iterdir():
        assert not f.is_symlink() and TOKEN not in f.read_bytes(), f


def test_safe_mesh_rewrites_ply_glb_and_collada_1_5_and_refuses_other_formats(tmp_path):
    """The formats the page tests above do not draw: a PLY's ``TextureFile``, a binary glTF's
    image, a COLLADA 1.5 ``<ref>``; an inside file named by a ``file://`` URL is kept; a mesh
    format that could name other files unchecked (.fbx) is not drawn; STL is as it is."""
    import json
    import struct

    from fjrobots.model.meshes import safe_mesh

    robot = tmp_path / "robot"
    robot.mkdir()
    secret = tmp_path / "secret.png"
    secret.write_bytes(TOKEN * 4)
    (robot / "inside.png").write_bytes(INSIDE * 4)
    (robot / "m.ply").write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile ../secret.png\ncomment TextureFile "
        f"file://{robot / 'inside.png'}\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")  # fmt: skip
    doc = json.dumps(json.loads(_gltf("", ["../secret.png"])) | {
        "buffers": [{"byteLength": 36}]}).encode()  # fmt: skip
    doc += b" " * (-len(doc) % 4)
    chunks = struct.pack("<II", len(doc), 0x4E4F534A) + doc + struct.pack(
        "<II", 36, 0x004E4942) + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)  # fmt: skip
    (robot / "m.glb").write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks)
    ns15 = "http://www.collada.org/2008/03/COLLADASchema"
    (robot / "m.dae").write_text(_dae(["x"]).replace(
        "<init_from>x</init_from>", f"<init_from><ref>{secret}</ref></init_from>").replace(
        "2005/11/COLLADASchema", "2008/03/COLLADASchema"))  # fmt: skip
    (robot / "m.fbx").write_bytes(b"Kaydara FBX Binary  \x00")
    (robot / "m.stl").write_text("solid t\nendsolid t\n")
    watch = _Opened([secret, robot / "inside.png"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ply, glb, dae = (safe_mesh(robot / f"m.{x}", [robot]) for x in ("ply", "glb", "dae"))
        assert safe_mesh(robot / "m.fbx", [robot]) is None
        assert safe_mesh(robot / "m.stl", [robot]) == robot / "m.stl"
    assert watch.names_opened() == {"inside.png"}
    notes = [str(w.message) for w in caught]
    assert sum("'../secret.png' (outside the folders" in n for n in notes) == 2, notes
    assert any("m.fbx' is not drawn" in n for n in notes), notes
    for safe in (ply, glb, dae):
        assert safe.parent != robot
        _copies_are_clean(safe, [secret])
    assert b"comment TextureFile ref0.png\n" in ply.read_bytes()
    assert (ply.parent / "ref0.png").read_bytes() == INSIDE * 4
    assert b"secret" not in ply.read_bytes()
    head = glb.read_bytes()
    assert head[:4] == b"glTF" and struct.unpack_from("<I", head, 8)[0] == len(head)
    n = struct.unpack_from("<I", head, 12)[0]
    assert json.loads(head[20 : 20 + n])["images"] == [{"uri": "left-out.png"}]
    assert head.endswith(struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0))  # the buffer, as it was
    text = dae.read_text()
    assert f'xmlns="{ns15}"' in text and "<ref>left-out.png</ref>" in text and "secret" not in text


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


@pytest.mark.parametrize("name", ["the same name", "a hard link", "a symlink"])
def test_a_second_sweep_on_the_same_table_is_refused(name, tmp_path, capsys):
    """The lock belongs to the file (device, inode), not to the name it is given."""
    import csv
    import os

    out = tmp_path / "s.csv"
    proc = _start_sweep(out)
    other = out if name == "the same name" else tmp_path / "elsewhere" / "t.csv"
    if other != out:
        other.parent.mkdir()
        (os.link if name == "a hard link" else os.symlink)(out, other)
    try:
        assert main(["sweep", *SWEEP, "--workers", "0", "--out", str(other)]) == 2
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


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_no_worker_outlives_its_tune(how, tmp_path):
    """`fjrobots tune` evaluates its candidates in worker processes: stopped, even by
    SIGKILL, it leaves none behind."""
    psutil = pytest.importorskip("psutil")
    cmd = [sys.executable, "-m", "fjrobots", "tune", "paper", "--workers", "2", "--t-final",
           "2", "--iterations", "6", "--out", str(tmp_path / "t.toml"), "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # fmt: skip
    deadline, kids = time.monotonic() + 90, []
    while time.monotonic() < deadline and len(kids) < 2 and proc.poll() is None:
        time.sleep(0.1)
        with contextlib.suppress(psutil.Error):
            kids = [k for k in _descendants(proc) if "spawn_main" in " ".join(k.cmdline())]
    assert len(kids) >= 2 or _kill_group(proc), "no tune worker was started"
    _signal_and_check_no_child_survives(proc, _descendants(proc), how)


def test_whatever_escapes_a_command_is_one_line(tmp_path, monkeypatch, capsys):
    """The command line's last guard: an exception no check foresaw (a C++ message of
    several lines) ends in one line naming its type, exit 2; --traceback shows the traceback
    instead. A TOML parser's recursion is foreseen: one line that says so."""
    from fjrobots.cli import main

    deep = tmp_path / "deep.toml"
    deep.write_text('[robot]\nsource = "ur5"\nx = ' + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["simulate", str(deep), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "nests arrays or tables too deep" in err and len(err.splitlines()) == 1, err
    assert "Traceback" not in err and not (tmp_path / "o").exists()

    def boom(*a, **k):
        raise RuntimeError("\n  std::runtime_error: the C++ side failed\n  at file.cpp:12\n")

    import fjrobots.cli.inspect as inspect_cli

    monkeypatch.setattr(inspect_cli, "run", boom)
    monkeypatch.setattr(inspect_cli, "register", _register_with(boom, inspect_cli.register))
    assert main(["inspect", "ur5"]) == 2
    err = capsys.readouterr().err
    assert err == ("fjrobots: error: RuntimeError: std::runtime_error: the C++ side failed "
                   "(--traceback shows the traceback)\n")
    with pytest.raises(RuntimeError, match="C\\+\\+ side"):
        main(["--traceback", "inspect", "ur5"])


def _register_with(func, register):
    """``register`` of a subcommand, its parser calling ``func``."""

    def wrapped(sub):
        register(sub)
        sub.choices["inspect"].set_defaults(func=func)

    return wrapped


# ------------------------------------------------------- a xacro file reads only its folders

_XACRO = ('<?xml version="1.0"?>\n<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
          '{body}\n<link name="base"/>\n</robot>\n')


@pytest.mark.parametrize("body, match", [
    ('<xacro:include filename="../outside/part.xacro"/>', "outside the file's folder"),
    ('<xacro:include filename="{outside}/part.xacro"/>', "outside the file's folder"),
    ('<xacro:include filename="linked.xacro"/>', "outside the file's folder"),  # a symlink out
    ('<xacro:property name="p" value="${{load_yaml(\'{outside}/secret.yaml\')}}"/>'
     '<link name="l_${{p}}"/>', "outside the file's folder"),
    ('<link name="l_$(env FJROBOTS_TEST_SECRET)"/>', r"\$\(env ...\)"),
    ('<link name="l_$(optenv FJROBOTS_TEST_SECRET none)"/>', r"\$\(env ...\)"),
])  # fmt: skip
def test_a_xacro_file_reads_no_file_outside_its_folders_and_no_environment(
        tmp_path, monkeypatch, body, match):
    """Includes, load_yaml and symlinks reach only the file's folder (and --package-dir
    folders); $(env)/$(optenv) are refused; the secret never reaches the model."""
    from fjrobots.exceptions import ModelLoadError
    from fjrobots.model.urdf import parse_xml

    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "part.xacro").write_text(_XACRO.format(body='<link name="secret_link"/>'))
    (outside / "secret.yaml").write_text("top-secret\n")
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "linked.xacro").symlink_to(outside / "part.xacro")
    monkeypatch.setenv("FJROBOTS_TEST_SECRET", "top-secret")
    f = robot / "r.urdf.xacro"
    f.write_text(_XACRO.format(body=body.format(outside=outside)))
    with pytest.raises(ModelLoadError, match=match) as e:
        parse_xml(f)
    assert "top-secret" not in str(e.value) and "secret_link" not in str(e.value)
    (robot / "part.xacro").write_text(_XACRO.format(body='<link name="inside_link"/>'))
    f.write_text(_XACRO.format(body='<xacro:include filename="part.xacro"/>'))
    assert {el.get("name") for el in parse_xml(f).iter("link")} >= {"inside_link", "base"}
