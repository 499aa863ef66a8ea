"""dsc-adaptive: the regressor, the physically consistent projection, the estimator, bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fjrobots as fj
from fjrobots.control import kernels
from fjrobots.control.adaptive import AdaptationGains, AdaptiveDSC, Regression
from fjrobots.control.inertial import (
    InertialProjection,
    dynamic_parameters,
    is_physically_consistent,
    pseudo_inertia,
)
from fjrobots.control.realtime import fast_path_program, program_maps
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.simulation import RealisticLoop, simulate_sampled
from fjrobots.simulation.result import SimulationResult


@pytest.fixture(scope="module")
def paper_sc():
    return fj.paper_scenario(t_final=2.0)


#: Quick identification for short runs: the filters start at 0.2 s and the least squares
#: 10 / 40 = 0.25 s later.
QUICK = AdaptationGains(filter_bandwidth=40.0, forgetting=0.5)


def _truth(plant) -> np.ndarray:
    m = plant.rigid.model
    return np.concatenate([m.inertias[j].toDynamicParameters() for j in range(1, m.njoints)])


def _rms(res, t0):
    m = res.t >= t0
    return float(np.sqrt(np.mean(res.tracking_error[m] ** 2)))


# -- the regressor -------------------------------------------------------------------------------
def test_regressor_reproduces_rnea_on_random_states(pin_robot, rng):
    """tau = Y(q, v, a) theta, theta the stacked toDynamicParameters, equals RNEA; and the last
    body's 10 columns carry exactly a change of its parameters (what the controller adapts)."""
    model = pin_robot.rigid.model
    data = model.createData()
    theta = np.concatenate(
        [model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)]
    )
    pert = pin.Model(model)
    dtheta = np.array([0.7, 0.05, -0.1, 0.02, 0.03, 0.001, 0.02, -0.002, 0.001, 0.04])
    last = model.njoints - 1
    pert.inertias[last] = pin.Inertia.FromDynamicParameters(theta[-10:] + dtheta)
    for _ in range(20):
        q, v, a = rng.normal(size=(3, model.nv))
        Y = pin.computeJointTorqueRegressor(model, data, q, v, a)
        tau = pin.rnea(model, model.createData(), q, v, a)
        np.testing.assert_allclose(Y @ theta, tau, rtol=1e-12, atol=1e-12)
        tau_p = pin.rnea(pert, pert.createData(), q, v, a)
        np.testing.assert_allclose(tau + Y[:, -10:] @ dtheta, tau_p, rtol=1e-12, atol=1e-12)


def test_the_law_runs_on_the_estimates(pin_robot, paper_sc):
    """The fast path's rigid-body terms are those of the estimated links (RNEA of a model
    holding thetâ, plus the friction beyond the nominal), and its compiled maps at K̂m are the
    law's own maps built for a robot with that Km (independent: fast_path_program)."""
    c = AdaptiveDSC(pin_robot, paper_sc.gains, paper_sc.reference)
    m = pin_robot.rigid.model
    phi = np.concatenate((_truth(pin_robot), [0.1, 0.2, 0.3]))
    phi[20:30] += pin.Inertia(0.7, np.array([0.0, 0.2, 0.0]), np.zeros((3, 3))).toDynamicParameters()
    km = np.array([12.0, 17.0, 25.0])
    c._apply(phi, km)
    truth = pin.Model(m)
    truth.inertias[3] = pin.Inertia.FromDynamicParameters(phi[20:30])
    q, v, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.5, -0.3]), np.array([0.2, 0.1, 0.4])
    _, rnea, _ = c.rigid_body_calls()
    want = pin.rnea(truth, truth.createData(), q, v, a) + phi[30:] * v
    np.testing.assert_allclose(rnea(q, v, a), want, rtol=1e-12)
    other = pin_robot.replace(Km=km)
    for got, ref in zip(c._fp.maps, program_maps(fast_path_program(c.gains, other))):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert c.parameter_estimates()["Km"].tolist() == km.tolist()


def test_filtered_regressions_hold_with_the_true_parameters(paper_sc):
    """On a recorded run with a 1 kg payload and a torque that steps at every sample, the
    filtered link and motor regressions hold with the true plant's parameters (to 1e-4 of
    their size), and not with the nominal's."""
    mis = ModelMismatch(payload=1.0, Km_scale=0.8)
    sc = paper_sc.replace(t_final=1.2)
    r = simulate_sampled(sc, RealisticLoop(rate=1000.0, mismatch=mis), controller="dsc",
                         throw=False)  # fmt: skip
    plant = mis.apply(sc.robot)
    reg = Regression(plant, 20.0)
    phi = np.concatenate((_truth(plant), np.broadcast_to(plant.F, (3,))))
    nominal = np.concatenate((_truth(sc.robot), np.broadcast_to(plant.F, (3,))))
    link, motor, scale, off = [], [], [], []
    for k in range(300, len(r.t) - 1):
        sl = slice(k - 1, k + 2)
        reg.motors(r.t[sl], r.q[sl], r.qm[sl], r.u[k - 1], r.u[k], kernels)
        if k % 2 == 0:  # the link filters take every other sample, as the controller's do
            reg.links(r.t[sl], r.q[sl], kernels)
            if k > 900:
                W, a, b = reg.rows(kernels)
                link.append(W @ phi - b)
                motor.append(a * plant.Km - b)
                off.append(W @ nominal - b)
                scale.append(b)
    size = np.sqrt(np.mean(np.square(scale)))
    assert np.sqrt(np.mean(np.square(link))) < 1e-4 * size
    assert np.sqrt(np.mean(np.square(motor))) < 1e-4 * size
    assert np.sqrt(np.mean(np.square(off))) > 1e-2 * size


# -- pseudo-inertia and the projection -----------------------------------------------------------
def test_pseudo_inertia_round_trip_and_known_bodies(rng):
    for _ in range(10):
        th = rng.normal(size=10)
        np.testing.assert_allclose(dynamic_parameters(pseudo_inertia(th)), th, rtol=1e-13)
    # a point mass of 2 kg at c: J = m [c; 1][c; 1]^T (rank one, consistent)
    c = np.array([0.1, -0.2, 0.3])
    point = pin.Inertia(2.0, c, np.zeros((3, 3))).toDynamicParameters()
    np.testing.assert_allclose(pseudo_inertia(point), 2.0 * np.outer(np.r_[c, 1], np.r_[c, 1]),
                               atol=1e-14)  # fmt: skip
    assert is_physically_consistent(point, tol=1e-12)
    box = pin.Inertia.FromBox(1.5, 0.3, 0.2, 0.1).toDynamicParameters()
    assert is_physically_consistent(box)
    # violating the triangle inequality (I_xx > I_yy + I_zz about the COM), negative mass
    bad = pin.Inertia(1.0, np.zeros(3), np.diag([1.0, 0.3, 0.3])).toDynamicParameters()
    assert not is_physically_consistent(bad)
    assert not is_physically_consistent(np.r_[-1.0, box[1:]])


@pytest.fixture(scope="module")
def projection(pin_robot):
    m = pin_robot.rigid.model
    th0 = m.inertias[m.njoints - 1].toDynamicParameters()
    return InertialProjection(th0, mass_max=5.0, reach=0.5)


def _consistent_at_com(theta, tol):
    """Independent check through Pinocchio's own Inertia: mass > 0, inertia about the COM
    positive definite, each principal moment <= the sum of the other two."""
    inertia = pin.Inertia.FromDynamicParameters(theta)
    lam = np.linalg.eigvalsh(inertia.inertia)
    return (inertia.mass > 0 and lam.min() > 0
            and all(lam[i] <= lam.sum() - lam[i] + tol for i in range(3)))  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=10, max_size=10))
def test_projection_keeps_every_estimate_physically_consistent(projection, raw):
    th = np.asarray(raw)
    p = projection.project(th)
    assert projection.contains(p)
    assert _consistent_at_com(p, 1e-12)
    np.testing.assert_allclose(projection.project(p), p, rtol=1e-9, atol=1e-10)  # idempotent


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=20, max_size=20))
def test_projection_is_nonexpansive_in_its_metric(projection, raw):
    """A projection onto a convex set never increases distances (the Lyapunov property)."""
    a, b = np.asarray(raw[:10]), np.asarray(raw[10:])
    Q = projection.metric
    d = lambda x, y: float(np.sqrt(max((x - y) @ Q @ (x - y), 0.0)))
    assert d(projection.project(a), projection.project(b)) <= d(a, b) * (1 + 1e-9) + 1e-12


def test_projection_contains_nominal_plus_payload(projection, pin_robot):
    m = pin_robot.rigid.model
    th0 = m.inertias[m.njoints - 1].toDynamicParameters()
    with_payload = th0 + pin.Inertia(4.0, np.array([0.0, 0.3, 0.0]), np.zeros((3, 3))
                                     ).toDynamicParameters()  # fmt: skip
    assert projection.contains(with_payload)
    np.testing.assert_array_equal(projection.project(with_payload), with_payload)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=10, max_size=10))
def test_compiled_projection_is_the_projection(projection, raw):
    """The identifier's compiled projection (its own 4 x 4 eigen-solver) is
    InertialProjection.project."""
    th = np.asarray(raw)
    got = th.copy()
    kernels.id_project(got, projection.scale[None, :], np.array([projection.eps]),
                       np.array([projection.trace_max]), np.zeros(0), np.zeros(0))  # fmt: skip
    np.testing.assert_allclose(got, projection.project(th), rtol=1e-9, atol=1e-10)


# -- the closed loop -----------------------------------------------------------------------------
def _run(sc, adaptation=QUICK, **loop):
    return simulate_sampled(sc, RealisticLoop(rate=1000.0, **loop), controller="dsc-adaptive",
                            adaptation=adaptation, throw=False)  # fmt: skip


def test_exact_model_adaptive_error_no_worse_than_dsc(paper_sc):
    """Exact model: the adaptation must not spoil the tracking (error over [1, 2] s within
    1.1x dsc's), and the estimates stay within 1 % of the truth."""
    r_d = simulate_sampled(paper_sc, RealisticLoop(rate=1000.0), controller="dsc")
    r_a = _run(paper_sc)
    assert r_a.success
    assert _rms(r_a, 1.0) <= 1.1 * _rms(r_d, 1.0)
    est = r_a.estimates
    assert abs(est["inertial"][-1, 0] / est["inertial"][0, 0] - 1) < 0.01
    np.testing.assert_allclose(est["Km"][-1], paper_sc.robot.Km, rtol=0.01)


@pytest.mark.parametrize("discretisation", ["semi-implicit", "euler"])
def test_without_adaptation_it_is_the_dsc_of_the_same_discretisation(discretisation):
    """Both adaptation gains zero: the estimates stay nominal and dsc-adaptive is the paper's
    dsc, sample by sample, also on an arm with link friction (F = 2 N m s/rad), where the
    semi-implicit step and forward Euler differ."""
    sc = fj.paper_scenario(t_final=0.3, F=2.0)
    loop = RealisticLoop(rate=1000.0, discretisation=discretisation)
    off = AdaptationGains(gamma_payload=0.0, gamma_km=0.0)
    r_a = simulate_sampled(sc, loop, controller="dsc-adaptive", adaptation=off)
    r_d = simulate_sampled(sc, loop, controller="dsc")
    assert r_a.success and r_d.success
    np.testing.assert_allclose(r_a.u, r_d.u, rtol=1e-7, atol=1e-7 * np.abs(r_d.u).max())
    other = "euler" if discretisation == "semi-implicit" else "semi-implicit"
    r_o = simulate_sampled(sc, RealisticLoop(rate=1000.0, discretisation=other),
                           controller="dsc")  # fmt: skip
    assert np.abs(r_o.u - r_d.u).max() > 1e-4 * np.abs(r_d.u).max()  # the two steps differ


def test_unknown_discretisation_refused(paper_sc):
    with pytest.raises(InvalidParameterError, match="'semi-implicit' or 'euler', not 'rk4'"):
        AdaptiveDSC(paper_sc.robot, paper_sc.gains, paper_sc.reference, discretisation="rk4")


def test_km_and_friction_converge(paper_sc):
    """True Km 20 % below the nominal and 1 N m s/rad of link friction the model lacks: the
    motor rows find Km (within 0.5 %) and the link rows the friction (within 2 %) in 2.5 s."""
    mis = ModelMismatch(Km_scale=0.8, link_friction=1.0)
    r = _run(paper_sc.replace(t_final=2.5), mismatch=mis)
    np.testing.assert_allclose(r.estimates["Km"][-1], 0.8 * paper_sc.robot.Km, rtol=0.005)
    np.testing.assert_array_equal(r.estimates["Km"][0], paper_sc.robot.Km)  # starts nominal
    np.testing.assert_allclose(r.estimates["F"][-1], 1.0, rtol=0.02)


def _identifiable(model) -> np.ndarray:
    """The inertial parameters the dynamics determine one by one (their direction lies in
    the row space of the regressor at random states), as indices."""
    rng, data = np.random.default_rng(0), model.createData()
    Y = np.vstack([pin.computeJointTorqueRegressor(model, data, *rng.normal(size=(3, model.nv)))
                   for _ in range(40)])  # fmt: skip
    _, s, vt = np.linalg.svd(Y)
    V = vt[s > 1e-9 * s[0]].T
    return np.flatnonzero(np.linalg.norm(np.eye(len(V)) - V @ V.T, axis=0) < 1e-6)


def test_every_link_identified(paper_sc):
    """1 kg payload and every link's mass and inertia x 1.1 on the paper's planar arm: the
    link torque the estimate predicts along the data matches the truth's to 0.1 %, every
    parameter the dynamics determine alone (the last body's m c_y, m c_z, I_xx here: the
    masses lump on a planar arm) is within 1 %, and every recorded estimate is physically
    consistent."""
    sc = paper_sc.replace(t_final=1.5)
    mis = ModelMismatch(payload=1.0, mass_scale=1.1)
    loop = RealisticLoop(rate=1000.0, mismatch=mis)
    ctrl = AdaptiveDSC(sc.nominal, sc.gains, sc.reference, adaptation=QUICK)
    r = simulate_sampled(sc, loop, controller=ctrl)
    plant = mis.apply(sc.robot)
    truth = np.concatenate((_truth(plant), np.zeros(3)))
    est = np.concatenate((r.estimates["links"][-1], r.estimates["F"][-1]))
    R = ctrl.identifier.R
    R = np.triu(R) + np.triu(R, 1).T
    assert (est - truth) @ R @ (est - truth) < 1e-6 * (truth @ R @ truth)
    ok = _identifiable(plant.rigid.model)
    assert {22, 24} <= set(ok)
    np.testing.assert_allclose(est[ok], truth[ok], rtol=0.01, atol=1e-3)
    assert all(is_physically_consistent(x[10 * j : 10 * j + 10])
               for x in r.estimates["links"][::50] for j in range(3))  # fmt: skip


def test_identification_under_encoder_noise(paper_sc):
    """1e-5 rad of encoder noise on q and qm: the paper's gains turn it into torques that
    step by 1e5 N m at every sample, yet the filtered regressions keep Km within 0.1 % and the
    last body's identifiable m c_y and I_xx within 2 %; without the filter (a pole far above
    the motion, 1000/s) the noise biases them by tens of per cent."""
    sc = paper_sc.replace(t_final=1.5)
    mis = ModelMismatch(payload=1.0)
    truth = _truth(mis.apply(sc.robot))[[22, 24]]
    noise = {"noise_q": 1e-5, "noise_qm": 1e-5, "mismatch": mis}
    r = _run(sc, **noise)
    assert r.success
    np.testing.assert_allclose(r.estimates["links"][-1, [22, 24]], truth, rtol=0.02)
    np.testing.assert_allclose(r.estimates["Km"][-1], sc.robot.Km, rtol=0.001)
    wide = _run(sc, AdaptationGains(filter_bandwidth=1000.0, forgetting=0.5), **noise)
    off = np.abs(wide.estimates["links"][-1, [22, 24]] / truth - 1).max()
    assert off > 0.1


LIMIT = 26.0  # [N m]: the paper's arm with 1 kg needs up to about 30


def test_identification_under_a_torque_limit(paper_sc):
    """A torque limit the controller is told of (limit_known): the identifier takes the
    applied (clipped) torque, and identifies the payload and Km while the drives saturate;
    told nothing, it takes its own command."""
    sc = fj.paper_scenario(t_final=1.5, observer="exact")
    mis = ModelMismatch(payload=1.0, Km_scale=0.9)
    r = _run(sc, mismatch=mis, torque_limit=LIMIT, limit_known=True)
    late = r.t > 0.5
    assert (r.u_command[late] != r.u[late]).mean() > 0.05  # it saturates while identifying
    truth = _truth(mis.apply(sc.robot))[[22, 24]]
    np.testing.assert_allclose(r.estimates["links"][-1, [22, 24]], truth, rtol=0.01)
    np.testing.assert_allclose(r.estimates["Km"][-1], 0.9 * sc.robot.Km, rtol=0.005)
    for listens in (True, False):
        c = AdaptiveDSC(sc.nominal, sc.gains, sc.reference, observe_applied=listens)
        q0 = np.asarray(sc.reference.sample(0.0).q)
        c.reset(q0, q0)
        u = c.step(0.001, q0, q0)
        c.applied(np.clip(u, -1.0, 1.0))
        held = c._fp.u_applied.copy()  # what the identifier takes at the next sample
        np.testing.assert_array_equal(held, np.clip(u, -1.0, 1.0) if listens else u)


def test_told_its_limit_it_is_dsc_aw_without_adaptation():
    """Told a torque limit (limit_known) with both adaptation gains zero, dsc-adaptive is
    dsc-aw sample by sample through a saturating start: the same compensated law (ξ), the
    same limited torque; told nothing, it carries no ξ."""
    sc = fj.paper_scenario(t_final=0.3)
    loop = RealisticLoop(rate=1000.0, torque_limit=LIMIT, limit_known=True)
    off = AdaptationGains(gamma_payload=0.0, gamma_km=0.0)
    r_a = simulate_sampled(sc, loop, controller="dsc-adaptive", adaptation=off)
    r_w = simulate_sampled(sc, loop, controller="dsc-aw")
    assert (np.abs(r_w.u_command) > LIMIT).mean() > 0.05  # the start saturates
    np.testing.assert_allclose(r_a.u_command, r_w.u_command, rtol=1e-7,
                               atol=1e-7 * np.abs(r_w.u_command).max())  # fmt: skip
    plain = AdaptiveDSC(sc.nominal, sc.gains, sc.reference, observe_applied=False)
    assert not plain.compensated


def test_told_the_urdf_limit_it_keeps_the_paper_arm():
    """The paper's arm with 1 kg + every link x1.1 and its URDF effort limits, the observer
    started at the measurement: without the anti-windup terms the law winds up and the arm is
    lost at 0.69 s (as dsc's); told the limit, dsc-adaptive keeps it, every applied torque
    within the limit, and its error falls after the start."""
    import dataclasses

    sc = fj.paper_scenario(t_final=1.0)
    sc = sc.replace(initial=dataclasses.replace(sc.initial, observer="measured"))
    limit = sc.robot.rigid.effort_limits
    loop = RealisticLoop(rate=1000.0, torque_limit="urdf", limit_known=True,
                         mismatch=ModelMismatch(payload=1.0, mass_scale=1.1))  # fmt: skip
    r = simulate_sampled(sc, loop, controller="dsc-adaptive", throw=False)
    assert r.success, r.message
    assert (np.abs(r.u) <= limit * (1 + 1e-12)).all()
    assert (np.abs(r.u_command) > limit).any()  # it saturated
    assert np.abs(r.tracking_error[r.t > 0.9]).max() < 0.3 * np.abs(r.tracking_error).max()


def test_a_payload_picked_up_late_is_learned(paper_sc):
    """A 1 kg payload picked up at 1.5 s (the run continued on the heavier plant with the same
    controller): the reset rule drops the old data and the estimate finds the new last body
    (its identifiable m c_y and I_xx within 2 %) by 3.5 s."""
    from fjrobots.simulation.scenario import InitialState

    sc = paper_sc.replace(t_final=1.5)
    ctrl = AdaptiveDSC(sc.nominal, sc.gains, sc.reference, adaptation=QUICK)
    first = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller=ctrl)

    class Later:  # the same controller, its time running on from 1.5 s
        name, n, uses_true_velocity = ctrl.name, ctrl.n, False
        reset = staticmethod(lambda *a, **k: None)
        step = staticmethod(lambda t, q, qm: ctrl.step(t + 1.5, q, qm))
        __getattr__ = staticmethod(lambda name: getattr(ctrl, name))

    ref = sc.reference
    init = InitialState(q=first.q[-1], v=first.v[-1], qm=first.qm[-1], vm=first.vm[-1])
    second = sc.replace(t_final=2.0, initial=init, reference=fj.SinusoidReference(
        offset=ref.offset, amplitude=ref.amplitude, omega=ref.omega,
        phase=ref.phase + 1.5 * ref.omega))  # fmt: skip
    loop = RealisticLoop(rate=1000.0, mismatch=ModelMismatch(payload=1.0))
    r = simulate_sampled(second, loop, controller=Later(), throw=False)
    assert r.t[-1] == pytest.approx(2.0)
    assert ctrl.identifier.resets == 1
    truth = _truth(ModelMismatch(payload=1.0).apply(sc.robot))[[22, 24]]
    np.testing.assert_allclose(r.estimates["links"][0, [22, 24]], _truth(sc.robot)[[22, 24]],
                               rtol=0.01)  # fmt: skip
    np.testing.assert_allclose(r.estimates["links"][-1, [22, 24]], truth, rtol=0.02)


def test_one_joint(tmp_path):
    """One controlled joint: dsc-adaptive runs, alone and in a sweep."""
    import sys
    from pathlib import Path

    from fjrobots.cli import main
    from fjrobots.studies.sweep import SweepSpec, parse_parameter, run_sweep

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from _chains import chain_urdf

    urdf = tmp_path / "one.urdf"
    urdf.write_text(chain_urdf(1))
    out = tmp_path / "run"
    assert main(["simulate", str(urdf), "--controller", "dsc-adaptive", "--t-final", "0.3",
                 "--out", str(out), "--quiet", "--no-html", "--no-figures"]) == 0  # fmt: skip
    r = SimulationResult.load(out / "result.npz")
    assert r.estimates["Km"].shape == (r.t.size, 1) and np.isfinite(r.u).all()
    sc = fj.default_scenario(fj.load_robot(str(urdf)), t_final=0.2).replace(
        loop=RealisticLoop(rate=1000.0, controller="dsc-adaptive"))  # fmt: skip
    spec = SweepSpec(scenario=sc, t_final=0.2, settle=0.1,
                     axes=(parse_parameter("loop.Km_scale=0.9,1.1"),))  # fmt: skip
    counts = run_sweep(spec, tmp_path / "s.csv", workers=0, progress=False)
    assert counts["ran"] == 2 and counts["diverged"] == 0


def test_estimates_round_trip(tmp_path, paper_sc):
    sc = paper_sc.replace(t_final=0.05)
    r = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc-adaptive")
    back = SimulationResult.load(r.save(tmp_path / "r.npz"))
    assert set(back.estimates) == {"inertial", "links", "F", "Km"}
    for k, a in r.estimates.items():
        np.testing.assert_array_equal(back.estimates[k], a)
    r_d = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc")
    assert r_d.estimates is None
    assert SimulationResult.load(r_d.save(tmp_path / "d.npz")).estimates is None


def test_estimates_figure(tmp_path, paper_sc):
    from fjrobots.viz.plotting import estimates_figure

    sc = paper_sc.replace(t_final=0.05)
    r = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc-adaptive")
    p = estimates_figure(r, tmp_path / "est.png")
    assert p.stat().st_size > 1000
    r_d = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc")
    with pytest.raises(InvalidParameterError, match="dsc-adaptive"):
        estimates_figure(r_d, tmp_path / "none.png")


# -- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"gamma_payload": -1.0}, "gamma_payload is -1.0; an adaptation gain must be"),
        ({"gamma_km": -0.5}, "gamma_km is -0.5; an adaptation gain must be"),
        ({"km_min": 20.0, "km_max": 10.0}, "inverted"),
        ({"km_min": 10.0, "km_max": 10.0}, "empty"),
        ({"filter_bandwidth": 0.0}, "filter_bandwidth"),
        ({"estimate_bandwidth": -1.0}, "estimate_bandwidth"),
    ],
)
def test_bad_adaptation_options(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        AdaptationGains(**kw)


def test_bad_per_joint_interval_and_nominal_outside(pin_robot, paper_sc):
    with pytest.raises(InvalidParameterError, match="inverted"):
        AdaptiveDSC(pin_robot, paper_sc.gains, paper_sc.reference,
                    adaptation=AdaptationGains(km_min=[5, 30, 5], km_max=[30, 20, 30]))  # fmt: skip
    with pytest.raises(InvalidParameterError, match="outside the Km interval"):
        AdaptiveDSC(pin_robot, paper_sc.gains, paper_sc.reference,
                    adaptation=AdaptationGains(km_min=20.0, km_max=30.0))  # fmt: skip


def test_analytic_backend_refused(analytic_robot, paper_sc):
    with pytest.raises(InvalidParameterError, match="needs a Pinocchio model"):
        AdaptiveDSC(analytic_robot, paper_sc.gains, paper_sc.reference)


def test_cli_bad_input_one_line(capsys):
    """The CLI turns the library's message into one line and exit 2."""
    from fjrobots.cli import main

    code = main(["compare-controllers", "paper-analytic", "--controllers", "dsc-adaptive",
                 "--t-final", "0.01", "--quiet", "--out",
                 "/tmp/fjrobots-adaptive-cli"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("fjrobots: error:") and "Pinocchio" in err[0]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--controllers", "dsc", "--gamma-payload", "1"], "apply to dsc-adaptive"),
        (["--controllers", "dsc-adaptive", "--gamma-km", "-1"], "gamma_km is -1.0"),
        (["--controllers", "dsc-adaptive", "--km-min", "30", "--km-max", "20"], "inverted"),
    ],
)
def test_cli_bad_adaptation_flags_one_line(capsys, argv, match):
    from fjrobots.cli import main

    code = main(["compare-controllers", "paper", "--t-final", "0.01", "--quiet",
                 "--out", "/tmp/fjrobots-adaptive-cli", *argv])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("fjrobots: error:") and match in err[0]


def test_cli_simulate_dsc_adaptive_writes_the_estimates(tmp_path):
    """`simulate --controller dsc-adaptive`: the result holds the estimates and the run's
    figures include them; `plot` draws them again from the saved result."""
    from fjrobots.cli import main
    from fjrobots.model.urdf import paper_urdf_path
    from fjrobots.viz.plotting import ESTIMATES_FIGURE, FIGURES

    out = tmp_path / "run"
    code = main(["simulate", str(paper_urdf_path()), "--controller", "dsc-adaptive",
                 "--t-final", "0.02",
                 "--out", str(out), "--quiet", "--no-html"])  # fmt: skip
    assert code == 0
    r = SimulationResult.load(out / "result.npz")
    assert r.controller == "dsc-adaptive" and r.estimates["Km"].shape == (21, 3)
    assert (out / ESTIMATES_FIGURE).stat().st_size > 1000
    (out / ESTIMATES_FIGURE).unlink()
    assert main(["plot", str(out / "result.npz"), "--out", str(tmp_path / "again")]) == 0
    again = {p.name for p in (tmp_path / "again").glob("*.png")}
    assert again == {*FIGURES, ESTIMATES_FIGURE}  # the paper's figures and the estimates


@pytest.mark.parametrize("gamma_km", ["0", "1e4"])
def test_cli_adaptation_flags_reach_the_controller(tmp_path, gamma_km):
    """`--gamma-km 0` keeps Km at the nominal under a 20 % stiffness error; the default gain
    moves it (the flags, with `--adapt-start 0 --adapt-filter 500`, are those the controller
    runs with)."""
    from fjrobots.cli import main
    from fjrobots.model.urdf import paper_urdf_path

    out = tmp_path / "run"
    code = main(["simulate", str(paper_urdf_path()), "--controller", "dsc-adaptive",
                 "--t-final", "0.1", "--Km-scale", "0.8", "--gamma-km", gamma_km,
                 "--adapt-start", "0", "--adapt-filter", "500", "--out", str(out), "--quiet",
                 "--no-html",
                 "--no-figures"])  # fmt: skip
    assert code == 0
    km = SimulationResult.load(out / "result.npz").estimates["Km"]
    moved = np.abs(km[-1] / km[0] - 1).max()
    assert (moved == 0.0) if gamma_km == "0" else (moved > 1e-3)


def test_the_adaptation_flags_say_the_defaults_they_have():
    """Each --adapt/--gamma flag's help ends with the AdaptationGains default it stands for
    (the parser is built without importing the controller, so the text is written out)."""
    import dataclasses
    import re

    from fjrobots.cli.options import ADAPTATION_FLAGS
    from fjrobots.control.adaptive import AdaptationGains

    defaults = {f.name: f.default for f in dataclasses.fields(AdaptationGains)}
    for _, field, _, text in ADAPTATION_FLAGS:
        said = re.search(r"\(([^()]*)\)$", text).group(1)
        if field in ("km_min", "km_max"):
            assert "nominal" in said and defaults[field] is None
        else:
            assert float(said) == defaults[field], (field, said, defaults[field])
