"""Observer and controller against the paper's own error and surface dynamics, point-wise.

At random closed-loop states, the derivatives the code produces must satisfy the identities
of Section 3.3: the observation error dynamics (33)-(36) and the surface dynamics (45)-(48).
A sign or a gain in the wrong place in (11)-(14) or (20)-(32) breaks one of them.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj

#: Every gain different from the others, so that a swapped gain cannot go unnoticed.
DISTINCT_GAINS = fj.Gains(
    l1=25.0, l2=20.0, D1=5.0, D2=1.5, D3=4.0, D4=0.7,
    k1=130.0, k2=15.0, k3=5.0, k4=120.0, tau2=1e-3, tau3=2e-3, tau4=3e-3,
)  # fmt: skip


@pytest.fixture(scope="module", params=["pinocchio", "analytic"])
def loop(request):
    robot = fj.paper_robot(backend=request.param, F=[0.3, 0.2, 0.1])  # F != 0 exercises F terms
    return fj.simulation.build_closed_loop(
        fj.Scenario(
            robot=robot,
            gains=DISTINCT_GAINS,
            reference=fj.SinusoidReference.paper(),
            initial=fj.InitialState(q=0.5),
        )
    )


def random_y(rng, n=3):
    return np.concatenate(
        (
            rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n),  # q, v
            rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n),  # qm, vm
            rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n),  # z1, z2
            rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n),  # z3, z4
            rng.uniform(-3, 3, 3 * n),  # filters
        )
    )  # fmt: skip


def split(loop, y):
    L = loop.layout
    return {k: y[L[k]] for k in L.NAMES}


def samples(loop, rng, k=10):
    """k random (t, state blocks, derivative blocks) of the closed loop."""
    for _ in range(k):
        t = rng.uniform(0, 10)
        y = random_y(rng)
        yield t, split(loop, y), split(loop, loop(t, y))


def errors(s, g):
    """x̃1, x̃3, the estimates (7)-(10) written out from the paper, and x̃2, x̃4."""
    x1t = s["q"] - s["z1"]
    x3t = s["qm"] - s["z3"]
    v_hat = s["z2"] + g.l1 * x1t
    vm_hat = s["z4"] + g.l2 * x3t
    return x1t, x3t, v_hat, vm_hat, s["v"] - v_hat, s["vm"] - vm_hat


def test_observation_error_dynamics_33_to_36(loop, rng):
    g, r = loop.observer.gains, loop.plant
    dyn = r.create_dynamics()
    for t, s, d in samples(loop, rng):
        x1t, x3t, v_hat, vm_hat, x2t, x4t = errors(s, g)
        # time derivatives of the errors from the code's derivatives
        dx1t = d["q"] - d["z1"]
        dx2t = d["v"] - d["z2"] - g.l1 * (d["q"] - d["z1"])
        dx3t = d["qm"] - d["z3"]
        dx4t = d["vm"] - d["z4"] - g.l2 * (d["qm"] - d["z3"])
        q = s["q"]
        M = dyn.mass_matrix(q)
        C = dyn.coriolis_matrix
        np.testing.assert_allclose(dx1t, x2t - g.D1 * x1t, atol=1e-9)  # (33)
        rhs34 = (
            -C(q, s["v"]) @ s["v"] + C(q, v_hat) @ v_hat - r.F * x2t
            - g.l1 * M @ x2t - g.D2 * x1t
        )  # fmt: skip
        np.testing.assert_allclose(M @ dx2t, rhs34, atol=1e-8)  # (34)
        np.testing.assert_allclose(dx3t, x4t - g.D3 * x3t, atol=1e-9)  # (35)
        np.testing.assert_allclose(
            dx4t, -(r.B / r.J) * x4t - g.l2 * x4t - g.D4 * x3t, atol=1e-8
        )  # (36)


def test_surface_dynamics_45_to_48(loop, rng):
    g, r = loop.controller.gains, loop.plant
    dyn = r.create_dynamics()
    for t, s, d in samples(loop, rng):
        ref = loop.reference.sample(t)
        x1t, x3t, v_hat, vm_hat, x2t, x4t = errors(s, g)
        S1 = s["q"] - ref.q
        S2 = v_hat - s["x2f"]
        S3 = s["qm"] - s["x3f"]
        S4 = vm_hat - s["x4f"]
        # virtual controls recovered from the filters: x_bar = x_f + tau x_f'
        y2 = -g.tau2 * d["x2f"]
        y3 = -g.tau3 * d["x3f"]
        y4 = -g.tau4 * d["x4f"]
        dS1 = d["q"] - ref.v
        dS2 = d["z2"] + g.l1 * (d["q"] - d["z1"]) - d["x2f"]
        dS3 = d["qm"] - d["x3f"]
        dS4 = d["z4"] + g.l2 * (d["qm"] - d["z3"]) - d["x4f"]
        M = dyn.mass_matrix(s["q"])
        np.testing.assert_allclose(dS1, S2 + y2 - g.k1 * S1 + x2t, atol=1e-9)  # (45)
        np.testing.assert_allclose(
            dS2, np.linalg.solve(M, r.Km * (S3 + y3)) - g.k2 * S2 + g.l1 * x2t, atol=1e-7
        )  # (46)
        np.testing.assert_allclose(dS3, S4 + y4 - g.k3 * S3 + x4t, atol=1e-9)  # (47)
        np.testing.assert_allclose(dS4, -g.k4 * S4 + g.l2 * x4t, atol=1e-6)  # (48)


def test_controller_and_observer_never_see_true_velocities(loop, rng):
    """Changing only the true v, vm changes the plant's derivative but not u, z' or xf'."""
    L = loop.layout
    y = random_y(rng)
    y2 = y.copy()
    y2[L["v"]] += rng.normal(size=3)
    y2[L["vm"]] += rng.normal(size=3)
    u1, xf1, _ = loop.control(1.0, y)
    u2, xf2, _ = loop.control(1.0, y2)
    np.testing.assert_array_equal(u1, u2)
    np.testing.assert_array_equal(xf1, xf2)
    d1, d2 = loop(1.0, y), loop(1.0, y2)
    np.testing.assert_array_equal(d1[L.observer()], d2[L.observer()])
    np.testing.assert_array_equal(d1[L.filters()], d2[L.filters()])
    assert not np.allclose(d1[L.plant()], d2[L.plant()])


def test_filters_start_at_their_virtual_controls(loop, rng):
    """x_jf(0) = x̄_j(0), set in order (NOTES.md): all filter derivatives vanish at t = 0."""
    q0 = rng.uniform(-1, 1, 3)
    y0 = loop.initial_state(q=q0, v=np.zeros(3), qm=q0 + 0.1, vm=np.zeros(3),
                            z=rng.normal(size=12))  # fmt: skip
    _, xf_dot, _ = loop.control(0.0, y0)
    np.testing.assert_allclose(xf_dot, 0.0, atol=1e-9)


def test_gains_validate_and_name_the_bad_value():
    with pytest.raises(fj.InvalidParameterError, match="tau3"):
        fj.Gains.paper().replace(tau3=0.0)
    with pytest.raises(fj.InvalidParameterError, match="k1"):
        fj.Gains.paper().replace(k1=-1.0)
    with pytest.raises(TypeError):
        fj.Gains.paper().replace(kk=1.0)


def test_reference_derivatives_match_finite_differences(rng):
    ref = fj.SinusoidReference.paper()
    h = 1e-6
    for t in rng.uniform(0, 10, 5):
        s, sp, sm = ref.sample(t), ref.sample(t + h), ref.sample(t - h)
        np.testing.assert_allclose(s.v, (sp.q - sm.q) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(s.a, (sp.v - sm.v) / (2 * h), atol=1e-8)
    # the paper's formulas, literally
    t = 0.7
    s = ref.sample(t)
    np.testing.assert_allclose(
        s.q,
        [1 + 0.5 * np.cos(1.5 * t + np.pi / 3), 0.7 * np.sin(1.5 * t + 2 * np.pi / 3),
         1 + 0.3 * np.cos(1.5 * t)],
        atol=1e-15,
    )  # fmt: skip
    assert ref.sample(np.linspace(0, 1, 7)).q.shape == (7, 3)
