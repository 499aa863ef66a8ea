"""The result of a simulation: time series, success flag, stats; saved to and loaded from .npz.

Time is on the first axis: ``t`` has shape (N,), every per-joint series (N, n).
The file is a plain ``numpy.savez`` archive (uncompressed: float samples barely compress,
and deflating them cost the paper command a tenth of its time) (load it with ``np.load`` anywhere)
with one extra entry, ``metadata``: a JSON string (robot, gains, parameters, stats).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from fjrobots._io import atomic_open
from fjrobots._validation import MAX_RECORDED_BYTES
from fjrobots.exceptions import ResultFileError, first_line
from fjrobots.model.actuators import units_of_kind

__all__ = ["SampledResult", "SimulationResult"]

#: Arrays stored in a result, with their per-sample width in multiples of n.
SERIES = {
    "q": 1, "v": 1, "qm": 1, "vm": 1,  # true plant state
    "v_hat": 1, "vm_hat": 1,  # observer estimates (x̂2, x̂4)
    "q_d": 1, "v_d": 1,  # reference
    "u": 1,  # applied torque
    "z": 4,  # observer state [z1, z2, z3, z4]
    "xf": 3,  # DSC filter state [x2f, x3f, x4f]
}  # fmt: skip

#: Task-space arrays (a Cartesian reference's run), saved as ``task_<name>``, with their width.
TASK_SERIES = {"p": 3, "p_d": 3, "angle_error": 0}

FORMAT_VERSION = 1

#: Values of :attr:`SimulationResult.status`.
STATUSES = ("success", "inaccurate", "diverged", "failed")

#: Most joints a result file may have (as many as a URDF: fjrobots.model.urdf.MAX_JOINTS).
MAX_RESULT_JOINTS = 200
#: Most bytes one array of a result file may hold (as many as a run may record), and all of
#: them together (a sampled run records more series); most members of the archive.
MAX_ARRAY_BYTES = MAX_RECORDED_BYTES
MAX_RESULT_BYTES = 2 * MAX_RECORDED_BYTES
MAX_MEMBERS = 64
#: Longest metadata text [characters] and its deepest nesting (a record of 200 joints and
#: 2000 visuals is about 2 MB and 9 deep).
MAX_METADATA_CHARS = 2**23
MAX_METADATA_DEPTH = 32


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Recorded closed-loop run.

    Attributes:
        t: Sample times [s], (N,).
        q, v, qm, vm: True link/motor positions [rad] and velocities [rad/s], (N, n).
        v_hat, vm_hat: Observer estimates of v and vm [rad/s], (N, n).
        q_d, v_d: Reference and its derivative, (N, n).
        u: Applied torque [N m], (N, n), computed from the same state as the row it is on.
        z: Observer state, (N, 4n). xf: DSC filter state, (N, 3n).
        success: True only if ``status`` is ``"success"``.
        message: What happened, in one sentence.
        status: ``"success"``; ``"inaccurate"`` (it reached t_final but tracked poorly, or
            its error kept growing: :mod:`fjrobots.simulation.verdict`); ``"diverged"`` (a
            state or tracking error left its bound: :mod:`fjrobots.simulation.divergence`;
            the arrays end where the run stopped); or ``"failed"`` (the integrator failed;
            the arrays end there). Like ``solve_ivp``'s status/success/
            message.
        divergence: For a diverged run: ``t`` [s], ``joint`` (name, or None), ``variable``,
            ``value``, ``bound``, ``reason`` ("state bound", "error bound", "growing
            error"); else None.
        stats: nfev, njev, nlu, nsteps, nrejected, integrator, wall_time [s] (integration and
            recording; not building the loop or loading compiled kernels), method, rtol, atol.
        metadata: robot name, joint names, backend, J, B, Km, F, gains, initial state...
        task: For a Cartesian reference, the task-space view of the run: ``frame`` (its
            name), ``p`` and ``p_d`` the frame's actual and desired positions [m] (N, 3),
            ``angle_error`` the orientation error |Log(R_dᵀ R)| [rad] (N,); else empty.
        robot: The :class:`~fjrobots.model.plant.FlexibleJointRobot` simulated, in memory only
            (not saved; ``None`` after :meth:`load`): playback draws a robot built from
            Pinocchio objects from it.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    qm: np.ndarray
    vm: np.ndarray
    v_hat: np.ndarray
    vm_hat: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    u: np.ndarray
    z: np.ndarray
    xf: np.ndarray
    success: bool = True
    message: str = ""
    stats: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    status: str = ""
    divergence: dict[str, Any] | None = None
    task: dict[str, Any] = field(default_factory=dict)
    robot: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        status = self.status or ("success" if self.success else
                                 "diverged" if self.divergence else "failed")  # fmt: skip
        if status not in STATUSES:
            raise ValueError(f"status {status!r} is not one of {', '.join(STATUSES)}")
        object.__setattr__(self, "status", status)
        object.__setattr__(self, "success", status == "success")

    @property
    def diverged(self) -> bool:
        return self.status == "diverged"

    @property
    def finished(self) -> bool:
        """Whether the run reached t_final (``success`` or ``inaccurate``)."""
        return self.status in ("success", "inaccurate")

    @property
    def warnings(self) -> tuple[str, ...]:
        """The run's one-line warnings (:func:`fjrobots.run`), in the order they were said."""
        return tuple(self.metadata.get("warnings") or ())

    #: What the file's ``kind`` entry says; :meth:`load` returns the class of that kind.
    KIND: ClassVar[str] = "ideal"

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def joint_names(self) -> list[str]:
        return list(self.metadata.get("joint_names", [f"joint{i + 1}" for i in range(self.n)]))

    @property
    def joint_kinds(self) -> list[str]:
        """"revolute" or "prismatic" per joint (``metadata["joint_kinds"]``; revolute if absent)."""
        kinds = self.metadata.get("joint_kinds")
        return list(kinds) if kinds and len(kinds) == self.n else ["revolute"] * self.n

    def units(self, quantity: str) -> list[str]:
        """Per-joint unit of ``quantity``: "position" (rad/m), "velocity" (rad/s, m/s) or
        "effort" (N m/N)."""
        return [getattr(units_of_kind(k), quantity) for k in self.joint_kinds]

    def unit_label(self, quantity: str) -> str:
        """The unit of ``quantity`` for a label shared by all joints: "rad", or "rad or m"
        when revolute and prismatic joints are mixed."""
        return " or ".join(dict.fromkeys(self.units(quantity)))

    @property
    def observation_error_v(self) -> np.ndarray:
        """x̃2 = v - v_hat [rad/s], (N, n)."""
        return self.v - self.v_hat

    @property
    def observation_error_vm(self) -> np.ndarray:
        """x̃4 = vm - vm_hat [rad/s], (N, n)."""
        return self.vm - self.vm_hat

    @property
    def tracking_error(self) -> np.ndarray:
        """q - q_d [rad], (N, n)."""
        return self.q - self.q_d

    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to ``path`` (.npz), atomically: no half-written file is left."""
        path = Path(path)
        meta = {
            "format_version": FORMAT_VERSION,
            "success": bool(self.success),
            "status": self.status,
            "divergence": self.divergence,
            "message": self.message,
            "stats": self.stats,
            "metadata": self.metadata,
            "kind": self.KIND,
            **self._extra_metadata(),
        }
        arrays = {"t": self.t, **{k: getattr(self, k) for k in SERIES}, **self._extra_arrays()}
        record = _robot_record(self.robot)
        if record is not None:  # a robot given as Pinocchio objects: playback needs it
            meta["metadata"] = {**self.metadata, "pinocchio_robot": record}
        if self.task:
            meta["task_frame"] = self.task["frame"]
            arrays.update({f"task_{k}": self.task[k] for k in TASK_SERIES})
        with atomic_open(path, "wb") as f:
            np.savez(f, metadata=np.array(json.dumps(meta, default=_json)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Raises:
            ResultFileError: the file is missing, not a result archive, or inconsistent.
        """
        path = Path(path)
        if not path.is_file():
            raise ResultFileError(
                f"No result file at {str(path)!r}. Run `fjrobots paper --out DIR` (or "
                "`fjrobots simulate`) first; it writes DIR/result.npz."
            )
        contents = _read_archive(path)
        meta = _parse_metadata(path, contents.pop("metadata"))
        t = contents.pop("t")
        _check_metadata(path, meta, contents["q"].shape[1])
        if str(meta.get("status", "")) not in ("", *STATUSES):
            raise ResultFileError(
                f"{path}: status {meta.get('status')!r} is not one of {', '.join(STATUSES)}; "
                "the file is inconsistent."
            )
        n_rows, n = t.shape[0], contents["q"].shape[1]
        task = _load_task(path, contents, meta, n_rows)
        kind = meta.get("kind", SimulationResult.KIND)
        target = _KINDS.get(kind) if isinstance(kind, str) else None
        if target is None or not issubclass(target, cls):
            raise ResultFileError(
                f"{path} holds a result of kind {kind!r}; load it with "
                f"{(target or SimulationResult).__name__}.load."
            )
        extra = {k: contents.pop(k) for k in list(contents) if k not in SERIES}
        return target(
            t=t,
            **contents,
            **target._extra_fields(extra, meta, n_rows, n, path),
            task=task,
            success=bool(meta.get("success", True)),
            status=str(meta.get("status", "")),
            divergence=meta.get("divergence"),
            message=str(meta.get("message", "")),
            stats=dict(meta.get("stats", {})),
            metadata=dict(meta.get("metadata", {})),
        )

    def _extra_arrays(self) -> dict[str, np.ndarray]:
        return {}

    def _extra_metadata(self) -> dict[str, Any]:
        return {}

    @classmethod
    def _extra_fields(cls, arrays: dict, meta: dict, n_rows: int, n: int, path: Path) -> dict:
        return {}


@dataclass(frozen=True, eq=False)
class SampledResult(SimulationResult):
    """A sampled-data run: the :class:`SimulationResult` arrays, one row per sample time.

    ``u`` is the held torque actually applied over [t_k, t_k+1) (after the limit);
    ``v_hat, vm_hat, z, xf`` are the controller's at t_k (zeros where a controller has no
    observer or filters). The last row (t = t_final) holds the torque the controller would
    apply next; it is not integrated.

    Extra attributes (saved too; :meth:`SimulationResult.load` gives a SampledResult back):
        u_command: Torque the controller asked for, before the limit [N m], (N, n).
        q_meas, qm_meas: Positions the controller received at t_k (noise, quantisation and
            delay included) [rad], (N, n).
        torque_limit: The limits used [N m], (n,), or None.
        time_saturated: Time each joint's command exceeded its limit [s], (n,).
        controller: Name of the controller.
        estimates: The parameter estimates of an adaptive controller at each t_k, by name,
            (N, k) each (``dsc-adaptive``: ``"inertial"`` (N, 10), the last body's standard
            parameters in Pinocchio's order, ``"links"`` (N, 10 nb) every body's, ``"F"``
            (N, n) the link friction [N m s/rad] and ``"Km"`` (N, n) [N m/rad]); None
            otherwise.
            Saved as arrays ``estimate__NAME``.
    """

    u_command: np.ndarray | None = None
    q_meas: np.ndarray | None = None
    qm_meas: np.ndarray | None = None
    torque_limit: np.ndarray | None = None
    time_saturated: np.ndarray | None = None
    controller: str = ""
    estimates: dict[str, np.ndarray] | None = None

    KIND: ClassVar[str] = "sampled"

    def _extra_arrays(self) -> dict[str, np.ndarray]:
        names = (*SAMPLED_SERIES, "torque_limit", "time_saturated")
        out = {k: np.asarray(getattr(self, k)) for k in names if getattr(self, k) is not None}
        for k, a in (self.estimates or {}).items():
            out[ESTIMATE_PREFIX + k] = np.asarray(a)
        return out

    def _extra_metadata(self) -> dict[str, Any]:
        return {"controller": self.controller}

    @classmethod
    def _extra_fields(cls, arrays: dict, meta: dict, n_rows: int, n: int, path: Path) -> dict:
        expected = {**{k: (n_rows, n) for k in SAMPLED_SERIES}, "torque_limit": (n,),
                    "time_saturated": (n,)}  # fmt: skip
        estimates = {}
        for k in [k for k in arrays if k.startswith(ESTIMATE_PREFIX)]:
            a = arrays.pop(k)
            if a.ndim != 2 or a.shape[0] != n_rows:
                raise ResultFileError(
                    f"{path}: array {k!r} has shape {a.shape}; an estimate series must be "
                    f"({n_rows}, k). The file is inconsistent."
                )
            estimates[k[len(ESTIMATE_PREFIX) :]] = a
        for k, a in arrays.items():
            if k not in expected or a.shape != expected[k]:
                raise ResultFileError(
                    f"{path}: array {k!r} of shape {a.shape} does not belong in a sampled "
                    "result; the file is inconsistent."
                )
        return {
            **{k: arrays.get(k) for k in expected},
            "controller": str(meta.get("controller", "")),
            "estimates": estimates or None,
        }


#: The per-joint series a sampled result adds, (N, n) each.
SAMPLED_SERIES = ("u_command", "q_meas", "qm_meas")
#: File prefix of the estimate series of :attr:`SampledResult.estimates`.
ESTIMATE_PREFIX = "estimate__"

_KINDS: dict[str, type[SimulationResult]] = {
    SimulationResult.KIND: SimulationResult,
    SampledResult.KIND: SampledResult,
}


def _robot_record(robot) -> dict | None:
    if robot is None:
        return None
    from fjrobots.model.loading import pinocchio_record

    return pinocchio_record(getattr(robot, "rigid", robot))


def _load_task(path: Path, contents: dict, meta: dict, n_rows: int) -> dict:
    """The task-space arrays of a result file (removed from ``contents``); {} if none."""
    keys = [f"task_{k}" for k in TASK_SERIES]
    found = [k for k in keys if k in contents]
    if not found:
        return {}
    if len(found) != len(keys) or "task_frame" not in meta:
        raise ResultFileError(f"{path}: its task-space arrays are incomplete ({found}).")
    task = {"frame": str(meta["task_frame"])}
    for k, w in TASK_SERIES.items():
        a = contents.pop(f"task_{k}")
        if a.shape != ((n_rows, w) if w else (n_rows,)):
            raise ResultFileError(f"{path}: array 'task_{k}' has shape {a.shape}; the file is "
                                  "inconsistent.")  # fmt: skip
        task[k] = a
    return task


def _read_archive(path: Path) -> dict[str, np.ndarray]:
    """The arrays of the result archive ``path``. Every member's ``.npy`` header is read first
    (not its data): its type, its shape against the others' (:func:`_check_shapes`), its size
    against the zip's declared size and the limits; only then is any array read, and the
    values checked finite (a member cannot inflate beyond its declared size)."""
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            if len(infos) > MAX_MEMBERS or sum(i.file_size for i in infos) > MAX_RESULT_BYTES:
                raise ResultFileError(
                    f"{path} holds {len(infos)} arrays of {sum(i.file_size for i in infos):,} "
                    f"bytes; a result holds at most {MAX_MEMBERS} arrays and "
                    f"{MAX_RESULT_BYTES / 2**30:g} GiB.")  # fmt: skip
            heads = {i.filename.removesuffix(".npy"): _member_header(path, z, i) for i in infos}
            _check_shapes(path, {k: h[0] for k, h in heads.items()})
            contents = {}
            for info in infos:
                with z.open(info) as f:
                    contents[info.filename.removesuffix(".npy")] = np.lib.format.read_array(
                        f, allow_pickle=False)  # fmt: skip
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        if isinstance(e, ResultFileError):
            raise
        raise ResultFileError(
            f"{path} is not a readable result archive ({e}). It may be truncated or not "
            "written by fjrobots; run the simulation again.") from e  # fmt: skip
    _check_values(path, contents)
    return contents


def _member_header(path: Path, z: zipfile.ZipFile, info: zipfile.ZipInfo) -> tuple:
    """(shape, dtype) of one ``.npy`` member, read from its header; the member must hold
    exactly the bytes its header announces (as the zip declares them), numbers only (or the
    metadata's text), within the size limits."""
    fmt = np.lib.format
    name = info.filename
    with z.open(info) as f:
        version = fmt.read_magic(f) if name.endswith(".npy") else None
        if version not in ((1, 0), (2, 0)):
            raise ResultFileError(f"{path}: member {name!r} is not a .npy array of the format "
                                  "numpy.savez writes; the file is not a result.")  # fmt: skip
        read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
        shape, _, dtype = read(f)
        offset = f.tell()
    size = math.prod(shape) * dtype.itemsize
    text = name == "metadata.npy" and dtype.kind == "U" and shape == ()
    if not (text or (dtype.kind in "fiu" and not dtype.hasobject)):
        raise ResultFileError(f"{path}: array {name!r} holds {dtype} values, not numbers; the "
                              "file was not written by fjrobots or was edited.")  # fmt: skip
    limit = 4 * MAX_METADATA_CHARS if text else MAX_ARRAY_BYTES
    if size > limit:
        raise ResultFileError(f"{path}: array {name!r} has shape {shape}, {size:,} bytes; an "
                              f"array of a result holds at most {limit:,}.")  # fmt: skip
    if offset + size != info.file_size:
        raise ResultFileError(f"{path}: array {name!r} announces {size:,} bytes but the "
                              f"archive holds {info.file_size - offset:,}; the file is "
                              "corrupt.")  # fmt: skip
    return shape, dtype


def _check_shapes(path: Path, shapes: dict[str, tuple]) -> None:
    """The arrays' shapes against each other, from their headers: one clear error, before
    any array is read."""
    missing = [k for k in ("metadata", "t", *SERIES) if k not in shapes]
    if missing:
        raise ResultFileError(f"{path} lacks the arrays {missing}; it was not written by "
                              "fjrobots' SimulationResult.save.")  # fmt: skip
    t = shapes["t"]
    if len(t) != 1 or t[0] < 1:
        raise ResultFileError(f"{path}: the times 't' have shape {t}; a result has one "
                              "row per sample, at least one.")  # fmt: skip
    n_rows, q = t[0], shapes["q"]
    n = q[1] if len(q) == 2 else -1
    if not 1 <= n <= MAX_RESULT_JOINTS:
        raise ResultFileError(f"{path}: the result has {n} joints; a result has 1 to "
                              f"{MAX_RESULT_JOINTS}.")  # fmt: skip
    for k, w in SERIES.items():
        if shapes[k] != (n_rows, w * n):
            raise ResultFileError(
                f"{path}: array {k!r} has shape {shapes[k]}, expected {(n_rows, w * n)}; "
                "the file is inconsistent."
            )


def _check_values(path: Path, contents: dict) -> None:
    """Every number finite, the times increasing."""
    for k, a in contents.items():
        if k != "metadata" and not np.all(np.isfinite(a)):
            raise ResultFileError(f"{path}: array {k!r} holds non-finite values; the file is "
                                  "corrupt or edited. Run the simulation again.")  # fmt: skip
    if np.any(np.diff(contents["t"]) < 0):
        raise ResultFileError(f"{path}: the times 't' are not increasing; the file is corrupt. "
                              "Run the simulation again.")  # fmt: skip


def _parse_metadata(path: Path, text: np.ndarray) -> Any:
    """The metadata JSON, its nesting at most :data:`MAX_METADATA_DEPTH` deep."""
    try:
        meta = json.loads(str(text))
    except (ValueError, RecursionError) as e:  # JSONDecodeError, a 5000-digit int, nesting
        raise ResultFileError(f"{path}: its metadata is not valid JSON of a result "
                              f"({first_line(e)}).") from None  # fmt: skip
    stack = [(meta, 1)]
    while stack:
        x, depth = stack.pop()
        if depth > MAX_METADATA_DEPTH:
            raise ResultFileError(f"{path}: its metadata nests more than {MAX_METADATA_DEPTH} "
                                  "deep; a result's nests 9. The file was edited.")  # fmt: skip
        items = x.values() if isinstance(x, dict) else x if isinstance(x, list) else ()
        stack.extend((c, depth + 1) for c in items)
    return meta


def robot_spec_ok(spec: Any) -> bool:
    """True if ``spec`` has the shape of a loader record (``PinocchioModel.spec``): text
    ``source``, optional text ``urdf``, ``root``, ``tip``, a table of numeric ``lock``."""
    def text_or_none(x):
        return x is None or isinstance(x, str)

    lock = spec.get("lock") if isinstance(spec, dict) else None
    return (isinstance(spec, dict) and isinstance(spec.get("source"), str)
            and all(text_or_none(spec.get(k)) for k in ("urdf", "root", "tip"))
            and (lock is None or (isinstance(lock, dict) and all(
                isinstance(v, int | float) and not isinstance(v, bool)
                for v in lock.values()))))  # fmt: skip


def _check_metadata(path: Path, meta: Any, n: int) -> None:
    """The metadata tables a result's readers rely on: their types, one clear error."""
    bad = None
    if not isinstance(meta, dict):
        bad = f"its metadata is a {type(meta).__name__}, not a table"
    elif not isinstance(meta.get("metadata", {}), dict) or not isinstance(
            meta.get("stats", {}), dict):  # fmt: skip
        bad = "its 'metadata' or 'stats' entry is not a table"
    else:
        md = meta.get("metadata", {})
        names = md.get("joint_names")
        if names is not None and not (isinstance(names, list) and len(names) == n
                                      and all(isinstance(x, str) for x in names)):  # fmt: skip
            bad = f"its joint_names are not {n} names"
        elif not isinstance(md.get("source", ""), str | type(None)):
            bad = "its source is not text"
        elif md.get("robot_spec") is not None and not robot_spec_ok(md["robot_spec"]):
            bad = ("its robot_spec is malformed (a table with text source, urdf, root, tip "
                   "and numeric locks)")
    if bad:
        raise ResultFileError(f"{path}: {bad}; the file was not written by fjrobots or was "
                              "edited. Run the simulation again.")  # fmt: skip


def _json(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
