"""No silent divergence: the shared check of both drivers, the result's status, the CLI's exit."""

from __future__ import annotations

import json

import numpy as np
import pytest
import urdf_snippets as U

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.model.actuators import effective_inertias
from fjrobots.simulation.divergence import (
    ERROR_BOUND_FACTOR,
    default_error_bounds,
    growth_divergence,
)


def light_damped_arm(tmp_path):
    """Two links, the last light (0.17 kg) with a URDF damping of 2 N m s/rad: the issue's
    xArm7 case in small."""
    text = U.robot(
        '<link name="base"/>', U.link("l1"), U.link("l2", U.inertial(mass=0.17, z=0.03, i=1e-4)),
        U.joint("j1", "base", "l1", z=0.0, axis="0 0 1"),
        U.joint("j2", "l1", "l2", extra='<dynamics damping="2.0"/>'),
    )  # fmt: skip
    return U.write(tmp_path, text)


def inertia_only_parameters(path):
    """J, B, Km from the link inertia alone (the defaults before F was accounted for):
    F/Km = 20 s on the light joint, and the run drifts away slowly."""
    m = effective_inertias(fj.model.load_rigid_model(path))
    Km = 20.0**2 * m
    J = 0.1 * m
    return {"Km": Km, "J": J, "B": 2 * 0.01 * np.sqrt(Km * J)}


def template_gains(robot) -> fj.Gains:
    """The hand-tuned default gains from before the robot-derived design (issue 10): τ4 = 10 ms
    whatever the friction, which is what makes the light damped joint drift away. (The
    derived design tracks this arm; the pre-run check refuses these gains.)"""
    from fjrobots.control.tuning import modal_frequencies

    w = float(np.max(modal_frequencies(robot)))
    tau3 = float(np.clip(1e-3 * (30.0 / w) ** 2, 5e-5, 5e-3))
    return fj.Gains(l1=25.0, l2=20.0, D1=5.0, D2=1.0, D3=5.0, D4=1.0, k1=10.0, k2=200.0,
                    k3=20.0, k4=120.0, tau2=1e-2, tau3=tau3, tau4=1e-2)  # fmt: skip


# ---------------------------------------------------------------- the growth test, closed form


def test_growth_test_flags_a_growing_error_and_nothing_else():
    t = np.linspace(0.0, 10.0, 2001)
    grow = 1e-3 * np.exp(0.5 * t) * (1.5 + np.sin(3 * t))  # oscillating, envelope e^(t/2)
    settle = 0.5 * np.exp(-t) * np.sin(5 * t)  # converging
    steady = 1e-2 * np.sin(t)  # periodic, bounded
    tiny = 1e-6 * np.exp(0.5 * t)  # growing but below the 1e-3 floor
    e = np.column_stack((settle, steady, tiny, grow))
    assert growth_divergence(t, e) == (3, pytest.approx(np.abs(grow[t >= 5]).max()))
    assert growth_divergence(t, e[:, :3]) is None
    # the start-up transient (before 1 s) is never judged
    assert growth_divergence(t[t <= 1.2], e[t <= 1.2, 3:]) is None


def sawtooth(t, period=2 * np.pi, start=4.0, peak=1.2e-3):
    """A bounded P-periodic error that rises through the whole of [5, 10] s (P > 5 s): it
    sets a new record in every quarter of the last half, as the Z1 arm's error did at 1 kHz."""
    return peak * np.mod(t - start, period) / period


def test_growth_is_confirmed_period_against_period_where_the_reference_repeats():
    t = np.linspace(0.0, 10.0, 4001)
    P = 2 * np.pi
    steady = sawtooth(t)[:, None]
    # the records alone call it growing: a window shorter than the period cannot tell
    assert growth_divergence(t, steady) is not None
    assert growth_divergence(t, steady, periodicity=(P, 0.0)) is None
    # a growing error is still found, and confirmed period against period
    grow = (1e-3 * np.exp(0.5 * t) * (1.5 + np.sin(3 * t)))[:, None]
    j, peak = growth_divergence(t, grow, periodicity=(P, 0.0))
    assert j == 0 and peak == pytest.approx(np.abs(grow[t >= 5]).max())
    # records need growth in every quarter, not once: quarter peaks 1, 3, 1.5, 2.5 (x 1e-3)
    # over [5, 10] s end 2.5 times the first but set no record in the third quarter
    steps = 1e-3 * np.select([t < 6.25, t < 7.5, t < 8.75], [1.0, 3.0, 1.5], 2.5)[:, None]
    assert growth_divergence(t, steps) is None
    # and so does the period form: e^(t/2) with a spike one period before the second quarter
    # of the last span ([7.28, 10] s against [1, 3.72] s) is not confirmed; without it it is
    rising = (1e-3 * np.exp(0.5 * t))[:, None]
    spike = rising + 1.0 * ((t > 7.96 - P) & (t < 8.64 - P))[:, None]
    assert growth_divergence(t, spike) is not None  # the records see no spike (before 5 s)
    assert growth_divergence(t, spike, periodicity=(P, 0.0)) is None
    assert growth_divergence(t, rising, periodicity=(P, 0.0)) is not None
    # a run too short for one period past its start is not judged on growth (the records
    # alone cannot tell a bounded periodic error from a growing one; the verdict warns), nor
    # is one whose reference starts repeating too late (from 3.5 s: 10 s holds no period more)
    short = t <= 6.0
    assert growth_divergence(t[short], rising[short]) is not None  # what the records say
    assert growth_divergence(t[short], rising[short], periodicity=(P, 0.0)) is None
    assert growth_divergence(t, steady, periodicity=(P, 3.5)) is None


def test_references_say_their_period():
    from fjrobots.reference.joint import SoftStartReference, periodicity_of

    ref = fj.SinusoidReference(offset=[0.0, 1.0], amplitude=[0.3, 0.2], omega=1.5)
    assert periodicity_of(ref) == (pytest.approx(2 * np.pi / 1.5), 0.0)
    assert ref.sample(0.7 + 2 * np.pi / 1.5).q == pytest.approx(ref.sample(0.7).q)
    # a joint that does not move does not spoil it; two frequencies do
    still = fj.SinusoidReference(offset=[0.0, 1.0], amplitude=[0.3, 0.0], omega=[1.5, 7.0])
    assert periodicity_of(still)[0] == pytest.approx(2 * np.pi / 1.5)
    two = fj.SinusoidReference(offset=[0, 0], amplitude=0.1, omega=[1, 2**0.5])
    assert periodicity_of(two) is None
    assert periodicity_of(fj.SinusoidReference(offset=[0, 0], amplitude=0.0, omega=1.0)) is None
    soft = SoftStartReference(ref, [0.1, 0.9], settle=2.5)
    assert periodicity_of(soft) == (pytest.approx(2 * np.pi / 1.5), 2.5)
    assert periodicity_of(object()) is None


def test_monitor_judges_a_periodic_reference_period_against_period():
    from fjrobots.reference.joint import QuinticReference
    from fjrobots.simulation.divergence import DivergenceMonitor

    t = np.linspace(0.0, 10.0, 4001)
    e = sawtooth(t)[:, None]

    def monitor(reference):
        return DivergenceMonitor(joint_names=["j"], units=["rad"], reference=reference,
                                 error_bound=np.array([1.0]), state_bound=1e8)  # fmt: skip

    periodic = fj.SinusoidReference(offset=[0.0], amplitude=[0.3], omega=1.0)
    assert monitor(periodic).check_growth(t, e) is None
    once = QuinticReference(q0=[0.0], q1=[0.3], t1=2.0)
    err = monitor(once).check_growth(t, e)
    assert err is not None and err.joint == "j" and "each quarter a new peak" in str(err)


def test_default_error_bound_is_twice_the_range_or_pi(tmp_path):
    rigid = fj.model.load_rigid_model(light_damped_arm(tmp_path))  # limits [-2, 2]
    assert default_error_bounds(rigid) == pytest.approx([ERROR_BOUND_FACTOR * 4.0] * 2)
    analytic = fj.paper_robot(backend="analytic").rigid  # no limits: π rad
    assert default_error_bounds(analytic) == pytest.approx([ERROR_BOUND_FACTOR * np.pi] * 3)
    cont = U.robot('<link name="base"/>', U.link("l1"),
                   U.joint("j1", "base", "l1", jtype="continuous", z=0.0))  # fmt: skip
    rigid = fj.model.load_rigid_model(U.write(tmp_path, cont, "c.urdf"))
    assert default_error_bounds(rigid) == pytest.approx([ERROR_BOUND_FACTOR * np.pi])
    prism = U.robot('<link name="base"/>', U.link("l1"),
                    U.joint("j1", "base", "l1", jtype="prismatic", z=0.0))  # fmt: skip
    rigid = fj.model.load_rigid_model(U.write(tmp_path, prism, "p.urdf"))
    assert default_error_bounds(rigid) == pytest.approx([ERROR_BOUND_FACTOR * 4.0])  # 4 m


# --------------------------------------------------------------------------- the ideal loop


def test_slowly_diverging_run_is_reported_and_a_good_one_is_not(tmp_path):
    path = light_damped_arm(tmp_path)
    robot = fj.load_robot(path, **inertia_only_parameters(path))
    bad = fj.default_scenario(robot, gains=template_gains(robot), t_final=10.0)
    with pytest.raises(fj.InvalidParameterError, match="pre-run check.*'j2'"):
        fj.simulate(bad)  # the check predicts it: refused before the run
    r = fj.simulate(bad, throw=False, force=True)
    # bounded so far (it left no bound), but growing: not a success, and not "diverged"
    assert r.status == "inaccurate" and not r.success and not r.diverged and r.finished
    assert "j2" in r.message and "kept growing" in r.message and r.divergence is None
    assert r.t[-1] == pytest.approx(10.0)
    assert any("pre-run check" in w and "forced" in w for w in r.warnings)
    e = np.abs(r.tracking_error[:, 1])
    assert e[r.t >= 9].max() > 2 * e[(r.t >= 5) & (r.t < 6)].max()  # it does grow
    # with the defaults (Km accounts for F) the same arm tracks
    good = fj.simulate(fj.default_scenario(fj.load_robot(path), t_final=10.0), throw=False)
    assert good.status == "success" and good.divergence is None
    # saved and loaded back
    r.save(tmp_path / "r.npz")
    back = fj.SimulationResult.load(tmp_path / "r.npz")
    assert back.status == "inaccurate" and back.message == r.message
    assert back.warnings == r.warnings


def test_error_bound_stops_the_run_where_the_error_crosses_it(tmp_path):
    path = light_damped_arm(tmp_path)
    robot = fj.load_robot(path, **inertia_only_parameters(path))
    s = fj.default_scenario(robot, t_final=10.0, gains=template_gains(robot),
                            integrator=fj.IntegratorOptions(error_bound=0.05))  # fmt: skip
    r = fj.simulate(s, throw=False, force=True)
    assert r.status == "diverged" and r.divergence["reason"] == "error bound"
    assert r.divergence["joint"] == "j2" and r.divergence["value"] > 0.05
    e = np.abs(r.tracking_error[:, 1])
    assert e.max() <= 0.05 + 1e-12 or r.t[-1] < 10.0  # recorded samples end at the crossing
    # the error first reaches 0.05 rad just before the reported time
    full = fj.simulate(s.replace(integrator=fj.IntegratorOptions(growth_check=False,
                                                                 error_bound=10.0)),
                       force=True)  # fmt: skip
    cross = full.t[np.argmax(np.abs(full.tracking_error[:, 1]) > 0.05)]
    assert r.divergence["t"] == pytest.approx(cross, abs=0.05)


def test_bad_error_bound_is_refused():
    with pytest.raises(fj.InvalidParameterError, match="error_bound"):
        fj.IntegratorOptions(error_bound=-1.0)
    with pytest.raises(fj.InvalidParameterError, match="error_bound"):
        fj.IntegratorOptions(error_bound="big")


# ------------------------------------------------------------------------- the sampled loop


def test_sampled_loop_uses_the_same_check():
    s = fj.paper_scenario(t_final=1.0, integrator=fj.IntegratorOptions(error_bound=1.0))
    r = fj.simulate_sampled(s, fj.RealisticLoop(rate=1000.0), throw=False)
    assert r.status == "success"  # the paper's arm starts 0.82 rad off the reference at most
    s = s.replace(integrator=fj.IntegratorOptions(error_bound=0.5))
    r = fj.simulate_sampled(s, fj.RealisticLoop(rate=1000.0), throw=False)
    assert r.status == "diverged" and r.divergence["reason"] == "error bound"
    assert r.t[-1] == 0.0 and r.divergence["joint"] == "joint3"  # 0.82 rad at t = 0
    m = fj.simulation.summary_metrics(r)
    assert m["status"] == "diverged" and m["success"] is False


# ------------------------------------------------------------------------------------ the CLI


def test_cli_says_a_slowly_growing_run_is_inaccurate(tmp_path, capsys):
    path = light_damped_arm(tmp_path)
    p = inertia_only_parameters(path)
    robot = fj.load_robot(path, **p)
    gains = "\n".join(f"{k} = {v!r}" for k, v in template_gains(robot).as_dict().items())
    vec = {k: "[" + ", ".join(f"{x:.17g}" for x in v) + "]" for k, v in p.items()}
    toml = tmp_path / "bad.toml"
    toml.write_text(f'[robot]\nsource = "{path.name}"\nKm = {vec["Km"]}\nJ = {vec["J"]}\n'
                    f'B = {vec["B"]}\n[gains]\n{gains}\n')  # fmt: skip
    out = tmp_path / "bad"
    code = main(["simulate", str(toml), "--t-final", "10", "--out", str(out), "--no-figures",
                 "--no-html", "--quiet"])  # fmt: skip
    _, err = capsys.readouterr()
    assert code == 2 and err.startswith("fjrobots: error: the gains fail the pre-run check")
    assert len(err.splitlines()) == 1 and not out.exists()
    # --force: the check's refusal becomes a warning line; the run grows without leaving its
    # bounds: it ran (exit 0), and says it tracked poorly
    code = main(["simulate", str(toml), "--t-final", "10", "--out", str(out), "--no-figures",
                 "--no-html", "--quiet", "--force"])  # fmt: skip
    _, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 2 and "pre-run check" in lines[0] and "'j2'" in lines[0], err
    assert code == 0 and lines[1].startswith("fjrobots: warning: inaccurate: "), err
    assert "'j2'" in lines[1] and "kept growing" in lines[1]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "inaccurate" and m["divergence"] is None
    out = tmp_path / "good"
    code = main(["simulate", str(path), "--t-final", "10", "--out", str(out), "--no-figures",
                 "--no-html", "--quiet"])
    assert code == 0 and json.loads((out / "metrics.json").read_text())["status"] == "success"


def test_cli_error_bound_option(tmp_path, capsys):
    out = tmp_path / "p"
    code = main(["paper", "--t-final", "0.2", "--out", str(out), "--no-figures", "--no-html",
                 "--quiet", "--error-bound", "0.5"])
    _, err = capsys.readouterr()
    assert code == 2 and "error bound 0.5 rad" in err and "'joint3'" in err
    assert not out.exists()  # stopped at its first sample: nothing to diagnose


def test_sweep_and_compare_controllers_report_a_diverged_run_as_a_result(tmp_path, monkeypatch,
                                                                        capsys):  # fmt: skip
    out = tmp_path / "s.csv"
    code = main(["sweep", "paper", "-p", "gains.k1=130,5000", "--t-final", "0.3", "--settle",
                 "0.1", "--workers", "0", "--quiet", "--out", str(out), "--force"])  # fmt: skip
    stdout, err = capsys.readouterr()
    assert code == 0 and "1 diverged" in stdout
    assert "1 of 2 runs diverged" in err and len(err.splitlines()) == 1
    import csv

    rows = list(csv.DictReader(out.open()))
    # the other run is bounded, but judged on [0.1, 0.3] s, inside the paper's transient
    assert sorted(r["status"] for r in rows) == ["diverged", "inaccurate"]
    import fjrobots.simulation.scenario as sc

    real = sc.Gains.paper
    monkeypatch.setattr(sc.Gains, "paper", classmethod(lambda cls: real().replace(k1=5000.0)))
    code = main(["compare-controllers", "paper", "--controllers", "dsc", "--t-final", "0.3",
                 "--quiet", "--out", str(tmp_path / "cc"), "--force"])  # fmt: skip
    stdout, err = capsys.readouterr()
    assert code == 0 and "diverged at" in stdout  # the table's status and note
    row = next(ln for ln in stdout.splitlines() if ln.startswith("dsc "))
    assert row.split()[1] == "diverged"
    assert json.loads((tmp_path / "cc" / "compare.json").read_text())["metrics"]["dsc"][
        "status"] == "diverged"


def test_scenario_file_sets_the_error_bound_and_growth_check(tmp_path):
    path = light_damped_arm(tmp_path)
    toml = tmp_path / "s.toml"
    toml.write_text(f'[robot]\nsource = "{path.name}"\n[integrator]\n'
                    'error_bound = [1.0, 0.5]\ngrowth_check = false\n')  # fmt: skip
    s = fj.load_scenario(toml)
    assert s.integrator.error_bound == (1.0, 0.5) and s.integrator.growth_check is False
    toml.write_text(f'[robot]\nsource = "{path.name}"\n[integrator]\nerror_bound = "x"\n')
    with pytest.raises(fj.ScenarioError, match="error_bound"):
        fj.load_scenario(toml)
