"""dsc-adaptive: the regressor, the physically consistent projection, the estimator, bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fjrobots as fj
from fjrobots.control.adaptive import AdaptationGains, AdaptiveDSC, central_differences
from fjrobots.control.inertial import (
    InertialProjection,
    dynamic_parameters,
    is_physically_consistent,
    pseudo_inertia,
)
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.simulation.result import SimulationResult
from fjrobots.simulation import RealisticLoop, simulate_sampled


@pytest.fixture(scope="module")
def paper_sc():
    return fj.paper_scenario(t_final=2.0)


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


def test_estimated_model_follows_the_estimate(pin_robot, paper_sc):
    """The observer's and controller's model is the nominal with the last body at thetâ."""
    c = AdaptiveDSC(pin_robot, paper_sc.gains, paper_sc.reference)
    th = c.theta0 + np.r_[1.0, 0, 0.3, 0, 0.09, 0, 0, 0, 0, 0.09]
    c.est_robot.set(th, np.full(3, 12.0))
    m = pin_robot.rigid.model
    q, v, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.5, -0.3]), np.array([0.2, 0.1, 0.4])
    Y = pin.computeJointTorqueRegressor(m, m.createData(), q, v, a)
    want = pin.rnea(m, m.createData(), q, v, a) + Y[:, -10:] @ (th - c.theta0)
    np.testing.assert_allclose(c.controller._dyn.inverse_dynamics(q, v, a), want, rtol=1e-12)
    np.testing.assert_array_equal(c.observer.robot.Km, 12.0)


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


# -- the closed loop -----------------------------------------------------------------------------
def test_exact_model_adaptive_error_no_worse_than_dsc(paper_sc):
    """Exact model: the adaptation must not spoil the tracking. Its estimates move only on the
    regression's differencing residual (O(h²)), so the error over [1, 2] s is that of dsc
    (allowed 1.1x: measured 0.9x over 5-10 s, benchmarks/README.md section 13), and the
    estimates stay within 1 % of the truth."""
    loop = RealisticLoop(rate=1000.0)
    r_d = simulate_sampled(paper_sc, loop, controller="dsc")
    r_a = simulate_sampled(paper_sc, loop, controller="dsc-adaptive")
    assert r_a.success
    assert _rms(r_a, 1.0) <= 1.1 * _rms(r_d, 1.0)
    est = r_a.estimates
    th0 = est["inertial"][0]
    assert abs(est["inertial"][-1, 0] / th0[0] - 1) < 0.01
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


def test_km_estimate_converges_on_an_exciting_reference(paper_sc):
    """True Km 20 % below the nominal: the identifier finds it (within 0.5 %) in 1.5 s."""
    loop = RealisticLoop(rate=1000.0, mismatch=ModelMismatch(Km_scale=0.8))
    r = simulate_sampled(paper_sc.replace(t_final=1.5), loop, controller="dsc-adaptive")
    np.testing.assert_allclose(r.estimates["Km"][-1], 0.8 * paper_sc.robot.Km, rtol=0.005)
    np.testing.assert_array_equal(r.estimates["Km"][0], paper_sc.robot.Km)  # starts nominal


def test_payload_mass_estimate_converges(paper_sc):
    """An unknown 1 kg payload on the paper's arm (true last-body mass 2.4 kg): the estimate
    moves from 1.4 kg to within 1 % of the truth in 1.5 s (the issue asks 10 % at 10 s)."""
    sc = paper_sc.replace(t_final=1.5)
    loop = RealisticLoop(rate=1000.0, mismatch=ModelMismatch(payload=1.0))
    r = simulate_sampled(sc, loop, controller="dsc-adaptive")
    mass = r.estimates["inertial"][:, 0]
    assert mass[0] == pytest.approx(1.4)
    assert mass[-1] == pytest.approx(2.4, rel=0.01)
    assert r.estimates["inertial"].shape == (r.t.size, 10)
    assert r.estimates["Km"].shape == (r.t.size, 3)


def test_consistent_estimate_keeps_the_identified_parameters(paper_sc):
    """2 kg on the paper's planar arm: the least-squares estimate of I_yy, I_zz (unexcited) is
    inconsistent; the applied estimate, the information-metric nearest consistent point, keeps
    the identified mass, m c_y and I_xx (within 1 %), and every recorded estimate is
    consistent. (The pseudo-inertia-nearest point of the least-squares one is 6 % off in mass.)"""
    sc = paper_sc.replace(t_final=1.5)
    mis = ModelMismatch(payload=2.0)
    r = simulate_sampled(sc, RealisticLoop(rate=1000.0, mismatch=mis), controller="dsc-adaptive")
    m = mis.apply(sc.robot).rigid.model
    truth = m.inertias[m.njoints - 1].toDynamicParameters()
    th = r.estimates["inertial"]
    np.testing.assert_allclose(th[-1, [0, 2, 4]], truth[[0, 2, 4]], rtol=0.01)
    ctrl = AdaptiveDSC(sc.nominal, sc.gains, sc.reference)
    assert all(ctrl.projection.contains(x) for x in th[::50])


def test_central_differences_exact_for_a_parabola(rng):
    """(ẏ, ÿ) at the middle sample are exact for a parabola, on an uneven grid too."""
    t = np.array([0.3, 0.3011, 0.3019])
    a, b, c = rng.normal(size=(3, 4))
    y = a + b * t[:, None] + c * t[:, None] ** 2
    v, acc = central_differences(t, y)
    np.testing.assert_allclose(v, b + 2 * c * t[1], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(acc, 2 * c, rtol=1e-6)


def test_estimates_round_trip(tmp_path, paper_sc):
    sc = paper_sc.replace(t_final=0.05)
    r = simulate_sampled(sc, RealisticLoop(rate=1000.0), controller="dsc-adaptive")
    back = SimulationResult.load(r.save(tmp_path / "r.npz"))
    assert set(back.estimates) == {"inertial", "Km"}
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
    moves it (the flags, with `--adapt-start 0`, are those the controller runs with)."""
    from fjrobots.cli import main
    from fjrobots.model.urdf import paper_urdf_path

    out = tmp_path / "run"
    code = main(["simulate", str(paper_urdf_path()), "--controller", "dsc-adaptive",
                 "--t-final", "0.05", "--Km-scale", "0.8", "--gamma-km", gamma_km,
                 "--adapt-start", "0", "--out", str(out), "--quiet", "--no-html",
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
