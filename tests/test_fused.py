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
    chain = fj.load_robot(fj.model.write_serial_chain_urdf(_tmp_chain(), 7), J=0.2, B=0.05, Km=400.0)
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
            np.testing.assert_allclose(fused.stages(ts, Y), F, rtol=1e-13, atol=1e-12 * np.abs(F).max())
        finally:
            fused_mod._HAS_PARALLEL = saved


def test_jacobian_against_central_differences(pair, rng):
    _, fused = pair
    m = fused.layout.size
    y, t = 0.3 * rng.normal(size=m), 1.3
    J = fused.jac(t, y)
    h = 1e-6
    Jn = np.empty_like(J)
    for i in range(m):
        e = np.zeros(m)
        e[i] = h
        Jn[:, i] = (fused(t, y + e) - fused(t, y - e)) / (2 * h)
    np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-6 * np.abs(Jn).max())


def test_fused_and_plain_runs_agree():
    s = fj.paper_scenario(t_final=0.5)
    a = fj.simulate(s, fast=True)
    b = fj.simulate(s, fast=False)
    assert a.stats["fast"] and not b.stats["fast"]
    assert np.abs(a.q - b.q).max() < 1e-8
    late = a.t > 0.25
    assert np.abs(a.u[late] - b.u[late]).max() < 0.05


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
