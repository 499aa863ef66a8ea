"""Watching a run: a :class:`~fjrobots.simulation.result.SimulationResult` played in meshcat.

Three copies of the robot, drawn by Pinocchio's ``MeshcatVisualizer`` from the URDF the run
was made with: the robot at q (solid), a translucent ghost at the reference q_d, and, on
request, a second ghost at the motor positions qm (which differ from q on a flexible joint).

Two ways to watch:

- :func:`play`: a live meshcat viewer in the browser, driven in real time (``speed``, ``loop``);
- :func:`write_html` / :func:`playback_html`: one standalone HTML file with meshcat's viewer
  and animation, the scene recorded in this process (no server): each mesh stored once for
  the three copies, simplified by default, the scene gzipped; it needs no network, loops, and
  has meshcat's play / pause / time-scrubber controls (open "Animations" in the panel).

meshcat is an optional extra (``pip install "fjrobots[viz]"``). The meshcat server is a
subprocess owned by :class:`MeshcatServer`; it is terminated on every exit path (exceptions,
Ctrl-C, and the parent's death: on Linux the server gets SIGTERM when its parent dies). Known
traps of meshcat 0.3.2 avoided here: ``Visualizer.close()`` is broken (the server process is
terminated directly), ``vis.wait()`` can break the connection (never called), Pinocchio's
``setCamera*`` helpers fail (the camera is set with a raw ``set_property``), and the URL is
asked from the server (port 7000 may be taken).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import os
import secrets
import selectors
import signal
import subprocess
import sys
import time
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fjrobots._io import atomic_write_text
from fjrobots.exceptions import (
    InvalidParameterError,
    ModelLoadError,
    OptionalDependencyError,
    PlaybackError,
)
from fjrobots.simulation.result import SimulationResult

__all__ = [
    "MeshcatServer",
    "RobotGeometry",
    "RobotScene",
    "check_host",
    "draw_task_path",
    "frame_times",
    "play",
    "playback_html",
    "robot_geometry",
    "write_html",
]

INSTALL_HINT = 'install the viewer extra: pip install "fjrobots[viz]" (or pip install meshcat)'

#: RGBA of the ghosts: the reference q_d and the motor positions qm.
REFERENCE_COLOR = (0.55, 0.55, 0.60, 0.30)
MOTOR_COLOR = (0.90, 0.15, 0.15, 0.30)

#: Camera direction in the world frame (z up); meshcat's orbit target is the origin. At this
#: position [m] it frames the paper's arm (reach 1.2 m): :func:`camera_position` scales it to
#: the robot's reach.
CAMERA_POSITION = (1.9, 0.2, 0.45)


def camera_position(model) -> np.ndarray:
    """Where the camera frames ``model`` (a ``pin.Model``) in any pose: along
    :data:`CAMERA_POSITION`, 1.6 times the robot's reach from the origin (no closer than
    :data:`CAMERA_POSITION`). The reach bounds every frame's distance from the origin: the
    lengths of the joint placements from the root to the frame, plus the frame's offset."""
    reach = [0.0] * model.njoints
    for j in range(1, model.njoints):
        reach[j] = reach[model.parents[j]] + np.linalg.norm(model.jointPlacements[j].translation)
    far = max((reach[f.parentJoint] + np.linalg.norm(f.placement.translation)
               for f in model.frames), default=0.0)  # fmt: skip
    c = np.asarray(CAMERA_POSITION, dtype=float)
    return c * max(1.0, 1.6 * far / np.linalg.norm(c))

#: Triangles per mesh in playback pages (:func:`playback_html`): the UR5's largest mesh has
#: 29k, the Panda's 80k; 4000 keeps their shapes and a 10 s page near 1.5 / 2.5 MB.
DEFAULT_MAX_FACES = 4000


def _require_meshcat():
    try:
        import meshcat
        import meshcat.animation
    except ImportError as e:
        raise OptionalDependencyError(f"Playback needs meshcat, which is not importable ({e}); "
                                      f"{INSTALL_HINT}.") from e  # fmt: skip
    return meshcat


# --------------------------------------------------------------------------------------------
# Geometry: which URDF, checked against the result
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RobotGeometry:
    """Kinematics and visual geometry of the robot a result was made with.

    Attributes:
        model: Pinocchio model whose configuration is the result's q (nq == n).
        visual_model: Its visual geometry (``pin.GeometryModel``); meshes that could not be
            found are left out (with a warning), primitives are kept.
        source: Path of the URDF the geometry came from.
        dropped_meshes: Mesh file names that could not be found.
    """

    model: object
    visual_model: object
    source: str
    dropped_meshes: tuple[str, ...] = ()


def robot_geometry(result: SimulationResult, urdf: str | os.PathLike | None = None, *,
                   robot=None, package_dirs: Mapping[str, str | os.PathLike] | None = None,
                   trusted_dirs: Iterable[str | os.PathLike] = ()) -> RobotGeometry:  # fmt: skip
    """The geometry for ``result``: ``urdf`` if given; else the visual model of a robot built
    from Pinocchio objects (``robot``, or the one the result holds in memory); else the
    URDF the result names (``metadata["robot_spec"]``, then ``metadata["source"]``).

    For the analytic backend, or a source that is missing, the bundled paper URDF is used when
    the result has 3 joints. The URDF's joints must be the result's (count and names).

    A result file can come from anywhere, so the URDF its metadata names is used only if it
    lies in a folder the user vouches for (:func:`check_metadata_urdf`): the current folder,
    ``trusted_dirs`` (the CLI passes the result file's folder), example-robot-data's install,
    or the bundled arm's folder. ``urdf`` (the user's own choice) is always used. Meshes come
    only from the URDF's folder and its package roots (``package_dirs``:
    :mod:`fjrobots.model.meshes`).

    Raises:
        ModelLoadError: no usable URDF, a URDF of a different robot than the result's, a
            metadata URDF outside those folders, a mesh outside the URDF's roots.
    """
    from fjrobots.model.loading import load_rigid_model

    meta = result.metadata
    n = result.n
    if urdf is None:
        held = _geometry_in_memory(result, robot, trusted_dirs)
        if held is not None:
            return held
    if urdf is None and meta.get("robot_spec"):
        return _geometry_from_spec(result, meta["robot_spec"], package_dirs, trusted_dirs)
    path = Path(urdf) if urdf is not None else _metadata_urdf(result, trusted_dirs)
    rigid = load_rigid_model(path, repair_inertia=True)  # drawn only: inertias unused
    names = list(rigid.joint_names)
    want = result.joint_names
    if len(names) != n or (meta.get("joint_names") and names != list(want)):
        raise ModelLoadError(
            f"{path} is a different robot than the result's: its joints are {names}, the "
            f"result's are {list(want)} ({n} joints). Pass the URDF the run was made with "
            "(--urdf PATH), or play a result of this robot."
        )
    visual_model, dropped = _visual_geometry(rigid.model, path, package_dirs=package_dirs)
    return RobotGeometry(rigid.model, visual_model, str(path), tuple(dropped))


def _metadata_urdf(result: SimulationResult, trusted_dirs: Iterable) -> Path:
    """The URDF a result's ``metadata["source"]`` names, if it exists, else the bundled paper
    arm (for a 3-joint result); checked against the folders the user vouches for
    (:func:`check_metadata_urdf`)."""
    from fjrobots.model.urdf import paper_urdf_path

    n = result.n
    src = result.metadata.get("source") or ""
    src = src if isinstance(src, str) else ""
    path = Path(src) if src and src.endswith(".urdf") else None
    if path is not None and not path.is_file():
        if n == 3:
            warnings.warn(f"the run's URDF {src!r} is gone; drawing the bundled paper arm",
                          stacklevel=3)  # fmt: skip
        path = None
    if path is None:
        if n != 3:
            raise ModelLoadError(
                f"The result names no URDF that exists (source {src!r}) and has {n} joints, "
                "so the bundled three-link arm does not fit. Pass the robot's URDF with "
                "--urdf PATH (urdf= in Python)."
            )
        path = paper_urdf_path()
    check_metadata_urdf(path, trusted_dirs)
    return path


def _geometry_in_memory(result: SimulationResult, robot,
                        trusted_dirs: Iterable = ()) -> RobotGeometry | None:  # fmt: skip
    """The Pinocchio model and visual model of a robot built from Pinocchio objects: ``robot``
    if given, else the one a fresh result holds, else the record a saved result carries
    (``metadata["pinocchio_robot"]``); ``None`` for a URDF robot. Refuses such a robot
    without a visual model (nothing to draw)."""
    meta = result.metadata
    if robot is None and getattr(result, "robot", None) is None and meta.get("pinocchio_robot"):
        return _geometry_from_record(result, meta["pinocchio_robot"], trusted_dirs)  # saved
    robot = getattr(result, "robot", None) if robot is None else robot
    rigid = getattr(robot, "rigid", robot)
    visual = getattr(rigid, "visual_model", None)
    if visual is None:
        if not meta.get("robot_spec") and str(meta.get("source", "")).startswith(
                "Pinocchio model"):  # fmt: skip
            raise ModelLoadError(
                f"the run was made with a {meta['source']} without a visual model; pass the "
                "robot with its visual model (playback_html(result, robot=robot)) or its "
                "URDF (--urdf PATH)."
            )
        return None
    names = list(rigid.joint_names)
    if names != result.joint_names:
        raise ModelLoadError(
            f"the robot given has joints {names}, the result's are {result.joint_names}; pass "
            "the robot the run was made with."
        )
    return RobotGeometry(rigid.model, visual, getattr(rigid, "source", ""), ())


def _geometry_from_record(result: SimulationResult, record: dict,
                          trusted_dirs: Iterable = ()) -> RobotGeometry:  # fmt: skip
    """The model and visual model saved with a result of a robot given as Pinocchio objects
    (:func:`fjrobots.model.loading.pinocchio_record`); mesh files that are gone are left out.
    The record's mesh paths come from the file: each must lie where a result may point
    (:func:`check_metadata_urdf`'s folders)."""
    from fjrobots.model.loading import model_from_record
    from fjrobots.model.rigid_body import independent_joint_names

    visuals = record.get("visuals") if isinstance(record, dict) else None
    for r in visuals if isinstance(visuals, list) else []:
        mesh = r.get("mesh") if isinstance(r, dict) else None
        if isinstance(mesh, str) and mesh:
            _check_named_by_result(mesh, trusted_dirs, "mesh", "draw the run with its URDF "
                                   "(--urdf PATH) or pass the robot (robot=...)")  # fmt: skip

    model, geom, dropped = model_from_record(record)
    names = independent_joint_names(model)
    if names != result.joint_names or len(names) != result.n:
        raise ModelLoadError(f"the result's Pinocchio model has joints {names}, its series "
                             f"{result.joint_names}; the file is inconsistent.")  # fmt: skip
    if dropped:
        warnings.warn(f"{_missing_meshes(dropped)} not found, those visuals are not drawn.",
                      stacklevel=3)  # fmt: skip
    return RobotGeometry(model, geom, str(result.metadata.get("source", "")), tuple(dropped))


def check_metadata_urdf(path: str | os.PathLike, trusted_dirs: Iterable[str | os.PathLike] = ()
                        ) -> None:  # fmt: skip
    """Refuse a URDF named by a result's metadata unless it lies (symlinks followed) in the
    current folder, one of ``trusted_dirs``, example-robot-data's install or the bundled
    arm's folder: a result file must not make fjrobots read, and embed the meshes of, any
    URDF on the machine.

    Raises:
        ModelLoadError: it lies elsewhere (the message says to pass ``--urdf`` to draw it).
    """
    _check_named_by_result(path, trusted_dirs, "URDF", f"pass it yourself: --urdf {path} "
                           "(urdf= in Python)")  # fmt: skip


def _check_named_by_result(path, trusted_dirs, what: str, fix: str) -> None:
    """A file a result names (its URDF, the meshes of its Pinocchio record) may be read only
    from the current folder, ``trusted_dirs``, example-robot-data or the bundled arm's."""
    from fjrobots.model.meshes import MeshRoots
    from fjrobots.model.urdf import paper_urdf_path

    real = Path(os.path.realpath(path))
    dirs = [Path.cwd(), *map(Path, trusted_dirs), paper_urdf_path().parent]
    erd = MeshRoots.for_urdf(real).packages.get("example-robot-data")
    dirs += [erd] if erd is not None else []
    if any(real.is_relative_to(Path(os.path.realpath(d))) for d in dirs):
        return
    raise ModelLoadError(
        f"the result names the {what} {str(path)!r}, which is outside the current folder and "
        "the result's folder; a result file may not point fjrobots at other files. If you "
        f"trust it, {fix}."
    )


def _spec_source(spec) -> str:
    """The URDF path or robot name a result's ``robot_spec`` names (checked to be text)."""
    from fjrobots.simulation.result import robot_spec_ok

    if not robot_spec_ok(spec):
        raise ModelLoadError(
            "the result's metadata has a malformed robot_spec (it must be a table with text "
            "source/urdf/root/tip and numeric locks); the file was not written by fjrobots or "
            "was edited. Pass the robot's URDF with --urdf PATH."
        )
    return spec.get("urdf") or spec["source"]


def _geometry_from_spec(result: SimulationResult, spec: dict, package_dirs=None,
                        trusted_dirs: Iterable = ()) -> RobotGeometry:  # fmt: skip
    """Rebuild exactly the model that was simulated (same locks, chain, converted joints)
    from the loader's record, with its visual geometry."""
    import pinocchio as pin

    from fjrobots.model.loading import load_model_xml, resolve_source
    from fjrobots.model.rigid_body import independent_joint_names

    check_metadata_urdf(resolve_source(_spec_source(spec)).path, trusted_dirs)
    full, xml, path, ids, q_ref = load_model_xml(spec)
    geom, dropped = _visual_geometry(full, Path(path), root=ET.fromstring(xml),
                                     package_dirs=package_dirs)  # fmt: skip
    if ids:
        model, geom = pin.buildReducedModel(full, geom, ids, q_ref)
    else:
        model = full
    names = independent_joint_names(model)
    if names != result.joint_names or len(names) != result.n:
        raise ModelLoadError(
            f"{spec.get('source')!r} now loads with joints {names}, but the result's are "
            f"{result.joint_names}; the robot description changed since the run. Pass the "
            "URDF the run was made with (--urdf PATH)."
        )
    return RobotGeometry(model, geom, str(path), tuple(dropped))


def _missing_meshes(dropped, shown: int = 3) -> str:
    """``"N mesh file(s) (a, b, c and k more)"``: a warning stays one readable line however
    many meshes a URDF names."""
    names = sorted({os.path.basename(str(m)) or str(m) for m in dropped})
    more = f" and {len(names) - shown} more" if len(names) > shown else ""
    return f"{len(set(dropped))} mesh file(s) ({', '.join(names[:shown])}{more})"


def _visual_geometry(model, path: Path, *, root: ET.Element | None = None,
                     package_dirs: Mapping[str, str | os.PathLike] | None = None):  # fmt: skip
    """Visual GeometryModel of ``path`` (or of the URDF tree ``root``, whose meshes are looked
    up beside ``path``); visuals whose mesh cannot be found are dropped. Meshes are read only
    from the URDF's folder and its package roots (:mod:`fjrobots.model.meshes`)."""
    import pinocchio as pin

    from fjrobots.exceptions import first_line
    from fjrobots.model.meshes import MeshRoots, original_names, resolve_meshes
    from fjrobots.model.urdf import quiet_stderr

    root = ET.parse(path).getroot() if root is None else root
    dropped = resolve_meshes(root, MeshRoots.for_urdf(path, package_dirs), str(path),
                             safe=True)  # the files a mesh names too
    xml = ET.tostring(root, encoding="unicode")  # every mesh now an absolute, checked path
    try:
        with quiet_stderr():
            geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL,
                                               package_dirs=[])  # fmt: skip
    except ValueError as e:
        raise ModelLoadError(f"Pinocchio could not read the visuals of {path}: "
                             f"{original_names(first_line(e, 500))}") from e  # fmt: skip
    if dropped:
        warnings.warn(
            f"{path}: {_missing_meshes(dropped)} not found, those visuals are not drawn. "
            "Primitive shapes are still drawn; put the meshes where the "
            "URDF says (package://NAME is looked up in NAME beside the URDF, or where "
            "--package-dir NAME=FOLDER says).",
            stacklevel=3,
        )
    return geom, dropped


# --------------------------------------------------------------------------------------------
# The meshcat server, owned
# --------------------------------------------------------------------------------------------


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """The server gets SIGTERM when its parent dies (Linux)."""
    from fjrobots._process import die_with_parent

    die_with_parent(signal.SIGTERM)


def check_host(host: str, timeout: float = 1.0) -> None:
    """``host`` must name an address of this machine: resolved within ``timeout`` [s] (a
    name the resolver cannot answer for fails at once, not when the server gives up) and one a
    socket can be bound to."""
    import socket
    import threading

    found: list = []

    def resolve() -> None:
        try:
            found.append(socket.getaddrinfo(host.strip("[]"), None, type=socket.SOCK_STREAM)[0])
        except OSError as e:
            found.append(e)

    worker = threading.Thread(target=resolve, daemon=True)
    worker.start()
    worker.join(timeout)
    fix = "give an address of this machine, e.g. --host 127.0.0.1 (the default)"
    if not found or isinstance(found[0], OSError):
        why = f"({found[0].strerror or found[0]})" if found else f"in {timeout:g} s"
        raise PlaybackError(f"--host {host}: the name cannot be resolved {why}; {fix}.")
    family, _, _, _, address = found[0]
    try:
        with socket.socket(family, socket.SOCK_STREAM) as sock:
            sock.bind((address[0], 0))
    except OSError as e:
        raise PlaybackError(f"--host {host} is not an address of this machine "
                            f"({e.strerror or e}); {fix}.") from None  # fmt: skip


def _token_window(zmq_url: str, token: str):
    """meshcat's ``ViewerWindow`` on ``zmq_url`` whose sockets give ``token`` (PLAIN)."""
    import zmq
    from meshcat.visualizer import ViewerWindow

    from fjrobots.viz.meshcat_bridge import TOKEN_USER

    class TokenWindow(ViewerWindow):
        def connect_zmq(self):
            self.zmq_socket = self.context.socket(zmq.REQ)
            self.zmq_socket.plain_username = TOKEN_USER.encode()
            self.zmq_socket.plain_password = token.encode()
            self.zmq_socket.connect(self.zmq_url)

    return TokenWindow(zmq_url, start_server=False, server_args=[])


class MeshcatServer:
    """A meshcat server subprocess and a connected ``meshcat.Visualizer``; a context manager.

    ``with MeshcatServer() as server: server.visualizer[...]...; print(server.url)``.
    :meth:`close` terminates the server's process group and waits for it; it runs on leaving
    the ``with`` block (also on Ctrl-C), at interpreter exit, and the server also dies with
    its parent process on Linux (the kernel's parent-death signal follows the thread that
    started the server: start it from a thread that lives as long as the viewer is needed).

    Args:
        timeout: Seconds to wait for the server to start, and for each answer to a command.
        host: Address the web page listens on: loopback (127.0.0.1) by default, so only this
            machine sees it; ``0.0.0.0`` or another interface's address shares it on the network.
            The command socket (ZeroMQ) is always on 127.0.0.1.
    """

    def __init__(self, *, timeout: float = 30.0, host: str = "127.0.0.1") -> None:
        meshcat = _require_meshcat()
        self.timeout = float(timeout)
        self.host = str(host)
        check_host(self.host)
        self.process: subprocess.Popen | None = None
        self.visualizer = None
        self.zmq_url = ""
        self.url = ""
        # meshcat's own server puts its web page on every interface: ours binds it to `host`.
        bridge = str(Path(__file__).with_name("meshcat_bridge.py"))
        launch = ("import runpy, sys; sys.argv = sys.argv[1:]; "
                  "runpy.run_path(sys.argv[0], run_name='__main__')")
        cmd = [sys.executable, "-u", "-c", launch, bridge, "--host", self.host]
        from fjrobots.viz.meshcat_bridge import TOKEN_ENV

        token = secrets.token_urlsafe(24)  # for this viewer's command socket only
        env = {**os.environ, TOKEN_ENV: token}
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(Path(meshcat.__file__).resolve().parent.parent),
                        env.get("PYTHONPATH", "")) if p)  # fmt: skip
        try:
            self.process = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                env=env, start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )  # fmt: skip
            self.zmq_url, _ = self._read_urls()  # the web URL is asked below
            import zmq

            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
                self.visualizer = meshcat.Visualizer(window=_token_window(self.zmq_url, token))
            window = self.visualizer.window
            for opt, val in ((zmq.RCVTIMEO, int(1000 * self.timeout)),
                             (zmq.SNDTIMEO, int(1000 * self.timeout)), (zmq.LINGER, 0)):
                window.zmq_socket.setsockopt(opt, val)  # fmt: skip
            self.url = self.visualizer.url()  # asked from the server: the port it really has
        except BaseException:
            self.close()
            raise
        import atexit

        atexit.register(self.close)

    def _read_urls(self) -> tuple[str, str]:
        sel = selectors.DefaultSelector()
        sel.register(self.process.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + self.timeout
        lines: list[str] = []
        zmq_url = web_url = ""
        buf = b""
        while not (zmq_url and web_url):
            left = deadline - time.monotonic()
            if left <= 0 or self.process.poll() is not None:
                why = ("exited with code " + str(self.process.returncode)
                       if self.process.poll() is not None
                       else f"did not start in {self.timeout:g} s")
                raise PlaybackError(f"The meshcat server {why} (output: {lines[-3:]}). Check that "
                                    f"meshcat is installed ({INSTALL_HINT}).")  # fmt: skip
            if not sel.select(timeout=min(left, 0.2)):
                continue
            chunk = os.read(self.process.stdout.fileno(), 4096)
            if not chunk:
                continue
            buf += chunk
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = raw.decode("utf-8", "replace").strip()
                lines.append(line)
                if line.startswith("zmq_url="):
                    zmq_url = line.split("=", 1)[1]
                elif line.startswith("web_url="):
                    web_url = line.split("=", 1)[1]
        sel.close()
        return zmq_url, web_url

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def close(self) -> None:
        """Terminate the server (its whole process group) and close the connection. Idempotent."""
        if self.visualizer is not None:
            with contextlib.suppress(Exception):
                self.visualizer.window.zmq_socket.close(linger=0)
            self.visualizer = None
        proc, self.process = self.process, None
        if proc is None:
            return
        if proc.poll() is None:
            for sig, wait in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, sig)
                try:
                    proc.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        with contextlib.suppress(Exception):
            proc.stdout.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()


def _send_guard(fn: Callable, *args, **kwargs):
    """Run a meshcat call; a timeout or a dead server becomes a PlaybackError."""
    import zmq

    try:
        return fn(*args, **kwargs)
    except zmq.ZMQError as e:
        raise PlaybackError(f"The meshcat server stopped answering ({e}).") from e


def simplified_mesh(path: str, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """A mesh file's triangles, at most ``max_faces`` of them: vertices (V, 3) float32 [the
    file's units] and faces (F, 3) uint32.

    trimesh reads the file (DAE through pycollada), merges coincident vertices and, above
    ``max_faces``, decimates it by quadric error (trimesh's ``simplify_quadric_decimation``,
    the ``fast-simplification`` package). ``path`` is the file Pinocchio resolved for the
    visual; the files it names are read only from its folder (:func:`safe_mesh_file`).

    Raises:
        OptionalDependencyError: trimesh, pycollada or fast-simplification is missing.
    """
    return _simplified_mesh(str(path), int(max_faces))


@functools.lru_cache(maxsize=256)
def _simplified_mesh(path: str, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        import trimesh

        from fjrobots.model.meshes import safe_mesh_file

        mesh = trimesh.load(safe_mesh_file(path), force="mesh")
        mesh.merge_vertices()
        if len(mesh.faces) > max_faces:
            mesh = mesh.simplify_quadric_decimation(face_count=max_faces)
    except ImportError as e:
        raise OptionalDependencyError(
            f"Simplifying meshes needs trimesh, pycollada and fast-simplification ({e}); "
            'pip install "fjrobots[viz]", or draw the meshes as they are (max_faces=None).'
        ) from e
    return (np.ascontiguousarray(mesh.vertices, dtype=np.float32),
            np.ascontiguousarray(mesh.faces, dtype=np.uint32))  # fmt: skip


def _visualizer_class(max_faces: int | None):
    """Pinocchio's MeshcatVisualizer, drawing each mesh file as :func:`safe_mesh_file` hands
    it (the files it names held to the folder rule), simplified unless ``max_faces`` is None."""
    from pinocchio.visualize import MeshcatVisualizer
    import meshcat.geometry as mg

    from fjrobots.model.meshes import safe_mesh_file

    class SafeVisualizer(MeshcatVisualizer):
        def loadMeshFromFile(self, geometry_object):  # Pinocchio's name
            if not geometry_object.meshPath:
                return super().loadMeshFromFile(geometry_object)
            path = safe_mesh_file(geometry_object.meshPath)
            if max_faces is None:
                geometry_object = geometry_object.copy()
                geometry_object.meshPath = path
                return super().loadMeshFromFile(geometry_object)
            vertices, faces = simplified_mesh(path, max_faces)
            return mg.TriangularMeshGeometry(vertices, faces)

    return SafeVisualizer


# --------------------------------------------------------------------------------------------
# The scene: robot, reference ghost, motor ghost
# --------------------------------------------------------------------------------------------


class RobotScene:
    """The robot at q, a translucent ghost at q_d and (optionally) one at qm, in one viewer.

    Args:
        visualizer: A ``meshcat.Visualizer`` (e.g. ``MeshcatServer().visualizer``).
        geometry: From :func:`robot_geometry`.
        show_reference: Draw the q_d ghost.
        show_motor: Draw the qm ghost.
        max_faces: Draw each mesh file simplified to at most this many triangles
            (:func:`simplified_mesh`); None draws the files as they are.
    """

    #: meshcat node names (under /meshcat) of the three copies.
    ROBOT, REFERENCE, MOTOR = "robot", "reference", "motor"

    def __init__(self, visualizer, geometry: RobotGeometry, *, show_reference: bool = True,
                 show_motor: bool = False, max_faces: int | None = None) -> None:  # fmt: skip
        _require_meshcat()
        MeshcatVisualizer = _visualizer_class(max_faces)

        self.visualizer = visualizer
        self.geometry = geometry
        self.copies: dict[str, MeshcatVisualizer] = {}
        wanted = [(self.ROBOT, None)]
        if show_reference:
            wanted.append((self.REFERENCE, REFERENCE_COLOR))
        if show_motor:
            wanted.append((self.MOTOR, MOTOR_COLOR))
        for name, color in wanted:
            viz = MeshcatVisualizer(geometry.model, None, geometry.visual_model, copy_models=False)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # reported once by robot_geometry
                _send_guard(viz.initViewer, viewer=visualizer)
                _send_guard(viz.loadViewerModel, rootNodeName=name,
                            visual_color=None if color is None else list(color))  # fmt: skip
            self.copies[name] = viz
        # Pinocchio's setCamera* fail against meshcat 0.3.2: a raw property on the camera node.
        x, y, z = camera_position(geometry.model)
        _send_guard(visualizer["/Cameras/default/rotated/<object>"].set_property,
                    "position", [x, z, -y])  # three.js is y-up: world (x, y, z) -> (x, z, -y)

    def display(self, q, q_d=None, qm=None) -> None:
        """Show the robot at q [rad], the ghosts at q_d and qm (those given and drawn)."""
        for name, cfg in ((self.ROBOT, q), (self.REFERENCE, q_d), (self.MOTOR, qm)):
            if cfg is not None and name in self.copies:
                _send_guard(self.copies[name].display, np.asarray(cfg, dtype=float))

    def set_robot_visible(self, visible: bool) -> None:
        """Show or hide the solid robot (the ghosts stay)."""
        _send_guard(self.visualizer[self.ROBOT].set_property, "visible", bool(visible))

    def record(self, frames: dict[str, np.ndarray], fps: float):
        """A ``meshcat.animation.Animation`` with one keyframe per row of ``frames``.

        Args:
            frames: Per copy name, configurations (K, n), row k shown at time k / fps.
            fps: Frame rate [1/s].
        """
        import pinocchio as pin
        from meshcat.animation import Animation

        anim = Animation(default_framerate=fps)
        for name, viz in self.copies.items():
            qs = frames.get(name)
            if qs is None:
                continue
            gm, gd = viz.visual_model, viz.visual_data
            nodes = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in gm.geometryObjects]
            clips = [anim.at_frame(self.visualizer, 0)[node].get_clip() for node in nodes]
            for k, q in enumerate(qs):
                pin.forwardKinematics(viz.model, viz.data, np.asarray(q, dtype=float))
                pin.updateGeometryPlacements(viz.model, viz.data, gm, gd)
                for clip, placement in zip(clips, gd.oMg):
                    # What meshcat's frame[node].set_transform(M) stores (the unscaled
                    # placement: a mesh's scale was set once by display()), without its
                    # pure-Python matrix-to-quaternion conversion: Pinocchio's, [x, y, z, w].
                    clip.set_property(k, "position", "vector3", placement.translation.tolist())
                    clip.set_property(
                        k, "quaternion", "quaternion",
                        pin.Quaternion(placement.rotation).coeffs().tolist())  # fmt: skip
        return anim


#: Colour of the desired task-space path (a Cartesian reference's), 0xRRGGBB.
TASK_PATH_COLOR = 0xFF6A00
#: Name of the desired path's node in the meshcat scene.
TASK_PATH_NODE = "task_path_desired"


def draw_task_path(visualizer, result: SimulationResult) -> bool:
    """Draw the desired path of the frame (``result.task["p_d"]``) as a line; return whether
    the result has one (a run with a Cartesian reference)."""
    task = getattr(result, "task", None)
    if not task:
        return False
    import meshcat.geometry as g

    pts = np.asarray(task["p_d"], dtype=np.float32)
    step = max(1, pts.shape[0] // 2000)  # a few thousand vertices draw the path exactly
    pts = np.vstack([pts[::step], pts[-1:]])
    line = g.Line(g.PointsGeometry(pts.T), g.LineBasicMaterial(color=TASK_PATH_COLOR,
                                                               linewidth=2))  # fmt: skip
    _send_guard(visualizer[TASK_PATH_NODE].set_object, line)
    return True


#: Highest frame rate of a page or the live viewer [1/s], and most frames of a page (an
#: hour at 30 fps: its animation alone is a few MB per joint).
MAX_FPS = 1000.0
MAX_FRAMES = 100_000


def _check_fps(fps: float) -> None:
    if not 0 < fps <= MAX_FPS:
        raise InvalidParameterError(f"fps is {fps!r}; it must be > 0 and at most {MAX_FPS:g} "
                                    "(30-60 is sensible).")  # fmt: skip


def frame_times(result: SimulationResult, fps: float) -> np.ndarray:
    """Uniform times 0, 1/fps, ... up to the end of the run [s], (K,); at most
    :data:`MAX_FRAMES`, checked before they are made."""
    _check_fps(fps)
    t0, t1 = float(result.t[0]), float(result.t[-1])
    count = (t1 - t0) * fps
    if not count < MAX_FRAMES:
        raise InvalidParameterError(
            f"the run spans {t1 - t0:g} s: at {fps:g} fps its page would have {count:.3g} frames, "
            f"more than {MAX_FRAMES}. Lower --fps (to {0.99 * MAX_FRAMES / (t1 - t0):.3g} or less)."
        )
    return t0 + np.arange(int(np.floor(count + 1e-9)) + 1) / fps


def _interp(t: np.ndarray, ts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (N, n) sampled at ts, linearly interpolated at t (K,) -> (K, n)."""
    return np.column_stack([np.interp(t, ts, x[:, j]) for j in range(x.shape[1])])


def _frames(result: SimulationResult, t: np.ndarray) -> dict[str, np.ndarray]:
    return {
        RobotScene.ROBOT: _interp(t, result.t, result.q),
        RobotScene.REFERENCE: _interp(t, result.t, result.q_d),
        RobotScene.MOTOR: _interp(t, result.t, result.qm),
    }


# --------------------------------------------------------------------------------------------
# Standalone HTML
# --------------------------------------------------------------------------------------------


def playback_html(result: SimulationResult, *, fps: float = 30.0, show_motor: bool = False,
                  urdf: str | os.PathLike | None = None, loop: bool = True,
                  robot_visible: bool = True, timeout: float = 60.0,
                  robot=None, max_faces: int | None = DEFAULT_MAX_FACES,
                  package_dirs: Mapping[str, str | os.PathLike] | None = None,
                  trusted_dirs: Iterable[str | os.PathLike] = ()) -> str:  # fmt: skip
    """One standalone HTML page that plays ``result`` (meshcat's static export).

    The run is resampled at ``fps`` [1/s] (30 keeps a 10 s run near 1.3 MB). The page embeds
    meshcat's JavaScript and the scene, requests nothing from the network, starts playing,
    repeats forever if ``loop``, and has play / pause / a time scrubber under "Animations".
    ``robot_visible=False`` hides the solid robot (the ghosts stay): a reference image for tests.
    ``robot``: the robot to draw when it was built from Pinocchio objects, instead of the one
    the result holds or records. A Cartesian run's desired path is drawn as a line
    (:func:`draw_task_path`). The scene holds every mesh drawn: only meshes from the URDF's
    folder and its package roots (``package_dirs``), see :func:`robot_geometry`.

    Each mesh is stored once and shared by the three copies, the scene is gzipped (the
    browser unpacks it), and meshes are drawn with at most ``max_faces`` triangles each
    (:func:`simplified_mesh`; ``None``: the files as they are, with their own colours). Without
    trimesh/fast-simplification the files are drawn as they are, with a warning. The page is
    made in this process (no meshcat server; ``timeout`` is kept for compatibility).
    """
    meshcat = _require_meshcat()
    t = frame_times(result, fps)
    geometry = robot_geometry(result, urdf, robot=robot, package_dirs=package_dirs,
                              trusted_dirs=trusted_dirs)  # fmt: skip
    frames = _frames(result, t)
    visualizer = meshcat.Visualizer(window=_SceneRecorder())  # in-process: no server
    if max_faces is not None and not _can_simplify():
        warnings.warn("meshes drawn as they are (bigger page): simplifying them needs trimesh, "
                      'pycollada and fast-simplification: pip install "fjrobots[viz]"',
                      stacklevel=2)  # fmt: skip
        max_faces = None
    scene = RobotScene(visualizer, geometry, show_motor=show_motor, max_faces=max_faces)
    scene.display(*(frames[k][0] for k in (scene.ROBOT, scene.REFERENCE, scene.MOTOR)))
    if not robot_visible:
        scene.set_robot_visible(False)
    draw_task_path(visualizer, result)
    anim = scene.record(frames, fps)
    visualizer.set_animation(anim, play=True, repetitions=float("inf") if loop else 1)
    html = visualizer.static_html()
    from html import escape

    name = result.metadata.get("scenario") or result.metadata.get("robot_name") or "run"
    title = f"fjrobots playback: {name}, {float(result.t[-1]):g} s"
    return html.replace("<title>MeshCat</title>", f"<title>{escape(title)}</title>", 1)


def write_html(result: SimulationResult, path: str | os.PathLike, **kwargs) -> Path:
    """Write :func:`playback_html` to ``path`` atomically (no half-written file); return it."""
    html = playback_html(result, **kwargs)
    return atomic_write_text(path, html)


# --------------------------------------------------------------------------------------------
# The page: the scene recorded in-process, each mesh stored once, compressed
# --------------------------------------------------------------------------------------------

def _can_simplify() -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None
               for m in ("trimesh", "collada", "fast_simplification"))  # fmt: skip


#: Mesh payloads (a mesh file's contents, a vertex array) at least this long [bytes] are
#: stored once in the page and referenced by every copy of the robot that draws them.
SHARED_PAYLOAD_BYTES = 256


class _SceneRecorder:
    """A meshcat "window" that keeps the scene instead of sending it to a server.

    It mirrors the server's scene tree (the last object, transform and animation of a path,
    its properties since the object was set), so the page it writes replays what
    ``Visualizer.static_html()`` would, without starting the meshcat server. Every ``send``
    is answered at once.
    """

    def __init__(self) -> None:
        self.nodes: dict[str, dict] = {}  # path -> {"object", "properties", "transform"}
        self.animations: list[dict] = []

    def send(self, command) -> None:
        data = command.lower()
        kind, path = data["type"], data.get("path", "")
        if kind == "set_animation":
            self.animations = [data]
            return
        if kind == "delete":
            for p in [p for p in self.nodes if p == path or p.startswith(path + "/")]:
                del self.nodes[p]
            return
        node = self.nodes.setdefault(path, {"object": None, "properties": [], "transform": None})
        if kind == "set_object":
            node["object"], node["properties"] = data, []
        elif kind == "set_property":
            node["properties"].append(data)
        elif kind == "set_transform":
            node["transform"] = data

    def commands(self) -> list[dict]:
        """The scene as commands: objects with their properties and transforms, then the
        animation."""
        out: list[dict] = []
        for node in self.nodes.values():
            out += [c for c in (node["object"], *node["properties"], node["transform"]) if c]
        return out + [_compact_animation(a) for a in self.animations]

    def get_scene(self) -> str:
        return page_html(self.commands())


def _payload_bytes(value) -> bytes | None:
    """The bytes of a mesh payload (file text, STL bytes, packed array), else None."""
    import umsgpack

    if isinstance(value, str):
        return value.encode("utf-8")
    if isinstance(value, bytes | bytearray):
        return bytes(value)
    if isinstance(value, umsgpack.Ext):
        return bytes([value.type & 0xFF]) + value.data
    return None


def _share_payloads(obj, blobs: dict[bytes, tuple[int, object]]):
    """``obj`` with every large mesh payload replaced by ``{"fjrobots_blob": i}``, the payload
    kept once in ``blobs`` (keyed by content: the robot and its ghosts draw the same files)."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            raw = _payload_bytes(v) if k in ("data", "array") else None
            if raw is not None and len(raw) >= SHARED_PAYLOAD_BYTES:
                key = hashlib.sha256(raw).digest()
                if key not in blobs:
                    blobs[key] = (len(blobs), v)
                out[k] = {"fjrobots_blob": blobs[key][0]}
            else:
                out[k] = _share_payloads(v, blobs)
        return out
    if isinstance(obj, list):
        return [_share_payloads(v, blobs) for v in obj]
    return obj


def _compact_animation(cmd: dict) -> dict:
    """meshcat's keyframes as flat float32 arrays (``times``, ``values``: three.js reads both
    forms) instead of one ``{"time", "value"}`` map per keyframe: ~6x smaller."""
    import umsgpack

    def f32(x) -> umsgpack.Ext:
        return umsgpack.Ext(0x17, np.ascontiguousarray(x, dtype="<f4").tobytes())

    anims = []
    for a in cmd["animations"]:
        tracks = []
        for tr in a["clip"]["tracks"]:
            keys = tr["keys"]
            tracks.append({"name": tr["name"], "type": tr["type"],
                           "times": f32([k["time"] for k in keys]),
                           "values": f32(np.ravel([k["value"] for k in keys]))})  # fmt: skip
        anims.append({"path": a["path"], "clip": {**a["clip"], "tracks": tracks}})
    return {**cmd, "animations": anims}


_PAGE_SCRIPT = """
(async function () {
  // Mesh payloads are stored once ("fjrobots_blob" commands) and put back into every
  // set_object that names them: the robot, the reference ghost and the motor ghost.
  const blobs = [];
  const handle = viewer.handle_command.bind(viewer);
  const resolve = (x) => {
    if (x === null || typeof x !== "object" || ArrayBuffer.isView(x)) return;
    for (const k of Object.keys(x)) {
      const v = x[k];
      if (v !== null && typeof v === "object" && v.fjrobots_blob !== undefined) \
x[k] = blobs[v.fjrobots_blob];
      else resolve(v);
    }
  };
  viewer.handle_command = function (cmd) {
    if (cmd.type === "fjrobots_blob") { blobs[cmd.index] = cmd.data; return; }
    if (cmd.type === "set_object") resolve(cmd.object);
    handle(cmd);
  };
  // The scene: msgpack commands, each after its length (uint32, little-endian), gzipped.
  const packed = Uint8Array.from(atob(document.getElementById("fjrobots-scene").textContent.trim()),
                                 c => c.charCodeAt(0));
  const stream = new Blob([packed]).stream().pipeThrough(new DecompressionStream("gzip"));
  const buf = new Uint8Array(await new Response(stream).arrayBuffer());
  const view = new DataView(buf.buffer);
  for (let off = 0; off < buf.length;) {
    const n = view.getUint32(off, true);
    viewer.handle_command_bytearray(buf.slice(off + 4, off + 4 + n));
    off += 4 + n;
  }
})();
"""


def page_html(commands: list[dict]) -> str:
    """A standalone page replaying meshcat ``commands`` (lowered dicts) with meshcat's own
    viewer script: every mesh payload once, the commands gzipped (the browser's
    ``DecompressionStream`` unpacks them), nothing requested from the network."""
    import base64
    import gzip
    import struct

    import umsgpack
    from meshcat.servers.zmqserver import VIEWER_ROOT

    blobs: dict[bytes, tuple[int, object]] = {}
    shared = [_share_payloads(c, blobs) if c["type"] == "set_object" else c for c in commands]
    ordered = [{"type": "fjrobots_blob", "index": i, "data": v, "path": ""}
               for i, v in sorted(blobs.values(), key=lambda x: x[0])]  # fmt: skip
    stream = io.BytesIO()
    for c in ordered + shared:
        b = umsgpack.packb(c)
        stream.write(struct.pack("<I", len(b)) + b)
    scene = base64.b64encode(gzip.compress(stream.getvalue(), compresslevel=6, mtime=0))
    main_js = Path(VIEWER_ROOT, "main.min.js").read_text(encoding="utf-8")
    return f"""<!DOCTYPE html>
<html>
<head><meta charset=utf-8><title>MeshCat</title>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{main_js}
</script>
<script id="fjrobots-scene" type="application/octet-stream">
{scene.decode("ascii")}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{_PAGE_SCRIPT}
</script>
</body>
</html>
"""


# --------------------------------------------------------------------------------------------
# Live playback
# --------------------------------------------------------------------------------------------


def play(result: SimulationResult, *, speed: float = 1.0, loop: bool = False,
         show_motor: bool = False, urdf: str | os.PathLike | None = None, fps: float = 30.0,
         hold: bool = False, on_url: Callable[[str], None] | None = print,
         server: MeshcatServer | None = None, robot=None, host: str = "127.0.0.1",
         package_dirs: Mapping[str, str | os.PathLike] | None = None,
         trusted_dirs: Iterable[str | os.PathLike] = ()) -> None:  # fmt: skip
    """Play ``result`` in a live meshcat viewer, in real time.

    Args:
        speed: Simulated seconds per wall-clock second (0.5 = half speed), > 0.
        loop: Start again at the end, until interrupted (Ctrl-C).
        show_motor: Also draw the motor positions qm as a red ghost.
        urdf: URDF to draw instead of the one the run names.
        fps: Display updates per wall-clock second.
        hold: After the last frame (without ``loop``), keep the viewer up until Ctrl-C.
        on_url: Called with the viewer's URL once it is up (default: print it).
        server: A running :class:`MeshcatServer` to draw into (then it is not closed here);
            by default one is started and always terminated on return, error or Ctrl-C.
        robot: The robot to draw, when it was built from Pinocchio objects (see
            :func:`playback_html`).
        host: Address of the viewer's web page when a server is started here (default
            loopback: this machine only).
        package_dirs, trusted_dirs: As in :func:`robot_geometry`.
    """
    if not speed > 0:
        raise InvalidParameterError(f"speed is {speed!r}; it must be > 0 (1 = real time).")
    _check_fps(fps)
    geometry = robot_geometry(result, urdf, robot=robot, package_dirs=package_dirs,
                              trusted_dirs=trusted_dirs)  # fmt: skip
    own = server is None
    server = MeshcatServer(host=host) if own else server
    try:
        scene = RobotScene(server.visualizer, geometry, show_motor=show_motor)
        q0 = _frames(result, result.t[:1])
        scene.display(q0["robot"][0], q0["reference"][0], q0["motor"][0])
        draw_task_path(server.visualizer, result)
        if on_url is not None:
            on_url(server.url)
        t0, t1 = float(result.t[0]), float(result.t[-1])
        period = 1.0 / fps
        while True:
            start = time.monotonic()
            while True:
                ts = t0 + speed * (time.monotonic() - start)
                last = ts >= t1
                f = _frames(result, np.array([min(ts, t1)]))
                scene.display(f["robot"][0], f["reference"][0], f["motor"][0])
                if last:
                    break
                time.sleep(period)  # the time shown comes from the clock, not a frame count
            if not loop:
                break
        while hold:
            time.sleep(0.5)
    finally:
        if own:
            server.close()
