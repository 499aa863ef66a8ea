"""The semi-implicit discretisation of RealTimeDSC (link friction implicit in the observer).

Independent answers: the one-joint closed form Δz2 = h ż2 / (1 + hF/m); the backward-Euler
equation of the friction term on a multi-joint arm, with the rest of ż2 taken from an
observer that has no friction; forward Euler itself where F = 0 (bit for bit); the actual
RealTimeDSC + plant one-period map, differentiated numerically, against the sampled check's
linearisation; and a run on a two-joint chain whose friction rate F/m exceeds the 1 kHz rate,
where forward Euler diverges and the semi-implicit step tracks.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fjrobots as fj
from fjrobots.control.design import DesignParameters, design_gains
from fjrobots.simulation.linear_check import check_design, sampled_map, tracking_state
from fjrobots.simulation.metrics import rms_over

H = 1e-3  # 1 kHz


def _chain(tmp_path, n, F, **kw):
    path = fj.model.write_serial_chain_urdf(tmp_path / f"c{n}.urdf", n, **kw)
    return fj.load_robot(path, F=F)


def _one_step(robot, disc, q, qm, w0, *, fast):
    """Internal state after one period from w0 with q, qm held (and its command)."""
    sc = fj.default_scenario(robot, t_final=1.0, warn_limits=False)
    n = robot.n
    c = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, discretisation=disc, fast=fast)
    c.reset(q, qm, 0.0, z=w0[: 4 * n], xf=w0[4 * n :])
    c.step(H, q, qm)
    return np.concatenate(c.internal_state())


def _start(robot, rng):
    n = robot.n
    q0 = np.asarray(fj.reference.default_reference(robot.rigid).sample(0.0).q)
    q = q0 + 0.05 * rng.standard_normal(n)
    qm = q + 0.01 * rng.standard_normal(n)
    w0 = np.concatenate([q - 0.01, 0.3 * rng.standard_normal(n), qm + 0.002,
                         0.2 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                         qm + 0.001, 0.1 * rng.standard_normal(n)])  # fmt: skip
    return q, qm, w0


@pytest.mark.parametrize("fast", [False, True])
def test_one_joint_step_is_the_closed_form(tmp_path, fast):
    """One joint of inertia m: the z2 increment is forward Euler's divided by 1 + hF/m; every
    other component of w moves as forward Euler moves it."""
    F = 1.5
    robot = _chain(tmp_path, 1, [F], base_mass=0.5)
    q, qm, w0 = _start(robot, np.random.default_rng(1))
    m = robot.create_dynamics().mass_matrix(q)[0, 0]
    assert F / m > 1.0 / H  # stiff: forward Euler's multiplier 1 - hF/m < -1 would diverge
    e = _one_step(robot, "euler", q, qm, w0, fast=fast)
    s = _one_step(robot, "semi-implicit", q, qm, w0, fast=fast)
    assert s[1] - w0[1] == pytest.approx((e[1] - w0[1]) / (1.0 + H * F / m), rel=1e-12)
    np.testing.assert_array_equal(np.delete(s, 1), np.delete(e, 1))


@pytest.mark.parametrize("fast", [False, True])
def test_step_solves_the_backward_euler_friction_equation(tmp_path, fast):
    """Three coupled joints: Δz2 = h [a - M^-1 F (v̂ + Δz2)], with a = ż2 of an observer
    whose model has no friction (everything but the friction term), M from the model."""
    F = np.array([0.4, 1.0, 2.5])
    robot = _chain(tmp_path, 3, F, base_mass=2.0, tip_mass=0.2)
    q, qm, w0 = _start(robot, np.random.default_rng(2))
    n = robot.n
    s = _one_step(robot, "semi-implicit", q, qm, w0, fast=fast)
    sc = fj.default_scenario(robot, t_final=1.0, warn_limits=False)
    frictionless = fj.VelocityObserver(robot.replace(F=0.0), sc.gains)
    c = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, fast=False)
    c.reset(q, qm, 0.0, z=w0[: 4 * n], xf=w0[4 * n :])
    u = c.step(0.0, q, qm)  # the torque held over the period
    est = frictionless.estimate(w0[: 4 * n], q, qm)
    a = frictionless.derivative(w0[: 4 * n], q, qm, u)[n : 2 * n]
    Minv = np.linalg.inv(robot.create_dynamics().mass_matrix(q))
    dz2 = s[n : 2 * n] - w0[n : 2 * n]
    np.testing.assert_allclose(dz2, H * (a - Minv @ (F * (est.v_hat + dz2))), rtol=1e-10,
                               atol=1e-12 * np.abs(dz2).max())  # fmt: skip
    e = _one_step(robot, "euler", q, qm, w0, fast=fast)
    assert np.abs(e[n : 2 * n] - s[n : 2 * n]).max() > 0.1 * np.abs(dz2).max()  # it matters


def test_without_friction_it_is_forward_euler_bit_for_bit():
    """The paper's arm has F = 0: the default discretisation gives Euler's run exactly
    (fast path and plain code), so the paper's numbers do not move."""
    sc = fj.paper_scenario(t_final=0.2)
    assert not np.any(sc.robot.F)
    runs = {d: fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0, discretisation=d))
            for d in ("euler", "semi-implicit")}  # fmt: skip
    for k in ("q", "qm", "u", "v_hat"):
        np.testing.assert_array_equal(getattr(runs["euler"], k), getattr(runs["semi-implicit"], k))
    rng = np.random.default_rng(3)
    q, qm = np.array([0.5, 0.4, 0.6]), np.array([0.52, 0.38, 0.61])
    w0 = np.concatenate([q - 0.01, rng.standard_normal(3), qm, rng.standard_normal(3),
                         rng.standard_normal(3), qm, rng.standard_normal(3)])  # fmt: skip
    for fast in (False, True):
        semi = _one_step(sc.robot, "semi-implicit", q, qm, w0, fast=fast)
        np.testing.assert_array_equal(semi, _one_step(sc.robot, "euler", q, qm, w0, fast=fast))


def _period_map(sc, t, y, disc):
    """The actual one-period map: RealTimeDSC started at w, the plant (tight solve_ivp) from x
    with the command held, the controller stepped with the new measurement."""
    robot, n = sc.robot, sc.robot.n
    dyn = robot.create_dynamics()
    c = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, rate=1.0 / H, discretisation=disc)
    q, qm = y[:n], y[2 * n : 3 * n]
    c.reset(q, qm, t, z=y[4 * n : 8 * n], xf=y[8 * n :])
    u = c.step(t, q, qm)

    def plant(_, x):
        return robot.plant_derivative(dyn, x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :], u)

    x1 = solve_ivp(plant, (t, t + H), y[: 4 * n], method="DOP853", rtol=1e-13,
                   atol=1e-14).y[:, -1]  # fmt: skip
    c.step(t + H, x1[:n], x1[2 * n : 3 * n])
    return np.concatenate([x1, *c.internal_state()])


def test_sampled_check_linearises_the_actual_one_period_map(tmp_path):
    """Central differences of the real controller + plant over one period against
    sampled_map, off the tracking state (so ż2 != 0 and M(q)'s own change counts), for both
    discretisations, on a two-joint chain with friction; the two maps differ by O(1)."""
    robot = _chain(tmp_path, 2, [0.3, 4.0], base_mass=2.0, tip_mass=0.2)
    sc = fj.default_scenario(robot, t_final=1.0, warn_limits=False)
    sc = sc.replace(gains=design_gains(robot, reference=sc.reference, rate=1.0 / H).gains)
    t, n = 0.3, robot.n
    y0 = tracking_state(sc, t) + 1e-3 * np.random.default_rng(4).standard_normal(11 * robot.n)
    maps = {}
    for disc in ("semi-implicit", "euler"):
        A = maps[disc] = sampled_map(sc, t, y0, rate=1.0 / H, discretisation=disc)
        G = np.empty_like(A)
        for i in range(y0.size):
            s = 1e-6 * max(1.0, abs(y0[i]))
            yp, ym = y0.copy(), y0.copy()
            yp[i] += s
            ym[i] -= s
            G[:, i] = (_period_map(sc, t, yp, disc) - _period_map(sc, t, ym, disc)) / (2 * s)
        row = np.abs(G).max(axis=1, keepdims=True)
        assert (np.abs(G - A) / row).max() < 1e-4, disc
        assert np.linalg.norm(G - A) < 1e-6 * np.linalg.norm(G), disc
        # z2 against q: where (M(q) + hF)^-1 M(q)'s own change with q enters (1e-5 of the
        # block if left out; central differences agree to ~1e-11 here)
        zq_G, zq_A = G[5 * n : 6 * n, :n], A[5 * n : 6 * n, :n]
        assert np.abs(zq_G - zq_A).max() < 1e-7 * np.abs(zq_G).max(), disc
    row = np.abs(maps["euler"]).max(axis=1, keepdims=True)
    assert (np.abs(maps["euler"] - maps["semi-implicit"]) / row).max() > 0.1


def test_friction_faster_than_the_rate_euler_diverges_semi_implicit_tracks(tmp_path):
    """A two-joint chain with F/m = 2.2e3 1/s on its last joint (forward Euler needs h < 2m/F,
    i.e. more than 1.1 kHz): at 1 kHz the check refuses Euler with a growing observer mode
    (z2) and its run diverges; the semi-implicit step passes the check and tracks. (The
    gains: the rule at 1 kHz with bandwidth 20 1/s; at the default 10 1/s a slow motor-side
    mode of the sampled loop fails the check's 0.5 1/s, with either discretisation.)"""
    robot = _chain(tmp_path, 2, [0.0, 6.0], base_mass=2.0, tip_mass=0.2)
    sc = fj.default_scenario(robot, t_final=2.0, warn_limits=False)
    g = design_gains(robot, reference=sc.reference, rate=1.0 / H,
                     parameters=DesignParameters(bandwidth=20.0)).gains  # fmt: skip
    sc = sc.replace(gains=g)
    euler = check_design(sc, rate=1.0 / H, discretisation="euler", points=2)
    assert euler.friction_rate[1] > 2.0 / H  # F/m > 2 x rate: Euler's mode unstable
    assert not euler.passed and euler.slowest.eigenvalue.real > 0
    assert euler.slowest.block == "z2" and euler.slowest.joint == 1
    assert "forward-Euler" in euler.reason()
    semi = check_design(sc, rate=1.0 / H, points=2)
    assert semi.passed, semi.reason()
    bad = fj.simulate_sampled(sc, fj.RealisticLoop(rate=1.0 / H, discretisation="euler"),
                              throw=False, force=True)  # fmt: skip
    assert not bad.success and "diverged" in bad.message
    good = fj.simulate_sampled(sc, fj.RealisticLoop(rate=1.0 / H))
    assert good.success and good.t[-1] == pytest.approx(2.0)
    assert np.max(rms_over(good.t, good.q - good.q_d, 1.0, 2.0)) < 0.02


def test_check_refuses_an_unknown_discretisation():
    sc = fj.paper_scenario(t_final=1.0)
    with pytest.raises(fj.InvalidParameterError, match="not 'rk4'"):
        check_design(sc, rate=1000.0, discretisation="rk4")
    with pytest.raises(fj.InvalidParameterError, match=r"y has shape \(3,\)"):
        sampled_map(sc, 0.0, np.zeros(3), rate=1000.0)


def test_the_sampled_step_function_is_backward_euler_on_the_friction_modes(tmp_path):
    """:func:`fjrobots.control.stepper.sampled_step` (what the steppers take, and what the
    sampled check linearises): its z2 block has the eigenvalues 1 / (1 + h λ), λ those of
    M^-1 F (the friction modes, backward Euler), the identity elsewhere; ``increment`` is
    h S ẇ; with ``"euler"`` or F = 0 it is forward Euler, S = I exactly."""
    from scipy.linalg import eigh

    from fjrobots.control.stepper import sampled_step

    robot = _chain(tmp_path, 3, [0.5, 0.3, 0.2], tip_mass=0.2)
    n, q = 3, np.array([0.3, -0.4, 0.2])
    step = sampled_step(robot, "semi-implicit")
    S = step.matrix(q, H, 7 * n)
    M = robot.create_dynamics().mass_matrix(q)
    lam = eigh(np.diag(robot.F), M, eigvals_only=True)  # F x = λ M x
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(S[n : 2 * n, n : 2 * n]).real),
                               np.sort(1.0 / (1.0 + H * lam)), rtol=1e-12)  # fmt: skip
    off = S.copy()
    off[n : 2 * n, n : 2 * n] = np.eye(n)
    np.testing.assert_array_equal(off, np.eye(7 * n))
    rate = np.random.default_rng(3).standard_normal(7 * n)
    np.testing.assert_allclose(step.increment(q, H, rate), H * S @ rate, rtol=1e-12)
    assert step.implicit
    for explicit in (sampled_step(robot, "euler"), sampled_step(robot.replace(F=0.0),
                                                                "semi-implicit")):  # fmt: skip
        assert not explicit.implicit
        np.testing.assert_array_equal(explicit.increment(q, H, rate), H * rate)
        np.testing.assert_array_equal(explicit.matrix(q, H, 7 * n), np.eye(7 * n))
