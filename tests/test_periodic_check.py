"""The periodic check: the monodromy of the loop linearised along a periodic reference.

Independent answers: the nonlinear closed loop's own one-period map, differentiated by finite
differences (scipy's LSODA on the fused right-hand side), and, for the sampled loop, the
product of every period's one-period map (no segment frozen).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fjrobots as fj
from fjrobots.exceptions import InvalidParameterError
from fjrobots.simulation.fused import FusedClosedLoop
from fjrobots.simulation.ideal import build_closed_loop
from fjrobots.simulation.linear_check import (
    check_design,
    monodromy,
    sampled_map,
    tracking_state,
)

#: Gains slow enough for the one-period map to be resolved (multipliers ~ 0.1, not 1e-14) and
#: integrated in a fraction of a second.
SLOW = dict(l1=25.0, l2=20.0, D1=1.0, D2=0.01, D3=1.0, D4=1.0, k1=3.0, k2=30.0, k3=20.0,
            k4=60.0, tau2=0.02, tau3=0.01, tau4=0.01)  # fmt: skip


def _scenario(tmp_path, omega=3.0, **gains):
    urdf = fj.model.write_serial_chain_urdf(tmp_path / "c2.urdf", 2)
    robot = fj.load_robot(str(urdf), F=[0.0, 0.05])
    ref = fj.SinusoidReference(offset=[0.3, -0.4], amplitude=[0.8, 1.0], omega=omega,
                               phase=[0.0, 1.0])  # fmt: skip
    sc = fj.default_scenario(robot, reference=ref, t_final=4.0, warn_limits=False)
    return sc.replace(gains=fj.Gains(**{**SLOW, **gains}))


def _one_period_map(sc, P):
    """∂y(P)/∂y(0) of the nonlinear closed loop from exact tracking, by forward differences."""
    fused = FusedClosedLoop(build_closed_loop(sc))
    y0 = tracking_state(sc, 0.0)

    def flow(y):
        return solve_ivp(fused, (0.0, P), y, method="LSODA", jac=fused.jac, rtol=1e-9,
                         atol=1e-11).y[:, -1]  # fmt: skip

    base = flow(y0)
    F = np.empty((y0.size, y0.size))
    for i in range(y0.size):
        e = 1e-6 * max(1.0, abs(y0[i]))
        y = y0.copy()
        y[i] += e
        F[:, i] = (flow(y) - base) / e
    return F


def _spectral_radius(A):
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def test_monodromy_is_the_nonlinear_loops_one_period_map(tmp_path):
    """On a 2-link chain (P = 2π/3 s) the monodromy (32 frozen segments) is the finite-
    difference one-period map of the nonlinear loop within 5 % (norm), converging with the
    segments (8: 24 %), and its Floquet margin matches the map's to 1e-3 where the frozen-time
    margin is off by 8e-3 (the time-varying loop decays faster than any frozen point says)."""
    sc = _scenario(tmp_path)
    Phi, P, t0 = monodromy(sc)
    assert (P, t0) == (pytest.approx(2 * np.pi / 3.0), 0.0) and Phi.shape == (22, 22)
    F = _one_period_map(sc, P)
    gap = np.linalg.norm(Phi - F) / np.linalg.norm(F)
    coarse = monodromy(sc, segments=8)[0]
    assert gap < 0.05 and np.linalg.norm(coarse - F) / np.linalg.norm(F) > 3 * gap
    exact = -np.log(_spectral_radius(F)) / P
    c = check_design(sc, predict=False)
    assert c.floquet is not None and c.period == pytest.approx(P)
    assert c.margin == pytest.approx(exact, abs=1e-3)
    assert abs(c.frozen_margin - exact) > 5e-3


def test_sampled_monodromy_is_the_product_of_every_periods_map(tmp_path):
    """At 200 Hz (419 periods in P): the monodromy's segments (A_d frozen over each, raised
    to its periods) against the product of all 419 one-period maps: the same multipliers."""
    sc = _scenario(tmp_path)
    Phi, P, _ = monodromy(sc, rate=200.0)
    K = round(P * 200.0)
    full = np.eye(22)
    for k in range(K):
        t = (k + 0.5) / 200.0
        full = sampled_map(sc, t, tracking_state(sc, t), rate=200.0) @ full
    mu, mu_full = np.sort(np.abs(np.linalg.eigvals(Phi)))[-4:], np.sort(
        np.abs(np.linalg.eigvals(full)))[-4:]  # fmt: skip
    np.testing.assert_allclose(mu, mu_full, rtol=1e-2)
    assert np.linalg.norm(Phi - full) / np.linalg.norm(full) < 0.05


def test_a_slow_loop_is_refused_by_its_floquet_exponent(tmp_path):
    """k1 = 0.5, k2 = 2: every mode decays, the slowest at ~0.16 1/s, below the default 0.5
    1/s: refused by the Floquet exponent (named as such), passed at min_decay = 0.1."""
    sc = _scenario(tmp_path, k1=0.5, k2=2.0, D1=5.0, D3=5.0)
    c = check_design(sc, predict=False)
    assert 0.1 < c.margin < 0.5 and not c.passed
    assert "Floquet exponent" in c.reason()
    assert check_design(sc, predict=False, min_decay=0.1).passed


def test_a_reference_that_does_not_repeat_keeps_the_frozen_screen(tmp_path):
    """Joints at incommensurate frequencies: no period, so no monodromy (one clear error) and
    the check's verdict is the frozen-time one."""
    sc = _scenario(tmp_path)
    sc = sc.replace(reference=fj.SinusoidReference(offset=[0.3, -0.4], amplitude=[0.8, 1.0],
                                                   omega=[3.0, np.sqrt(2.0)]))  # fmt: skip
    with pytest.raises(InvalidParameterError, match="periodic"):
        monodromy(sc)
    c = check_design(sc, predict=False)
    assert c.floquet is None and c.margin == c.frozen_margin
    assert check_design(_scenario(tmp_path), predict=False, periodic=False).floquet is None
