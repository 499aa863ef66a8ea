"""The sampled-data loop, its sensor/limit/mismatch options and the real-time DSC stepper.

Horizons are short (0.05-0.4 s): the first 50 ms hold the paper's torque spike, where
sampling matters most.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fjrobots
from fjrobots import (
    InvalidParameterError,
    RealisticLoop,
    RealTimeDSC,
    ScenarioError,
    simulate_sampled,
)
from fjrobots.control import FullStateDSC
from fjrobots.exceptions import RunWarning
from fjrobots.model import ModelMismatch


@pytest.fixture(scope="module")
def robot():
    return fjrobots.paper_robot()


def scenario(t_final, observer="zero", **kw):
    return fjrobots.paper_scenario(t_final=t_final, observer=observer, **kw)


def max_diff_to(ideal, res):
    """max |q - q_ideal| on the sampled run's grid (ideal interpolated from its 10 µs-1 ms
    output; the interpolation error is below 1e-6 rad there)."""
    qi = np.column_stack([np.interp(res.t, ideal.t, ideal.q[:, j]) for j in range(res.n)])
    return np.abs(res.q - qi).max()


def test_high_rate_reproduces_the_ideal_loop():
    """ZOH + one Euler step per period are first-order in h: the distance to the ideal loop
    must halve when the rate doubles (an independent check that it converges to the ideal
    loop and not elsewhere), and at 20 kHz be below 1 mrad (half a sample of delay of a
    motion that moves by ~1 rad in the first 50 ms gives O(h) = 5e-5 s x ~10 rad/s; the
    bound leaves a factor 2 above that). The ideal run's own error (Radau, rtol 1e-7) is
    orders of magnitude below these distances."""
    sc = scenario(0.2, integrator=fjrobots.IntegratorOptions(rtol=1e-7, atol=1e-9))
    ideal = fjrobots.simulate(sc)
    e10 = max_diff_to(ideal, simulate_sampled(sc, RealisticLoop(rate=10_000)))
    e20 = max_diff_to(ideal, simulate_sampled(sc, RealisticLoop(rate=20_000)))
    assert e20 < 1e-3
    assert 1.6 < e10 / e20 < 2.5


def test_result_layout_and_defaults():
    res = simulate_sampled(scenario(0.05))
    assert isinstance(res, fjrobots.SimulationResult)
    np.testing.assert_allclose(res.t, np.arange(51) * 1e-3, atol=1e-15)
    assert res.q.shape == (51, 3) and res.z.shape == (51, 12) and res.xf.shape == (51, 9)
    np.testing.assert_array_equal(res.u, res.u_command)  # no limit: applied = commanded
    np.testing.assert_array_equal(res.q_meas, res.q)  # no noise, no delay
    assert res.torque_limit is None and np.all(res.time_saturated == 0)
    assert res.metadata["loop"]["rate"] == 1000.0


def test_saturated_run_never_exceeds_limit_and_plant_gets_the_clipped_torque(robot):
    limit = np.array([40.0, 30.0, 20.0])
    sc = scenario(0.1)
    res = simulate_sampled(sc, RealisticLoop(rate=1000, torque_limit=limit))
    assert np.all(np.abs(res.u) <= limit)
    over = np.abs(res.u_command[:-1]) > limit
    assert over.any()  # the paper's spike saturates: the test could fail
    np.testing.assert_allclose(res.time_saturated, 1e-3 * over.sum(axis=0))
    np.testing.assert_allclose(
        fjrobots.simulation.summary_metrics(res)["time_saturated"], res.time_saturated
    )
    # independent check: integrate the plant alone under the recorded piecewise-constant u
    dyn, n = robot.create_dynamics(), 3
    x = np.concatenate((res.q[0], res.v[0], res.qm[0], res.vm[0]))
    for k in range(10):

        def rhs(t, y, u=res.u[k]):
            return robot.plant_derivative(dyn, y[:n], y[n : 2 * n], y[2 * n : 3 * n], y[3 * n :], u)

        sol = solve_ivp(rhs, (res.t[k], res.t[k + 1]), x, rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    np.testing.assert_allclose(x[:n], res.q[10], atol=1e-7)
    np.testing.assert_allclose(x[2 * n : 3 * n], res.qm[10], atol=1e-7)


def test_dsc_that_knows_the_limit_feeds_its_observer_the_clipped_torque(robot):
    """Euler step: z4' has the term u / J and nothing else depends on u, so after one period
    the two observers differ in z4 by exactly h (u_applied - u_command) / J."""
    sc = scenario(1.0)
    q = np.full(3, 0.5)
    a = RealTimeDSC(robot, sc.gains, sc.reference)
    b = RealTimeDSC(robot, sc.gains, sc.reference)
    ua_cmd, ub = (c.reset(q, q) or c.step(0.0, q, q) for c in (a, b))
    assert np.abs(ub).max() > 20.0
    np.testing.assert_array_equal(ua_cmd, ub)  # the command is the law's, unclipped
    ua = np.clip(ub, -20.0, 20.0)
    a.applied(ua)  # the actuator clipped a's torque; b's was applied as commanded
    a.step(1e-3, q, q), b.step(1e-3, q, q)
    dz4 = a.internal_state()[0][9:] - b.internal_state()[0][9:]
    np.testing.assert_allclose(dz4, 1e-3 * (ua - ub) / robot.J, rtol=1e-9)
    np.testing.assert_array_equal(a.internal_state()[0][:9], b.internal_state()[0][:9])


@pytest.mark.parametrize("fast", [True, False])
def test_dsc_that_does_not_observe_the_applied_torque_ignores_the_report(robot, fast):
    sc = scenario(1.0)
    q = np.full(3, 0.5)
    a = RealTimeDSC(robot, sc.gains, sc.reference, observe_applied=False, fast=fast)
    b = RealTimeDSC(robot, sc.gains, sc.reference, fast=fast)
    for c in (a, b):
        c.reset(q, q)
        c.applied(np.clip(c.step(0.0, q, q), -20.0, 20.0))
    for c in (a, b):
        c.step(1e-3, q, q)
    b_cmd = RealTimeDSC(robot, sc.gains, sc.reference, fast=fast)  # no report at all
    b_cmd.reset(q, q), b_cmd.step(0.0, q, q), b_cmd.step(1e-3, q, q)
    np.testing.assert_array_equal(a.internal_state()[0], b_cmd.internal_state()[0])
    assert not np.array_equal(a.internal_state()[0], b.internal_state()[0])


@pytest.mark.parametrize("known", [True, False])
def test_limit_known_is_the_dsc_listening_to_the_applied_torque(known):
    """The loop reports the clipped torque to every controller (``applied``); limit_known
    only decides whether the DSC built by name listens: the same run as a ready
    RealTimeDSC(observe_applied=known)."""
    sc = scenario(0.05)
    loop = RealisticLoop(torque_limit=200.0, limit_known=known)
    by_name = simulate_sampled(sc, loop)
    ready = RealTimeDSC(sc.nominal, sc.gains, sc.reference, observe_applied=known)
    mine = simulate_sampled(sc, loop, controller=ready)
    assert (np.abs(by_name.u_command) > 200.0).any()
    for k in ("u", "u_command", "z", "q"):
        np.testing.assert_array_equal(getattr(by_name, k), getattr(mine, k))
    other = simulate_sampled(sc, loop.replace(limit_known=not known))
    assert not np.array_equal(other.z, by_name.z)


def test_urdf_effort_limit(robot):
    res = simulate_sampled(scenario(0.01), RealisticLoop(torque_limit="urdf"))
    np.testing.assert_array_equal(res.torque_limit, robot.rigid.effort_limits)
    assert np.all(np.abs(res.u) <= res.torque_limit)


def test_quantised_measurements_are_multiples_of_the_step():
    counts = 4096
    step = 2 * math.pi / counts
    res = simulate_sampled(scenario(0.05), RealisticLoop(counts_per_rev=counts))
    for meas, true in ((res.q_meas, res.q), (res.qm_meas, res.qm)):
        k = meas / step
        np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9)
        assert np.abs(meas - true).max() <= step / 2 + 1e-12
        assert np.abs(meas - true).max() > step / 10  # it really quantised


def test_delay_hands_the_controller_old_samples():
    res = simulate_sampled(scenario(0.03), RealisticLoop(delay=3))
    np.testing.assert_array_equal(res.q_meas[3:], res.q[:-3])
    np.testing.assert_array_equal(res.q_meas[:3], np.repeat(res.q[:1], 3, axis=0))


def test_noise_is_seeded_bit_for_bit_and_has_the_asked_spread():
    sc = scenario(0.2, observer="measured")
    loop = RealisticLoop(noise_q=1e-4, noise_qm=2e-4, seed=7)
    a = simulate_sampled(sc, loop)
    b = simulate_sampled(sc, loop)
    c = simulate_sampled(sc, loop.replace(seed=8))
    for name in ("q", "qm", "u", "q_meas", "z", "xf"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.u, c.u)
    assert not np.array_equal(a.q_meas, c.q_meas)
    # sample std over 201 x 3 draws is within ~10% of sigma (5 standard errors)
    assert np.std(a.q_meas - a.q) == pytest.approx(1e-4, rel=0.15)
    assert np.std(a.qm_meas - a.qm) == pytest.approx(2e-4, rel=0.15)


def test_full_state_baseline_equals_output_feedback_with_exact_observer():
    """With the observer started exact, the continuous observer error stays zero, so the two
    laws coincide. Sampled, the held-measurement Euler observer errs by O(h^2) per period,
    O(h) over the run: the runs must agree far better than with a wrong observer start, and
    the gap must shrink like h (rate x4 -> gap / 4)."""
    law_gap, full = [], []
    for rate in (1000, 4000):
        sc = scenario(0.3, observer="exact")
        loop = RealisticLoop(rate=rate)
        a = simulate_sampled(sc, loop, controller="dsc")
        b = simulate_sampled(sc, loop, controller="dsc-full-state")
        law_gap.append(np.abs(a.q - b.q).max())
        full.append(b)
    wrong = simulate_sampled(scenario(0.3, observer="zero"), RealisticLoop(rate=1000))
    assert law_gap[0] < 1e-3
    assert law_gap[0] < 1e-2 * np.abs(wrong.q - full[0].q).max()
    assert 3.0 < law_gap[0] / law_gap[1] < 5.0


def test_full_state_baseline_starts_from_the_true_velocity():
    """A moving start: at t = 0 the exact observer and the true velocities give one torque."""
    sc = fjrobots.paper_scenario(t_final=0.01).replace(
        initial=fjrobots.InitialState(q=0.5, v=[0.3, -0.2, 0.1], vm=[0.1, 0.0, -0.4],
                                      observer="exact")
    )  # fmt: skip
    a = simulate_sampled(sc, controller="dsc")
    b = simulate_sampled(sc, controller="dsc-full-state")
    np.testing.assert_allclose(a.u[0], b.u[0], rtol=1e-12)
    np.testing.assert_allclose(a.xf[0], b.xf[0], rtol=1e-12)


def test_full_state_law_is_the_dsc_law_at_zero_observer_error(robot):
    """At one instant, the same positions, velocities and filters give the same torque."""
    sc = scenario(1.0)
    q, qm = np.array([0.3, -0.2, 0.9]), np.array([0.35, -0.1, 0.8])
    v, vm = np.array([0.5, -1.0, 0.2]), np.array([0.1, 0.4, -0.3])
    dsc = RealTimeDSC(robot, sc.gains, sc.reference)
    fs = FullStateDSC(robot, sc.gains, sc.reference)
    dsc.reset(q, qm, 0.2, z=np.concatenate((q, v, qm, vm)))
    fs.reset(q, qm, 0.2, v=v, vm=vm)
    np.testing.assert_array_equal(dsc.internal_state()[1], fs.internal_state()[1])
    np.testing.assert_allclose(dsc.step(0.2, q, qm), fs.step(0.2, q, qm, v=v, vm=vm), rtol=1e-12)


def test_realtime_step_contract(robot):
    sc = scenario(1.0)
    c = RealTimeDSC(robot, sc.gains, sc.reference, rate=1000)
    with pytest.raises(InvalidParameterError, match="reset"):
        c.step(0.0, np.zeros(3), np.zeros(3))
    c.reset([0.5] * 3, [0.5] * 3)
    u0 = c.step(0.0, np.full(3, 0.5), np.full(3, 0.5))
    np.testing.assert_array_equal(u0, c.step(0.0, np.full(3, 0.5), np.full(3, 0.5)))
    c.step(0.001, np.full(3, 0.5), np.full(3, 0.5))
    with pytest.raises(InvalidParameterError, match="before the previous call"):
        c.step(0.0005, np.full(3, 0.5), np.full(3, 0.5))
    with pytest.raises(InvalidParameterError, match=r"shape \(3,\)"):
        c.step(0.002, np.zeros(2), np.zeros(3))


def test_mismatch_payload_and_scales(robot):
    q0 = np.zeros(3)  # every link horizontal: extra G1 = m g (a1 + a2 + a3)
    dyn = robot.create_dynamics()
    plant = ModelMismatch(payload=0.5).apply(robot)
    g_extra = plant.create_dynamics().gravity(q0) - dyn.gravity(q0)
    np.testing.assert_allclose(g_extra, 0.5 * 9.81 * np.array([1.2, 0.7, 0.3]), rtol=1e-12)
    scaled = ModelMismatch(mass_scale=2.0, Km_scale=[1.0, 1.1, 1.2], J_scale=0.5).apply(robot)
    q = np.array([0.3, -0.4, 1.1])
    np.testing.assert_allclose(scaled.create_dynamics().gravity(q), 2 * dyn.gravity(q))
    np.testing.assert_allclose(scaled.create_dynamics().mass_matrix(q), 2 * dyn.mass_matrix(q))
    np.testing.assert_allclose(scaled.Km, robot.Km * [1.0, 1.1, 1.2])
    np.testing.assert_allclose(scaled.J, robot.J * 0.5)
    assert ModelMismatch().apply(robot) is robot
    # analytic backend: mass scaling works, a payload is refused
    ana = fjrobots.paper_robot(backend="analytic")
    a2 = ModelMismatch(mass_scale=2.0).apply(ana)
    np.testing.assert_allclose(
        a2.create_dynamics().gravity(q), 2 * ana.create_dynamics().gravity(q)
    )
    with pytest.raises(InvalidParameterError, match="Pinocchio backend"):
        ModelMismatch(payload=1.0).apply(ana)


def test_mismatch_reaches_the_plant_not_the_controller():
    sc = scenario(0.05)
    a = simulate_sampled(sc, RealisticLoop())
    b = simulate_sampled(sc, RealisticLoop(mismatch=ModelMismatch(payload=1.0)))
    # first torque: same measurement, same nominal model -> same command
    np.testing.assert_array_equal(a.u[0], b.u[0])
    assert np.abs(a.q[-1] - b.q[-1]).max() > 1e-6
    assert b.metadata["nominal_model_differs"]


# -- bad input: one clear message each ---------------------------------------------------------
def test_rate_that_does_not_divide_the_horizon():
    with pytest.raises(ScenarioError, match=r"not a whole number.*t_final = 1 or 1\.001 s"):
        simulate_sampled(scenario(1.0005), RealisticLoop(rate=1000))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"noise_q": -1e-3}, r"^noise_q is -0.001; it must be a number >= 0 \[rad\]\.$"),
        ({"noise_qm": float("nan")}, r"noise_qm is nan; it must be a number >= 0 \[rad\]"),
        ({"torque_limit": 0.0}, r"^torque_limit is 0.0; it must be a number or one per joint "
         r"> 0 \[N m\], or 'urdf', or left out \(off\)\.$"),
        ({"torque_limit": [10.0, 0.0, 5.0]}, r"torque_limit\[1\] is 0.0; it must be a number"),
        ({"torque_limit": "effort"}, r"torque_limit is 'effort'; .*, or 'urdf', or left out"),
        ({"torque_rate_limit": -1.0}, r"torque_rate_limit is -1.0; .* > 0 \[N m/s\]"),
        ({"rate": 0.0}, r"rate is 0.0; it must be a number > 0 \[Hz\]"),
        ({"delay": -1}, r"delay is -1; it must be a whole number >= 0 \[samples\]"),
        ({"delay": 1.5}, r"^delay is 1.5; it must be a whole number >= 0 \[samples\]\.$"),
        ({"counts_per_rev": 0}, "counts_per_rev is 0; it must be a whole number >= 1"),
        ({"limit_known": 1}, "limit_known is 1; give true or false"),
        ({"controller": "pid"}, "controller 'pid' is unknown; choose one of dsc, dsc-aw"),
        ({"discretisation": "rk2"}, "'rk2' is unknown; choose one of semi-implicit, euler"),
        ({"plant_method": "Euler"}, "plant_method 'Euler' is unknown"),
    ],
)
def test_bad_loop_options(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        RealisticLoop(**kw)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"payload": -1.0}, r"payload is -1.0; it must be a number >= 0 \[kg\]"),
        ({"mass_scale": 0.0}, "mass_scale is 0.0; it must be a number or one per joint > 0"),
        ({"Km_scale": [1.0, "a"]}, r"Km_scale\[1\] is 'a'; it must be a number"),
    ],
)
def test_bad_mismatch_options(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        ModelMismatch(**kw)


def test_unknown_controller_name():
    with pytest.raises(
        InvalidParameterError, match="controller 'pid' is unknown; choose one of dsc"
    ):
        simulate_sampled(scenario(0.01), controller="pid")


def test_wrong_length_torque_limit():
    with pytest.raises(InvalidParameterError, match="torque_limit has shape"):
        simulate_sampled(scenario(0.01), RealisticLoop(torque_limit=[1.0, 2.0]))


def test_bad_mismatch():
    with pytest.raises(InvalidParameterError, match="payload"):
        ModelMismatch(payload=-1.0)
    with pytest.raises(InvalidParameterError, match=r"mass_scale\[1\]"):
        ModelMismatch(mass_scale=[1.0, 0.0, 1.0])
    with pytest.raises(InvalidParameterError, match="payload_frame 'hand'"):
        ModelMismatch(payload=1.0, payload_frame="hand").apply(fjrobots.paper_robot())


def test_divergence_is_reported_not_returned_as_nan():
    """Below 500 Hz the Euler filter pole 1 - h/tau leaves the unit circle (module doc): the
    pre-run check refuses the design, and a forced run diverges and says so."""
    sc = scenario(0.2)
    with pytest.raises(fjrobots.CheckFailedError, match="the gains fail the pre-run check.*"
                       "sampled at 250 Hz.*Run anyway with --force"):  # fmt: skip
        simulate_sampled(sc, RealisticLoop(rate=250))
    with pytest.warns(RunWarning, match="running anyway: forced"):
        with pytest.raises(fjrobots.SimulationDivergedError, match="diverged at t ="):
            simulate_sampled(sc, RealisticLoop(rate=250), force=True)
    with pytest.warns(RunWarning):
        res = simulate_sampled(sc, RealisticLoop(rate=250), throw=False, force=True)
    assert res.status == "diverged" and not res.success and not res.finished
    assert "diverged" in res.message and res.divergence["reason"] == "state bound"
    assert any("running anyway: forced" in w for w in res.warnings)
    assert np.all(np.isfinite(res.q)) and res.t[-1] < 0.2


def test_discretisations_advance_the_frozen_input_laws_as_documented(robot):
    """Over one period with q, qm and u held: rk4 converges at fourth order to an independent
    tight solve_ivp of the same continuous laws; euler is one explicit step; zoh moves each
    filter exactly as a first-order low-pass toward its held input x̄ = xf + tau xf'."""
    sc = scenario(1.0)
    q, qm = np.array([0.5, 0.4, 0.6]), np.array([0.55, 0.35, 0.6])
    h = 1e-3

    def make(disc, substeps=1, fast=False):  # the plain code (the fast path: test_realtime_fast)
        c = RealTimeDSC(robot, sc.gains, sc.reference, discretisation=disc, substeps=substeps,
                        fast=fast)  # fmt: skip
        c.reset(q, qm, 0.0, z=np.concatenate((q - 0.01, np.full(3, 0.2), qm, np.zeros(3))))
        return c

    ref = make("euler")
    w0 = np.concatenate(ref.internal_state())
    u0 = ref.step(0.0, q, qm)
    rate0 = ref._rhs(0.0, w0, q, qm, u0)  # the continuous laws at the start

    sol = solve_ivp(lambda t, w: ref._rhs(t, w, q, qm, u0), (0.0, h), w0, method="DOP853",
                    rtol=1e-13, atol=1e-12)  # fmt: skip
    err = []
    for m in (10, 20):
        c = make("rk4", substeps=m)
        c.step(h, q, qm)
        err.append(np.abs(np.concatenate(c.internal_state()) - sol.y[:, -1]).max())
    assert err[1] < 1e-5 * np.abs(sol.y[:, -1]).max()
    assert 10 < err[0] / err[1] < 24  # fourth order: halving the substep divides by 16

    c = make("euler")
    c.step(h, q, qm)
    np.testing.assert_allclose(np.concatenate(c.internal_state()), w0 + h * rate0, rtol=1e-13)
    c = make("euler", fast=True)
    c.step(h, q, qm)
    np.testing.assert_allclose(np.concatenate(c.internal_state()), w0 + h * rate0, rtol=1e-12)

    c = make("zoh")
    c.step(h, q, qm)
    z1, xf1 = c.internal_state()
    tau = np.repeat([sc.gains.tau2, sc.gains.tau3, sc.gains.tau4], 3)
    xf0, xf_dot0 = w0[12:], rate0[12:]
    x_bar = xf0 + tau * xf_dot0
    np.testing.assert_allclose(xf1, x_bar + (xf0 - x_bar) * np.exp(-h / tau), rtol=1e-12)
    np.testing.assert_allclose(z1, w0[:12] + h * rate0[:12], rtol=1e-13)


def test_sampled_result_loads_back_as_itself(tmp_path):
    """A sampled run's file keeps what only a sampled run has: the commanded torque before the
    limit, the measured positions, the limits and the controller's name."""
    from fjrobots.simulation import SampledResult, SimulationResult

    sc = fjrobots.paper_scenario(t_final=0.02)
    r = simulate_sampled(sc, RealisticLoop(torque_limit=50.0))
    assert np.any(np.abs(r.u_command) > 50.0)  # the paper's start saturates: u != u_command
    back = SimulationResult.load(r.save(tmp_path / "r.npz"))
    assert type(back) is SampledResult and back.controller == r.controller == "dsc"
    for k in ("u", "u_command", "q_meas", "qm_meas", "torque_limit", "time_saturated"):
        np.testing.assert_array_equal(getattr(back, k), getattr(r, k))
    ideal = fjrobots.simulate(fjrobots.paper_scenario(t_final=0.02))
    assert type(SimulationResult.load(ideal.save(tmp_path / "i.npz"))) is SimulationResult
    with pytest.raises(fjrobots.ResultFileError, match="kind 'ideal'"):
        SampledResult.load(tmp_path / "i.npz")


def test_applied_torque_report_is_checked(robot):
    sc = scenario(1.0)
    c = RealTimeDSC(robot, sc.gains, sc.reference)
    with pytest.raises(InvalidParameterError, match="reset"):
        c.applied(np.zeros(3))
    c.reset(np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidParameterError, match=r"shape \(3,\)"):
        c.applied(np.zeros(2))
