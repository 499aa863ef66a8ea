"""The plant written once (fjrobots.model.plant) and the forms derived from it.

Derived forms against the description: the linearised check's plant Jacobian against central
differences of it, the motor position solved from its link side (the fused loop's and the
compiled kernel's rates: test_fused.py, test_plant_rk.py). Then the description and every
form against answers that do not come from it: the power balance of the plant's energy (kept
when unforced and frictionless), the mass-spring model of its linearisation at rest, the
equilibrium the defaults write. A sign flipped in the description fails these for every form,
in seconds.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from test_plant_rk import friction_prismatic

import fjrobots as fj
from fjrobots.simulation.fused import FusedClosedLoop
from fjrobots.simulation.linear_check import plant_jacobian
from fjrobots.simulation.plant_rk import LeanRK45

FRICTION = dict(F=[0.4, 0.9, 1.7], B=[0.05, 0.3, 0.02])


@pytest.fixture(scope="module", params=["paper", "prismatic"])
def robot(request, tmp_path_factory):
    if request.param == "paper":
        return fj.paper_robot(**FRICTION)
    return friction_prismatic(tmp_path_factory.mktemp("prismatic"))


def split(x, n):
    return x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]


def random_state(rng, n):
    return rng.normal(size=4 * n) * np.repeat([0.8, 3.0, 0.9, 4.0], n)


def derivative(robot, dyn, x, u):
    return robot.plant_derivative(dyn, *split(x, robot.n), u)


# --- the derived forms against the description ----------------------------------------------
# (the fused loop's and the compiled kernel's rates against the plain ones: test_fused.py's
# test_same_rhs_and_torque_at_random_states, test_plant_rk.py's
# test_lean_right_hand_side_is_the_plant_derivative)
def test_check_plant_jacobian_against_central_differences(robot, rng):
    dyn, n = robot.create_dynamics(), robot.n
    for _ in range(3):
        x, u = random_state(rng, n), 50.0 * rng.normal(size=n)
        A, B = plant_jacobian(robot, x)
        h = 1e-6
        An = np.column_stack([(derivative(robot, dyn, x + h * e, u)
                               - derivative(robot, dyn, x - h * e, u)) / (2 * h)
                              for e in np.eye(4 * n)])  # fmt: skip
        # the plant is affine in u: a difference over a whole unit is exact
        Bn = np.column_stack([derivative(robot, dyn, x, u + e) - derivative(robot, dyn, x, u)
                              for e in np.eye(n)])  # fmt: skip
        np.testing.assert_allclose(A, An, rtol=1e-6, atol=1e-6 * np.abs(An).max())
        np.testing.assert_allclose(B, Bn, rtol=1e-10, atol=1e-12)


def test_motor_position_solves_the_link_side(robot, rng):
    dyn, n = robot.create_dynamics(), robot.n
    for _ in range(5):
        q, v, a = rng.normal(size=n), 2.0 * rng.normal(size=n), 5.0 * rng.normal(size=n)
        qm = robot.motor_position(dyn, q, v, a)
        np.testing.assert_allclose(robot.link_acceleration(dyn, q, v, qm), a, atol=1e-9)


# --- against answers that do not come from the description ----------------------------------
def energy(robot, model, data, x):
    """Kinetic + potential energy of links, rotors and springs: ½ vᵀM(q)v + ½ J vm² +
    ½ Km (qm - q)² + the links' gravity potential (Pinocchio's own energies)."""
    q, v, qm, vm = split(x, robot.n)
    return (pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)
            + 0.5 * np.sum(robot.J * vm**2) + 0.5 * np.sum(robot.Km * (qm - q) ** 2))  # fmt: skip


def energy_rate(robot, model, data, x, xdot):
    """dE/dt along ẋ, term by term (so that a huge motor torque costs no accuracy): the links'
    energy by a central difference along q' (and exactly, T being quadratic in v, along v'),
    the rotors' J vm vm' and the springs' Km (qm - q)(qm' - q') as products. Returns the
    rate and the size of its largest rounding-prone part."""
    n = robot.n
    q, v, qm, vm = split(x, n)
    dq, dv, dqm, dvm = split(xdot, n)

    def links(q, v):
        return pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)

    h = 1e-6 / max(1.0, np.abs(dq).max())
    s = 1.0 / max(1.0, np.abs(dv).max())
    link_rate = ((links(q + h * dq, v) - links(q - h * dq, v)) / (2 * h)
                 + (links(q, v + s * dv) - links(q, v - s * dv)) / (2 * s))  # fmt: skip
    spring_rate = np.sum(robot.Km * (qm - q) * (dqm - dq))
    rotor_rate = np.sum(robot.J * vm * dvm)
    size = abs(link_rate) + np.abs(robot.Km * (qm - q) * (dqm - dq)).sum() + 1.0
    return link_rate + spring_rate + rotor_rate, size


def plain_pairs(robot, rng, k=5):
    """(x, u, ẋ) from the description at random states and torques."""
    dyn = robot.create_dynamics()
    for _ in range(k):
        x, u = random_state(rng, robot.n), 50.0 * rng.normal(size=robot.n)
        yield x, u, derivative(robot, dyn, x, u)


def fused_pairs(robot, rng, k=5):
    """(x, u, ẋ) from the fused closed loop's plant rows at random loop states, u its torque."""
    fused = FusedClosedLoop(fj.simulation.build_closed_loop(fj.default_scenario(robot)))
    n = robot.n
    for _ in range(k):
        y, t = 0.3 * rng.normal(size=11 * n), rng.uniform(0, 5)
        yield y[: 4 * n], fused.torque(t, y), fused(t, y)[: 4 * n]


def lean_pairs(robot, rng, k=5):
    """(x, u, ẋ) from the compiled RK45 kernel's right-hand side."""
    lean = LeanRK45(robot, 1e-8, 1e-10)
    assert lean.uses_aba
    for _ in range(k):
        x, u = random_state(rng, robot.n), 50.0 * rng.normal(size=robot.n)
        lean.u[:] = u
        yield x, u, lean.derivative(x)


FORMS = {"plain": plain_pairs, "fused": fused_pairs, "lean": lean_pairs}


@pytest.mark.parametrize("form", list(FORMS))
def test_power_balance(robot, rng, form):
    """dE/dt along each form's ẋ is the power put in, u·vm, less the friction's, F v² + B vm²
    (the fused loop's torques at random loop states reach 1e7 N m)."""
    model = robot.rigid.model
    data, n = model.createData(), robot.n
    for x, u, xdot in FORMS[form](robot, rng):
        _, v, _, vm = split(x, n)
        rate, size = energy_rate(robot, model, data, x, xdot)
        power = u @ vm - robot.F @ v**2 - robot.B @ vm**2
        tol = 1e-7 * (size + robot.F @ v**2 + robot.B @ vm**2) + 1e-12 * np.abs(u * vm).sum()
        assert rate == pytest.approx(power, abs=tol), form


def test_unforced_frictionless_plant_keeps_its_energy(rng):
    """0.5 s of the paper's arm with F = B = 0 and u = 0 from a swinging, sprung state:
    integrated by the compiled RK45 kernel and by scipy on the plain derivative, E stays."""
    robot = fj.paper_robot(F=0.0, B=0.0)
    model, n = robot.rigid.model, robot.n
    data, dyn = model.createData(), robot.create_dynamics()
    x0 = np.concatenate([[0.3, -0.5, 0.8], [1.0, -2.0, 1.5], [0.5, -0.2, 0.6], [2.0, 0.0, -1.0]])
    e0 = energy(robot, model, data, x0)
    lean = LeanRK45(robot, 1e-11, 1e-12)
    x, ts = x0, np.linspace(0.0, 0.5, 6)
    for t, t1 in zip(ts[:-1], ts[1:], strict=True):
        assert lean.advance(t, t1, x)
        x = lean.y.copy()
        assert energy(robot, model, data, x) == pytest.approx(e0, rel=1e-8)
    plain = solve_ivp(lambda _t, y: derivative(robot, dyn, y, np.zeros(n)), (0.0, 0.5), x0,
                      method="DOP853", rtol=1e-11, atol=1e-12, t_eval=ts[1:])  # fmt: skip
    for y in plain.y.T:
        assert energy(robot, model, data, y) == pytest.approx(e0, rel=1e-8)


@pytest.mark.parametrize("friction", [False, True])
def test_check_plant_jacobian_at_rest_is_the_mass_spring_model(rng, friction):
    """At rest, springs holding the links against gravity and motors holding the springs,
    the plant is to first order M̃ δ̈ + D δ̇ + K̃ δ = δu over δ = (q, qm): M̃ = diag(M(q), J),
    D = diag(F, B), K̃ the potential energy's Hessian [[∂G/∂q + Km, -Km], [-Km, Km]] (∂G/∂q by
    central differences of G). Built here from those, not from the plant's equations."""
    robot = fj.paper_robot(**FRICTION) if friction else fj.paper_robot()
    dyn, n = robot.create_dynamics(), robot.n
    q = rng.uniform(-1.0, 1.0, n)
    x = np.concatenate([q, np.zeros(n), q + dyn.gravity(q) / robot.Km, np.zeros(n)])
    h = 1e-6
    dG = np.column_stack([(dyn.gravity(q + h * e) - dyn.gravity(q - h * e)) / (2 * h)
                          for e in np.eye(n)])  # fmt: skip
    Km = np.diag(robot.Km)
    K = np.block([[dG + Km, -Km], [-Km, Km]])
    inv_mass = np.linalg.inv(np.block([[dyn.mass_matrix(q), np.zeros((n, n))],
                                       [np.zeros((n, n)), np.diag(robot.J)]]))  # fmt: skip
    D = np.diag(np.concatenate([robot.F, robot.B]))
    pos, vel = np.r_[0:n, 2 * n : 3 * n], np.r_[n : 2 * n, 3 * n : 4 * n]  # (q, qm), (v, vm)
    want = np.zeros((4 * n, 4 * n))
    want[np.ix_(pos, vel)] = np.eye(2 * n)
    want[np.ix_(vel, pos)] = -inv_mass @ K
    want[np.ix_(vel, vel)] = -inv_mass @ D
    A, B = plant_jacobian(robot, x)
    np.testing.assert_allclose(A, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())
    np.testing.assert_allclose(B[3 * n :], np.diag(1.0 / robot.J), rtol=1e-14)
    assert not B[: 3 * n].any()


def test_default_start_is_at_rest_for_every_form():
    """The defaults write the equilibrium themselves (a new robot's start,
    ``equilibrium_initial_state``: qm(0) = q(0) + G(q(0)) / Km); the plant, the fused loop's
    plant rows, the compiled kernel and the motor position solved from the link side all see
    the links at rest there."""
    from fjrobots.simulation.defaults import equilibrium_initial_state

    robot = fj.paper_robot(**FRICTION)
    n = robot.n
    sc = fj.default_scenario(robot, initial=equilibrium_initial_state(robot, [0.4, -0.9, 0.7]))
    init = sc.initial.resolve(n)
    q, qm = init["q"], init["qm"]
    zero = np.zeros(n)
    dyn = robot.create_dynamics()
    np.testing.assert_allclose(robot.link_acceleration(dyn, q, zero, qm), 0.0, atol=1e-12)
    np.testing.assert_allclose(robot.motor_position(dyn, q, zero, zero), qm, rtol=1e-14)
    x = np.concatenate([q, zero, qm, zero])
    lean = LeanRK45(robot, 1e-8, 1e-10)
    lean.u[:] = robot.Km * (qm - q)  # the motor holds the spring
    np.testing.assert_allclose(lean.derivative(x), 0.0, atol=1e-12)
    fused = FusedClosedLoop(fj.simulation.build_closed_loop(sc))
    y0 = fused.plain.initial_state(q=q, v=zero, qm=qm, vm=zero, z=init["z"])
    np.testing.assert_allclose(fused(0.0, y0)[n : 2 * n], 0.0, atol=1e-12)

