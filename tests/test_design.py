"""The robot-derived gain design, the pre-run linearised check and `fjrobots tune` (issue 10).

Independent answers used: the plant's own equations (exact tracking state), the forward-Euler
filter's stability boundary h < 2τ (realtime.py), the small-h limit of the sampled map, the
articulated inertia's bound 1/(M^-1)_jj <= M_jj, the rule's scaling laws (τ3 ∝ m/Km, τ4 ∝ m/F)
checked by changing the robot, and short simulations of designs the check refuses.
"""

from __future__ import annotations

from pathlib import Path

import _robots
import numpy as np
import pytest

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.control.design import DesignParameters, design_gains, joint_scales
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.urdf import shipped_urdf
from fjrobots.simulation.fused import FusedClosedLoop
from fjrobots.simulation.linear_check import check_design, forced_error, tracking_state
from fjrobots.simulation.metrics import rms_over
from fjrobots.simulation.ideal import build_closed_loop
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


def _rule(p, s, Km, rate=None):
    """The rule of docs/gain_design.md written out again from the robot's scales (m_j from
    the Schur complement in the caller), to compare with design_gains."""
    h = 0.0 if rate is None else 1.0 / rate
    lam, k2_0, floor = p.bandwidth, p.ratio * p.bandwidth, max(p.min_filter, h)
    w2 = np.maximum(s.spring_frequency**2, Km / s.inertia)
    phi = s.friction_rate
    cap = 0.2 / floor if h == 0 else min(0.2 / floor, p.filter / h)
    spring = np.minimum(k2_0 * w2 * floor / (p.spring * lam), max(cap, k2_0))
    k2 = np.maximum.reduce([np.full(len(phi), k2_0), np.sqrt(p.friction_decay * phi / 2.2),
                            spring])  # fmt: skip
    tau2 = np.maximum(p.filter / k2, h)
    b = p.spring * lam * (k2 / k2_0) / w2
    tau3 = max(float(np.min(np.minimum.reduce([b, 0.2 / k2, tau2]))), floor)
    fric = np.where(phi > 0, p.friction * k2 / (lam * np.maximum(phi, 1e-300)), np.inf)
    tau4 = max(float(np.min(np.minimum.reduce([p.filter / k2, fric, 20.0 * b]))), floor)
    if h > 0:  # the motor chain at the rate: k3 h = 1/2, x4f dead-beat
        k3, tau4 = max(2 * lam, 0.5 / h), h
    else:
        k3 = 2 * lam
    return k2, tau2, k3, tau3, tau4


@pytest.mark.parametrize("name", list(SIX))
def test_rule_passes_its_check_on_robots_of_every_size(name):
    """The gains are the rule's equations of each joint's own m_j, ω_j, φ_j (k2, τ2) and of
    the most demanding joint's (the motor chain k3, τ3, τ4: one number), written out again
    here from the Schur-complement inertia; the design passes its check."""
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
    for rate in (None, 1000.0):
        g = design_gains(robot, rate=rate).gains
        k2, tau2, k3, tau3, tau4 = _rule(p, s, robot.Km, rate)
        np.testing.assert_allclose(g.k2, k2, rtol=1e-12)
        np.testing.assert_allclose(g.tau2, tau2, rtol=1e-12)
        assert np.ndim(g.tau3) == np.ndim(g.tau4) == np.ndim(g.k3) == 0  # one number
        assert (g.k3, g.tau3, g.tau4) == pytest.approx((k3, tau3, tau4), rel=1e-12)
        assert g.k1 == p.bandwidth * (1 if rate is None else 2) and g.k4 == 12 * p.bandwidth
        h_phi = 0.0 if rate is None else s.friction_rate / rate  # μ: 0 where h φ > 0.1
        np.testing.assert_array_equal(g.mu, np.where(h_phi > 0.1, 0.0, 1.0))
        assert g.D2 == pytest.approx(min(1.0, 25.0 * m.min()), rel=1e-9)  # one number
    gs = design_gains(robot, rate=1000.0).gains.for_joints(n)
    # Sampled at 1 kHz: every filter at least one period (forward Euler needs h < 2 τ).
    assert min(gs.tau2.min(), gs.tau3.min(), gs.tau4.min()) >= 1e-3
    sc = fj.default_scenario(robot, gains=d.gains, warn_limits=False)
    c = check_design(sc, points=3)
    assert c.passed, c.reason()
    assert c.margin > 0.5 and c.least_damped.damping > 0.02


def test_tau3_follows_the_spring_and_tau4_the_friction():
    """τ3 follows the stiffest spring (τ3 ∝ 1/ω^2), τ4 and k2 a joint's friction; k2 and τ2
    of the other joints do not move, the motor chain (τ4) is the same on every joint."""
    rigid = _chain(4, base_mass=4.0, tip_mass=0.4)
    stiff = _robot(rigid)
    stiff = stiff.replace(Km=stiff.Km * 10.0)  # spring-limited τ3 (below 0.2/k2, above 50 µs)
    d1 = design_gains(stiff)
    d4 = design_gains(stiff.replace(Km=stiff.Km / 4.0))
    assert d1.limits["tau3"][0].startswith("spring") and d4.limits["tau3"] == d1.limits["tau3"]
    assert d4.gains.tau3 == pytest.approx(4.0 * d1.gains.tau3, rel=1e-9)
    # Friction on joint 3 only: τ4 = c_F k2 / (k1 F_j / m_j) from there, for every joint.
    m = joint_scales(stiff).inertia
    F = np.zeros(4)
    F[2] = 4000.0 * m[2]  # F/m = 4000 1/s on joint 3
    d = design_gains(stiff.replace(F=F))
    assert d.limits["tau4"] == (f"friction ({rigid.joint_names[2]})",) * 4
    assert d.gains.tau4 == pytest.approx(0.5 * 200.0 / (10.0 * 4000.0), rel=1e-9)
    others = [0, 1, 3]
    g, g1 = d.gains.for_joints(4), d1.gains.for_joints(4)
    for k in ("k2", "tau2"):
        np.testing.assert_array_equal(getattr(g, k)[others], getattr(g1, k)[others])
    d2 = design_gains(stiff.replace(F=2 * F))
    assert d2.gains.tau4 == pytest.approx(d.gains.tau4 / 2, rel=1e-9)
    # Friction-dominated (φ = 1e6 1/s): k2 = sqrt(σ_F φ / 2.2) on that joint makes the slow
    # mode 2.2 k2^2 / φ = σ_F = 2 1/s (measured on soft springs; these are stiff, where the
    # mode is faster): the design's slowest mode decays faster than with k2 = 200.
    F[2] = 1e6 * m[2]
    heavy = stiff.replace(F=F)
    d3 = design_gains(heavy)
    assert d3.limits["k2"][2] == "friction"
    assert d3.gains.k2[2] == pytest.approx(np.sqrt(2.0 * 1e6 / 2.2), rel=1e-9)
    np.testing.assert_array_equal(d3.gains.k2[others], g1.k2[others])
    sc = fj.default_scenario(heavy, gains=d3.gains, warn_limits=False)
    assert check_design(sc, points=2).margin >= 1.5
    slow = check_design(sc.replace(gains=d3.gains.replace(k2=200.0, tau2=0.01)), points=2)
    assert slow.slowest.joint == 2 and slow.margin < 1.0


def test_sampled_design_uses_fast_friction_as_damping():
    """At 1 kHz a joint with h φ = 1.3 (its link friction stops it within a period) gets
    μ = 0: the law cancels its friction on the commanded velocity x2f only (x̄3 differs from
    the paper's by exactly Km^-1 F (x2f - v̂) on that joint), and the motor chain runs at the
    rate (k3 h = 1/2, τ4 = h, k1 = 2 λ); the ideal loop keeps μ = 1 (the paper's law). With
    springs stiff enough for the lost cancellation to show (ω ≈ 63 rad/s), the sampled check
    passes the design, and predicts the same gains with the friction cancelled (μ = 1) to
    track that joint more than 3 times worse (1.2e-3 against 2.4e-4 rad)."""
    from fjrobots.control import law

    rigid = _chain(4, base_mass=4.0, tip_mass=0.4)
    robot = _robot(rigid)
    robot = robot.replace(Km=robot.Km * 10.0)
    m = joint_scales(robot).inertia
    F = np.zeros(4)
    F[3] = 1300.0 * m[3]
    robot = robot.replace(F=F)
    d = design_gains(robot, rate=1000.0)
    g = d.gains
    assert g.mu.tolist() == [1.0, 1.0, 1.0, 0.0] and design_gains(robot).gains.mu == 1.0
    assert (g.k1, g.k3, g.tau3, g.tau4) == (20.0, 500.0, 1e-3, 1e-3)
    assert d.limits["k3"][0].startswith("rate") and d.limits["tau4"][0].startswith("rate")
    lay = law.ColumnLayout(4, law.INPUTS)
    gap = (law.law_forms(lay, g, robot).expr["x3_bar"]
           - law.law_forms(lay, g.replace(mu=1.0), robot).expr["x3_bar"])
    want = np.diag(F / robot.Km) @ (lay.var("x2f") - lay.var("z2") - 25.0 * lay.var("q")
                                    + 25.0 * lay.var("z1"))  # v̂ = z2 + l1 (q - z1)
    np.testing.assert_allclose(gap, want, atol=1e-15)
    sc = fj.default_scenario(robot, gains=g, warn_limits=False)
    damp = check_design(sc, rate=1000.0, points=3, max_error=1e-3)
    cancel = check_design(sc.replace(gains=g.replace(mu=1.0)), rate=1000.0, points=3,
                          max_error=1e-3)  # fmt: skip
    assert damp.passed, damp.reason()
    assert int(np.argmax(cancel.predicted_error)) == 3
    assert cancel.predicted_error[3] > 3.0 * damp.predicted_error[3]


def test_one_motor_chain_for_every_joint_keeps_a_coupled_chain_stable(tmp_path):
    """Why the motor chain is one number: a 12-link chain with stiff springs (Km = 2000
    N m/rad, light links between heavy ones, k2 raised up to 4000 on the light ones) under
    the rule passes its check; the same gains with each joint's own τ4 (the minimum of that
    joint's terms, as a per-joint rule would give) have a mode growing at ~3e3 1/s: the
    joints' motor chains lag differently, and M^-1 diag(H_j) M couples them."""
    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c.urdf", 12)
    robot = fj.load_robot(urdf, J=0.05, B=1.0, Km=2000.0)
    sc = fj.default_scenario(robot, t_final=0.2, warn_limits=False)
    d = design_gains(robot)
    s, p, g = d.scales, d.parameters, d.gains
    w2 = np.maximum(s.spring_frequency**2, robot.Km / s.inertia)
    b = p.spring * p.bandwidth * (g.k2 / (p.ratio * p.bandwidth)) / w2
    own = np.maximum(np.minimum(p.filter / g.k2, 20.0 * b), p.min_filter)
    assert np.ptp(own) > 0 and np.min(own) == g.tau4
    ok = check_design(sc.replace(gains=g), points=3)
    mixed = check_design(sc.replace(gains=g.replace(tau4=own)), points=3)
    assert ok.passed, ok.reason()
    assert mixed.margin < -100.0


def _light_tip_arm(tmp_path):
    """Issue 10's 7-joint arm (0.17 kg tip) with URDF-like damping F = 2 N m s/rad on its
    last joint and the F-aware default J, B, Km (as benchmarks/all_robots.py loads it)."""
    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c7.urdf", 7, base_mass=4.0,
                                            tip_mass=0.17)  # fmt: skip
    return fj.load_robot(urdf, F=[0.0] * 6 + [2.0])


def _rms(x):
    return np.sqrt(np.mean(np.square(x), axis=0))


@pytest.mark.parametrize("case", ["ideal", "1 kHz"])
def test_forced_error_predicts_the_simulated_steady_error(case, tmp_path):
    """The check's predicted steady error (the loop's forced response to the residual of
    exact tracking) against the simulation, past the start-up transient (t in [2, 3] s;
    the slowest mode decays at 5 1/s): the issue's light-tip arm with F = 2 N m s/rad on
    its last joint in the ideal loop (its error is that joint's friction through the motor
    chain's lag), a chain of tiny links at 1 kHz (the filters at one period and the held
    torque; the rule's motor chain of the ideal loop, k3 = 2 λ, τ4 = c / k2, whose error is
    worth predicting). Dropping the sampled residual's plant step or its held torque fails
    it."""
    if case == "ideal":
        robot, rate, tol = _light_tip_arm(tmp_path), None, 0.05
    else:
        rigid = _chain(9, link_length=0.05, base_mass=0.3, tip_mass=0.02, base_radius=0.01)
        robot, rate, tol = _robot(rigid), 1000.0, 0.2
    sc = fj.default_scenario(robot, t_final=3.0, warn_limits=False)
    g = design_gains(robot, reference=sc.reference, rate=rate).gains
    sc = sc.replace(gains=g if rate is None else g.replace(k3=20.0, tau4=0.01))
    r = fj.simulate(sc) if rate is None else fj.simulate_sampled(sc, fj.RealisticLoop(rate=rate))
    ts = np.arange(2.0, 3.0001, 0.125)
    k = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    sim = (r.q - r.q_d)[k]
    pred = np.array([forced_error(sc, t, rate=rate)[: robot.n] for t in ts])
    j = int(np.argmax(_rms(sim)))
    assert _rms(sim)[j] > 5e-4  # an error worth predicting
    assert _rms(pred - sim)[j] < tol * _rms(sim)[j], (_rms(pred)[j], _rms(sim)[j])
    assert np.all(_rms(pred - sim) < 0.3 * _rms(sim)[j])


def test_check_refuses_a_design_predicted_to_track_badly(tmp_path):
    """The light-tip arm with F = 2 on its last joint: stable (margin 5 1/s) but it tracks
    to ~1.3e-3 rad RMS under the rule (1e-2 under the old one-number rule): the check passes
    it on stability, and refuses it, naming the worst joint, with max_error = 1e-3."""
    robot = _light_tip_arm(tmp_path)
    sc = fj.default_scenario(robot, warn_limits=False)
    c = check_design(sc, points=8)
    assert c.passed and c.margin > 4.0
    assert 1e-3 < c.predicted_rms < 3e-3
    worst = robot.joint_names[int(np.argmax(c.predicted_error))]
    bad = check_design(sc, points=8, max_error=1e-3)
    assert not bad.passed and repr(worst) in bad.reason() and "predicted" in bad.reason()
    assert check_design(sc, points=8, max_error=1e-2).passed
    assert bad.as_dict()["predicted_rms"] == pytest.approx(c.predicted_rms)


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
    r = fj.simulate(sc, throw=False, force=True)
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


def test_cli_simulate_max_error_refuses_a_design_predicted_to_track_badly(tmp_path, capsys):
    """--max-error makes the predicted steady error part of the pre-run check: the light-tip
    arm with F = 2 (stable; predicted ~1.5e-3 rad) is refused at 1e-3 in one line naming the
    joint, runs at 1e-2 and without the option; a bound <= 0 is bad input."""
    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c7.urdf", 7, base_mass=4.0,
                                            tip_mass=0.17)  # fmt: skip
    toml = tmp_path / "arm.toml"
    toml.write_text(f'[robot]\nsource = "{urdf}"\nF = [0, 0, 0, 0, 0, 0, 2.0]\n')
    args = ["simulate", str(toml), "--t-final", "0.05", "--no-figures", "--no-html", "--quiet"]
    assert main([*args, "--max-error", "1e-3", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "predicted steady tracking error" in err and "joint" in err
    assert not (tmp_path / "a").exists()
    assert main([*args, "--max-error", "1e-2", "--out", str(tmp_path / "b")]) == 0
    assert "predicts" not in capsys.readouterr().err  # the bound given: refused or passed
    assert main([*args, "--out", str(tmp_path / "c")]) == 0  # without it: run, with a warning
    err = [line for line in capsys.readouterr().err.splitlines() if "predicts" in line]
    assert len(err) == 1 and "a steady tracking error of" in err[0]
    err = err[0]
    assert "'joint" in err and "rad RMS" in err and "--max-error" in err
    assert main([*args, "--max-error", "0", "--out", str(tmp_path / "d")]) == 2
    assert "max_error" in capsys.readouterr().err


def test_cli_simulate_designs_the_gains_for_the_control_rate(tmp_path, capsys):
    """At 500 Hz the 7-link chain's ideal-loop design fails the sampled check (its filters
    are too fast for the rate) and the design for 500 Hz passes it: ``simulate ROBOT --rate``
    and a scenario file's [loop] rate use the design for the rate, under the file's [gains]
    entries."""
    from fjrobots.simulation.scenario_file import load_scenario_file

    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c7.urdf", 7, base_mass=4.0,
                                            tip_mass=0.17)  # fmt: skip
    robot = fj.load_robot(str(urdf))
    sc = fj.default_scenario(robot, warn_limits=False)
    ideal = design_gains(robot, reference=sc.reference).gains
    at500 = design_gains(robot, reference=sc.reference, rate=500.0).gains
    assert not check_design(sc.replace(gains=ideal), rate=500.0, points=4).passed
    assert check_design(sc.replace(gains=at500), rate=500.0, points=4).passed
    quick = ["--t-final", "0.05", "--no-figures", "--no-html", "--quiet"]
    assert main(["simulate", str(urdf), "--rate", "500", *quick, "--out", str(tmp_path / "a")]) == 0
    toml = tmp_path / "s.toml"
    toml.write_text(f'[robot]\nsource = "{urdf}"\n[gains]\nk1 = 12.0\n[loop]\nrate = 500\n')
    sf = load_scenario_file(toml)
    assert sf.scenario.gains == at500.replace(k1=12.0)
    assert sf.scenario.rule == fj.GainRule(overrides={"k1": 12.0})
    assert main(["simulate", str(toml), *quick, "--out", str(tmp_path / "b")]) == 0
    # a file without [loop] designs for the ideal loop; --rate 500 redesigns under its k1
    toml.write_text(f'[robot]\nsource = "{urdf}"\n[gains]\nk1 = 12.0\n')
    assert load_scenario_file(toml).scenario.gains == ideal.replace(k1=12.0)
    assert main(["simulate", str(toml), "--rate", "500", *quick, "--out", str(tmp_path / "c")]) == 0
    assert "fail the pre-run check" not in capsys.readouterr().err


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
    # Independent: simulate the returned gains again, with the start the candidates had.
    from fjrobots.simulation.runner import soft_start_for

    start = fj.StartOptions(soft_start=soft_start_for(sc))
    r = fj.simulate(sc.replace(gains=res.best.gains, start=start))
    assert np.max(rms_over(r.t, r.q - r.q_d, 0.5, 1.0)) == pytest.approx(res.best.rms, rel=1e-6)


def test_cli_tune_writes_a_scenario_simulate_runs(tmp_path, capsys):
    out = tmp_path / "t.toml"
    assert main(["tune", "paper", "--t-final", "0.5", "--iterations", "1", "--workers", "2",
                 "--torque-limit", "none", "--out", str(out)]) == 0  # fmt: skip
    text = out.read_text()
    assert "[gains]" in text and "tau4" in text
    source = next(ln for ln in text.splitlines() if ln.startswith("source = "))
    assert not Path(source.split('"')[1]).is_absolute()  # relative to the file, as it reads it
    sf = fj.simulation.load_scenario_file(out)
    assert sf.scenario.gains.k1 > 0 and sf.scenario.robot.n == 3
    assert main(["simulate", str(out), "--t-final", "0.05", "--no-figures", "--no-html",
                 "--quiet", "--out", str(tmp_path / "run")]) == 0  # fmt: skip


# ------------------------------------------------ κ_F: k2 of friction-dominated joints (tune)

SCARA = shipped_urdf("scara.urdf")  # not from example-robot-data


def test_friction_gain_raises_k2_where_friction_is_faster_than_it():
    """A SCARA (revolute, revolute, prismatic quill, light revolute tool with damping 0.05
    N m s/rad: φ ≈ 500 1/s) at 1 kHz. κ_F = 0 (the rule's default) is the rule; κ_F = 2
    sets k2_j = max(k2_j, min(2 φ_j, c/h)), which raises the tool joint only."""
    robot = fj.load_robot(str(SCARA))
    sc = fj.default_scenario(robot, warn_limits=False)
    base = design_gains(robot, reference=sc.reference, rate=1000.0)
    assert design_gains(robot, reference=sc.reference, rate=1000.0,
                        parameters=DesignParameters(friction_gain=0.0)).gains == base.gains
    raised = design_gains(robot, reference=sc.reference, rate=1000.0,
                          parameters=DesignParameters(friction_gain=2.0))  # fmt: skip
    phi = np.asarray(base.scales.friction_rate)
    k2 = np.broadcast_to(base.gains.k2, phi.shape)
    want = np.maximum(k2, np.minimum(2.0 * phi, 2.0 / 1e-3))
    assert (want > k2).tolist() == [False, False, False, True]
    assert np.allclose(raised.gains.k2, want, rtol=1e-12)
    assert np.allclose(raised.gains.tau2, np.maximum(2.0 / want, 1e-3), rtol=1e-12)
    assert raised.limits["k2"][3] == "friction gain"
    # the rule alone (the tool's friction as damping, μ = 0 there) already tracks the tool
    before = check_design(sc.replace(gains=base.gains), rate=1000.0, points=8)
    assert base.gains.mu.tolist() == [1.0, 1.0, 1.0, 0.0]
    assert before.passed and before.predicted_error[3] < 5e-4
    with pytest.raises(InvalidParameterError, match="friction_gain"):
        DesignParameters(friction_gain=-1.0)


def test_tune_searches_the_friction_gain_from_off(tmp_path):
    """From κ_F = 0 the first round tries κ_F = 1 and 2 (the other parameters times and
    divided by the step), and a tuned sampled-loop file runs in the sampled loop."""
    robot = fj.load_robot(str(SCARA))
    sc = fj.default_scenario(robot, t_final=0.2, warn_limits=False)
    res = tune(sc, rate=1000.0, iterations=1, workers=1)
    tried = sorted(t.parameters.friction_gain for t in res.trials)
    assert tried == [0.0] * 7 + [1.0, 2.0]
    out = tmp_path / "t.toml"
    assert main(["tune", str(SCARA), "--rate", "1000", "--t-final", "0.2", "--iterations",
                 "1", "--workers", "1", "--torque-limit", "none", "--out", str(out)]) == 0
    sf = fj.simulation.load_scenario_file(out)
    assert sf.scenario.loop is not None and sf.scenario.loop.rate == 1000.0
    assert sf.scenario.rule is None  # all thirteen gains, as tuned


def test_tune_writes_the_loader_options_a_xacro_needs(tmp_path):
    """The scenario tune writes for a xacro robot loaded with --package-dir and
    --repair-inertia names both (paths relative to the file), and loads back."""
    import argparse

    from fjrobots.cli.tune import scenario_toml
    from fjrobots.simulation.scenario_file import load_scenario_file

    data = Path(__file__).parent / "data"
    robot = fj.load_robot(str(data / "arm.urdf.xacro"),
                          package_dirs={"fjrobots_test_arm": str(data)})  # fmt: skip
    args = argparse.Namespace(gains_only=False, root=None, tip=None, lock=None, rate=None,
                              repair_inertia=True,
                              package_dir=[("fjrobots_test_arm", str(data))])  # fmt: skip
    gains = fj.default_scenario(robot, warn_limits=False).gains
    out = tmp_path / "sub" / "t.toml"
    out.parent.mkdir()
    out.write_text(scenario_toml(robot, str(data / "arm.urdf.xacro"), args, gains, "test",
                                 folder=out.parent))  # fmt: skip
    text = out.read_text()
    assert "repair_inertia = true" in text and '"fjrobots_test_arm" = "../' in text, text
    assert load_scenario_file(out).scenario.robot.n == 3


@pytest.mark.parametrize("name", ["ur5", "scara"])
def test_lowest_rate_meets_the_accuracy_and_half_of_it_does_not(name):
    """The lowest rate the check's prediction finds (a bisection over the design for each
    rate): the simulation at that rate tracks to RMS < 1e-3 over [3, 6] s, at half of it it
    does not (diverges, or tracks worse)."""
    from fjrobots.simulation.linear_check import lowest_rate

    robot = fj.load_robot("ur5" if name == "ur5" else str(SCARA))
    sc = fj.default_scenario(robot, t_final=6.0, warn_limits=False)
    found = lowest_rate(sc, relative=0.2)
    assert found.rate is not None and 100.0 < found.rate < 1000.0
    assert all(p for r, p, _ in found.tried if r >= found.rate)
    rms = {}
    for rate in (found.rate, found.rate / 2):
        r = fj.simulate_sampled(sc, fj.RealisticLoop(rate=rate), throw=False, force=True)
        done = r.success and r.t[-1] >= 6.0 - 1e-9
        rms[rate] = float(np.max(rms_over(r.t, r.q - r.q_d, 3.0, 6.0))) if done else np.inf
    assert rms[found.rate] < 1e-3 < rms[found.rate / 2], rms


def test_an_implausible_urdf_value_is_named_with_its_option(tmp_path):
    """Damping 2 N m s/rad on a 8e-6 kg m^2 link (F/m = 2.5e5 1/s), and a motor 1000 times
    heavier than its link: each is named, with the option that overrides it, in the check's
    notes and in the reason of a refusal; a plausible robot has none."""
    from fjrobots.control.design import implausible_values

    notes = implausible_values(["a", "b", "c"], np.array([1.0, 8e-6, 1e-3]),
                               np.array([0.1, 1e-6, 1.0]), np.array([1.0, 2.0, 0.0]))
    assert len(notes) == 2 and "'b'" in notes[0] and "--F" in notes[0]
    assert "'c'" in notes[1] and "--J" in notes[1] and "1e+03 times" in notes[1]
    assert implausible_values(["a"], np.array([1.0]), np.array([0.1]), np.array([4e3])) == []
    assert implausible_values(["a"], np.array([1.0]), np.array([0.1]), np.array([6e3]))
    robot = _light_tip_arm(tmp_path)
    c = check_design(fj.default_scenario(robot, warn_limits=False), rate=1000.0, points=2,
                     max_error=1e-4)  # fmt: skip
    assert not c.passed and "'joint7'" in c.reason() and "give a smaller --F" in c.reason()
    assert check_design(fj.default_scenario(_robot(_chain(3)), warn_limits=False),
                        points=2).notes == ()


def test_tune_with_no_passing_design_says_what_would():
    """At 40 Hz no design of the SCARA passes: tune's refusal names the lowest rate at which
    the design does (the bisection's, 360 Hz) and the flag, not a dead end."""
    robot = fj.load_robot(str(SCARA))
    sc = fj.default_scenario(robot, t_final=0.5, warn_limits=False)
    with pytest.raises(InvalidParameterError) as e:
        tune(sc, rate=40.0, iterations=1, workers=1)
    msg = str(e.value)
    assert "No design passed" in msg and "tune with --rate 360 or faster" in msg
    assert "give other start parameters" not in msg


@pytest.mark.parametrize("D2", [0.01, 0.3, 50.0])
def test_link_observer_error_polynomial(tmp_path, D2):
    """docs/gain_design.md's link-observer error polynomial s² + (D1 + l1) s + (l1 D1 + D2/m):
    on one link (no C, no F: the linearisation is exact there) its roots are eigenvalues of
    the closed loop's Jacobian, real for D2/m below (l1 - D1)^2 / 4 (below l1 in particular),
    a lightly damped pair far above it."""
    p = fj.model.write_serial_chain_urdf(tmp_path / "c1.urdf", 1)
    robot = fj.load_robot(str(p))
    m = robot.create_dynamics().mass_matrix(np.zeros(1))[0, 0]
    g = fj.Gains(l1=25.0, l2=20.0, D1=5.0, D2=D2, D3=4.0, D4=2.0, k1=10.0, k2=200.0, k3=20.0,
                 k4=120.0, tau2=0.01, tau3=0.001, tau4=0.01)  # fmt: skip
    ref = fj.SinusoidReference(offset=[0.3], amplitude=[0.5], omega=1.0)
    sc = fj.default_scenario(robot, reference=ref, gains=g, warn_limits=False)
    jac = FusedClosedLoop(build_closed_loop(sc)).jac(0.7, tracking_state(sc, 0.7))
    lam = np.linalg.eigvals(jac)
    roots = np.roots([1.0, g.D1 + g.l1, g.l1 * g.D1 + g.D2 / m])
    for r in roots:
        assert np.min(np.abs(lam - r)) < 1e-8 * abs(r)
    # real exactly while (l1 - D1)^2 >= 4 D2/m (so for D2/m <= l1, the rule's bound)
    assert np.all(np.isreal(roots)) == (D2 / m <= (g.l1 - g.D1) ** 2 / 4)
