"""Closed-loop runs: the paper's acceptance numbers, theory checks on simulated trajectories,
backend agreement, integrator convergence, divergence handling and the result file."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import fjrobots as fj
from fjrobots.simulation.metrics import max_abs_over, rms_over

#: Accuracy on q that the default integrator is stated to reach (README), [rad].
STATED_Q_ACCURACY = 1e-8


@pytest.fixture(scope="module")
def short_run():
    return fj.simulate(fj.paper_scenario(t_final=1.0))


def test_paper_preset_meets_the_issue_numbers(paper_run):
    r = paper_run
    assert r.success and r.t[-1] == pytest.approx(10.0)
    e = r.tracking_error
    rms = rms_over(r.t, e, 2.0, 10.0)
    assert np.all(rms < 1e-4), rms
    assert np.all(max_abs_over(r.t, e, 2.0, 10.0) < 5e-4)
    assert np.all(max_abs_over(r.t, e, 1.5) < 1e-2)
    assert np.all(max_abs_over(r.t, r.observation_error_v, 1.0) < 1e-2)
    # bounded: every recorded signal stays finite and modest after the first 50 ms
    late = r.t > 0.05
    for name in ("q", "v", "qm", "vm", "v_hat", "vm_hat", "u", "z", "xf"):
        a = getattr(r, name)
        assert np.all(np.isfinite(a)), name
        assert np.abs(a[late]).max() < 1e4, name
    # the observer starts wrong (z = 0) so that Figs 1-3 show it converging
    assert np.abs(r.observation_error_v[0]).min() > 1.0


def test_metrics_of_the_preset_are_consistent(paper_run):
    m = fj.compute_metrics(paper_run)
    e = paper_run.tracking_error
    assert m["max_abs_tracking_error"]["0-1s"] == pytest.approx(
        list(np.abs(e[paper_run.t <= 1]).max(0))
    )
    assert m["peak_abs_torque"][0] == pytest.approx(np.abs(paper_run.u[:, 0]).max())
    assert 0 < m["peak_torque_time"][0] < 0.01  # the spike is in the first milliseconds


def test_simulated_observer_error_follows_33_to_36(short_run):
    """Integrate the error system (33)-(36) on its own, driven by the recorded true q, v, using
    the analytic model; it must reproduce the observer error of the closed-loop run."""
    r = short_run
    g = fj.Gains.paper()
    robot = fj.paper_robot(backend="analytic")
    dyn = robot.create_dynamics()
    qs, vs = CubicSpline(r.t, r.q), CubicSpline(r.t, r.v)

    def err(t, x):
        e1, e2, e3, e4 = x[:3], x[3:6], x[6:9], x[9:]
        q, v = qs(t), vs(t)
        v_hat = v - e2
        M = dyn.mass_matrix(q)
        rhs = (-dyn.coriolis_matrix(q, v) @ v + dyn.coriolis_matrix(q, v_hat) @ v_hat
               - robot.F * e2 - g.l1 * M @ e2 - g.D2 * e1)  # fmt: skip
        return np.concatenate((
            e2 - g.D1 * e1, np.linalg.solve(M, rhs),
            e4 - g.D3 * e3, -(robot.B / robot.J) * e4 - g.l2 * e4 - g.D4 * e3,
        ))  # fmt: skip

    x1t = r.q - r.z[:, :3]
    x3t = r.qm - r.z[:, 6:9]
    x0 = np.concatenate((x1t[0], r.observation_error_v[0], x3t[0], r.observation_error_vm[0]))
    sol = solve_ivp(err, (0, r.t[-1]), x0, t_eval=r.t, rtol=1e-9, atol=1e-11, method="DOP853")
    assert sol.success
    np.testing.assert_allclose(sol.y[3:6].T, r.observation_error_v, atol=2e-4 * 12.5)
    np.testing.assert_allclose(sol.y[9:].T, r.observation_error_vm, atol=1e-6)
    np.testing.assert_allclose(sol.y[:3].T, x1t, atol=1e-6)


def test_exact_initial_estimate_keeps_the_observer_error_at_zero():
    r = fj.simulate(fj.paper_scenario(t_final=1.0, observer="exact"))
    assert np.abs(r.observation_error_v).max() < 1e-9
    assert np.abs(r.observation_error_vm).max() < 1e-9
    assert np.abs(r.q - r.z[:, :3]).max() < 1e-12


def test_time_axis_has_no_near_duplicate_samples(short_run):
    """The fine and coarse output grids join without a pair of samples ~1e-18 s apart."""
    t = short_run.t
    assert t[0] == 0.0 and t[-1] == 1.0
    assert np.diff(t).min() > 1e-9
    for T in (0.03, 0.05, 0.0501, 2.0005, 10.0):
        tt = fj.paper_scenario(t_final=T).output_times()
        assert tt[0] == 0.0 and tt[-1] == T and np.diff(tt).min() > 1e-9, T


def test_finite_differences_of_q_match_the_recorded_velocity(short_run):
    """np.gradient(q, t) is the recorded link velocity to the grid's second-order error
    (with a duplicated sample it reached 64 rad/s against a 3.7 rad/s peak)."""
    r = short_run
    dq = np.gradient(r.q, r.t, axis=0)
    assert np.abs(dq - r.v).max() <= 1e-3 * np.abs(r.v).max()


def test_backends_give_the_same_closed_loop():
    """0.2 s: the analytic backend's run (pure Python) costs ~10 s per simulated second; the
    torque is compared after the observer's transient (0.1 s: 1.4e-3 N m apart)."""
    p = fj.simulate(fj.paper_scenario(t_final=0.2))
    a = fj.simulate(fj.paper_scenario(t_final=0.2, backend="analytic"))
    np.testing.assert_array_equal(a.t, p.t)
    assert np.abs(a.q - p.q).max() < 1e-6
    assert np.abs(a.u[a.t > 0.1] - p.u[a.t > 0.1]).max() < 0.01


def test_halving_the_tolerance_changes_q_by_less_than_the_stated_accuracy(short_run):
    d = fj.IntegratorOptions()
    half = fj.simulate(
        fj.paper_scenario(t_final=1.0, integrator=fj.IntegratorOptions(
            method=d.method, rtol=d.rtol / 2, atol=d.atol / 2))  # fmt: skip
    )
    assert np.abs(half.q - short_run.q).max() < STATED_Q_ACCURACY


def test_an_explicit_method_agrees_with_the_default(short_run):
    """A different family of integrator (explicit DOP853) lands on the same trajectory."""
    other = fj.simulate(
        fj.paper_scenario(
            t_final=0.3, integrator=fj.IntegratorOptions(method="DOP853", rtol=1e-8, atol=1e-10)
        )
    )
    k = other.t.size
    assert np.abs(other.q - short_run.q[:k]).max() < 1e-7


def test_divergence_stops_with_when_and_what():
    s = fj.paper_scenario(t_final=1.0, integrator=fj.IntegratorOptions(divergence_bound=2000.0))
    with pytest.raises(fj.SimulationDivergedError) as info:
        fj.simulate(s)
    e = info.value
    assert 0.0 < e.t < 1.0 and abs(e.value) > 2000.0
    assert f"t = {e.t:.6g} s" in str(e) and e.variable in str(e)
    r = fj.simulate(s, throw=False)
    assert not r.success and "diverged" in r.message
    assert r.t[-1] <= e.t and np.all(np.isfinite(r.u))


def test_a_genuinely_unstable_loop_is_reported_not_returned_as_nan():
    """A surface gain far too high for 1 ms filters (k1 = 2000) destabilises the loop: the run
    must stop and say so, not return NaN."""
    s = fj.paper_scenario(t_final=2.0).replace(gains=fj.Gains.paper().replace(k1=2000.0))
    with pytest.raises(fj.InvalidParameterError, match="pre-run check"):
        fj.simulate(s)  # the linearised check sees it before the run
    with pytest.raises(fj.SimulationDivergedError, match="diverged at t = "):
        fj.simulate(s, force=True)
    r = fj.simulate(s, throw=False, force=True)
    assert not r.success and r.t[-1] < 2.0
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.u))


def test_result_round_trip(tmp_path, short_run):
    p = short_run.save(tmp_path / "sub" / "result.npz")
    back = fj.SimulationResult.load(p)
    for k in ("t", "q", "v", "qm", "vm", "v_hat", "vm_hat", "q_d", "v_d", "u", "z", "xf"):
        np.testing.assert_array_equal(getattr(back, k), getattr(short_run, k))
    assert back.metadata == short_run.metadata and back.stats == short_run.stats
    assert [f.name for f in tmp_path.joinpath("sub").iterdir()] == ["result.npz"]
    # a plain numpy user can read it too
    with np.load(p) as data:
        assert data["q"].shape == short_run.q.shape


def test_corrupt_or_foreign_result_files_are_refused(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(fj.ResultFileError, match="not a readable result"):
        fj.SimulationResult.load(bad)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(fj.ResultFileError, match="lacks the arrays"):
        fj.SimulationResult.load(foreign)
    with pytest.raises(fj.ResultFileError, match="No result file"):
        fj.SimulationResult.load(tmp_path / "missing.npz")


def test_rms_and_max_metrics_against_closed_forms():
    t = np.linspace(0, 4, 40001)
    x = np.stack([np.sin(2 * np.pi * t), 3 * np.ones_like(t)], axis=1)
    np.testing.assert_allclose(rms_over(t, x, 2.0, 4.0), [1 / np.sqrt(2), 3.0], rtol=1e-6)
    np.testing.assert_allclose(max_abs_over(t, x, 0.0, 1.0), [1.0, 3.0], rtol=1e-6)
    assert rms_over(t, x, 5.0) is None


def test_lapack_direct_radau_is_scipys_radau(monkeypatch):
    """The LAPACK-direct LU in the scipy path's Radau (the plain loop) changes nothing but
    the cost: same steps, same numbers as scipy.integrate.Radau, to the last bit."""
    import importlib

    from scipy import integrate

    sim = importlib.import_module("fjrobots.simulation.ideal")
    s = fj.paper_scenario(t_final=0.05)
    lean = fj.simulate(s, fast=False)
    monkeypatch.setitem(sim._SOLVERS, "Radau", integrate.Radau)
    plain = fj.simulate(s, fast=False)
    assert lean.stats["integrator"] == plain.stats["integrator"] == "scipy.integrate.Radau"
    assert lean.stats["nsteps"] == plain.stats["nsteps"]
    np.testing.assert_array_equal(lean.q, plain.q)
    np.testing.assert_array_equal(lean.u, plain.u)


def test_fused_radau_run_matches_scipys_radau_on_the_same_loop():
    """fjrobots' own Radau (the fused default) against scipy.integrate.Radau stepping the same
    fused right-hand side with the same exact Jacobian: the same method and step control, so
    about the same steps and the same solution to far below the tolerance."""
    opts = fj.IntegratorOptions(method="Radau", rtol=1e-6, atol=1e-8)
    s = fj.paper_scenario(t_final=1.0, integrator=opts)
    own = fj.simulate(s)
    assert own.stats["integrator"] == "fjrobots.radau (3 stages)"
    import importlib

    sim = importlib.import_module("fjrobots.simulation.ideal")
    loop = sim.build_closed_loop(s)
    fused = sim.FusedClosedLoop(loop)
    y0 = loop.initial_state(**s.initial.resolve(3))
    ys, stats, failure = sim._integrate_scipy(
        fused, fused.jac, y0, s.output_times(), s.integrator, lambda t: None, loop
    )
    assert failure is None and stats["integrator"] == "scipy.integrate.Radau"
    assert abs(own.stats["nsteps"] - stats["nsteps"]) <= 0.05 * stats["nsteps"]
    L = loop.layout
    assert np.abs(own.q - ys[:, L["q"]]).max() < 1e-8  # rtol 1e-6: 100x below
    late = own.t >= 0.5
    u_scipy = fused.torques(own.t, ys)
    assert np.abs(own.u[late] - u_scipy[late]).max() < 0.05  # two rtol-1e-6 runs: ~0.015
