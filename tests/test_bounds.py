"""Model bounds against independent answers: the analytic three-link arm's eigenvalues on a
dense grid, brute-force Coriolis norms, and fresh random samples."""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.control.bounds import estimate_bounds, joint_box


@pytest.fixture(scope="module")
def analytic_robot():
    return fj.FlexibleJointRobot(fj.model.ThreeLinkArmModel(), J=0.5, B=0.02, Km=15.0, F=0.1)


@pytest.fixture(scope="module")
def analytic_bounds(analytic_robot):
    return estimate_bounds(analytic_robot, velocity_bound=2.0, n_samples=400, seed=1)


def _grid_mass_eigs(n_grid: int = 181):
    """λ_min, λ_max of Appendix II's M over a dense (q2, q3) grid (M depends on them only),
    written out from the printed formulas, not through the package's model."""
    m1, m2, m3 = 1.0, 0.7, 1.4
    a1, a2, a3 = 0.5, 0.4, 0.3
    I1, I2, I3 = 43.33e-3, 25.08e-3, 32.67e-3
    d1 = 0.5 * ((m1 / 4 + m2 + m3) * a1**2 + I1)
    d2 = 0.5 * ((m2 / 4 + m3) * a2**2 + I2)
    d3 = 0.5 * (m3 / 4 * a3**2 + I3)
    d4, d5, d6 = (m2 / 2 + m3) * a1 * a2, m3 * a1 * a3 / 2, m3 * a2 * a3 / 2
    g = np.linspace(-np.pi, np.pi, n_grid)
    q2, q3 = np.meshgrid(g, g, indexing="ij")
    c2, c3, c23 = np.cos(q2), np.cos(q3), np.cos(q2 + q3)
    M = np.empty(q2.shape + (3, 3))
    M[..., 0, 0] = 2 * (d1 + d2 + d3) + 2 * d4 * c2 + 2 * d5 * c23 + 2 * d6 * c3
    M[..., 0, 1] = M[..., 1, 0] = 2 * (d2 + d3) + d4 * c2 + d5 * c23 + 2 * d6 * c3
    M[..., 0, 2] = M[..., 2, 0] = 2 * d3 + d5 * c23 + d6 * c3
    M[..., 1, 1] = 2 * (d2 + d3) + 2 * d6 * c3
    M[..., 1, 2] = M[..., 2, 1] = 2 * d3 + d6 * c3
    M[..., 2, 2] = 2 * d3
    lam = np.linalg.eigvalsh(M)
    return lam[..., 0].min(), lam[..., -1].max(), M


def test_mass_bounds_match_the_dense_grid_of_the_analytic_model(analytic_bounds):
    lam_min, lam_max, _ = _grid_mass_eigs()
    # The grid (2° spacing) brackets the true extrema from inside; the estimates must agree
    # to well within the grid's own resolution and never be looser than the grid.
    est = analytic_bounds.estimates
    assert est["M_m"].value == pytest.approx(lam_min, rel=2e-3)
    assert est["M_M"].value == pytest.approx(lam_max, rel=2e-3)
    assert est["M_m"].value <= lam_min * (1 + 1e-9)
    assert est["M_M"].value >= lam_max * (1 - 1e-9)


def test_bounds_carry_the_margin_in_the_direction_the_proof_needs(analytic_bounds):
    """M_m below the search's infimum, M_M, C_M, H_M above its suprema, by the margin."""
    b, est, m = analytic_bounds, analytic_bounds.estimates, analytic_bounds.margin
    assert m == pytest.approx(1e-2)
    assert b.M_m == pytest.approx((1 - m) * est["M_m"].value, rel=1e-12)
    for k in ("M_M", "C_M", "H_M"):
        assert getattr(b, k) == pytest.approx((1 + m) * est[k].value, rel=1e-12), k
    # the margin covers more than the search error measured on the Panda (5e-4, 9e-4)
    lam_min, lam_max, _ = _grid_mass_eigs()
    assert b.M_m < lam_min * (1 - 5e-3) and b.M_M > lam_max * (1 + 5e-3)
    with pytest.raises(fj.InvalidParameterError, match="margin"):
        estimate_bounds(fj.paper_robot(), n_samples=5, margin=1.0)


def test_h_bound_matches_the_grid(analytic_bounds):
    _, _, M = _grid_mass_eigs(121)
    H = np.linalg.norm(np.linalg.inv(M) * 15.0, ord=2, axis=(-2, -1)).max()
    assert analytic_bounds.estimates["H_M"].value == pytest.approx(H, rel=5e-3)
    assert analytic_bounds.H_M >= H * (1 - 1e-9)


def test_coriolis_bound_against_brute_force(analytic_robot, analytic_bounds):
    """sup |C(q, v)|_2 over a (q2, q3) grid and many unit v (C depends on q2, q3 only)."""
    dyn = analytic_robot.create_dynamics()
    rng = np.random.default_rng(7)
    V = rng.standard_normal((400, 3))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    best = 0.0
    g = np.linspace(-np.pi, np.pi, 37)
    for q2 in g:
        for q3 in g:
            q = np.array([0.0, q2, q3])
            # C is linear in v: C(q, v) = sum_k v_k C(q, e_k).
            Ck = np.stack([dyn.coriolis_matrix(q, e) for e in np.eye(3)])
            Cs = np.einsum("nk,kij->nij", V, Ck)
            best = max(best, np.linalg.norm(Cs, ord=2, axis=(1, 2)).max())
    assert analytic_bounds.C_M >= best * (1 - 1e-9)
    assert analytic_bounds.estimates["C_M"].value == pytest.approx(best, rel=0.03)


def test_estimates_are_never_exceeded_by_fresh_samples(analytic_robot, analytic_bounds):
    dyn = analytic_robot.create_dynamics()
    rng = np.random.default_rng(12345)
    lo, hi = analytic_bounds.lower, analytic_bounds.upper
    for _ in range(1000):
        q = lo + (hi - lo) * rng.random(3)
        v = rng.standard_normal(3)
        v /= np.linalg.norm(v)
        lam = np.linalg.eigvalsh(dyn.mass_matrix(q))
        assert lam[0] >= analytic_bounds.M_m * (1 - 1e-9)
        assert lam[-1] <= analytic_bounds.M_M * (1 + 1e-9)
        assert np.linalg.norm(dyn.coriolis_matrix(q, v), 2) <= analytic_bounds.C_M * (1 + 1e-9)
        H = np.linalg.norm(np.linalg.solve(dyn.mass_matrix(q), 15.0 * np.eye(3)), 2)
        assert H <= analytic_bounds.H_M * (1 + 1e-9)


def test_pinocchio_paper_arm_gives_the_analytic_bounds(analytic_bounds):
    b = estimate_bounds(fj.paper_robot(F=0.1), n_samples=400, seed=1)
    for k in ("M_m", "M_M", "C_M", "H_M"):
        assert getattr(b, k) == pytest.approx(getattr(analytic_bounds, k), rel=1e-3), k
    # ω1 from the URDF's velocity limits of 20 rad/s per joint.
    assert b.omega1 == pytest.approx(20.0 * np.sqrt(3))
    assert b.omega1_source == "velocity limits"
    assert b.f_m == pytest.approx(0.1)


def test_report_counts_and_refinement(analytic_bounds):
    assert analytic_bounds.n_samples == 400
    for k, e in analytic_bounds.estimates.items():
        assert e.n_evaluations > 400, k
        # Refinement can only improve the sampled value.
        if k == "M_m":
            assert e.value <= e.sampled
        else:
            assert e.value >= e.sampled
        assert e.refinement_change >= 0.0
    v = analytic_bounds.estimates["C_M"].v
    assert v is not None and np.linalg.norm(v) == pytest.approx(1.0)
    d = analytic_bounds.as_dict()
    assert d["estimates"]["C_M"]["n_evaluations"] > 400


def test_seed_makes_it_reproducible(analytic_robot):
    a = estimate_bounds(analytic_robot, velocity_bound=1.0, n_samples=50, n_refine=1, seed=3)
    b = estimate_bounds(analytic_robot, velocity_bound=1.0, n_samples=50, n_refine=1, seed=3)
    assert a.M_m == b.M_m and a.C_M == b.C_M


def test_box_clips_unbounded_joints_and_rejects_bad_input(analytic_robot):
    lo, hi = joint_box(fj.model.ThreeLinkArmModel())
    assert np.allclose(lo, -np.pi) and np.allclose(hi, np.pi)
    with pytest.raises(fj.InvalidParameterError, match="velocity_bound"):
        estimate_bounds(analytic_robot, n_samples=10)  # the analytic model has no limits
    with pytest.raises(fj.InvalidParameterError, match="lower limit"):
        estimate_bounds(analytic_robot, velocity_bound=1.0, lower=1.0, upper=0.0)
    with pytest.raises(fj.InvalidParameterError, match="n_samples"):
        estimate_bounds(analytic_robot, velocity_bound=1.0, n_samples=0)


def test_a_smaller_box_is_searched_as_given(analytic_robot, analytic_bounds):
    """On q2, q3 ∈ [1, 2] the extrema (at q2 = q3 = 0 on the full box) are not reached."""
    b = estimate_bounds(analytic_robot, velocity_bound=2.0, lower=[-1, 1.0, 1.0],
                        upper=[1, 2.0, 2.0], n_samples=100, seed=0)  # fmt: skip
    assert analytic_bounds.M_m * 1.5 < b.M_m and b.M_M < analytic_bounds.M_M / 1.5
    dyn = analytic_robot.create_dynamics()
    g = np.linspace(1.0, 2.0, 41)
    lams = [np.linalg.eigvalsh(dyn.mass_matrix(np.array([0.0, a, c]))) for a in g for c in g]
    assert b.estimates["M_m"].value == pytest.approx(min(lam[0] for lam in lams), rel=1e-6)
    assert b.estimates["M_M"].value == pytest.approx(max(lam[-1] for lam in lams), rel=1e-6)


def test_continuous_joint_gets_the_pi_box(tmp_path):
    """The loader rebuilds a continuous joint with limits ±1000π; the box is ±π."""
    import urdf_snippets as U

    text = U.robot('<link name="base"/>', U.link("l1"), U.link("l2"),
                   U.joint("j1", "base", "l1", jtype="continuous", z=0.0),
                   U.joint("j2", "l1", "l2"))  # fmt: skip
    rigid = fj.model.load_rigid_model(U.write(tmp_path, text))
    assert abs(rigid.upper_limits[0]) > 3000  # what Pinocchio holds
    lo, hi = joint_box(rigid)
    assert lo == pytest.approx([-np.pi, -2.0]) and hi == pytest.approx([np.pi, 2.0])
