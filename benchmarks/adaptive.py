"""dsc-adaptive against dsc on the paper's arm and the Panda (fingers locked), sampled at 1 kHz.

    python benchmarks/adaptive.py [--robot paper|panda|both] [--t-final 10] [--noise 1e-6,1e-5]

For each robot: an unknown payload of 0, 0.5, 1, 2 kg (at the tool frame, Km exact) and a true
Km of 0.8 and 1.2 times the nominal (no payload); `dsc` and `dsc-adaptive` on the default
reference; RMS of |q - q_d| over the second half of the run, peak |u|, and for dsc-adaptive the
final payload-mass estimate and Km / Km_true. Then a constant reference (q_d = q_d(0), 1 kg
payload) for the boundedness of the estimates. Table (markdown) on stdout; the estimates figure
of the 1 kg run into benchmarks/figures/adaptive_estimates_<robot>.png. ``--noise``: instead,
the 1 kg case with Gaussian encoder noise of those standard deviations on q and qm (the
identifier differences the positions twice: its weak point).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import fjrobots
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.reference.joint import SinusoidReference
from fjrobots.simulation import RealisticLoop, simulate_sampled
from fjrobots.viz.plotting import estimates_figure

FIGURES = Path(__file__).resolve().parent / "figures"
CASES = [(0.0, 1.0), (0.5, 1.0), (1.0, 1.0), (2.0, 1.0), (0.0, 0.8), (0.0, 1.2)]


def scenario(robot: str, t_final: float):
    if robot == "paper":
        return fjrobots.paper_scenario(t_final=t_final)
    r = fjrobots.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    return fjrobots.default_scenario(r, t_final=t_final)


def second_half_rms(res, t_final: float) -> float:
    if not res.success:
        return float("nan")
    m = res.t >= 0.5 * t_final
    return float(np.sqrt(np.mean(res.tracking_error[m] ** 2)))


def truth(sc, mismatch: ModelMismatch) -> dict[str, np.ndarray]:
    plant = mismatch.apply(sc.robot)
    m = plant.rigid.model
    return {"inertial": m.inertias[m.njoints - 1].toDynamicParameters().copy(),
            "Km": np.asarray(plant.Km, dtype=float)}  # fmt: skip


def run(robot: str, t_final: float) -> None:
    sc = scenario(robot, t_final)
    print(f"\n### {robot} ({sc.robot.n} joints), {t_final:g} s at 1 kHz\n")
    print(
        "| payload [kg] | Km true/nominal | dsc RMS [rad] | dsc-adaptive RMS [rad] | ratio to "
        "exact dsc | dsc peak [N m] | adaptive peak [N m] | mass est./true | Km est./true |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    exact = None
    for payload, kms in CASES:
        mis = ModelMismatch(payload=payload, Km_scale=kms)
        loop = RealisticLoop(rate=1000.0, mismatch=mis)
        r_d = simulate_sampled(sc, loop, controller="dsc", throw=False)
        r_a = simulate_sampled(sc, loop, controller="dsc-adaptive", throw=False)
        e_d, e_a = second_half_rms(r_d, t_final), second_half_rms(r_a, t_final)
        if payload == 0.0 and kms == 1.0:
            exact = e_d
        tr = truth(sc, mis)
        est = r_a.estimates
        mass = est["inertial"][-1, 0] / tr["inertial"][0] if r_a.success else float("nan")
        km = est["Km"][-1] / tr["Km"] if r_a.success else np.full(sc.robot.n, np.nan)
        note_d = "" if r_d.success else f" (diverged {r_d.t[-1]:.2f} s)"
        note_a = "" if r_a.success else f" (diverged {r_a.t[-1]:.2f} s)"
        print(f"| {payload:g} | {kms:g} | {e_d:.2e}{note_d} | {e_a:.2e}{note_a} | "
              f"{e_a / exact:.2f} | {np.abs(r_d.u).max():.3g} | {np.abs(r_a.u).max():.3g} | "
              f"{mass:.3f} | {np.nanmin(km):.3f}-{np.nanmax(km):.3f} |", flush=True)  # fmt: skip
        if payload == 1.0 and r_a.success:
            FIGURES.mkdir(exist_ok=True)
            path = FIGURES / f"adaptive_estimates_{robot}.png"
            estimates_figure(r_a, path, truth=tr)
            print(f"<!-- wrote {path} -->")
    # a constant reference: no excitation beyond gravity; the estimates must stay bounded
    q0 = np.asarray(sc.reference.sample(0.0).q)
    const = SinusoidReference(offset=q0, amplitude=0.0, omega=1.0, phase=0.0)
    sc_c = sc.replace(reference=const)
    mis = ModelMismatch(payload=1.0)
    r = simulate_sampled(sc_c, RealisticLoop(rate=1000.0, mismatch=mis),
                         controller="dsc-adaptive", throw=False)  # fmt: skip
    if r.success:
        th = r.estimates["inertial"]
        km = r.estimates["Km"] / np.asarray(sc.robot.Km)
        print(f"\nconstant reference, 1 kg: success {r.success}; mass estimate in "
              f"[{th[:, 0].min():.3f}, {th[:, 0].max():.3f}] kg (true "
              f"{truth(sc, mis)['inertial'][0]:.3f}); max |theta| {np.abs(th).max():.3g}; "
              "Km/nominal in "
              f"[{km.min():.3f}, {km.max():.3f}]; RMS error 2nd half "
              f"{second_half_rms(r, t_final):.2e} rad")  # fmt: skip
    else:
        print(f"\nconstant reference, 1 kg: {r.message}")


def noise_rows(robot: str, t_final: float, levels: list[float], adaptation=None) -> None:
    sc = scenario(robot, t_final)
    mis = ModelMismatch(payload=1.0)
    opts = "" if adaptation is None else " (" + ", ".join(
        f"{k} {getattr(adaptation, k):g}" for k in ("filter_bandwidth", "gamma_km")) + ")"
    print(f"\n### {robot}, 1 kg, encoder noise on q and qm, {t_final:g} s at 1 kHz{opts}\n")
    print("| noise std [rad] | exact dsc RMS [rad] | dsc RMS [rad] | dsc-adaptive RMS [rad] | "
          "ratio to exact dsc | mass est./true | Km est./true |")
    print("|---|---|---|---|---|---|---|")
    for noise in levels:
        runs = {}
        for name, mm, ctrl in (("exact", ModelMismatch(), "dsc"), ("dsc", mis, "dsc"),
                               ("adaptive", mis, "dsc-adaptive")):
            loop = RealisticLoop(rate=1000.0, noise_q=noise, noise_qm=noise, mismatch=mm)
            runs[name] = simulate_sampled(sc, loop, controller=ctrl, throw=False,
                                          adaptation=adaptation if name == "adaptive" else None)
        e = {k: second_half_rms(r, t_final) for k, r in runs.items()}
        r_a = runs["adaptive"]
        tr = truth(sc, mis)
        mass = r_a.estimates["inertial"][-1, 0] / tr["inertial"][0] if r_a.success else np.nan
        km = r_a.estimates["Km"][-1] / tr["Km"] if r_a.success else np.full(sc.robot.n, np.nan)
        print(f"| {noise:g} | {e['exact']:.2e} | {e['dsc']:.2e} | {e['adaptive']:.2e} | "
              f"{e['adaptive'] / e['exact']:.2f} | {mass:.3f} | "
              f"{np.nanmin(km):.3f}-{np.nanmax(km):.3f} |", flush=True)  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", choices=("paper", "panda", "both"), default="both")
    p.add_argument("--t-final", type=float, default=10.0)
    p.add_argument("--noise", default=None, help="comma-separated encoder noise levels [rad]")
    p.add_argument("--adapt-filter", type=float, default=None,
                   help="with --noise: the identifier's filter_bandwidth [1/s]")
    p.add_argument("--gamma-km", type=float, default=None, help="with --noise: gamma_km")
    a = p.parse_args(argv)
    if a.noise:
        from fjrobots.control.adaptive import AdaptationGains

        levels = [float(x) for x in a.noise.split(",")]
        kw = {k: v for k, v in (("filter_bandwidth", a.adapt_filter), ("gamma_km", a.gamma_km))
              if v is not None}  # fmt: skip
        adaptation = AdaptationGains(**kw) if kw else None
        for robot in ("paper", "panda") if a.robot == "both" else (a.robot,):
            noise_rows(robot, a.t_final, levels, adaptation)
        return 0
    for robot in ("paper", "panda") if a.robot == "both" else (a.robot,):
        run(robot, a.t_final)
    return 0


if __name__ == "__main__":
    sys.exit(main())
