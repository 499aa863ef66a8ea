"""dsc-adaptive against dsc on the paper's arm and the Panda (fingers locked), sampled at 1 kHz.

    python benchmarks/adaptive.py [--robot paper|panda|both] [--t-final 10]

For each robot, on the default reference, 10 s at 1 kHz, RMS of |q - q_d| over [5, 10] s and
its ratio to `dsc` on the exact model (the goal: at most 2x), for:

- the exact model;
- a 1 kg payload at the tool frame and every link's mass and inertia x 1.1;
- the same with 1e-5 rad of Gaussian encoder noise on q and qm;
- the same with the URDF's effort limits (the controller told of them: the identifier takes the
  applied torque), the observer started at the measured positions (from z(0) = 0 the paper's
  arm asks 7e6 N m at the first sample);
- a 1 kg payload picked up at t = 5 s (RMS over [8, 10] s; the run is continued from the
  state at 5 s on the plant with the payload, the controller kept);
- Km x 0.8 and 1 N m s/rad of link friction the model lacks.

Also the peak torque, and for dsc-adaptive how far the estimates end from the truth: the
last body's mass, Km, the link friction; the parameters the dynamics determine one by one
(at random states: the rest enter only in combinations) and the friction: their count, largest
relative error and how many end within 5 %; and the relative RMS error of the link torque the
estimate predicts along the data it was identified from (what the law uses). Table (markdown)
on stdout; the estimates figure of the
payload + mass run into benchmarks/figures/adaptive_estimates_<robot>.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

import fjrobots
from fjrobots.control.registry import make_controller
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.reference.joint import SinusoidReference
from fjrobots.simulation import RealisticLoop, simulate_sampled
from fjrobots.simulation.scenario import InitialState
from fjrobots.viz.plotting import estimates_figure

FIGURES = Path(__file__).resolve().parent / "figures"
LOADED = {"payload": 1.0, "mass_scale": 1.1}
CASES = [  # (label, mismatch, loop options, RMS window start [s])
    ("exact model", {}, {}, 5.0),
    ("1 kg + links x1.1", LOADED, {}, 5.0),
    ("1 kg + links x1.1, noise 1e-5 rad", LOADED, {"noise_q": 1e-5, "noise_qm": 1e-5}, 5.0),
    ("1 kg + links x1.1, URDF limits", LOADED, {"torque_limit": "urdf", "limit_known": True},
     5.0),
    ("1 kg picked up at 5 s", "late", {}, 8.0),
    ("Km x0.8 + link friction 1", {"Km_scale": 0.8, "link_friction": 1.0}, {}, 5.0),
]


def scenario(robot: str, t_final: float):
    if robot == "paper":
        return fjrobots.paper_scenario(t_final=t_final)
    r = fjrobots.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    return fjrobots.default_scenario(r, t_final=t_final)


class Continued:
    """A controller carried into a second run: its reset is skipped and its time shifted."""

    def __init__(self, ctrl, t_offset: float) -> None:
        self.ctrl, self.t_offset = ctrl, t_offset
        self.name, self.n, self.uses_true_velocity = ctrl.name, ctrl.n, False

    def reset(self, *args, **kw) -> None:
        pass

    def step(self, t, q, qm):
        return self.ctrl.step(t + self.t_offset, q, qm)

    def __getattr__(self, name):
        return getattr(self.ctrl, name)


def shifted(ref: SinusoidReference, dt: float) -> SinusoidReference:
    return SinusoidReference(offset=ref.offset, amplitude=ref.amplitude, omega=ref.omega,
                             phase=ref.phase + ref.omega * dt)  # fmt: skip


def late_payload(sc, controller: str, t_pick: float):
    """(result of [t_pick, t_final] with t shifted by t_pick, controller): the payload picked up
    at t_pick, the run continued with the same controller."""
    loop = RealisticLoop(rate=1000.0)
    ctrl = make_controller(controller, sc.nominal, sc.gains, sc.reference, loop)
    first = simulate_sampled(sc.replace(t_final=t_pick), loop, controller=ctrl, throw=False)
    if not first.success:
        return first, ctrl
    init = InitialState(q=first.q[-1], v=first.v[-1], qm=first.qm[-1], vm=first.vm[-1])
    second = sc.replace(t_final=sc.t_final - t_pick, initial=init,
                        reference=shifted(sc.reference, t_pick))  # fmt: skip
    loop2 = loop.replace(mismatch=ModelMismatch(payload=1.0))
    res = simulate_sampled(second, loop2, controller=Continued(ctrl, t_pick), throw=False)
    return res, ctrl


def run_case(sc, controller: str, mismatch, loop_kw: dict):
    """(result, controller, the true plant, time offset of the result's t)."""
    if mismatch == "late":
        res, ctrl = late_payload(sc, controller, 5.0)
        return res, ctrl, ModelMismatch(payload=1.0).apply(sc.robot), 5.0
    mis = ModelMismatch(**mismatch)
    loop = RealisticLoop(rate=1000.0, mismatch=mis, **loop_kw)
    if "torque_limit" in loop_kw:  # no drive gives the paper's start-up spike (z(0) = 0)
        sc = sc.replace(initial=dataclasses.replace(sc.initial, observer="measured"))
    ctrl = make_controller(controller, sc.nominal, sc.gains, sc.reference, loop)
    res = simulate_sampled(sc, loop, controller=ctrl, throw=False)
    return res, ctrl, mis.apply(sc.robot), 0.0


def rms_after(res, t0: float, offset: float, t_end: float) -> float:
    """RMS of the tracking error from t0 on; NaN if the run ended early (diverged)."""
    if res.t[-1] + offset < t_end - 1e-9:
        return float("nan")
    m = res.t + offset >= t0
    return float(np.sqrt(np.mean(res.tracking_error[m] ** 2)))


def true_parameters(plant) -> np.ndarray:
    m = plant.rigid.model
    theta = [m.inertias[j].toDynamicParameters() for j in range(1, m.njoints)]
    return np.concatenate([*theta, np.broadcast_to(plant.F, (plant.n,))])


def identifiable(model) -> np.ndarray:
    """Indices of the inertial parameters the dynamics determine one by one (their direction
    lies in the row space of the joint-torque regressor at random states)."""
    rng, data = np.random.default_rng(0), model.createData()
    Y = np.vstack([pin.computeJointTorqueRegressor(model, data, *rng.normal(size=(3, model.nv)))
                   for _ in range(60)]).reshape(-1, 10 * (model.njoints - 1))  # fmt: skip
    _, sv, vt = np.linalg.svd(Y)
    V = vt[sv > 1e-9 * sv[0]].T
    return np.flatnonzero(np.linalg.norm(np.eye(len(V)) - V @ V.T, axis=0) < 1e-6)


#: Information thresholds of the data-determined directions, relative to the largest.
DETERMINED = (1e-6, 1e-8)


def relative_scale(plant, truth: np.ndarray) -> np.ndarray:
    """What each parameter's error is relative to: itself, or 1 % of its body's mass (0.01
    N m s/rad for a friction) where it is smaller."""
    n = plant.n
    body = np.repeat(np.abs(truth[: -n : 10]), 10)
    return np.maximum(np.abs(truth), np.r_[1e-2 * body, np.full(n, 1e-2)])


def determined(ctrl, plant, truth: np.ndarray) -> str:
    """The estimate's error along the directions the identifier's data determine: the
    eigenvectors of its information R in the relative coordinates x = theta / scale
    (:func:`relative_scale`, where a unit vector's component is one parameter's relative
    error) whose eigenvalue is at least each of :data:`DETERMINED` times the largest; per
    threshold "count: largest |error|, how many within 5 %"."""
    R = np.triu(ctrl.identifier.R) + np.triu(ctrl.identifier.R, 1).T
    est = np.concatenate((ctrl.parameter_estimates()["links"], ctrl.parameter_estimates()["F"]))
    scale = relative_scale(plant, truth)
    lam, V = np.linalg.eigh(R * np.outer(scale, scale))
    err = np.abs(V.T @ ((est - truth) / scale))[::-1]
    cells = []
    for thr in DETERMINED:
        e = err[: int((lam > thr * lam[-1]).sum())]
        cells.append(f"{len(e)}: {100 * e.max():.2g} %, {int((e <= 0.05).sum())}")
    return "; ".join(cells)


def identified(ctrl, plant, truth: np.ndarray) -> tuple[str, float]:
    """("count, max error, how many within 5 %" of the parameters the dynamics determine one
    by one (their direction lies in the row space of the joint-torque regressor at random
    states; the link friction with them), errors relative to the truth (to 1 % of the
    body's mass, or 0.01 N m s/rad, where it is 0); the relative RMS error of the link torque
    the estimate predicts along the identifier's data, sqrt(eᵀ R e / truthᵀ R truth))."""
    R = np.triu(ctrl.identifier.R) + np.triu(ctrl.identifier.R, 1).T
    n = plant.n
    est = np.concatenate((ctrl.parameter_estimates()["links"], ctrl.parameter_estimates()["F"]))
    err = np.abs(est - truth) / relative_scale(plant, truth)
    ok = np.r_[identifiable(plant.rigid.model), np.arange(len(truth) - n, len(truth))]
    cell = (f"{len(ok)}/{len(truth)}, {100 * err[ok].max():.1f} %, "
            f"{int((err[ok] <= 0.05).sum())}")  # fmt: skip
    return cell, float(np.sqrt((est - truth) @ R @ (est - truth) / (truth @ R @ truth)))


def row(sc, label, mismatch, loop_kw, t0, exact: dict, robot: str) -> str:
    out = {}
    for name in ("dsc", "dsc-adaptive"):
        wall = time.perf_counter()
        out[name] = (*run_case(sc, name, mismatch, loop_kw), time.perf_counter() - wall)
    r_d = out["dsc"][0]
    r_a, ctrl, plant, off, wall = out["dsc-adaptive"]
    t_end = sc.t_final
    e_d, e_a = rms_after(r_d, t0, out["dsc"][3], t_end), rms_after(r_a, t0, off, t_end)
    ref = exact[t0]
    cells = [label, f"{e_d:.2e} ({e_d / ref:.0f}x)", f"{e_a:.2e}", f"**{e_a / ref:.2f}x**",
             f"{np.abs(r_d.u).max():.3g}", f"{np.abs(r_a.u).max():.3g}",
             f"{np.abs(r_a.u_command).max():.3g}"]  # fmt: skip
    if r_a.t[-1] + off >= t_end - 1e-9:  # reached the end (a poor start aside)
        est = ctrl.parameter_estimates()
        truth = true_parameters(plant)
        nb = len(est["links"]) // 10
        mass = est["inertial"][0] / truth[10 * (nb - 1)]
        km = est["Km"] / plant.Km
        alone, torque = identified(ctrl, plant, truth)
        cells += [f"{mass:.3f}", f"{km.min():.3f}-{km.max():.3f}",
                  f"{np.abs(est['F'] - plant.F).max():.2g}", alone,
                  determined(ctrl, plant, truth), f"{100 * torque:.3f} %"]
    else:
        cells += [f"diverged {r_a.t[-1] + off:.2f} s"] + [""] * 5
    cells.append(f"{wall:.1f}")
    if mismatch == LOADED and not loop_kw and r_a.success:
        FIGURES.mkdir(exist_ok=True)
        m = plant.rigid.model
        estimates_figure(r_a, FIGURES / f"adaptive_estimates_{robot}.png",
                         truth={"inertial": m.inertias[m.njoints - 1].toDynamicParameters(),
                                "Km": plant.Km})  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def run(robot: str, t_final: float) -> None:
    sc = scenario(robot, t_final)
    print(f"\n### {robot} ({sc.robot.n} joints), {t_final:g} s at 1 kHz\n")
    r_x = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc", throw=False)
    exact = {t0: rms_after(r_x, t0, 0.0, t_final) for t0 in (5.0, 8.0)}
    print(f"exact-model dsc: RMS {exact[5.0]:.3e} rad over [5, 10] s, {exact[8.0]:.3e} over "
          "[8, 10] s\n")  # fmt: skip
    print("| case | dsc RMS (x exact) | dsc-adaptive RMS [rad] | ratio to exact dsc | dsc peak "
          "[N m] | adaptive peak applied [N m] | adaptive peak command [N m] | last-body mass "
          "est./true | Km est./true | max F error [N m s/rad] | determined alone: count, max "
          "error, within 5 % | data-determined directions (information >= 1e-6; 1e-8 of the "
          "largest): count: max error, within 5 % | links' torque error | adaptive run [s] |")
    print("|---" * 14 + "|")
    for label, mismatch, loop_kw, t0 in CASES:
        print(row(sc, label, mismatch, loop_kw, t0, exact, robot), flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", choices=("paper", "panda", "both"), default="both")
    p.add_argument("--t-final", type=float, default=10.0)
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")  # the paper arm's start-up spike warns on every run
    for robot in ("paper", "panda") if a.robot == "both" else (a.robot,):
        run(robot, a.t_final)
    return 0


if __name__ == "__main__":
    sys.exit(main())
