"""The robot-derived gain design, the pre-run linearised check and `fjrobots tune` (issue 10).

Independent answers used: the plant's own equations (exact tracking state), the forward-Euler
filter's stability boundary h < 2τ (realtime.py), the small-h limit of the sampled map, the
articulated inertia's bound 1/(M^-1)_jj <= M_jj, the rule's scaling laws (τ3 ∝ m/Km, τ4 ∝ m/F)
checked by changing the robot, and short simulations of designs the check refuses.
"""

from __future__ import annotations

import _robots
import numpy as np
import pytest

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.control.design import DesignParameters, design_gains, joint_scales
from fjrobots.exceptions import InvalidParameterError
from fjrobots.simulation.fused import FusedClosedLoop
from fjrobots.simulation.linear_check import check_design, tracking_state
from fjrobots.simulation.metrics import rms_over
from fjrobots.simulation.simulate import build_closed_loop
from fjrobots.studies.tune import tune


def _robot(rigid, **kw):
    p = fj.control.default_flexible_joint_parameters(rigid)
    return fj.FlexibleJointRobot(rigid, **{**p, **kw})


def _chain(n, **kw):
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp(prefix="fjrobots-design-")) / f"c{n}.urdf"
    return fj.model.load_rigid_model(fj.model.write_serial_chain_urdf(path, n, **kw))


SIX = {
    "double_pendulum": lambda: fj.model.load_rigid_model("double_pendulum"),
    "paper": lambda: fj.paper_robot().rigid,
    "ur5": _robots.ur5,
    "kinova": _robots.kinova,
    "panda": _robots.panda_arm,
    "chain12": lambda: _robots.chain(12),
}


def _articulated_inertia(M: np.ndarray) -> np.ndarray:
    """1 / (M^-1)_jj by the Schur complement M_jj - M_jr M_rr^-1 M_rj (not by inverting M)."""
    n = len(M)
    out = np.empty(n)
    for j in range(n):
        r = [i for i in range(n) if i != j]
        out[j] = M[j, j] - M[j, r] @ np.linalg.solve(M[np.ix_(r, r)], M[r, j]) if r else M[j, j]
    return out


@pytest.mark.parametrize("name", list(SIX))
def test_rule_passes_its_check_on_robots_of_every_size(name):
    """Per joint, the gains are the rule's equations of that joint's own m_j, ω_j, φ_j
    (docs/gain_design.md), and the design passes its check."""
    rigid = SIX[name]()
    robot = _robot(rigid)
    d = design_gains(robot)
    s, p, n = d.scales, d.parameters, robot.n
    dyn = robot.create_dynamics()
    ref = fj.reference.default_reference(rigid)
    span = 2 * np.pi / np.min(np.asarray(ref.omega)[np.asarray(ref.omega) > 0])
    qs = [np.asarray(ref.sample(t).q) for t in np.linspace(0.0, span, 16, endpoint=False)]
    m = np.min([_articulated_inertia(dyn.mass_matrix(q)) for q in qs], axis=0)
    np.testing.assert_allclose(s.inertia, m, rtol=1e-9)
    # The articulated inertia never exceeds the diagonal of M.
    assert np.all(s.inertia <= s.mass_diagonal[0] * (1 + 1e-12))
    g = d.gains.for_joints(n)
    k1, k2_0 = p.bandwidth, p.ratio * p.bandwidth
    w2 = np.maximum(s.spring_frequency**2, robot.Km / m)
    assert np.all(g.k2 >= k2_0) and np.all(g.k1 == k1)
    np.testing.assert_allclose(g.k2 * g.tau2, p.filter, rtol=1e-12)
    np.testing.assert_allclose(g.D2, min(1.0, 25.0 * m.min()), rtol=1e-9)  # one number
    for j in range(n):
        assert p.min_filter <= g.tau3[j] <= max(min(g.tau2[j], 0.2 / g.k2[j]), p.min_filter)
        if d.limits["tau3"][j] == "spring":
            want = p.spring * k1 * (g.k2[j] / k2_0) / w2[j]
            assert g.tau3[j] == pytest.approx(want, rel=1e-9)
        assert p.min_filter <= g.tau4[j] <= p.filter / g.k2[j] + 1e-15
    sc = fj.default_scenario(robot, gains=d.gains, warn_limits=False)
    c = check_design(sc, points=3)
    assert c.passed, c.reason()
    assert c.margin > 0.5 and c.least_damped.damping > 0.02
    # Sampled at 1 kHz: every filter at least one period (forward Euler needs h < 2 τ).
    gs = design_gains(robot, rate=1000.0).gains.for_joints(n)
    assert min(gs.tau2.min(), gs.tau3.min(), gs.tau4.min()) >= 1e-3


def test_tau3_follows_the_spring_and_tau4_the_friction_per_joint():
    """Each joint's τ3 follows its own spring (τ3 ∝ 1/ω^2), τ4 and k2 its own friction; the
    other joints' gains do not move."""
    rigid = _chain(4, base_mass=4.0, tip_mass=0.4)
    stiff = _robot(rigid)
    stiff = stiff.replace(Km=stiff.Km * 10.0)  # spring-limited τ3 (below 0.2/k2, above 50 µs)
    d1 = design_gains(stiff)
    d4 = design_gains(stiff.replace(Km=stiff.Km / 4.0))
    both = [j for j in range(4) if d1.limits["tau3"][j] == d4.limits["tau3"][j] == "spring"]
    assert both  # the springs set τ3 on some joints
    np.testing.assert_allclose(d4.gains.tau3[both], 4.0 * d1.gains.tau3[both], rtol=1e-9)
    # Friction on joint 3 only: τ4 = c_F k2 / (k1 F_j / m_j) there, the rest unchanged.
    m = joint_scales(stiff).inertia
    F = np.zeros(4)
    F[2] = 4000.0 * m[2]  # F/m = 4000 1/s on joint 3
    d = design_gains(stiff.replace(F=F))
    assert d.limits["tau4"][2] == "friction"
    assert d.gains.tau4[2] == pytest.approx(0.5 * 200.0 / (10.0 * 4000.0), rel=1e-9)
    others = [0, 1, 3]
    for k in ("k2", "tau2", "tau3", "tau4"):
        np.testing.assert_array_equal(getattr(d.gains, k)[others], getattr(d1.gains, k)[others])
    d2 = design_gains(stiff.replace(F=2 * F))
    assert d2.gains.tau4[2] == pytest.approx(d.gains.tau4[2] / 2, rel=1e-9)
    # Friction-dominated (φ = 1e6 1/s): k2 = sqrt(σ_F φ / 2.2) on that joint makes the slow
    # mode 2.2 k2^2 / φ = σ_F = 2 1/s (measured on soft springs; these are stiff, where the
    # mode is faster): the design's slowest mode decays faster than with k2 = 200.
    F[2] = 1e6 * m[2]
    heavy = stiff.replace(F=F)
    d3 = design_gains(heavy)
    assert d3.limits["k2"][2] == "friction"
    assert d3.gains.k2[2] == pytest.approx(np.sqrt(2.0 * 1e6 / 2.2), rel=1e-9)
    np.testing.assert_array_equal(d3.gains.k2[others], d1.gains.k2[others])
    sc = fj.default_scenario(heavy, gains=d3.gains, warn_limits=False)
    assert check_design(sc, points=2).margin >= 1.5
    slow = check_design(sc.replace(gains=d3.gains.replace(k2=200.0, tau2=0.01)), points=2)
    assert slow.slowest.joint == 2 and slow.margin < 1.0


def test_sampled_friction_raises_k3_on_that_joint_only():
    """At 1 kHz a joint with h φ = 1.3 gets k3 = 2 λ h φ / 0.25 (the ideal loop keeps 2 λ);
    with springs stiff enough for the mode to show (ω ≈ 63 rad/s), the sampled check's
    slowest mode, on that joint, is faster than with k3 = 2 λ."""
    rigid = _chain(4, base_mass=4.0, tip_mass=0.4)
    robot = _robot(rigid)
    robot = robot.replace(Km=robot.Km * 10.0)
    m = joint_scales(robot).inertia
    F = np.zeros(4)
    F[3] = 1300.0 * m[3]
    robot = robot.replace(F=F)
    d = design_gains(robot, rate=1000.0)
    assert d.gains.k3[3] == pytest.approx(20.0 * 1.3 / 0.25, rel=1e-9)
    np.testing.assert_array_equal(d.gains.k3[:3], 20.0)
    assert d.limits["k3"] == ("ratio", "ratio", "ratio", "sampled friction")
    np.testing.assert_array_equal(design_gains(robot).gains.k3, 20.0)
    sc = fj.default_scenario(robot, gains=d.gains, warn_limits=False)
    fast = check_design(sc, rate=1000.0, points=3)
    slow = check_design(sc.replace(gains=d.gains.replace(k3=20.0)), rate=1000.0, points=3)
    assert fast.passed and slow.slowest.joint == 3
    assert fast.margin > 2.0 * slow.margin


def test_paper_preset_keeps_the_paper_gains():
    assert fj.paper_scenario().gains == fj.Gains.paper()


def test_tracking_state_is_exact_tracking():
    """At the state of exact tracking the plant moves like the reference: q̇ = q̇_d and
    v̇ = q̈_d (the springs carry M q̈_d + C q̇_d + G + F q̇_d)."""
    robot = _robot(_robots.ur5(), F=0.3)
    sc = fj.default_scenario(robot, warn_limits=False)
    fused = FusedClosedLoop(build_closed_loop(sc))
    n, t, h = robot.n, 0.7, 1e-5
    ydot = fused(t, tracking_state(sc, t))
    r, rp, rm = (sc.reference.sample(x) for x in (t, t + h, t - h))
    assert np.allclose(ydot[:n], r.v, atol=1e-12)
    qdd = (np.asarray(rp.v) - np.asarray(rm.v)) / (2 * h)
    assert np.allclose(ydot[n : 2 * n], qdd, atol=1e-5)


def test_sampled_check_matches_euler_filter_boundary_and_the_ideal_limit():
    """The paper's τ = 1 ms filters under forward Euler need h < 2τ (realtime.py): the sampled
    check refuses 400 Hz, accepts 1 kHz; at 50 kHz its slowest mode is the ideal loop's."""
    sc = fj.paper_scenario()
    assert not check_design(sc, rate=400.0, points=2).passed
    ok = check_design(sc, rate=1000.0, points=2)
    assert ok.passed
    ideal = check_design(sc, points=2)
    fast = check_design(sc, rate=50_000.0, points=2)
    assert fast.margin == pytest.approx(ideal.margin, rel=2e-2)


def test_check_refuses_a_diverging_design_and_names_the_joint():
    """A light last joint with URDF-like damping 2 N m s/rad (issue 10) under the old
    template's τ4 = 10 ms: the check fails on that joint, and the simulation does diverge."""
    rigid = _chain(7, base_mass=4.0, tip_mass=0.17)
    robot = _robot(rigid, F=[0.0] * 6 + [2.0])
    bad = design_gains(robot).gains.replace(tau4=1e-2)
    sc = fj.default_scenario(robot, gains=bad, t_final=3.0, warn_limits=False)
    c = check_design(sc, points=3)
    assert not c.passed and c.slowest.joint_name == "joint7"
    assert "joint7" in c.reason()
    grow = c.slowest.eigenvalue.real
    assert grow > 0
    # Independent: the simulation's error on joint 7 grows, at about the predicted rate.
    r = fj.simulate(sc, throw=False)
    e = np.abs(r.q[:, 6] - r.q_d[:, 6])
    rate = np.log(e[r.t > 2.5].max() / e[(r.t > 1.0) & (r.t < 1.5)].max()) / 1.5
    assert 0.3 * grow < rate < 3.0 * grow, (rate, grow)
    good = fj.simulate(sc.replace(gains=design_gains(robot).gains))
    assert np.abs(good.q[:, 6] - good.q_d[:, 6])[good.t > 2.5].max() < 0.1 * e[r.t > 2.5].max()


def test_cli_simulate_refuses_unless_forced(tmp_path, capsys):
    """The issue-10 arm (Km from the inertia alone) with the old template's k2 = 200,
    τ4 = 10 ms, as a scenario file."""
    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c7.urdf", 7, tip_mass=0.17)
    Km = fj.control.default_flexible_joint_parameters(fj.model.load_rigid_model(urdf))["Km"]
    toml = tmp_path / "bad.toml"
    toml.write_text(f'[robot]\nsource = "{urdf}"\nF = [0, 0, 0, 0, 0, 0, 2.0]\n'
                    f"Km = {list(map(float, Km))}\n"
                    "[gains]\nk2 = 200.0\ntau2 = 0.01\ntau3 = 0.001\ntau4 = 0.01\n")
    args = ["simulate", str(toml), "--t-final", "0.05", "--no-figures", "--no-html", "--quiet",
            "--out", str(tmp_path / "o")]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "joint7" in err and "--force" in err
    assert not (tmp_path / "o").exists()
    assert main([*args, "--force"]) == 0


def test_bad_input_rate_too_slow(capsys):
    robot = _robot(_robots.ur5())
    with pytest.raises(InvalidParameterError, match="too slow for any design"):
        design_gains(robot, rate=10.0)
    assert main(["gains", "ur5", "--samples", "20", "--rate", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fjrobots: error:") and "at least 20 Hz" in err and "\n" not in err


def test_bad_input_spring_too_soft_to_hold_the_robot_up(tmp_path, capsys):
    robot = _robot(_robots.ur5(), Km=1e-3)
    with pytest.raises(InvalidParameterError, match="hold itself up"):
        fj.default_scenario(robot, warn_limits=False)
    assert main(["simulate", "ur5", "--Km", "0.001", "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "hold itself up" in err and "\n" not in err and not (tmp_path / "o").exists()


def test_tune_improves_on_a_poor_start_on_the_paper_arm():
    sc = fj.default_scenario(fj.paper_robot(), t_final=1.0, warn_limits=False)
    # λ = 2 (RMS 0.14 rad over [0.5, 1] s); from λ = 1 (0.106) the search's first neighbour
    # λ = 2 is worse, a local minimum of this 1 s objective (the start-up transient dominates)
    poor = DesignParameters(bandwidth=2.0)
    res = tune(sc, start=poor, iterations=2, workers=1)
    assert res.improved and res.best.passed
    assert res.best.rms < 0.5 * res.start.rms
    # Independent: simulate the returned gains again.
    r = fj.simulate(sc.replace(gains=res.best.gains))
    assert np.max(rms_over(r.t, r.q - r.q_d, 0.5, 1.0)) == pytest.approx(res.best.rms, rel=1e-6)


def test_cli_tune_writes_a_scenario_simulate_runs(tmp_path, capsys):
    out = tmp_path / "t.toml"
    assert main(["tune", "paper", "--t-final", "0.5", "--iterations", "1", "--workers", "2",
                 "--torque-limit", "none", "--out", str(out)]) == 0  # fmt: skip
    text = out.read_text()
    assert "[gains]" in text and "tau4" in text
    sf = fj.simulation.load_scenario_file(out)
    assert sf.scenario.gains.k1 > 0 and sf.scenario.robot.n == 3
    assert main(["simulate", str(out), "--t-final", "0.05", "--no-figures", "--no-html",
                 "--quiet", "--out", str(tmp_path / "run")]) == 0  # fmt: skip
