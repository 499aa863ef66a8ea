"""The fused fast path against the plain closed loop: same right-hand side, same torque, an
exact Jacobian (against finite differences), the same simulated trajectory."""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.simulation.fused import FusedClosedLoop

GAINS = fj.Gains(l1=25.0, l2=20.0, D1=5.0, D2=1.5, D3=4.0, D4=0.7, k1=130.0, k2=15.0,
                 k3=5.0, k4=120.0, tau2=1e-3, tau3=2e-3, tau4=3e-3)  # fmt: skip


def loops():
    paper = fj.paper_robot(F=[0.3, 0.2, 0.1])
    mismatched = paper.replace(Km=[14.0, 15.5, 16.0], J=0.45, B=0.03, F=0.0)
    chain = fj.load_robot(fj.model.write_serial_chain_urdf(_tmp_chain(), 7),
                          J=0.2, B=0.05, Km=400.0)
    yield "paper", fj.Scenario(robot=paper, gains=GAINS, reference=fj.SinusoidReference.paper(),
                               initial=fj.InitialState(q=0.5))  # fmt: skip
    yield "mismatch", fj.Scenario(robot=mismatched, model=paper, gains=GAINS,
                                  reference=fj.SinusoidReference.paper(),
                                  initial=fj.InitialState(q=0.5))  # fmt: skip
    yield "chain7", fj.Scenario(robot=chain, gains=GAINS,
                                reference=fj.reference.default_reference(chain.rigid),
                                initial=fj.InitialState(q=0.1))  # fmt: skip
    one = fj.load_robot(fj.model.write_serial_chain_urdf(_tmp_chain(), 1), J=0.2, B=0.05, Km=400.0)
    yield "one joint", fj.Scenario(robot=one, gains=GAINS,  # Pinocchio's batches are 1-D then
                                   reference=fj.reference.default_reference(one.rigid),
                                   initial=fj.InitialState(q=0.1))  # fmt: skip
    yield "quintic", fj.Scenario(robot=paper, gains=GAINS,
                                 reference=fj.QuinticReference(q0=[0.5] * 3, q1=[1.0, -0.2, 0.3],
                                                               t0=0.5, t1=3.0),
                                 initial=fj.InitialState(q=0.5))  # fmt: skip


def _tmp_chain():
    import tempfile
    from pathlib import Path

    return Path(tempfile.mkdtemp()) / "chain7.urdf"


@pytest.fixture(scope="module", params=list(loops()), ids=lambda p: p[0])
def pair(request):
    loop = fj.simulation.build_closed_loop(request.param[1])
    return loop, FusedClosedLoop(loop)


def test_same_rhs_and_torque_at_random_states(pair, rng):
    plain, fused = pair
    m = plain.layout.size
    for _ in range(10):
        y, t = rng.normal(size=m), rng.uniform(0, 10)
        a, b = plain(t, y), fused(t, y)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-9 * np.abs(a).max())
        u = plain.control(t, y)[0]
        np.testing.assert_allclose(fused.torque(t, y), u, rtol=1e-10, atol=1e-9 * np.abs(u).max())


@pytest.mark.parametrize("b", [1, 3, 700])  # 700: the threaded batch of the recording
def test_batched_rhs_and_torques_equal_the_single_calls(pair, rng, b):
    """stages() (the Radau stages) and torques() (the recording) against the plain loop,
    state by state; and the fallback without Pinocchio's parallel calls."""
    import fjrobots.simulation.fused as fused_mod

    plain, fused = pair
    m = plain.layout.size
    Y, ts = rng.normal(size=(b, m)), np.sort(rng.uniform(0, 5, size=b))
    F, U = fused.stages(ts, Y), fused.torques(ts, Y)
    assert F.shape == (b, m) and U.shape == (b, plain.layout.n)
    for i in range(0, b, max(1, b // 7)):
        a = plain(ts[i], Y[i])
        np.testing.assert_allclose(F[i], a, rtol=1e-10, atol=1e-9 * np.abs(a).max())
        u = plain.control(ts[i], Y[i])[0]
        np.testing.assert_allclose(U[i], u, rtol=1e-10, atol=1e-9 * np.abs(u).max())
    if b == 3:
        saved = fused_mod._HAS_PARALLEL
        fused_mod._HAS_PARALLEL = False
        try:
            np.testing.assert_allclose(fused.stages(ts, Y), F, rtol=1e-13,
                                       atol=1e-12 * np.abs(F).max())
        finally:
            fused_mod._HAS_PARALLEL = saved


@pytest.mark.parametrize("which", ["jac", "jac_reference"])
def test_jacobian_against_central_differences(pair, rng, which):
    """The compiled Jacobian and its NumPy form, each against central differences of the
    right-hand side (an independent answer: no derivative code involved)."""
    _, fused = pair
    m = fused.layout.size
    y, t = 0.3 * rng.normal(size=m), 1.3
    J = getattr(fused, which)(t, y)
    h = 1e-6
    Jn = np.empty_like(J)
    for i in range(m):
        e = np.zeros(m)
        e[i] = h
        Jn[:, i] = (fused(t, y + e) - fused(t, y - e)) / (2 * h)
    np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-6 * np.abs(Jn).max())


def test_compiled_jacobian_equals_its_numpy_form(pair, rng):
    """kernels.loop_jacobian (the chain rule in one compiled loop) against jac_reference (the
    same chain rule in NumPy matrix products), to rounding, at states of several scales; and a
    fresh array per call (the solvers keep the Jacobian they are given)."""
    _, fused = pair
    m = fused.layout.size
    for scale in (0.01, 0.3, 2.0):
        y, t = scale * rng.normal(size=m), rng.uniform(0, 10)
        J, R = fused.jac(t, y), fused.jac_reference(t, y)
        assert J.shape == R.shape == (m, m)
        np.testing.assert_allclose(J, R, rtol=1e-12, atol=1e-12 * np.abs(R).max())
    assert fused.jac(t, y) is not fused.jac(t, y)


def test_loop_jacobian_kernel_reads_the_upper_triangles_only(rng):
    """The kernel on random maps against the chain rule written here, where M^-1 and M are
    given as their upper triangles with garbage below (as some Pinocchio versions leave
    them): the garbage must not matter."""
    from fjrobots.control.kernels import loop_jacobian

    n, m = 4, 44
    E_y, E_w = rng.normal(size=(m, m)), rng.normal(size=(m, 3 * n))
    P_y = rng.normal(size=(6 * n, m))
    d = [rng.normal(size=(n, n)) for _ in range(9)]
    sym = [a + a.T for a in (d[2], d[5], d[8])]
    R = [P_y[k * n : (k + 1) * n] for k in range(6)]
    want = E_y + E_w[:, :n] @ (d[0] @ R[0] + d[1] @ R[1] + sym[0] @ R[2])
    want += E_w[:, n : 2 * n] @ (d[3] @ R[0] + d[4] @ R[3] + sym[1] @ R[4])
    want += E_w[:, 2 * n :] @ (d[6] @ R[0] + d[7] @ R[3] + sym[2] @ R[5])
    upper = [np.triu(a) + np.tril(rng.normal(size=(n, n)), -1) * 1e3 for a in sym]
    out = np.empty((m, m))
    loop_jacobian(E_y, E_w, P_y, d[0], d[1], upper[0], d[3], d[4], upper[1], d[6], d[7],
                  upper[2], out)  # fmt: skip
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_fused_and_plain_runs_agree():
    """0.2 s: the plain loop (Python) costs ~5 s per simulated second; u is compared after
    the observer's transient (t > 0.1 s: 1.4e-3 N m apart)."""
    s = fj.paper_scenario(t_final=0.2)
    a = fj.simulate(s, fast=True)
    b = fj.simulate(s, fast=False)
    assert a.stats["fast"] and not b.stats["fast"]
    assert np.abs(a.q - b.q).max() < 1e-8
    late = a.t > 0.1
    assert np.abs(a.u[late] - b.u[late]).max() < 0.01


def test_blockwise_fused_loop_equals_plain(rng, tmp_path):
    """A 20-joint chain (block-diagonal maps of (11, 17, 20) coefficients): same rhs and
    torque as the plain loop."""
    robot = fj.load_robot(fj.model.write_serial_chain_urdf(tmp_path / "c20.urdf", 20))
    s = fj.Scenario(robot=robot, gains=GAINS, reference=fj.reference.default_reference(robot.rigid),
                    initial=fj.InitialState(q=0.1))  # fmt: skip
    plain = fj.simulation.build_closed_loop(s)
    fused = FusedClosedLoop(plain)
    assert fused._CE.shape == (11, 17, 20)
    for _ in range(5):
        y, t = 0.3 * rng.normal(size=plain.layout.size), rng.uniform(0, 10)
        a, b = plain(t, y), fused(t, y)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-9 * np.abs(a).max())
        u = plain.control(t, y)[0]
        np.testing.assert_allclose(fused.torque(t, y), u, rtol=1e-10, atol=1e-9 * np.abs(u).max())
