"""One run, whatever the door: the same robot and loop through every way of running it.

For each robot (the paper's arm, the Panda, the xArm7 and, where pybullet's data files are
installed or ``--iiwa PATH`` is given, pybullet's KUKA iiwa URDF) and each loop (ideal, and
sampled at ``--rate``), the scenario is run through

- the Python entry point with default arguments (``fjrobots.run``),
- ``fjrobots simulate ROBOT [--rate R]`` (its ``result.npz``),
- ``fjrobots compare-controllers ROBOT --controllers dsc --rate R`` (sampled only: the
  command compares sampled controllers),
- a one-row ``fjrobots sweep`` (``-p loop=ideal`` or ``-p loop.rate=R``),
- a scenario file with ``[robot] source`` and ``[loop] rate``,

and the table gives each door's status, steady RMS tracking error (the largest joint's, over
[settle, t_final]), its relative spread against the Python door, and the run's warnings as the
result records them (``result.warnings``, a comparison's or a sweep row's ``warnings``: the
same set everywhere; a robot's load lines, such as friction it does not model, are the
loader's, said once where the robot is loaded). Usage::

    python benchmarks/doors.py --t-final 10 --out benchmarks/results/doors.md
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import tempfile
import warnings
from pathlib import Path

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.simulation.metrics import summary_metrics
from fjrobots.simulation.presets import scenario_by_name


def _iiwa(path: str | None) -> str | None:
    if path:
        return path
    try:
        import pybullet_data
    except ImportError:
        return None
    p = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
    return str(p) if p.is_file() else None


def _cli(argv: list[str]) -> tuple[int, list[str], str]:
    """(exit status, warning lines, error line) of a command."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    lines = err.getvalue().splitlines()
    said = [ln.removeprefix("fjrobots: warning: ") for ln in lines
            if ln.startswith("fjrobots: warning: ")]  # fmt: skip
    error = next((ln for ln in lines if ln.startswith("fjrobots: error: ")), "")
    return rc, said, error


REFUSED = ("refused", float("nan"), [])


#: Chain options of the robots that need one (the Panda's hand branches: its fingers locked).
LOCKS = {"panda": "panda_finger_joint1=0"}


def _lock_flags(robot):
    return ["--lock", LOCKS[robot]] if robot in LOCKS else []


def _lock_dict(robot):
    if robot not in LOCKS:
        return None
    name, value = LOCKS[robot].split("=")
    return {name: float(value)}


def _toml(robot, T, rate, tmp) -> Path:
    f = tmp / "scenario.toml"
    text = f't_final = {T}\n[robot]\nsource = "{robot}"\n'
    if robot in LOCKS:
        name, value = LOCKS[robot].split("=")
        text += f"lock = {{ {name} = {value} }}\n"
    if rate:
        text += f"[loop]\nrate = {rate}\n"
    f.write_text(text)
    return f


def door_python(robot, T, rate, tmp):
    sc = scenario_by_name(robot, t_final=T, lock=_lock_dict(robot))
    if rate:
        sc = sc.replace(loop=fj.RealisticLoop(rate=rate))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            r = fj.run(sc, throw=False)
        except fj.CheckFailedError:
            return REFUSED
    return r.status, summary_metrics(r)["rms_tracking_error"], list(r.warnings)


def door_simulate(robot, T, rate, tmp):
    out = tmp / "sim"
    rc, said, error = _cli(["simulate", robot, "--t-final", str(T), "--out", str(out), "--no-figures",
                     "--no-html", "--quiet", *(["--rate", str(rate)] if rate else []),
                     *_lock_flags(robot)])
    if "pre-run check" in error:
        return REFUSED
    r = fj.SimulationResult.load(out / "result.npz")
    return r.status, summary_metrics(r)["rms_tracking_error"], list(r.warnings)


def door_compare(robot, T, rate, tmp):
    if not rate:
        return None
    out = tmp / "cmp"
    rc, said, error = _cli(["compare-controllers", robot, "--controllers", "dsc", "--t-final", str(T),
                     "--rate", str(rate), "--out", str(out), "--quiet", *_lock_flags(robot)])
    m = json.loads((out / "compare.json").read_text())["metrics"]["dsc"]
    return m["status"], m.get("rms_tracking_error"), list(m.get("warnings") or [])


def door_sweep(robot, T, rate, tmp):
    out = tmp / "sweep.csv"
    p = f"loop.rate={rate}" if rate else "loop=ideal"
    source = robot if robot not in LOCKS else str(_toml(robot, T, None, tmp))
    rc, said, error = _cli(["sweep", source, "-p", p, "--t-final", str(T), "--workers", "1",
                     "--out", str(out), "--quiet"])
    row = next(csv.DictReader(out.open()))
    said = [w for w in row["warnings"].split(" | ") if w]
    return row["status"], float(row["rms_tracking_error"] or "nan"), said


def door_file(robot, T, rate, tmp):
    if robot == "paper":  # the paper's scenario is a preset, not a robot file
        return None
    out = tmp / "file"
    rc, said, error = _cli(["simulate", str(_toml(robot, T, rate, tmp)), "--out", str(out),
                            "--no-figures", "--no-html", "--quiet"])  # fmt: skip
    if "pre-run check" in error:
        return REFUSED
    r = fj.SimulationResult.load(out / "result.npz")
    return r.status, summary_metrics(r)["rms_tracking_error"], list(r.warnings)


DOORS = {"python": door_python, "simulate": door_simulate, "compare": door_compare,
         "sweep": door_sweep, "file": door_file}  # fmt: skip


def main_(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--iiwa", default=None, help="pybullet's kuka_iiwa/model.urdf")
    ap.add_argument("--robots", default="paper,panda,xarm7,iiwa")
    ap.add_argument("--out", default=None, help="Markdown table to write")
    a = ap.parse_args(argv)
    robots = []
    for name in a.robots.split(","):
        robots.append(_iiwa(a.iiwa) if name == "iiwa" else name)
    lines = ["| robot | loop | door | status | RMS [rad or m] | rel. to python | warnings |",
             "|---|---|---|---|---:|---:|---|"]
    for robot in filter(None, robots):
        for rate in (None, a.rate):
            base = None
            for door, fun in DOORS.items():
                with tempfile.TemporaryDirectory() as tmp:
                    got = fun(robot, a.t_final, rate, Path(tmp))
                if got is None:
                    continue
                status, rms, said = got
                rms = float("nan") if rms is None else float(rms)
                base = rms if door == "python" else base
                rel = abs(rms - base) / abs(base) if base else float("nan")
                n_warn = len(said)
                label = Path(robot).parent.name + "/" + Path(robot).name if "/" in robot else robot
                lines.append(f"| {label} | {'ideal' if rate is None else f'{rate:g} Hz'} | "
                             f"{door} | {status} | {rms:.4e} | {rel:.1e} | {n_warn} |")
                print(lines[-1], flush=True)
    if a.out:
        Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main_()
