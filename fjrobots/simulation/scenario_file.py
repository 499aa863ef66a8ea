"""A whole scenario in one TOML file: robot, parameters, gains, reference, initial state,
horizon, integrator and outputs.

Every table and key is optional except ``[robot] source``; what is left out takes the
toolkit's default for a new robot (see :mod:`fjrobots.defaults`). Every path in the file
(URDF, CSV, the output directory) is relative to the file.
An unknown key anywhere is an error that names it and lists the allowed ones::

    name = "UR5, default reference"   # a label for reports
    t_final = 10.0                    # [s]

    [robot]
    source = "ur5"                    # example-robot-data name, or a URDF path
    # root = "base_link"              # the link fixed to the world
    # tip = "tool0"                   # the last link of the chain to control
    # lock = { panda_finger_joint1 = 0.0 }
    # J = 0.5                         # [kg m^2]: a number, or one per joint
    # B = 0.02                        # [N m s/rad]
    # Km = 15.0                       # [N m/rad]
    # F = 0.0                         # [N m s/rad]; default: the URDF's <dynamics damping>

    [gains]                           # any of l1 l2 D1 D2 D3 D4 k1 k2 k3 k4 tau2 tau3 tau4
    # k1 = 130.0                      # the others keep the default gains
    # tau3 = [5e-5, 5e-5, 1e-5]       # a number, or one per joint

    [reference]
    kind = "default"                  # "default" | "sinusoid" | "quintic" | "csv" | "cartesian"
    # sinusoid: offset (default: home pose), amplitude, omega, phase (default 0);
    #           q_d = offset + amplitude cos(omega t + phase)
    # quintic:  q0 (default: home pose), q1, t0 (default 0), t1
    # csv:      file, bc = "clamped" | "natural"
    # cartesian: waypoints = [[x, y, z], ...] [m], times = [...] [s] (> 0), frame (default:
    #           the last body frame), relative (waypoints as offsets from the start, default
    #           false), orientations = [[roll, pitch, yaw], ...] [rad] (default: hold the
    #           start's), position_only (default false), q0 (start, default: home pose);
    #           the frame's path, by IK (fjrobots.reference.cartesian)

    [initial]                         # default: at rest on q_d(0), springs pre-loaded
    # q = [...]                       # default q_d(0)
    # v = 0.0
    # qm = [...]                      # default q + G(q)/Km (equilibrium)
    # vm = 0.0
    # observer = "measured"           # "zero" | "measured" | "exact"

    [integrator]                      # method rtol atol max_step divergence_bound
    # error_bound = 6.3               # |q - q_d| [rad or m] that ends the run as diverged
    # growth_check = true             # a steadily growing error also ends it as diverged
    # method = "Radau"

    [output]
    # dir = "runs/ur5"                # default: runs/<file stem> (relative to this file)
    # figures = true
    # html = true                     # the playback page
    # package_dirs = { ur_description = "meshes/ur" }   # package://NAME/ meshes, for the page
    # dt = 1e-3                       # sample spacing [s]

    [check]                           # what fjrobots.run's keywords of these names do
    # force = false                   # run even if the design fails the pre-run check
    # max_error = 1e-3                # the accuracy asked for [rad or m]
    # settle = 2.0                    # errors are judged after this time [s]

    [loop]                            # present: run the sampled ("realistic") loop
    # controller = "dsc-aw"           # any name of fjrobots.simulation.CONTROLLERS
    # rate = 1000.0                   # [Hz]
    # torque_limit = "urdf"           # a number, one per joint, or "urdf" [N m]
    # any option of fjrobots.RealisticLoop, by the name of its command-line flag
    # (noise_q, counts_per_rev, delay, payload, Km_scale, ...)

    [start]                           # how the run starts, in either loop
    # soft_start = 1.0                # blend into q_d over this time [s]; 0: none

    [adaptation]                      # dsc-adaptive's AdaptationGains (with that controller)
    # gamma_payload = 1e4
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fjrobots.exceptions import FJRobotsError, InvalidParameterError, ScenarioError, first_line
from fjrobots.options import from_table
from fjrobots.simulation.loop import RealisticLoop, StartOptions
from fjrobots.simulation.scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ScenarioFile", "load_scenario", "load_scenario_file", "overlay_reference",
    "reference_from_table",
]

#: Largest scenario file [bytes]: one is a few hundred bytes; a bigger one is not read.
MAX_FILE_BYTES = 2**20
_GAINS = ("l1", "l2", "D1", "D2", "D3", "D4", "k1", "k2", "k3", "k4", "tau2", "tau3", "tau4",
          "mu")
_SCHEMA: dict[str, Any] = {
    "name": str,
    "t_final": float,
    "robot": {
        "source": str, "root": str, "tip": str, "lock": dict,
        "J": "vec", "B": "vec", "Km": "vec", "F": "vec", "repair_inertia": bool,
    },
    "gains": {g: "vec" for g in _GAINS},  # one number, or one per joint
    "reference": {
        "kind": str, "offset": "vec", "amplitude": "vec", "omega": "vec", "phase": "vec",
        "q0": "vec", "q1": "vec", "t0": float, "t1": float, "file": str, "bc": str,
        "frame": str, "waypoints": "mat", "times": "vec", "orientations": "mat",
        "relative": bool, "position_only": bool,
    },
    "initial": {"q": "vec", "v": "vec", "qm": "vec", "vm": "vec", "observer": str},
    "integrator": {
        "method": str, "rtol": float, "atol": float, "max_step": float,
        "divergence_bound": float, "error_bound": "vec", "growth_check": bool,
    },
    "output": {"dir": str, "figures": bool, "html": bool, "dt": float, "package_dirs": dict},
    "check": {"force": bool, "max_error": float, "settle": float},
    "loop": "options",  # RealisticLoop's declared options (fjrobots.options.from_table)
    "start": "options",  # StartOptions' declared options
    "adaptation": "options",  # AdaptationGains' fields
}  # fmt: skip
_KINDS = {
    "default": set(),
    "sinusoid": {"offset", "amplitude", "omega", "phase"},
    "quintic": {"q0", "q1", "t0", "t1"},
    "csv": {"file", "bc"},
    "cartesian": {"frame", "waypoints", "times", "orientations", "relative", "position_only",
                  "q0"},
}


@dataclass(frozen=True)
class ScenarioFile:
    """A loaded scenario file.

    Attributes:
        scenario: The scenario to simulate.
        out_dir: Where outputs go (``[output] dir``, default ``runs/<file stem>``).
        figures: Whether to draw figures.
        path: The TOML file.
        html: Whether to write the playback page (``[output] html``).
        check: The ``[check]`` table: ``force``, ``max_error``, ``settle`` (the keyword
            arguments of :func:`fjrobots.run` of the same names).
        package_dirs: ``[output] package_dirs``: where ``package://NAME/...`` meshes are, for
            the page (``NAME -> folder``, relative to the file).
    """

    scenario: Scenario
    out_dir: Path
    figures: bool
    path: Path
    html: bool = True
    check: dict | None = None
    package_dirs: dict | None = None


def _check_keys(table: dict, schema: dict, where: str, path: Path) -> None:
    for key, value in table.items():
        if key not in schema:
            raise ScenarioError(
                f"{path}: unknown key {key!r} in {where}; allowed keys: "
                f"{', '.join(schema)}."
            )
        kind = schema[key]
        label = f"{where}.{key}" if where != "the top level" else key
        if kind == "options":
            if not isinstance(value, dict):
                raise ScenarioError(f"{path}: {label} must be a table [{key}].")
        elif isinstance(kind, dict):
            if not isinstance(value, dict):
                raise ScenarioError(f"{path}: {label} must be a table [{key}].")
            _check_keys(value, kind, f"[{key}]", path)
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(f"{path}: {label} = {value!r} must be a number.")
        elif kind == "vec":
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)) or (
                isinstance(value, list)
                and value
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
            )
            if not ok:
                raise ScenarioError(
                    f"{path}: {label} = {value!r} must be a number or a list of numbers."
                )
        elif kind == "mat":
            ok = isinstance(value, list) and value and all(
                isinstance(row, list) and row and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in row)
                for row in value)  # fmt: skip
            if not ok:
                raise ScenarioError(
                    f"{path}: {label} = {value!r} must be a list of rows of numbers, e.g. "
                    "[[0.1, 0.0, 0.0], [0.1, 0.1, 0.0]]."
                )
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(f"{path}: {label} = {value!r} must be a whole number.")
        elif kind == "limit":
            if value != "urdf":
                _check_keys({key: value}, {key: "vec"}, where, path)
        elif kind is dict:
            if not isinstance(value, dict):
                raise ScenarioError(f"{path}: {label} must be a table, e.g. {{ name = 0.0 }}.")
        elif not isinstance(value, kind):
            raise ScenarioError(
                f"{path}: {label} = {value!r} must be a {kind.__name__}."
            )


def _relative(path: Path, text: str) -> Path:
    p = Path(text).expanduser()
    return p if p.is_absolute() else path.parent / p


def load_scenario_file(path: str | os.PathLike, *, reference: dict | None = None) -> ScenarioFile:
    """Read and check a TOML scenario file (see the module docstring for its keys).

    ``reference`` holds ``[reference]`` keys laid over the file's table (the command line's
    ``--reference KEY=VALUE``): a ``kind`` other than the file's starts the table afresh.

    Raises:
        ScenarioError: missing file, malformed TOML (with the line), unknown key (named,
            with the allowed ones), wrong type, or inconsistent values.
        ModelLoadError: the robot cannot be loaded.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {str(path)!r}. Check the path.")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path} has {path.stat().st_size:,} bytes; a scenario file has at "
                            f"most {MAX_FILE_BYTES:,} (waypoints go in a CSV file).")  # fmt: skip
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path} is not a UTF-8 text file: {e}.") from e
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path} is not valid TOML: {e}.") from e
    except RecursionError:
        raise ScenarioError(f"{path} nests arrays or tables too deep to read; a scenario file "
                            "nests 3 deep.") from None  # fmt: skip
    except ValueError as e:  # an integer of more than 4300 digits
        raise ScenarioError(f"{path} holds a value TOML cannot read ({first_line(e)}).") from None
    if reference:
        data["reference"] = overlay_reference(data.get("reference", {}), reference)
    _check_keys(data, _SCHEMA, "the top level", path)
    robot_t = data.get("robot", {})
    if "source" not in robot_t:
        raise ScenarioError(
            f'{path}: [robot] source is missing; give a robot name (source = "ur5") or a '
            'URDF path (source = "arm.urdf").'
        )
    try:
        return _build(path, data)
    except ScenarioError:
        raise
    except FJRobotsError as e:
        raise type(e)(f"{path}: {e}") from e


def _build(path: Path, data: dict) -> ScenarioFile:
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.scenario import IntegratorOptions

    robot = _robot(path, data.get("robot", {}), data.get("output", {}).get("package_dirs", {}))
    reference = _reference(path, data.get("reference", {}), robot)
    loop = _loop(path, data.get("loop"), data.get("adaptation"))
    gains = _gains(_gains_overrides(data.get("gains", {})))
    it = data.get("integrator", {})
    integrator = IntegratorOptions(**{k: _integrator_value(k, v) for k, v in it.items()})
    initial = _initial(path, data.get("initial", {}), robot, reference)
    t_final = float(data.get("t_final", 10.0))
    scenario = default_scenario(
        robot,
        reference=reference,
        gains=gains,
        initial=initial,
        t_final=t_final,
        integrator=integrator,
        name=data.get("name", path.stem),
    ).replace(loop=loop, start=from_table(data.get("start", {}), StartOptions, "[start]"))
    out = data.get("output", {})
    if "dt" in out:
        scenario = scenario.replace(output_dt=float(out["dt"]))
    return ScenarioFile(
        scenario=scenario,
        out_dir=_relative(path, out["dir"]) if "dir" in out else Path("runs") / path.stem,
        figures=bool(out.get("figures", True)),
        html=bool(out.get("html", True)),
        path=path,
        check=dict(data.get("check", {})),
        package_dirs={str(k): str(_relative(path, str(v)))
                      for k, v in out.get("package_dirs", {}).items()},  # fmt: skip
    )


def _robot(path: Path, rt: dict, package_dirs: dict):
    """The ``[robot]`` table: the robot, its source relative to the scenario file (and the
    ``[output] package_dirs`` of a xacro's ``$(find NAME)``, relative to it too)."""
    from fjrobots.model.loading import load_robot, resolve_source

    source = rt["source"]
    candidate = _relative(path, source)
    if candidate.is_file() or Path(source).suffix.lower() in (".urdf", ".xml", ".xacro"):
        source = str(candidate)
    resolve_source(source)
    robot = load_robot(
        source,
        J=rt.get("J"), B=rt.get("B"), Km=rt.get("Km"), F=rt.get("F"),
        lock=rt.get("lock"), root=rt.get("root"), tip=rt.get("tip"),
        repair_inertia=rt.get("repair_inertia", False),
        package_dirs={str(k): str(_relative(path, str(v))) for k, v in package_dirs.items()},
    )  # fmt: skip
    return robot


def overlay_reference(table: dict, given: dict) -> dict:
    """``given`` ``[reference]`` keys laid over ``table``; a new ``kind`` starts afresh."""
    if not isinstance(table, dict):
        return dict(given)
    same_kind = given.get("kind", table.get("kind", "default")) == table.get("kind", "default")
    return {**table, **given} if same_kind else dict(given)


def reference_from_table(table: dict, robot, where: Path = Path("--reference")):
    """The reference a ``[reference]`` table describes, checked as a scenario file's is;
    relative file names are relative to ``where``'s folder, messages start with ``where``."""
    _check_keys(table, _SCHEMA["reference"], "[reference]", where)
    return _reference(where, table, robot)


def _reference(path: Path, table: dict, robot):
    """The ``[reference]`` table: a reference of ``kind`` (default, sinusoid, quintic, spline
    from a CSV file, cartesian) for the robot's controlled joints."""
    t = _ReferenceTable(path, dict(table), robot)
    try:
        reference = t.build()
    except InvalidParameterError as e:
        raise ScenarioError(f"{path}: [reference] {e}") from e
    if reference.n != robot.n:
        raise ScenarioError(
            f"{path}: the reference has {reference.n} joint column(s) but the robot has "
            f"{robot.n} controlled joints ({', '.join(robot.joint_names)})."
        )
    return reference


class _ReferenceTable:
    """The ``[reference]`` table's keys, checked against its ``kind``."""

    def __init__(self, path: Path, table: dict, robot) -> None:
        self.path, self.robot = path, robot
        self.kind = table.pop("kind", "default")
        self.t = table
        if self.kind not in _KINDS:
            raise ScenarioError(
                f"{path}: [reference] kind = {self.kind!r} is unknown; choose one of "
                f"{', '.join(repr(k) for k in _KINDS)}."
            )
        extra = set(table) - _KINDS[self.kind]
        if extra:
            raise ScenarioError(
                f"{path}: [reference] key(s) {', '.join(sorted(extra))} do not apply to kind = "
                f"{self.kind!r}; it takes: "
                f"{', '.join(sorted(_KINDS[self.kind])) or 'no other key'}."
            )

    def need(self, key: str):
        if key not in self.t:
            raise ScenarioError(f"{self.path}: [reference] kind = {self.kind!r} needs {key!r}.")
        return self.t[key]

    def joints(self, key: str, default=None) -> np.ndarray:
        """One value per controlled joint (one number for all of them)."""
        n = self.robot.n
        arr = np.array(self.t.get(key, default) if default is not None else self.need(key),
                       dtype=float)  # fmt: skip
        if arr.ndim == 0:
            return np.full(n, float(arr))
        if arr.shape != (n,):
            raise ScenarioError(
                f"{self.path}: [reference] {key} has {arr.size} values but the robot has {n} "
                f"controlled joints ({', '.join(self.robot.joint_names)})."
            )
        return arr

    def build(self):
        from fjrobots.reference.cartesian import CartesianReference
        from fjrobots.reference.joint import (
            QuinticReference,
            SinusoidReference,
            SplineReference,
            default_reference,
            home_pose,
        )

        rigid, t, kind = self.robot.rigid, self.t, self.kind
        if kind == "default":
            return default_reference(rigid)
        if kind == "sinusoid":
            return SinusoidReference(
                offset=self.joints("offset", home_pose(rigid)), amplitude=self.joints("amplitude"),
                omega=self.joints("omega"), phase=self.joints("phase", 0.0))  # fmt: skip
        if kind == "quintic":
            return QuinticReference(q0=self.joints("q0", home_pose(rigid)), q1=self.joints("q1"),
                                    t0=t.get("t0", 0.0), t1=self.need("t1"))  # fmt: skip
        if kind == "cartesian":
            return CartesianReference(
                self.robot, waypoints=self.need("waypoints"), times=self.need("times"),
                frame=t.get("frame"), orientations=t.get("orientations"),
                position_only=t.get("position_only", False), relative=t.get("relative", False),
                q0=self.joints("q0") if "q0" in t else None)  # fmt: skip
        return SplineReference.from_csv(_relative(self.path, self.need("file")),
                                        bc_type=t.get("bc", "clamped"))  # fmt: skip


def _gains_overrides(table: dict) -> dict:
    """The ``[gains]`` table's entries: one number, or a list of one per joint."""
    return {k: float(v) if np.ndim(v) == 0 else [float(x) for x in v] for k, v in table.items()}


def _gains(given: dict):
    """All thirteen gains (what ``fjrobots tune`` writes), or changes to the design the run
    makes for the robot, the reference and the loop's rate."""
    from fjrobots.control.gains import Gains
    from fjrobots.simulation.scenario import GainRule

    if set(_GAINS) - {"mu"} <= set(given):  # a full [gains] table (μ: 1 if not given)
        return Gains(**given)
    return GainRule(overrides=given)


def _initial(path: Path, ini: dict, robot, reference):
    """The ``[initial]`` table: the start (default: at rest on the reference's first point,
    springs holding the links, the observer started from the measurement)."""
    from fjrobots.simulation.defaults import equilibrium_initial_state
    from fjrobots.simulation.scenario import InitialState

    observer = ini.get("observer", "measured")
    if observer not in ("zero", "measured", "exact"):
        raise ScenarioError(
            f"{path}: [initial] observer = {observer!r}; choose 'zero', 'measured' or 'exact'."
        )
    q0 = ini.get("q", np.asarray(reference.sample(0.0).q))
    base = equilibrium_initial_state(robot, q0, observer=observer)
    initial = InitialState(
        q=base.q,
        v=ini.get("v", 0.0),
        qm=ini.get("qm", base.qm),
        vm=ini.get("vm", 0.0),
        observer=observer,
    )
    return initial


def _loop(path: Path, table: dict | None, adaptation: dict | None) -> RealisticLoop | None:
    """The ``[loop]`` table (keys: the options of
    :class:`~fjrobots.simulation.loop.RealisticLoop`, as the command line's flags) and the
    ``[adaptation]`` table of ``dsc-adaptive``; no ``[loop]``: the ideal continuous loop."""
    from fjrobots.options import from_table

    if table is None:
        if adaptation is not None:
            raise ScenarioError(f"{path}: [adaptation] needs a [loop] table with "
                                'controller = "dsc-adaptive".')  # fmt: skip
        return None
    try:
        loop = from_table(table, RealisticLoop, f"{path}: [loop]")
        if adaptation is not None:
            import dataclasses

            from fjrobots.control.adaptive import AdaptationGains

            names = [f.name for f in dataclasses.fields(AdaptationGains)]
            extra = sorted(set(adaptation) - set(names))
            if extra:
                raise ScenarioError(f"{path}: [adaptation]: unknown key(s) {', '.join(extra)}; "
                                    f"allowed: {', '.join(names)}.")  # fmt: skip
            loop = loop.replace(adaptation=AdaptationGains(**adaptation))
    except InvalidParameterError as e:
        raise ScenarioError(str(e) if str(e).startswith(str(path)) else f"{path}: {e}") from e
    return loop


def load_scenario(path: str | os.PathLike) -> Scenario:
    """The :class:`~fjrobots.simulation.scenario.Scenario` of a TOML scenario file
    (:func:`load_scenario_file` also gives its output options)."""
    return load_scenario_file(path).scenario


def _integrator_value(key: str, value):
    """An [integrator] value as IntegratorOptions takes it."""
    if key in ("method", "growth_check"):
        return value
    if key == "error_bound" and isinstance(value, list):
        return tuple(float(x) for x in value)
    return float(value)
