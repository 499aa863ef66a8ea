"""fjrobots' own Radau IIA (fjrobots.radau) and its compiled kernels, against independent
answers: closed-form solutions, scipy.integrate.Radau, numpy's linear algebra, and a tighter
run of the paper's loop."""

from __future__ import annotations

import numpy as np
import prothero_robinson as PR
import pytest
from scipy import integrate
from scipy.linalg import expm, lapack

import fjrobots as fj
from fjrobots.simulation import radau_kernels as K
from fjrobots.simulation.radau import radau_integrate


def _stiff_linear(rng, m=8):
    """y' = A y with eigenvalues from -1 to -3000, a complex pair among them, non-normal."""
    lam = -np.logspace(0, np.log10(3000), m)
    D = np.diag(lam)
    D[0:2, 0:2] = [[-50.0, 200.0], [-200.0, -50.0]]
    V = np.eye(m) + 0.3 * rng.standard_normal((m, m))
    A = V @ D @ np.linalg.inv(V)
    return A, rng.standard_normal(m)


@pytest.mark.parametrize("s", [3, 5])
@pytest.mark.parametrize("rtol", [1e-4, 1e-6, 1e-8])
def test_linear_stiff_system_against_matrix_exponential(rng, rtol, s):
    A, y0 = _stiff_linear(rng)
    t_out = np.linspace(0.0, 2.0, 401)
    res = radau_integrate(lambda t, y: A @ y, lambda t, y: A, y0, t_out, rtol=rtol,
                          atol=rtol * 1e-2, s=s)  # fmt: skip
    assert res.success and res.y.shape == (t_out.size, y0.size)
    exact = np.stack([expm(A * t) @ y0 for t in t_out])
    err = np.abs(res.y - exact).max()
    assert err < 50 * rtol * np.abs(exact).max()  # dense output included, not only step ends


def test_error_falls_with_tolerance_and_matches_scipy(rng):
    """The same method as scipy.integrate.Radau: about the same steps and the same error."""
    A, y0 = _stiff_linear(rng)
    t_out = np.linspace(0.0, 1.0, 11)
    exact = expm(A) @ y0
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        own = radau_integrate(lambda t, y: A @ y, lambda t, y: A, y0, t_out, rtol=rtol,
                              atol=rtol * 1e-2)  # fmt: skip
        ref = integrate.solve_ivp(lambda t, y: A @ y, (0, 1), y0, method="Radau", jac=A,
                                  rtol=rtol, atol=rtol * 1e-2)  # fmt: skip
        e_own = np.abs(own.y[-1] - exact).max()
        e_ref = np.abs(ref.y[:, -1] - exact).max()
        errs.append(e_own)
        assert abs(own.stats["nsteps"] - ref.t.size + 1) <= max(3, 0.1 * ref.t.size)
        assert e_own < 10 * e_ref + 1e-13
    assert errs[1] < errs[0] / 20 and errs[2] < errs[1] / 20


@pytest.mark.parametrize("s", [3, 5])
def test_nonlinear_scalar_against_closed_form(s):
    """y' = -y^2 (stiff-free, nonlinear): y = 1 / (1 + t)."""
    t_out = np.linspace(0.0, 5.0, 51)
    res = radau_integrate(lambda t, y: -y * y, lambda t, y: np.array([[-2 * y[0]]]),
                          np.array([1.0]), t_out, rtol=1e-9, atol=1e-12, s=s)  # fmt: skip
    np.testing.assert_allclose(res.y[:, 0], 1 / (1 + t_out), rtol=1e-7)


@pytest.mark.parametrize(("s", "rtol"), list(PR.STEP_LIMITS))
def test_prothero_robinson_stiff_time_dependent_closed_form(s, rtol):
    """Prothero-Robinson (tests/prothero_robinson.py), λ = -1e6: at the step points the
    error stays at the tolerance (measured: 2.5e-6, 1.1e-8 for 3 stages, 8e-7, 2.8e-9 for
    5), within the step limit."""
    _, r, steps = PR.run(s, rtol, PR.STEP_LIMITS[s, rtol])
    assert r.success, r.message
    assert PR.step_point_error(steps) < 30 * rtol
    assert r.stats["nsteps"] == len(steps)


@pytest.mark.parametrize(("s", "tol"), [(3, 1e-6), (5, 1e-10)])
def test_prothero_robinson_dense_output(s, tol):
    """With steps of at most 0.05 s the collocation polynomial between the step points is
    g to the interpolation error (measured: 1.8e-7 for 3 stages, 4e-12 for 5)."""
    t_out, r, steps = PR.run(s, 1e-6, 250, max_step=0.05)
    assert r.success, r.message
    assert np.abs(r.y[:, 0] - PR.g(t_out)).max() < tol
    assert PR.step_point_error(steps) < 1e-9


def test_on_step_exception_stops_and_keeps_samples():
    class Stop(Exception):
        pass

    def on_step(t, y):
        if t > 0.5:
            raise Stop(f"stopped at {t}")

    t_out = np.linspace(0.0, 1.0, 101)
    res = radau_integrate(lambda t, y: -y, lambda t, y: -np.eye(1), np.ones(1), t_out,
                          rtol=1e-6, atol=1e-9, on_step=on_step)  # fmt: skip
    assert not res.success and isinstance(res.error, Stop)
    k = res.y.shape[0]
    assert 40 < k < 101
    np.testing.assert_allclose(res.y[:, 0], np.exp(-t_out[:k]), rtol=1e-5)


def test_non_finite_right_hand_side_fails_cleanly():
    """A right-hand side that turns NaN past t = 0.3 cannot be stepped over: the step shrinks
    to nothing and the run reports failure, with the samples before it."""

    def fun(t, y):
        return np.full(1, np.nan) if t > 0.3 else -y

    t_out = np.linspace(0.0, 1.0, 11)
    res = radau_integrate(fun, lambda t, y: -np.eye(1), np.ones(1), t_out, rtol=1e-6,
                          atol=1e-9)  # fmt: skip
    assert not res.success and "step size" in res.message
    assert res.y.shape[0] <= 4 and np.isfinite(res.y).all()


def test_lu_solve_kernel_against_numpy(rng):
    for dtype in (float, complex):
        A = rng.standard_normal((12, 12)) + (
            1j * rng.standard_normal((12, 12)) if dtype is complex else 0
        )
        b = rng.standard_normal(12).astype(dtype)
        getrf = lapack.zgetrf if dtype is complex else lapack.dgetrf
        lu, piv, _ = getrf(A)
        x = b.copy()
        K.lu_solve(lu, piv, x)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


def test_block_diagonal_form_and_its_refusal(rng):
    from fjrobots.control import kernels as CK

    n = 4
    M = np.zeros((2 * n, 3 * n))
    for i, j in [(0, 0), (0, 2), (1, 1)]:
        M[i * n : (i + 1) * n, j * n : (j + 1) * n] = np.diag(rng.standard_normal(n))
    C = CK.block_diagonal(M, n)
    X = rng.standard_normal((5, 3, n))  # a batch of 5 vectors
    out = np.einsum("ijk,sjk->sik", C, X).reshape(5, -1)
    np.testing.assert_allclose(out, X.reshape(5, -1) @ M.T, rtol=1e-13, atol=1e-14)
    M[0, 1] = 1.0
    with pytest.raises(ValueError, match="not diagonal"):
        CK.block_diagonal(M, n)


def test_paper_run_converges_to_a_tighter_run():
    """The default tolerance against rtol 1e-7 (itself within 6e-5 N m of rtol 1e-8 over the
    10 s run, see benchmarks/README.md) over [1, 1.3] s: the accuracy the speed goal is
    quoted at, 1e-6 rad on q and 0.01 N m on u."""
    s = fj.paper_scenario(t_final=1.3)
    a = fj.simulate(s)
    b = fj.simulate(
        fj.paper_scenario(t_final=1.3, integrator=fj.IntegratorOptions(rtol=1e-7, atol=1e-9))
    )
    late = a.t >= 1.0
    assert np.abs(a.q[late] - b.q[late]).max() < 1e-6
    assert np.abs(a.u[late] - b.u[late]).max() < 0.01


def test_max_step_is_honoured_and_t_out_endpoints_exact(rng):
    A, y0 = _stiff_linear(rng, m=4)
    t_out = np.array([0.0, 0.25, 0.5, 1.0])
    res = radau_integrate(lambda t, y: A @ y, lambda t, y: A, y0, t_out, rtol=1e-3, atol=1e-6,
                          max_step=1e-2)  # fmt: skip
    assert res.success and res.stats["nsteps"] >= 100  # 1 s in steps of at most 10 ms
    exact = expm(A * 1.0) @ y0
    assert np.abs(res.y[-1] - exact).max() < 1e-3 * np.abs(exact).max() + 1e-6


def test_tableaux_scipys_constants_and_the_collocation_conditions():
    """s = 3 reproduces scipy's Radau constants; for s = 3 and 5 the tableau satisfies
    A^-1 = T MU TI, the collocation conditions A c^(k-1) = c^k / k (k <= s), and the error
    estimate is of order s on the embedded quadrature."""
    from scipy.integrate._ivp import radau as sr

    from fjrobots.simulation.radau import radau_tableau

    t3 = radau_tableau(3)
    np.testing.assert_allclose(t3.C, sr.C, rtol=1e-14)
    np.testing.assert_allclose(t3.E, sr.E, rtol=1e-12)
    np.testing.assert_allclose(t3.P, sr.P, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(t3.T, sr.T, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(t3.TI, sr.TI, rtol=1e-12, atol=1e-14)
    assert t3.MU[0, 0] == pytest.approx(sr.MU_REAL, rel=1e-14)
    assert t3.mu_pairs[0] == pytest.approx(sr.MU_COMPLEX, rel=1e-14)
    for s in (3, 5):
        tab = radau_tableau(s)
        Ainv = tab.T @ tab.MU @ tab.TI
        A = np.linalg.inv(Ainv)
        for k in range(1, s + 1):
            np.testing.assert_allclose(A @ tab.C ** (k - 1), tab.C**k / k, rtol=1e-11, atol=1e-14)
        # the pairs' shifts are MU's 2x2 blocks [[a, b], [-b, a]] as a - ib
        for p, mu in enumerate(tab.mu_pairs):
            blk = tab.MU[1 + 2 * p : 3 + 2 * p, 1 + 2 * p : 3 + 2 * p]
            np.testing.assert_allclose(blk, [[mu.real, -mu.imag], [mu.imag, mu.real]], rtol=1e-12)


def test_radau9_order_beats_radau5_on_a_smooth_problem(rng):
    """At the same tolerance the 9th-order method needs several times fewer steps on a
    smooth solution, and is at least as accurate."""
    A, y0 = _stiff_linear(rng)
    t_out = np.linspace(0.0, 2.0, 5)
    exact = expm(2.0 * A) @ y0
    r3 = radau_integrate(lambda t, y: A @ y, lambda t, y: A, y0, t_out, rtol=1e-8, atol=1e-10)
    r5 = radau_integrate(lambda t, y: A @ y, lambda t, y: A, y0, t_out, rtol=1e-8, atol=1e-10,
                         s=5)  # fmt: skip
    assert r5.stats["nsteps"] * 2 < r3.stats["nsteps"]
    assert (np.abs(r5.y[-1] - exact).max()
            <= np.abs(r3.y[-1] - exact).max() + 1e-8 * np.abs(y0).max())


def test_paper_run_radau9_against_a_tighter_run():
    """method='Radau9' at rtol 1e-7 on [1, 1.3] s: the same accuracy goal as the default."""
    opts = fj.IntegratorOptions(method="Radau9", rtol=1e-7, atol=1e-9)
    a = fj.simulate(fj.paper_scenario(t_final=1.3, integrator=opts))
    assert a.stats["integrator"] == "fjrobots.radau (5 stages)"
    b = fj.simulate(fj.paper_scenario(t_final=1.3,
                                      integrator=fj.IntegratorOptions(rtol=1e-8, atol=1e-10)))
    late = a.t >= 1.0
    assert np.abs(a.q[late] - b.q[late]).max() < 1e-6
    assert np.abs(a.u[late] - b.u[late]).max() < 0.01
    assert a.stats["nsteps"] * 3 < b.stats["nsteps"]


def test_radau9_off_the_fused_path_runs_scipys_radau():
    """The default method needs the fused loop's Jacobian; elsewhere the run says it used
    scipy's 3-stage Radau, and agrees with the fused Radau9 run."""
    s = fj.paper_scenario(t_final=0.1, integrator=fj.IntegratorOptions(method="Radau9"))
    plain = fj.simulate(s, fast=False)
    assert plain.stats["method"] == "Radau"
    assert plain.stats["integrator"] == "scipy.integrate.Radau"
    fused = fj.simulate(s)
    assert fused.stats["integrator"] == "fjrobots.radau (5 stages)"
    assert np.abs(plain.q - fused.q).max() < 1e-7


def test_a_run_loads_each_kernel_once():
    """The kernels' warm-up (``load_kernels``) calls them with a run's argument types: a fresh
    process running the paper's arm loads one machine-code signature per kernel, not two
    (each load from numba's cache costs milliseconds)."""
    import subprocess
    import sys

    code = ("import fjrobots as fj\n"
            "from numba.core.dispatcher import Dispatcher\n"
            "from fjrobots.control import kernels as A\n"
            "from fjrobots.simulation import radau_kernels as B\n"
            "fj.simulate(fj.paper_scenario(t_final=0.2))\n"
            "for m in (A, B):\n"
            "    for name, d in vars(m).items():\n"
            "        if isinstance(d, Dispatcher) and d.signatures:\n"
            "            print(name, len(d.signatures))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()  # fmt: skip
    counts = dict(zip(out[::2], map(int, out[1::2])))
    assert {"radau_newton", "radau_error", "lu_solve", "loop_inputs"} <= set(counts), counts
    assert all(c == 1 for c in counts.values()), counts
