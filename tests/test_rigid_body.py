"""Pinocchio's terms from the URDF against the paper's Appendix II, and the theory's identities."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import fjrobots as fj
from fjrobots.model.analytic import PAPER_INERTIAS, PAPER_LENGTHS, PAPER_MASSES


def random_states(rng, k=20):
    for _ in range(k):
        yield rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3), rng.uniform(-20, 20, 3)


@pytest.fixture(scope="module")
def dyns():
    p = fj.model.load_rigid_model(fj.model.paper_urdf_path()).create_dynamics()
    a = fj.model.ThreeLinkArmModel().create_dynamics()
    return p, a


def test_urdf_holds_table_1():
    m = fj.model.load_rigid_model(fj.model.paper_urdf_path()).model
    for i in range(3):
        I = m.inertias[i + 1]
        assert I.mass == pytest.approx(PAPER_MASSES[i])
        assert I.lever[1] == pytest.approx(PAPER_LENGTHS[i] / 2)  # centre of mass mid-link
        assert I.inertia[0, 0] == pytest.approx(PAPER_INERTIAS[i])  # about the joint axis (x)
    assert np.all(m.armature == 0.0)  # J belongs to the motor side
    assert np.allclose(m.gravity.linear, [0, 0, -9.81])


def test_pinocchio_equals_appendix_ii(dyns, rng):
    p, a = dyns
    for q, v, acc in random_states(rng):
        np.testing.assert_allclose(p.mass_matrix(q), a.mass_matrix(q), atol=1e-10, rtol=0)
        np.testing.assert_allclose(p.gravity(q), a.gravity(q), atol=1e-10, rtol=0)
        np.testing.assert_allclose(
            p.nonlinear_effects(q, v), a.nonlinear_effects(q, v), atol=1e-10, rtol=0
        )
        np.testing.assert_allclose(p.coriolis_matrix(q, v), a.coriolis_matrix(q, v), atol=1e-10)
        np.testing.assert_allclose(
            p.inverse_dynamics(q, v, acc), a.inverse_dynamics(q, v, acc), atol=1e-9
        )
        np.testing.assert_allclose(
            p.forward_dynamics(q, v, acc), a.forward_dynamics(q, v, acc), atol=1e-9
        )


def test_gravity_is_gradient_of_potential_energy(dyns, rng):
    """G = dV/dq with V from Pinocchio's own potential energy (independent of RNEA)."""
    model = fj.model.load_rigid_model(fj.model.paper_urdf_path()).model
    data = model.createData()
    p, _ = dyns
    h = 1e-6
    for q, _, _ in random_states(rng, 5):
        grad = np.array([
            (pin.computePotentialEnergy(model, data, q + h * e)
             - pin.computePotentialEnergy(model, data, q - h * e)) / (2 * h)
            for e in np.eye(3)
        ])  # fmt: skip
        np.testing.assert_allclose(p.gravity(q), grad, atol=1e-7)


@pytest.mark.parametrize("backend", ["pinocchio", "analytic"])
def test_mdot_minus_2c_is_skew(dyns, rng, backend):
    d = dyns[0] if backend == "pinocchio" else dyns[1]
    h = 1e-6
    for q, v, _ in random_states(rng, 10):
        mdot = (d.mass_matrix(q + h * v) - d.mass_matrix(q - h * v)) / (2 * h)
        N = mdot - 2 * d.coriolis_matrix(q, v)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7)
        x = rng.normal(size=3)
        assert abs(x @ N @ x) < 1e-7


@pytest.mark.parametrize("backend", ["pinocchio", "analytic"])
def test_property_2_christoffel_symmetry(dyns, rng, backend):
    """C(q, xi) zeta = C(q, zeta) xi (Property 2)."""
    d = dyns[0] if backend == "pinocchio" else dyns[1]
    for q, xi, zeta in random_states(rng, 10):
        np.testing.assert_allclose(
            d.coriolis_matrix(q, xi) @ zeta, d.coriolis_matrix(q, zeta) @ xi, atol=1e-10
        )


def test_mass_matrix_is_hessian_of_kinetic_energy(dyns, rng):
    """M from CRBA against the Hessian (in v) of Pinocchio's kinetic energy: independent paths."""
    model = fj.model.load_rigid_model(fj.model.paper_urdf_path()).model
    data = model.createData()
    p, _ = dyns
    for q, _, _ in random_states(rng, 5):
        def T(v, q=q):
            return pin.computeKineticEnergy(model, data, q, v)

        E = np.eye(3)
        # T is exactly quadratic in v, so T(ei + ej) - T(ei) - T(ej) = M_ij exactly.
        H = np.array([[T(E[i] + E[j]) - T(E[i]) - T(E[j]) for j in range(3)] for i in range(3)])
        np.testing.assert_allclose(p.mass_matrix(q), H, atol=1e-10)
