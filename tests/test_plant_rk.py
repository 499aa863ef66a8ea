"""The lean plant stepper of the sampled loop (fjrobots.simulation.plant_rk) against what it
replaces: its right-hand side against ``FlexibleJointRobot.plant_derivative``, its steps
against scipy's ``RK45``, a sampled run against the same run with scipy's RK45."""

from __future__ import annotations

import numpy as np
import pytest
import urdf_snippets as U
from scipy import integrate

import fjrobots as fj
from fjrobots.simulation import plant_rk_kernels, sampled
from fjrobots.simulation.plant_rk import LeanRK45, lean_rk45_supports, plant_uses_aba


def friction_prismatic(tmp_path) -> fj.FlexibleJointRobot:
    """A revolute and a prismatic joint, link friction F > 0 on both."""
    text = U.robot('<link name="base"/>', U.link("l1"), U.link("l2"),
                   U.joint("j1", "base", "l1", z=0.0, axis="0 0 1"),
                   U.joint("slide", "l1", "l2", jtype="prismatic", axis="1 0 0"))  # fmt: skip
    rigid = fj.model.load_rigid_model(U.write(tmp_path, text))
    return fj.FlexibleJointRobot(rigid, J=[0.05, 0.2], B=[0.3, 1.1], Km=[200.0, 900.0],
                                 F=[0.7, 2.5])  # fmt: skip


@pytest.fixture(scope="module")
def paper():
    return fj.paper_robot()


def robots(tmp_path):
    """(name, robot, uses_aba) on both backends, with and without friction."""
    return [
        ("paper", fj.paper_robot(), True),
        ("paper, friction", fj.paper_robot(F=[0.4, 0.9, 1.7]), True),
        ("friction + prismatic", friction_prismatic(tmp_path), True),
        ("analytic", fj.paper_robot(backend="analytic", F=[0.4, 0.9, 1.7]), False),
    ]


def random_state(rng, n):
    return rng.normal(size=4 * n) * np.repeat([0.8, 3.0, 0.9, 4.0], n)


def test_lean_right_hand_side_is_the_plant_derivative(tmp_path):
    rng = np.random.default_rng(3)
    for name, robot, aba in robots(tmp_path):
        n, dyn = robot.n, robot.create_dynamics()
        lean = LeanRK45(robot, 1e-8, 1e-10)
        assert lean.uses_aba == aba == plant_uses_aba(robot), name
        for _ in range(5):
            x, u = random_state(rng, n), rng.normal(size=n) * 50.0
            lean.u[:] = u
            want = robot.plant_derivative(dyn, x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:], u)
            got = lean.derivative(x)
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12 * np.abs(want).max(),
                                       err_msg=name)  # fmt: skip


def test_tableau_and_constants_are_scipys():
    K, R = plant_rk_kernels, integrate.RK45
    for name in ("A", "B", "C", "E"):
        np.testing.assert_array_equal(getattr(K, name), getattr(R, name), err_msg=name)
    from scipy.integrate._ivp import rk  # the step-control constants live there

    assert (K.SAFETY, K.MIN_FACTOR, K.MAX_FACTOR) == (rk.SAFETY, rk.MIN_FACTOR, rk.MAX_FACTOR)
    assert LeanRK45.TOO_SMALL_STEP == R.TOO_SMALL_STEP


def scipy_period(robot, dyn, x, t, t1, u, first_step, rtol=1e-8, atol=1e-10):
    """scipy's RK45 over one period as the sampled loop ran it: (y, nfev, step_size, steps)."""
    n = robot.n

    def rhs(_t, y):
        return robot.plant_derivative(dyn, y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:], u)

    kw = {} if first_step is None else {"first_step": first_step}
    s = integrate.RK45(rhs, t, x, t1, rtol=rtol, atol=atol, **kw)
    steps = 0
    while s.status == "running":
        s.step()
        steps += 1
    assert s.status == "finished"
    return s.y, s.nfev, s.step_size, steps


@pytest.mark.parametrize("backend", ["pinocchio", "analytic"])
def test_periods_take_scipys_steps(backend):
    """Periods of the paper's start under torques of 1e6 N m, then 30 N m: the first with
    scipy's own initial step, one forced to try the whole period at once (rejected down to
    a step that would then grow: scipy does not grow a step right after a rejection); the
    same evaluations, steps, end states."""
    robot = fj.paper_robot(backend=backend, F=0.3)
    sc = fj.paper_scenario(t_final=0.01, backend=backend)
    n, dyn = robot.n, robot.create_dynamics()
    init = sc.initial.resolve(n)
    x = np.concatenate((init["q"], init["v"], init["qm"], init["vm"]))
    lean = LeanRK45(robot, 1e-8, 1e-10)
    rng = np.random.default_rng(0)
    h, dt, rejected = None, 1e-3, 0
    for k in range(12):
        u = rng.normal(size=n) * (1e6 if k < 3 else 30.0)
        t, t1 = k * dt, (k + 1) * dt
        first = None if h is None else (t1 - t if k == 4 else min(h, t1 - t))
        y, nfev, h, steps = scipy_period(robot, dyn, x, t, t1, u, first)
        lean.u[:] = u
        assert lean.advance(t, t1, x, first)
        assert lean.nfev == nfev and lean.t == t1
        np.testing.assert_allclose(lean.y, y, rtol=1e-12, atol=1e-12 * np.abs(y).max())
        # the step sizes follow the error estimate, a sum of nearly cancelling terms: its
        # round-off moves them by more than it moves the states
        assert lean.step_size == pytest.approx(h, rel=1e-6)
        rejected += (nfev - 1 - (first is None)) // 6 - steps
        x = y
    assert rejected > 0  # the rejection branch was exercised


def test_a_long_advance_takes_scipys_steps(paper):
    """0.1 s in one advance from a loaded spring under 1 kN m, trying it all at once first:
    hundreds of steps, rejections, and steps that scipy keeps from growing right after one;
    the same evaluations and end state."""
    n, dyn = paper.n, paper.create_dynamics()
    x = np.concatenate((np.full(n, 0.5), np.zeros(n), np.full(n, 1.0), np.zeros(n)))
    u = np.full(n, 1e3)
    y, nfev, h, _ = scipy_period(paper, dyn, x, 0.0, 0.1, u, 0.1)
    lean = LeanRK45(paper, 1e-8, 1e-10)
    lean.u[:] = u
    assert lean.advance(0.0, 0.1, x, 0.1)
    assert lean.nfev == nfev
    np.testing.assert_allclose(lean.y, y, rtol=1e-13, atol=1e-13 * np.abs(y).max())
    assert lean.step_size == pytest.approx(h, rel=1e-6)  # round-off moves it by 1e-8


def test_failure_where_scipy_fails(paper):
    """A finite state whose derivative overflows (NaN errors): the step shrinks below the
    float spacing, as in scipy, at the same t with scipy's message; a non-finite start is
    refused as scipy refuses it."""
    n, dyn = paper.n, paper.create_dynamics()
    x = np.zeros(4 * n)
    x[n] = 1e200
    u = np.zeros(n)

    def rhs(_t, y):
        return paper.plant_derivative(dyn, y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:], u)

    s = integrate.RK45(rhs, 0.0, x, 1e-3, rtol=1e-8, atol=1e-10, first_step=1e-4)
    while s.status == "running":
        msg = s.step()
    assert s.status == "failed"
    lean = LeanRK45(paper, 1e-8, 1e-10)
    assert not lean.advance(0.0, 1e-3, x, 1e-4)
    assert lean.message == msg and lean.t == s.t and lean.nfev == s.nfev
    x[n] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        lean.advance(0.0, 1e-3, x, 1e-4)


def test_tolerances_the_lean_stepper_takes():
    assert lean_rk45_supports(1e-8, 1e-10)
    assert not lean_rk45_supports(1e-17, 1e-10)  # scipy raises it, with a warning
    assert not lean_rk45_supports(1e-8, [1e-10] * 12)


def sampled_pair(monkeypatch, sc, **kw):
    """The same sampled run with the lean stepper and with scipy's RK45 (the stepper's
    fallback for tolerances the lean one does not take)."""
    lean = fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0), **kw)
    with monkeypatch.context() as mp:
        mp.setattr(sampled, "lean_rk45_supports", lambda rtol, atol: False)
        ref = fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0), **kw)
    return lean, ref


@pytest.mark.parametrize("backend", ["pinocchio", "analytic"])
def test_sampled_run_equals_the_scipy_path(monkeypatch, backend):
    t_final = 0.3 if backend == "pinocchio" else 0.05
    sc = fj.paper_scenario(t_final=t_final, backend=backend)
    lean, ref = sampled_pair(monkeypatch, sc)
    assert lean.stats["nfev"] == ref.stats["nfev"]
    assert lean.stats["method"] == ref.stats["method"] == "sampled 1000 Hz + RK45"
    np.testing.assert_allclose(lean.q, ref.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lean.u, ref.u, rtol=0, atol=1e-10 * np.abs(ref.u).max())


def test_first_compilation_of_the_plant_kernel_is_announced(monkeypatch, caplog):
    """Like the ideal loop's kernels: where numba's cache holds none (the first sampled run
    after installing), one log line says the kernel is being compiled and how long it took;
    with it cached, nothing is said."""
    import importlib
    import logging

    sim = importlib.import_module("fjrobots.simulation.simulate")  # the module, not the function

    sc = fj.paper_scenario(t_final=0.002)
    with caplog.at_level(logging.INFO, logger="fjrobots"):
        fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0))
    assert not [r for r in caplog.records if "plant kernel" in r.getMessage()]
    monkeypatch.setattr(sim, "_has_cache", lambda d: False)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="fjrobots"):
        fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0))
    said = [r.getMessage() for r in caplog.records if "plant kernel" in r.getMessage()]
    assert said == ["compiling the sampled loop's plant kernel (once after installing) ..."]
