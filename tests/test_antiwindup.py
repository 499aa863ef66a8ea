"""The anti-windup DSC (docs/antiwindup.md): its claimed properties, each against an
independent answer (the paper's controller, finite differences, the limits themselves)."""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.control.antiwindup import AntiWindupDSC
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.law import compensation_gains
from fjrobots.control.observer import VelocityObserver
from fjrobots.control.realtime import RealTimeDSC
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import SinusoidReference, SoftStartReference
from fjrobots.simulation.defaults import equilibrium_initial_state
from fjrobots.simulation import RealisticLoop, simulate_sampled


@pytest.fixture(scope="module")
def paper_short():
    return fj.paper_scenario(t_final=0.3)


def _aw(sc, **kw):
    return AntiWindupDSC(sc.nominal, sc.gains, sc.reference, **kw)


def _law(robot, gains, ratio=0.25):
    return DynamicSurfaceController(robot, gains,
                                    compensation=compensation_gains(gains, robot.n, ratio))


@pytest.mark.parametrize("fast", [True, False])
def test_without_saturation_it_is_the_papers_dsc_sample_by_sample(paper_short, fast):
    """ξ = 0 (no limit): dsc-aw's step is the DSC's step, bit for bit against the same code
    path (plain against plain, compiled against compiled), and to round-off against the
    other one."""
    sc = paper_short
    r_dsc = simulate_sampled(sc, controller=RealTimeDSC(sc.nominal, sc.gains, sc.reference,
                                                        fast=fast))  # fmt: skip
    aw = _aw(sc, fast=fast)
    r_aw = simulate_sampled(sc, controller=aw)
    assert np.abs(r_dsc.u).max() > 1e6  # the paper's start: far from trivial torques
    np.testing.assert_array_equal(r_aw.u, r_dsc.u)  # bit for bit
    np.testing.assert_array_equal(r_aw.q, r_dsc.q)
    np.testing.assert_array_equal(r_aw.z, r_dsc.z)
    np.testing.assert_array_equal(aw.aux_state(), 0.0)
    other = simulate_sampled(sc, controller=RealTimeDSC(sc.nominal, sc.gains, sc.reference,
                                                        fast=not fast))  # fmt: skip
    np.testing.assert_allclose(r_aw.u, other.u, rtol=0, atol=1e-11 * np.abs(other.u).max())


def test_dsc_aw_runs_on_the_dscs_compiled_path(paper_short):
    """By name (the loop's options), dsc-aw is built on the fast path, as dsc is."""
    from fjrobots.simulation.controllers import build_controller

    aw = build_controller("dsc-aw", paper_short, RealisticLoop(torque_limit=100.0))
    assert isinstance(aw, AntiWindupDSC) and aw.fast and aw.compensated
    assert aw._fp.C["E"].shape == (11, 25, 3)  # [z, xf, ξ] rates over X's 25 blocks


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("discretisation", ["semi-implicit", "euler"])
def test_with_link_friction_it_is_the_dsc_of_its_discretisation(paper_short, discretisation,
                                                                fast):  # fmt: skip
    """F/m far above the rate's 2/h on one joint (where forward Euler's observer is unstable):
    without saturation dsc-aw is, sample by sample, the dsc of the same discretisation (and
    code path), and the two discretisations really differ there."""
    sc = paper_short.replace(t_final=0.05)
    sc = sc.replace(robot=sc.robot.replace(F=[0.0, 0.0, 4.0]))
    dsc = RealTimeDSC(sc.nominal, sc.gains, sc.reference, fast=fast,
                      discretisation=discretisation)  # fmt: skip
    aw = _aw(sc, discretisation=discretisation, fast=fast)
    r_dsc, r_aw = simulate_sampled(sc, controller=dsc), simulate_sampled(sc, controller=aw)
    np.testing.assert_allclose(r_aw.u, r_dsc.u, rtol=0, atol=1e-12 * np.abs(r_dsc.u).max())
    other = "euler" if discretisation == "semi-implicit" else "semi-implicit"
    r_other = simulate_sampled(sc, controller=_aw(sc, discretisation=other, fast=fast))
    assert np.abs(r_other.u - r_aw.u).max() > 1e-6 * np.abs(r_aw.u).max()


def test_applied_torque_never_exceeds_the_magnitude_and_rate_limits(paper_short):
    L, R = np.array([100.0, 60.0, 40.0]), 2.0e4
    loop = RealisticLoop(torque_limit=L.tolist(), torque_rate_limit=R)
    r = simulate_sampled(paper_short, loop, controller="dsc-aw")
    assert r.success
    assert np.all(np.abs(r.u) <= L)  # every sample, every joint
    assert np.all(np.abs(np.diff(r.u, axis=0)) <= R * loop.dt * (1 + 1e-12))
    assert np.abs(r.u_command).max() > 10 * L.max()  # the limits were really active
    assert np.any(np.abs(r.u) == L)


def test_its_own_limited_torque_obeys_both_limits_and_is_what_it_integrates(paper_short):
    """Driven with no report of the applied torque, dsc-aw integrates its own limited torque:
    the rate window around the torque held, then the magnitude clip, recomputed here from
    the commands; a twin told that very torque through applied() stays identical."""
    sc = paper_short
    L, R = np.array([100.0, 60.0, 40.0]), 2.0e4
    r = simulate_sampled(sc, RealisticLoop(torque_limit=L.tolist(), torque_rate_limit=R),
                         controller="dsc-aw")  # fmt: skip
    alone, told = _aw(sc, torque_limit=L, rate_limit=R), _aw(sc, torque_limit=L, rate_limit=R)
    z0 = sc.initial.resolve(3)["z"]
    for c in (alone, told):
        c.reset(r.q_meas[0], r.qm_meas[0], 0.0, z=z0)
    held, bound = None, 0
    for k in range(len(r.t)):
        u_c = alone.step(r.t[k], r.q_meas[k], r.qm_meas[k])
        np.testing.assert_array_equal(told.step(r.t[k], r.q_meas[k], r.qm_meas[k]), u_c)
        h = r.t[k] - r.t[k - 1] if k else 0.0  # the sample's length
        want = u_c if held is None else np.clip(u_c, held - R * h, held + R * h)
        held = np.clip(want, -L, L)
        np.testing.assert_array_equal(alone.limited, held)
        told.applied(held)
        bound += bool(np.any(held != u_c))
    assert bound > 10  # the limits really were active
    np.testing.assert_array_equal(alone.aux_state(), told.aux_state())
    assert np.abs(alone.aux_state()).max() > 0


def test_a_saturated_run_stays_bounded_and_recovers():
    # the paper's start (observer at z = 0, springs unloaded) asks ~1e6 N m; under 300 N m
    sc = fj.paper_scenario(t_final=3.0)
    ctrl = AntiWindupDSC(sc.nominal, sc.gains, sc.reference, torque_limit=300.0)
    r = simulate_sampled(sc, RealisticLoop(torque_limit=300.0), controller=ctrl)
    assert r.success and np.all(np.abs(r.u) <= 300.0)
    sat = np.any(r.u != r.u_command, axis=1)
    assert sat[:10].all() and not sat[r.t > 0.5].any()  # saturated at the start only
    e = np.abs(r.tracking_error).max(axis=1)
    assert e[r.t >= 2.5].max() < 0.02 * e[:100].max()  # recovered
    assert np.abs(ctrl.aux_state()).max() < 0.2  # ξ decays once the limit lets go


def _random_state(rng, n):
    return {
        "q": rng.uniform(-1, 1, n), "v": rng.uniform(-2, 2, n),
        "qm": rng.uniform(-1, 1, n), "vm": rng.uniform(-2, 2, n),
        "z": rng.uniform(-1, 1, 4 * n), "xf": rng.uniform(-2, 2, 3 * n),
        "xi": rng.uniform(-0.5, 0.5, 4 * n),
    }  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
def test_compensated_surfaces_obey_the_unsaturated_error_dynamics(analytic_robot, seed):
    """dS̄/dt along the closed loop (u = sat(u_c) into plant and observer), by central
    differences, against the derived right-hand sides (docs/antiwindup.md)."""
    rob, g = analytic_robot, fj.Gains.paper()
    n, ref = rob.n, SinusoidReference.paper()
    law, obs, dyn = _law(rob, g), VelocityObserver(rob, g), rob.create_dynamics()
    L = 40.0
    s0, t0 = _random_state(np.random.default_rng(seed), n), 0.7

    def at(s, t):
        est = obs.estimate(s["z"], s["q"], s["qm"])
        tm = law.terms(s["q"], s["qm"], est, s["xf"], ref.sample(t), s["xi"])
        return est, tm

    est, tm = at(s0, t0)
    u = np.clip(tm.u, -L, L)
    assert np.any(u != tm.u)  # saturated: Δu != 0 drives ξ
    x = rob.plant_derivative(dyn, s0["q"], s0["v"], s0["qm"], s0["vm"], u)
    rate = {"q": x[:n], "v": x[n : 2 * n], "qm": x[2 * n : 3 * n], "vm": x[3 * n :],
            "z": obs.derivative(s0["z"], s0["q"], s0["qm"], u), "xf": tm.xf_dot,
            "xi": law.xi_derivative(s0["q"], s0["xi"], u - tm.u)}  # fmt: skip
    eps = 1e-6
    plus = at({k: s0[k] + eps * rate[k] for k in s0}, t0 + eps)[1].s_bar
    minus = at({k: s0[k] - eps * rate[k] for k in s0}, t0 - eps)[1].s_bar
    fd = (plus - minus) / (2 * eps)

    sb = tm.s_bar.reshape(4, n)
    y = (s0["xf"] - tm.x_bar).reshape(3, n)  # filter errors y2, y3, y4
    x2t, x4t = s0["v"] - est.v_hat, s0["vm"] - est.vm_hat
    m_inv_km = np.linalg.solve(dyn.mass_matrix(s0["q"]), np.diag(rob.Km))
    rhs = np.concatenate((
        -g.k1 * sb[0] + sb[1] + y[0] + x2t,
        -g.k2 * sb[1] + m_inv_km @ (sb[2] + y[1]) + g.l1 * x2t,
        -g.k3 * sb[2] + sb[3] + y[2] + x4t,
        -g.k4 * sb[3] + g.l2 * x4t,
    ))  # fmt: skip
    np.testing.assert_allclose(fd, rhs, rtol=1e-6, atol=1e-6 * np.abs(rhs).max())


def test_aux_states_are_zero_without_saturation_and_decay_after(analytic_robot):
    law = _law(analytic_robot, fj.Gains.paper())
    q = np.full(3, 0.3)
    assert np.all(law.xi_derivative(q, np.zeros(12), np.zeros(3)) == 0)
    xi = np.random.default_rng(0).normal(size=12)
    h = 1e-3  # forward Euler with Δu = 0: the linear ξ system (Hurwitz: -c_i on the diagonal)
    for _ in range(10000):
        xi = xi + h * law.xi_derivative(q, xi, np.zeros(3))
    assert np.abs(xi).max() < 1e-6


def test_soft_start_reference_is_smooth_and_blends_into_q_d():
    ref = SinusoidReference.paper()
    q0 = np.array([0.5, -0.2, 0.1])
    s = SoftStartReference(ref, q0, 1.5)
    a = s.sample(0.0)
    np.testing.assert_array_equal(a.q, q0)
    np.testing.assert_array_equal(a.v, 0.0)
    np.testing.assert_array_equal(a.a, 0.0)
    t = np.linspace(1.5, 4.0, 50)
    np.testing.assert_allclose(s.sample(t).q, ref.sample(t).q, rtol=0, atol=1e-15)
    t = np.linspace(0.01, 1.49, 40)  # v, a are the derivatives of q (central differences)
    h = 1e-5
    fd_v = (s.sample(t + h).q - s.sample(t - h).q) / (2 * h)
    fd_a = (s.sample(t + h).v - s.sample(t - h).v) / (2 * h)
    np.testing.assert_allclose(s.sample(t).v, fd_v, atol=1e-7)
    np.testing.assert_allclose(s.sample(t).a, fd_a, atol=1e-6)
    # smooth at both ends: the jerk (FD of a) is continuous across t = 0 and t = settle
    jerk = lambda t: (s.sample(t + h).a - s.sample(t - h).a) / (2 * h)
    np.testing.assert_allclose(jerk(2 * h), 0.0, atol=1e-6)
    ref_jerk = (ref.sample(1.5 + 3 * h).a - ref.sample(1.5 + h).a) / (2 * h)
    np.testing.assert_allclose(jerk(1.5 - 2 * h), ref_jerk, atol=1e-3)


def test_soft_start_asks_no_more_than_tracking_and_far_less_than_the_paper_start():
    # from a rest the arm can hold (springs loaded), the paper's gains and reference
    sc = fj.paper_scenario(t_final=3.0)
    rest = sc.replace(initial=equilibrium_initial_state(sc.robot, 0.5),
                      start=fj.StartOptions(soft_start=2.0))
    soft = simulate_sampled(rest, RealisticLoop(), controller="dsc")
    paper = simulate_sampled(sc.replace(t_final=0.1), controller="dsc")
    peak_start = np.abs(soft.u[soft.t < 1.0]).max()
    peak_track = np.abs(soft.u[soft.t >= 1.0]).max()
    assert peak_start <= peak_track
    assert np.abs(paper.u).max() > 1e4 * peak_start
    np.testing.assert_allclose(soft.q_d[0], soft.q[0], atol=0)  # leaves the measured position


def test_bad_limits_one_clear_message_each(paper_short):
    with pytest.raises(InvalidParameterError, match="'semi-implicit' or 'euler', not 'rk4'"):
        AntiWindupDSC(paper_short.nominal, paper_short.gains, paper_short.reference,
                      discretisation="rk4")  # fmt: skip
    with pytest.raises(InvalidParameterError, match="torque_limit is 0.0; .* > 0 .N m"):
        RealisticLoop(torque_limit=0.0)
    with pytest.raises(InvalidParameterError, match="torque_rate_limit is 0.0; .* > 0 .N m/s"):
        RealisticLoop(torque_rate_limit=0.0)
    with pytest.raises(InvalidParameterError, match="torque_rate_limit is -5.0; .* > 0"):
        RealisticLoop(torque_rate_limit=-5.0)
    with pytest.raises(InvalidParameterError, match="gravity needs at the start pose"):
        simulate_sampled(paper_short, RealisticLoop(torque_limit=5.0), controller="dsc-aw")
    sc = paper_short
    with pytest.raises(InvalidParameterError, match="finite number > 0"):
        AntiWindupDSC(sc.nominal, sc.gains, sc.reference, rate_limit=0.0)
    with pytest.raises(InvalidParameterError, match="aw_ratio"):
        AntiWindupDSC(sc.nominal, sc.gains, sc.reference, aw_ratio=0.0)


class _Recorder(AntiWindupDSC):
    """dsc-aw that keeps its terms, estimate, filters and measurement at every evaluation."""

    def _evaluate(self, t, q, qm):
        u = super()._evaluate(t, q, qm)
        self.log.append((self.terms, self.estimate, self.internal_state()[1], q.copy()))
        return u


def _sampled_fd_error(rate: float) -> tuple[np.ndarray, float]:
    sc = fj.paper_scenario(t_final=0.05, observer="measured")
    sc = sc.replace(initial=equilibrium_initial_state(sc.robot, 0.5, observer="measured"))
    L, n, g, rob = 18.0, 3, sc.gains, sc.nominal  # 18 N m: saturated the whole run
    c = _Recorder(sc.nominal, sc.gains, sc.reference, rate=rate, torque_limit=L)
    c.log = []
    r = simulate_sampled(sc, RealisticLoop(rate=rate, torque_limit=L), controller=c)
    log, dyn = c.log[1:], rob.create_dynamics()  # [0] is reset's evaluation
    sb = np.array([m[0].s_bar for m in log]).reshape(-1, 4, n)
    fd = (sb[2:] - sb[:-2]) * (rate / 2)
    rhs = []
    for k in range(1, len(log) - 1):
        tm, est, xf, q = log[k]
        s, y = tm.s_bar.reshape(4, n), (xf - tm.x_bar).reshape(3, n)
        x2t, x4t = r.v[k] - est.v_hat, r.vm[k] - est.vm_hat
        mk = np.linalg.solve(dyn.mass_matrix(q), np.diag(rob.Km))
        rhs.append([-g.k1 * s[0] + s[1] + y[0] + x2t,
                    -g.k2 * s[1] + mk @ (s[2] + y[1]) + g.l1 * x2t,
                    -g.k3 * s[2] + s[3] + y[2] + x4t, -g.k4 * s[3] + g.l2 * x4t])  # fmt: skip
    rhs = np.array(rhs)
    sat = float(np.mean(np.any(r.u != r.u_command, axis=1)))
    return np.abs(fd - rhs).max(axis=(0, 2)) / np.abs(rhs).max(axis=(0, 2)), sat


def test_compensated_error_dynamics_hold_on_a_sampled_run_to_first_order():
    """On the sampled loop (Euler controller, continuous plant) the derived dS̄/dt match
    central differences of the recorded S̄ up to O(h): the mismatch halves when the rate
    doubles. S̄3 goes through the 1 ms filter x3f, whose Euler step is off by O(h / tau3)."""
    e4, sat4 = _sampled_fd_error(4000.0)
    e8, sat8 = _sampled_fd_error(8000.0)
    assert sat4 == 1.0 and sat8 == 1.0  # Δu != 0 at every sample
    assert np.all(e8 < 0.65 * e4)
    assert np.all(e8[[0, 1, 3]] < 0.03) and e8[2] < 0.3


def test_a_divergence_under_a_binding_rate_limit_says_so():
    """The paper's start asks 7e6 N m at once; under 100 N m and 200 N m/s the actuators cannot
    follow and the arm is lost. The run must fail loudly naming the rate limit, and its
    time_rate_limited must be the time the command was further than R dt from the torque held
    (recomputed from the recorded commanded and applied torques)."""
    sc = fj.paper_scenario(t_final=1.0)
    R, loop = 200.0, RealisticLoop(torque_limit=100.0, torque_rate_limit=200.0)
    with pytest.raises(fj.SimulationDivergedError, match=r"rate limit \(200 N m/s"):
        simulate_sampled(sc, loop, controller="dsc-aw")
    r = simulate_sampled(sc, loop, controller="dsc-aw", throw=False, force=True)
    assert r.status == "diverged" and "--soft-start" in r.message
    ask = np.abs(r.u_command[1:] - r.u[:-1])  # command at sample k + 1 against the held u
    at_rate = ask > R * loop.dt * (1 + 1e-12)
    assert np.all(np.abs(np.diff(r.u, axis=0)) <= R * loop.dt * (1 + 1e-12))
    # the last recorded row's clip is not counted (the run stops before holding it)
    np.testing.assert_allclose(r.stats["time_rate_limited"], loop.dt * at_rate[:-1].sum(axis=0))
    free = simulate_sampled(sc, RealisticLoop(torque_limit=100.0), controller="dsc-aw")
    assert free.success and free.stats["time_rate_limited"] == [0.0, 0.0, 0.0]
