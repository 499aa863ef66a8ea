"""Loading any robot: real models from example-robot-data, synthetic chains, and bad input.

The dynamics Pinocchio gives the loaded models are checked against computations that do not
use the algorithms the model uses (CRBA, RNEA, ABA): M from the kinetic energy, G from finite
differences of the potential energy, C(q, v) v from Lagrange's equation with finite
differences, and the locked / converted models against the full model Pinocchio builds from
the untouched file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import urdf_snippets as U

import fjrobots as fj
from fjrobots import InvalidParameterError, ModelLoadError, paper_robot
from fjrobots.model import paper_urdf_path
from fjrobots.model.analytic import ThreeLinkArmModel
from fjrobots.model.chains import serial_chain_urdf, write_serial_chain_urdf
from fjrobots.model.loading import (
    UNBOUNDED_LIMIT,
    example_robot_names,
    load_rigid_model,
    load_robot,
    resolve_source,
)

PANDA_LOCK = {"panda_finger_joint1": 0.0}


def random_q(model, rng, k=3):
    lo, hi = model.lower_limits, model.upper_limits
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    return [rng.uniform(lo, hi) for _ in range(k)]


# --------------------------------------------------------------------------------------
# Real robots
# --------------------------------------------------------------------------------------


def test_ur5_loads_six_revolute_joints():
    m = load_rigid_model("ur5")
    assert m.joint_names == (
        "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
    )  # fmt: skip
    assert m.notes == ()
    assert m.model.nq == m.model.nv == 6
    np.testing.assert_allclose(m.effort_limits, [150, 150, 150, 28, 28, 28])


def test_panda_arm_only_with_fingers_locked():
    m = load_rigid_model("panda", lock=PANDA_LOCK)
    assert m.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert any("panda_finger_joint2" in n and "mimic" in n for n in m.notes)
    # The hand and both fingers ride on link 7: its body mass includes them.
    assert m.model.inertias[7].mass == pytest.approx(0.735522 + 0.73 + 2 * 0.015)


def test_kinova_continuous_joints_become_angles():
    m = load_rigid_model("kinova")
    assert m.nv == m.model.nq == 6
    cont = ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6")
    note = next(n for n in m.notes if "continuous" in n)
    assert all(c in note for c in cont)
    for c in cont:
        i = m.joint_names.index(c)
        assert m.lower_limits[i] == -UNBOUNDED_LIMIT and m.upper_limits[i] == UNBOUNDED_LIMIT


def test_kinova_revolute_rebuild_equals_pinocchios_continuous_model():
    """Pinocchio's own continuous joints (q = [cos, sin]) give the same dynamics."""
    m = load_rigid_model("kinova")
    full = pin.buildModelFromUrdf(str(resolve_source("kinova").path))
    assert full.nq == 9 and full.nv == 6
    rng = np.random.default_rng(0)
    dyn, data = m.create_dynamics(), full.createData()
    for q in random_q(m, rng):
        q = q + 2 * np.pi * rng.integers(-2, 3, 6) * [1, 0, 0, 1, 0, 1]  # any turn count
        v = rng.normal(size=6)
        qf = np.concatenate([[np.cos(x), np.sin(x)] if full.joints[i + 1].nq == 2 else [x]
                             for i, x in enumerate(q)])  # fmt: skip
        Mf = pin.crba(full, data, qf)
        Mf = np.triu(Mf) + np.triu(Mf, 1).T
        np.testing.assert_allclose(dyn.mass_matrix(q), Mf, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            dyn.nonlinear_effects(q, v), pin.nonLinearEffects(full, data, qf, v), atol=1e-10
        )


def _kinetic_mass_matrix(model, q):
    """M from Pinocchio's kinetic energy (forward kinematics, no CRBA): T is quadratic in v,
    so M_ij = T(e_i + e_j) - T(e_i) - T(e_j) exactly."""
    data, n = model.createData(), model.nv
    E = np.eye(n)
    T = lambda v: pin.computeKineticEnergy(model, data, q, v)
    Ti = np.array([T(E[i]) for i in range(n)])
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = 2 * Ti[i] if i == j else T(E[i] + E[j]) - Ti[i] - Ti[j]
    return M


def _fd_gravity(model, q, h=1e-6):
    data = model.createData()
    V = lambda q: pin.computePotentialEnergy(model, data, q)
    E = np.eye(model.nv)
    return np.array([(V(q + h * e) - V(q - h * e)) / (2 * h) for e in E])


def _fd_coriolis_times_v(model, q, v, h=1e-6):
    """Lagrange: C(q, v) v = Ṁ v - ∂T/∂q, by central differences of the kinetic energy."""
    Mk = lambda q: _kinetic_mass_matrix(model, q)
    Mdot = (Mk(q + h * v) - Mk(q - h * v)) / (2 * h)
    data = model.createData()
    T = lambda q: pin.computeKineticEnergy(model, data, q, v)
    dTdq = np.array([(T(q + h * e) - T(q - h * e)) / (2 * h) for e in np.eye(model.nv)])
    return Mdot @ v - dTdq


@pytest.mark.parametrize(
    "source,kw", [("ur5", {}), ("panda", {"lock": PANDA_LOCK}), ("kinova", {})]
)
def test_model_terms_equal_independent_computations(source, kw):
    m = load_rigid_model(source, **kw)
    dyn, rng = m.create_dynamics(), np.random.default_rng(1)
    for q in random_q(m, rng, k=2):
        v, a = rng.normal(size=m.nv), rng.normal(size=m.nv)
        M = dyn.mass_matrix(q)
        scale = np.abs(M).max()
        np.testing.assert_allclose(M, _kinetic_mass_matrix(m.model, q), atol=1e-10 * scale)
        G = dyn.gravity(q)
        np.testing.assert_allclose(G, _fd_gravity(m.model, q), atol=1e-6 * max(1, abs(G).max()))
        Cv = dyn.nonlinear_effects(q, v) - G
        np.testing.assert_allclose(Cv, _fd_coriolis_times_v(m.model, q, v), atol=1e-5)
        np.testing.assert_allclose(Cv, dyn.coriolis_matrix(q, v) @ v, atol=1e-10)
        np.testing.assert_allclose(
            dyn.inverse_dynamics(q, v, a), M @ a + dyn.nonlinear_effects(q, v), atol=1e-9
        )
        np.testing.assert_allclose(
            dyn.forward_dynamics(q, v, M @ a + dyn.nonlinear_effects(q, v)), a, atol=1e-8
        )


def test_locked_fingers_give_the_full_models_submatrix():
    """Locking is exact: with the fingers frozen at 0.03 m, M, G and C v of the arm are the
    arm rows/columns of the full model's at the same fingers' position and zero velocity."""
    lock = {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}
    m = load_rigid_model("panda", lock=lock)
    full = pin.buildModelFromUrdf(str(resolve_source("panda").path))
    assert full.nv == 9
    dyn, data, rng = m.create_dynamics(), full.createData(), np.random.default_rng(2)
    for q in random_q(m, rng):
        v = rng.normal(size=7)
        qf, vf = np.concatenate([q, [0.03, 0.03]]), np.concatenate([v, [0, 0]])
        Mf = pin.crba(full, data, qf)
        Mf = np.triu(Mf) + np.triu(Mf, 1).T
        np.testing.assert_allclose(dyn.mass_matrix(q), Mf[:7, :7], atol=1e-12)
        np.testing.assert_allclose(
            dyn.nonlinear_effects(q, v), pin.nonLinearEffects(full, data, qf, vf)[:7], atol=1e-10
        )


def test_panda_loads_with_its_second_finger_following_the_first():
    """No lock, or the chain to the left finger: the arm and finger 1 are controlled, finger 2
    follows it (a mimic joint); the same model both ways."""
    m = load_rigid_model("panda")
    assert m.joint_names == (*(f"panda_joint{i}" for i in range(1, 8)), "panda_finger_joint1")
    assert m.has_mimic and m.nv == 8
    assert any("'panda_finger_joint2' follows 'panda_finger_joint1'" in n for n in m.notes)
    tip = load_rigid_model("panda", tip="panda_leftfinger")
    q = np.r_[np.zeros(7), 0.02]
    np.testing.assert_allclose(tip.create_dynamics().mass_matrix(q),
                               m.create_dynamics().mass_matrix(q), rtol=1e-14)  # fmt: skip


def _mimic_serial() -> str:
    """base - j1 - l1 - j2 - l2 - j3 - l3; j2 mimics j1 (multiplier 2, offset 0.1)."""
    mimic = '<mimic joint="j1" multiplier="2" offset="0.1"/>'
    return U.robot('<link name="base"/>', U.link("l1"), U.link("l2"), U.link("l3"),
                   U.joint("j1", "base", "l1", z=0.0), U.joint("j2", "l1", "l2", extra=mimic),
                   U.joint("j3", "l2", "l3", axis="1 0 0"))  # fmt: skip


def test_a_mimic_joint_follows_a_locked_leader_locked(tmp_path):
    p = U.write(tmp_path, _mimic_serial())
    m = load_rigid_model(p, lock={"j1": 0.3})
    assert m.joint_names == ("j3",) and not m.has_mimic
    assert any("'j2' locked at 0.7" in n for n in m.notes)  # 2 * 0.3 + 0.1
    full = pin.buildModelFromUrdf(str(p))  # mimic ignored: three independent joints
    data = full.createData()
    for q3 in (-0.5, 1.1):
        Mf = pin.crba(full, data, np.array([0.3, 0.7, q3]))
        g = pin.computeGeneralizedGravity(full, data, np.array([0.3, 0.7, q3]))
        dyn = m.create_dynamics()
        assert dyn.mass_matrix(np.array([q3]))[0, 0] == pytest.approx(Mf[2, 2], abs=1e-14)
        assert dyn.gravity(np.array([q3]))[0] == pytest.approx(g[2], abs=1e-12)
    with pytest.raises(ModelLoadError, match=r"'j2' mimics 'j1', which is not a controlled "
                       r"joint.*lock=\{'j2': value\}"):  # fmt: skip
        load_rigid_model(p, root="l1")  # its leader above the chain


def test_tip_selects_chain_and_locks_the_rest():
    m = load_rigid_model("panda", tip="panda_link7")
    assert m.nv == 7
    assert any("locked 1 joint(s) off the chain: panda_finger_joint1=0" in n for n in m.notes)
    assert any("'panda_finger_joint2' locked at 0 with its leader" in n for n in m.notes)


def test_load_robot_defaults_friction_to_urdf_damping_and_broadcasts():
    r = load_robot("panda", lock=PANDA_LOCK, J=0.1, B=0.2, Km=[100.0] * 7)
    np.testing.assert_array_equal(r.F, np.full(7, 0.003))
    np.testing.assert_array_equal(r.J, np.full(7, 0.1))
    assert load_robot("panda", lock=PANDA_LOCK, F=0.0).F.tolist() == [0.0] * 7


def test_example_robot_names_and_unknown_name():
    names = example_robot_names()
    assert {"ur5", "panda", "kinova"} <= set(names)
    with pytest.raises(ModelLoadError, match=r"'ur55'.*Known robot names: .*kinova.*ur5"):
        load_rigid_model("ur55")


# --------------------------------------------------------------------------------------
# The paper's arm through the generic path
# --------------------------------------------------------------------------------------


def test_paper_urdf_through_generic_loader_equals_paper_path():
    generic = load_robot(paper_urdf_path(), J=0.5, B=0.02, Km=15.0)
    paper = paper_robot()
    assert generic.joint_names == paper.joint_names
    for k in ("J", "B", "Km", "F"):
        np.testing.assert_array_equal(getattr(generic, k), getattr(paper, k))
    dg, dp, da = (generic.create_dynamics(), paper.create_dynamics(),
                  ThreeLinkArmModel().create_dynamics())
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, a = rng.uniform(-3, 3, 3), rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_array_equal(dg.mass_matrix(q), dp.mass_matrix(q))
        np.testing.assert_array_equal(dg.inverse_dynamics(q, v, a), dp.inverse_dynamics(q, v, a))
        np.testing.assert_array_equal(dg.coriolis_matrix(q, v), dp.coriolis_matrix(q, v))
        # and both equal the paper's hand-written Appendix II model
        np.testing.assert_allclose(dg.mass_matrix(q), da.mass_matrix(q), atol=1e-9)
        np.testing.assert_allclose(dg.nonlinear_effects(q, v), da.nonlinear_effects(q, v),
                                   atol=1e-8)  # fmt: skip


# --------------------------------------------------------------------------------------
# Synthetic chains
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [12, 25])
def test_synthetic_chain_loads(tmp_path, n):
    p = write_serial_chain_urdf(tmp_path / f"chain{n}.urdf", n)
    m = load_rigid_model(p)
    assert m.nv == n and m.joint_names == tuple(f"joint{i}" for i in range(1, n + 1))
    masses = [m.model.inertias[i].mass for i in range(1, n + 1)]
    assert masses[0] == pytest.approx(4.0) and masses[-1] == pytest.approx(0.4)
    assert np.all(np.diff(masses) < 0)
    axes = {j.shortname() for j in m.model.joints[1:]}
    assert axes == {"JointModelRZ", "JointModelRY"}  # alternating axes: a 3-D chain
    q = np.random.default_rng(4).uniform(-1, 1, n)
    M = m.create_dynamics().mass_matrix(q)
    np.testing.assert_allclose(M, _kinetic_mass_matrix(m.model, q), atol=1e-10 * abs(M).max())
    # gravity at rest upright vanishes; total weight checked through the potential energy
    assert np.allclose(m.create_dynamics().gravity(np.zeros(n)), 0.0, atol=1e-9)


def test_chain_generator_rejects_bad_sizes():
    with pytest.raises(InvalidParameterError, match="n_links"):
        serial_chain_urdf(0)


# --------------------------------------------------------------------------------------
# Bad input, one clear message each
# --------------------------------------------------------------------------------------


def test_meshes_are_never_needed(tmp_path):
    body = U.inertial() + (
        '<visual><geometry><mesh filename="package://nowhere/missing.dae"/></geometry></visual>'
    )
    m = load_rigid_model(U.write(tmp_path, U.two_link(body)))
    assert m.nv == 2


def test_link_missing_inertial(tmp_path):
    with pytest.raises(ModelLoadError, match=r"link 'l2', moved by joint 'j2', has no <inertial>"):
        load_rigid_model(U.write(tmp_path, U.two_link("")))


@pytest.mark.parametrize("mass", ["0", "-1.5"])
def test_zero_or_negative_mass(tmp_path, mass):
    with pytest.raises(ModelLoadError, match=rf"link 'l2'.* mass {float(mass):g} kg"):
        load_rigid_model(U.write(tmp_path, U.two_link(U.inertial(mass=float(mass)))))


def test_negative_mass_on_a_link_fixed_to_a_moving_one(tmp_path):
    """A tool of negative mass bolted (fixed joint) to the last link: the body the joint moves
    still has a positive total mass (1 - 0.4 kg), so only the per-link check can refuse it."""
    text = U.robot(
        '<link name="base"/>', U.link("l1"), U.link("l2"), U.link("tool", U.inertial(mass=-0.4)),
        U.joint("j1", "base", "l1", z=0.0), U.joint("j2", "l1", "l2"),
        U.joint("mount", "l2", "tool", jtype="fixed"),
    )  # fmt: skip
    with pytest.raises(ModelLoadError, match=r"link 'tool' has mass -0.4 kg"):
        load_rigid_model(U.write(tmp_path, text))


def test_unknown_lock_joint_lists_the_real_ones(tmp_path):
    with pytest.raises(ModelLoadError, match=r"'elbow'.*does not exist.*'j1', 'j2'"):
        load_rigid_model(U.write(tmp_path, U.two_link()), lock={"elbow": 0.0})


def test_lock_value_outside_limits(tmp_path):
    with pytest.raises(InvalidParameterError, match=r"lock value 3 of joint 'j2'.*\[-2, 2\]"):
        load_rigid_model(U.write(tmp_path, U.two_link()), lock={"j2": 3.0})


def test_wrong_length_parameter_names_length_and_joints():
    with pytest.raises(InvalidParameterError, match=r"Km has shape \(3,\).*6 controlled joints "
                       r"\(shoulder_pan_joint, .*wrist_3_joint\)"):  # fmt: skip
        load_robot("ur5", Km=[1.0, 2.0, 3.0])


def test_branching_without_chain_is_refused_and_names_tips(tmp_path):
    p = U.write(tmp_path, U.branching())
    with pytest.raises(ModelLoadError, match=r"branches at link 'torso'.*tip=LINK.*'hand_a', "
                       r"'hand_b'"):  # fmt: skip
        load_rigid_model(p)


def test_branching_with_tip_is_the_chain_with_the_other_arm_locked(tmp_path):
    p = U.write(tmp_path, U.branching())
    m = load_rigid_model(p, tip="hand_a")
    assert m.joint_names == ("j1", "ja1", "ja2")
    assert any("jb1=0" in n for n in m.notes)
    full = pin.buildModelFromUrdf(str(p))  # joints j1, ja1, ja2, jb1
    q = np.array([0.3, -0.4, 0.5])
    data = full.createData()
    Mf = pin.crba(full, data, np.concatenate([q, [0.0]]))
    Mf = np.triu(Mf) + np.triu(Mf, 1).T
    np.testing.assert_allclose(m.create_dynamics().mass_matrix(q), Mf[:3, :3], atol=1e-14)
    # the other arm's mass stays, rigidly attached to the torso
    assert m.model.inertias[1].mass == pytest.approx(2.0)


def test_floating_base_is_refused_then_fixed_with_root(tmp_path):
    p = U.write(tmp_path, U.floating())
    with pytest.raises(ModelLoadError, match=r"'free' is floating.*root='body'"):
        load_rigid_model(p)
    m = load_rigid_model(p, root="body")
    assert m.joint_names == ("j1",)
    assert any("root link 'body' is fixed to the world" in n for n in m.notes)


def test_floating_base_robot_by_name_needs_a_chain():
    with pytest.raises(ModelLoadError, match=r"floating-base robot.*tip=LINK.*'LF_FOOT'"):
        load_rigid_model("anymal")
    m = load_rigid_model("anymal", tip="LF_FOOT")
    assert m.joint_names == ("LF_HAA", "LF_HFE", "LF_KFE")


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"tip": "hand_c"}, r"tip link 'hand_c' does not exist"),
        ({"root": "hand_a", "tip": "hand_b"}, r"tip link 'hand_b' is not below root link"),
    ],
)
def test_bad_root_or_tip(tmp_path, kw, match):
    with pytest.raises(ModelLoadError, match=match):
        load_rigid_model(U.write(tmp_path, U.branching()), **kw)


def test_missing_file_and_malformed_xml(tmp_path):
    with pytest.raises(ModelLoadError, match="URDF file not found"):
        load_rigid_model(tmp_path / "nope.urdf")
    p = U.write(tmp_path, U.two_link()[:-5])
    with pytest.raises(ModelLoadError, match=r"not well-formed XML \(line 1"):
        load_rigid_model(p)


def test_revolute_without_limit_is_refused(tmp_path):
    text = U.two_link().replace('<limit lower="-2" upper="2" effort="50" velocity="3"/>', "", 1)
    with pytest.raises(ModelLoadError, match=r"joint 'j1' has no <limit>"):
        load_rigid_model(U.write(tmp_path, text))


def test_massless_inertia_about_axis_is_refused(tmp_path):
    # a point mass on the axis of the last joint: M is singular
    body = ('<inertial><origin xyz="0 0 0"/><mass value="1"/>'
            '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>')  # fmt: skip
    with pytest.raises(ModelLoadError, match=r"mass matrix is singular.*'j2'"):
        load_rigid_model(U.write(tmp_path, U.two_link(body)))


# --------------------------------------------------------------------------------------
# Simulations (short)
# --------------------------------------------------------------------------------------


def test_paper_urdf_generic_and_paper_path_simulate_identically():
    from fjrobots import paper_scenario, simulate

    s = paper_scenario(t_final=0.3)
    generic = s.replace(robot=load_robot(paper_urdf_path(), J=0.5, B=0.02, Km=15.0))
    a, b = simulate(s), simulate(generic)
    for k in ("t", "q", "v", "qm", "vm", "u", "z", "xf"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


@pytest.mark.parametrize("n", [12, 25])
def test_synthetic_chain_simulates_briefly(tmp_path, n):
    """Loads and runs 0.2 s with the default design (tracking is not the point here).

    12 links: bounded. 25 links with these stiff springs (Km = 2000 N m/rad on links down to
    4e-5 kg m^2, ω_j up to 7450 rad/s): the design's start-up transient (the observer
    starting at zero velocity while the reference moves, with k2 raised on the light links)
    grows, which the frozen-time check cannot see; the run must then end as "diverged", not
    silently, and the check with the issue's accuracy bound refuses the design (its
    predicted steady error is ~2e-2 rad)."""
    from fjrobots import IntegratorOptions, simulate
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.linear_check import check_design

    robot = load_robot(write_serial_chain_urdf(tmp_path / "c.urdf", n), J=0.05, B=1.0, Km=2000.0)
    s = default_scenario(robot, t_final=0.2,
                         integrator=IntegratorOptions(method="RK45", rtol=1e-4, atol=1e-6))
    r = simulate(s, throw=False)
    assert r.q.shape == (r.t.size, n)
    if n == 12:
        assert r.success and r.t[-1] == pytest.approx(0.2)
        assert all(np.all(np.isfinite(getattr(r, k))) for k in ("q", "v", "qm", "vm", "u"))
        assert np.abs(r.q - r.q_d).max() < 0.5  # bounded, not diverged
        return
    assert r.success or (r.status == "diverged" and r.divergence["variable"])
    c = check_design(s, points=3, max_error=1e-3)
    assert not c.passed and "predicted steady tracking error" in c.reason()


@pytest.mark.parametrize(
    "source,lock",
    [("ur5", {"elbow_joint": 0.7}), ("kinova", {"j2s6s200_joint_4": 1.2})],
)
def test_locking_a_joint_mid_chain_is_exact(source, lock):
    """A locked joint in the middle of the chain (a continuous one for the Kinova): the
    reduced model's M and C v + G are the full model's rows/columns of the other joints."""
    (name, value), = lock.items()
    m = load_rigid_model(source, lock=lock)
    full = load_rigid_model(source)
    k = full.joint_names.index(name)
    keep = [i for i in range(full.nv) if i != k]
    assert m.joint_names == tuple(full.joint_names[i] for i in keep)
    dm, df, rng = m.create_dynamics(), full.create_dynamics(), np.random.default_rng(5)
    for q in random_q(m, rng):
        v = rng.normal(size=m.nv)
        qf, vf = np.insert(q, k, value), np.insert(v, k, 0.0)
        np.testing.assert_allclose(dm.mass_matrix(q), df.mass_matrix(qf)[np.ix_(keep, keep)],
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(dm.nonlinear_effects(q, v),
                                   df.nonlinear_effects(qf, vf)[keep], atol=1e-10)  # fmt: skip


def test_joint_order_in_the_file_does_not_matter(tmp_path):
    text = U.robot(U.joint("j2", "l1", "l2"), U.link("l2"), U.link("l1"),
                   U.joint("j1", "base", "l1", z=0.0), '<link name="base"/>')  # fmt: skip
    m = load_rigid_model(U.write(tmp_path, text))
    ref = load_rigid_model(U.write(tmp_path, U.two_link(), "ordered.urdf"))
    assert m.joint_names == ("j1", "j2")
    q = np.array([0.4, -0.9])
    np.testing.assert_array_equal(m.create_dynamics().mass_matrix(q),
                                  ref.create_dynamics().mass_matrix(q))  # fmt: skip


def test_a_robot_name_that_loads_another_robot_is_reported():
    """example-robot-data's ``ur3`` loads the UR5's file: a note and a warning say so."""
    import warnings

    from fjrobots.model.loading import RobotAliasWarning

    with pytest.warns(RobotAliasWarning, match="'ur3' loads ur5_robot.urdf.*'ur5'"):
        rigid = load_rigid_model("ur3")
    assert any("'ur3' loads ur5_robot.urdf" in n for n in rigid.notes)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ur5 loads its own file: no warning
        assert not any("loads" in n for n in load_rigid_model("ur5").notes)


# --------------------------------------------------------------------------------------
# Loader fixes of issue 10 (so100's joint named like a link; a 3-DoF hip's massless links)
# --------------------------------------------------------------------------------------


def _with_gripper_named_like_its_link() -> str:
    """so100's layout: the jaw's joint is named 'gripper' like its parent link."""
    return U.robot(
        '<link name="base"/>', U.link("l1"), U.link("gripper"), U.link("jaw", U.inertial(0.3)),
        U.joint("j1", "base", "l1", z=0.0), U.joint("j2", "l1", "gripper"),
        U.joint("gripper", "gripper", "jaw", axis="1 0 0"),
    )  # fmt: skip


@pytest.mark.parametrize("kw", [{"tip": "gripper"}, {"lock": {"gripper": 0.4}}])
def test_a_locked_joint_named_like_a_link_loads_exactly(tmp_path, kw):
    """Pinocchio's reduction used to stop on two frames named 'gripper'; now the locked joint
    is renamed inside the loader only, and the arm's M and G are the full model's rows and
    columns with the gripper at its lock value (the full model built from the untouched file)."""
    path = U.write(tmp_path, _with_gripper_named_like_its_link())
    m = load_rigid_model(path, **kw)
    assert list(m.joint_names) == ["j1", "j2"]
    full = pin.buildModelFromUrdf(str(path))
    data, rng = full.createData(), np.random.default_rng(3)
    g = kw.get("lock", {}).get("gripper", 0.0)
    dyn = m.create_dynamics()
    for q in random_q(m, rng):
        qf = np.concatenate([q, [g]])
        Mf = pin.crba(full, data, qf)
        Mf = np.triu(Mf) + np.triu(Mf, 1).T
        np.testing.assert_allclose(dyn.mass_matrix(q), Mf[:2, :2], atol=1e-12)
        np.testing.assert_allclose(dyn.gravity(q),
                                   pin.computeGeneralizedGravity(full, data, qf)[:2],
                                   atol=1e-10)  # fmt: skip


def _hip(thigh: str | None = None) -> str:
    """A 3-DoF hip (Z, X, Y revolute joints) with two massless links between them, then a
    thigh, a knee and a shank (the 'human' robot of example-robot-data has this layout)."""
    return U.robot(
        '<link name="pelvis"/>', '<link name="hip_z_link"/>', '<link name="hip_x_link"/>',
        U.link("thigh", thigh), U.link("shank"),
        U.joint("hip_Z", "pelvis", "hip_z_link", axis="0 0 1", z=0.0),
        U.joint("hip_X", "hip_z_link", "hip_x_link", axis="1 0 0", z=0.0),
        U.joint("hip_Y", "hip_x_link", "thigh", axis="0 1 0", z=0.0),
        U.joint("knee", "thigh", "shank", axis="0 1 0", z=-0.4),
    )  # fmt: skip


def test_a_hip_with_massless_links_between_its_joints_loads(tmp_path):
    """The massless links carry the thigh and shank: every joint moves inertia, M is positive
    definite and is the full model's (nothing locked)."""
    path = U.write(tmp_path, _hip())
    m = load_rigid_model(path)
    assert list(m.joint_names) == ["hip_Z", "hip_X", "hip_Y", "knee"]
    full = pin.buildModelFromUrdf(str(path))
    data, dyn = full.createData(), m.create_dynamics()
    for q in random_q(m, np.random.default_rng(4)):
        M = dyn.mass_matrix(q)
        assert np.linalg.eigvalsh(M).min() > 1e-6
        Mf = pin.crba(full, data, q)
        np.testing.assert_allclose(M, np.triu(Mf) + np.triu(Mf, 1).T, atol=1e-12)


def test_a_joint_whose_whole_subtree_is_massless_is_still_refused(tmp_path):
    """The knee moves nothing with mass (the shank has none; the hip's massless links still
    pass, they carry the thigh): refused, naming the joint, its link and that nothing beyond
    it has mass."""
    text = _hip().replace(U.link("shank"), '<link name="shank"/>')
    with pytest.raises(ModelLoadError, match=r"link 'shank', moved by joint 'knee', has no "
                       r"<inertial>.*nothing beyond it has mass"):  # fmt: skip
        load_rigid_model(U.write(tmp_path, text))


def _broken_arm(tmp_path):
    """The paper arm with link 2's and link 3's inertias against the triangle inequality."""
    import re

    text = paper_urdf_path().read_text()
    for name, moments in (("link2", ("0.1", "0.1", "0.5")), ("link3", ("0.2", "0.01", "0.3"))):
        new = 'ixx="{}" iyy="{}" izz="{}" ixy="0" ixz="0" iyz="0"/>'.format(*moments)
        text, k = re.subn(rf'(<link name="{name}">.*?<inertia )[^/]*/>', rf"\g<1>{new}", text,
                          count=1, flags=re.S)  # fmt: skip
        assert k == 1
    return U.write(tmp_path, text, "bad.urdf")


def test_an_impossible_inertia_is_refused_on_every_load_path(tmp_path):
    """The triangle inequality of principal moments holds for a URDF path, a pin.Model and a
    RobotWrapper of the same arm alike: one rule, one message naming every offending body and
    the option that repairs them."""
    model = pin.buildModelFromUrdf(str(paper_urdf_path()))
    assert fj.load_robot(model).n == 3  # the good arm loads either way
    path = _broken_arm(tmp_path)
    bad = pin.buildModelFromUrdf(str(path))
    for source in (str(path), bad, pin.RobotWrapper(bad)):
        with pytest.raises(fj.ModelLoadError) as e:
            fj.load_robot(source)
        text = str(e.value)
        assert "2 inertia(s)" in text and text.count("triangle inequality") == 2, text
        assert "'link2'" in text and "'link3'" in text and "--repair-inertia" in text, text
        assert "'link1'" not in text, text


def test_the_repair_is_the_nearest_consistent_inertia():
    """consistent_inertia against closed forms: on a broken triangle inequality
    p3 > p1 + p2 it raises p1 and p2 by (p3 - p1 - p2)/2 each about the same axes; the result
    is consistent; no consistent inertia is nearer in the Frobenius norm of the second
    moments S = tr(I)/2 - I (random consistent ones, and the one-sided optimum of SciPy);
    a consistent inertia is left as it is."""
    from scipy.optimize import minimize
    from scipy.spatial.transform import Rotation

    from fjrobots.model.urdf import consistent_inertia, inertia_problem

    def second_moments(inertia):
        return 0.5 * np.trace(inertia) * np.eye(3) - inertia

    rng = np.random.default_rng(7)
    for _ in range(20):
        R = Rotation.random(random_state=rng).as_matrix()
        p1, p2 = np.sort(rng.uniform(0.01, 1.0, 2))
        p = np.array([p1, p2, (p1 + p2) * rng.uniform(1.01, 3.0)])
        inertia = R @ np.diag(p) @ R.T
        assert inertia_problem(inertia) is not None
        d = p[2] - p[0] - p[1]
        new = consistent_inertia(inertia)
        np.testing.assert_allclose(new, R @ np.diag(p + [d / 2, d / 2, 0]) @ R.T, atol=1e-12)
        assert inertia_problem(new) is None
        best = np.linalg.norm(second_moments(new - inertia))
        assert best == pytest.approx(d / 2)
        for _ in range(50):  # random consistent inertias: none is nearer
            A = rng.normal(size=(3, 3))
            S = A @ A.T * rng.uniform(0, 1) + second_moments(new)
            other = np.trace(S) * np.eye(3) - S
            assert np.linalg.norm(second_moments(other - inertia)) >= best - 1e-12
        # the least raise of the moments (no moment lowered) that restores the inequality
        opt = minimize(lambda x: x @ x, np.ones(3), bounds=[(0, None)] * 3, method="SLSQP",
                       constraints={"type": "ineq", "fun": lambda x: x[0] + x[1] - x[2] - d})
        assert np.linalg.norm(opt.x) == pytest.approx(d / np.sqrt(2), rel=1e-6)
    good = np.diag([0.3, 0.4, 0.5])
    np.testing.assert_allclose(consistent_inertia(good), good, atol=1e-15)


def test_the_repair_option_loads_every_path_alike_and_records_each_link(tmp_path):
    """With repair_inertia the broken arm loads on every path with the same repaired
    inertias (the closed form's), one note per link; the caller's pin.Model is left alone;
    the run's metadata records the notes and the spec that reloads it."""
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.ideal import run_metadata

    path = _broken_arm(tmp_path)
    bad = pin.buildModelFromUrdf(str(path))
    before = bad.inertias[2].inertia.copy()
    loaded = [fj.load_robot(s, repair_inertia=True) for s in (str(path), bad,
                                                               pin.RobotWrapper(bad))]
    np.testing.assert_array_equal(bad.inertias[2].inertia, before)
    want = {2: np.diag([0.25, 0.25, 0.5]), 3: np.diag([0.245, 0.055, 0.3])}
    for robot in loaded:
        for j, inertia in want.items():
            np.testing.assert_allclose(robot.rigid.model.inertias[j].inertia, inertia,
                                       atol=1e-12)  # fmt: skip
        notes = [n for n in robot.rigid.notes if "repaired" in n]
        assert len(notes) == 2 and "'link2'" in notes[0] and "'link3'" in notes[1], notes
    meta = run_metadata(default_scenario(loaded[0], t_final=0.1))
    assert meta["robot_spec"]["repair_inertia"] is True
    assert sum("repaired" in n for n in meta["robot_notes"]) == 2
    assert load_rigid_model(**{k: v for k, v in meta["robot_spec"].items()
                               if k != "urdf"}).model.inertias[3].mass > 0  # fmt: skip


def test_the_repair_option_on_the_command_line_and_in_a_scenario_file(tmp_path, capfd):
    from fjrobots.cli import main
    from fjrobots.simulation.scenario_file import load_scenario_file

    path = _broken_arm(tmp_path)
    assert main(["inspect", str(path)]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "'link3'" in err and "--repair-inertia" in err, err
    assert main(["inspect", str(path), "--repair-inertia"]) == 0
    assert capfd.readouterr().out.count("repaired") == 2
    toml = tmp_path / "s.toml"
    toml.write_text('[robot]\nsource = "bad.urdf"\nrepair_inertia = true\n')
    assert load_scenario_file(toml).scenario.robot.n == 3


def test_pybullet_xarm6_loads_only_with_the_repair():
    """pybullet's xArm6: link2 and link3 break the triangle inequality (0.7 % and 16 % of
    the other two moments' sum); refused naming both and the option, loaded with it."""
    pybullet_data = pytest.importorskip("pybullet_data")
    from pathlib import Path

    path = Path(pybullet_data.getDataPath(), "xarm", "xarm6_robot.urdf")
    with pytest.raises(ModelLoadError, match=r"'link2'.*'link3'.*--repair-inertia"):
        load_robot(str(path))
    robot = load_robot(str(path), repair_inertia=True)
    assert robot.n == 6 and sum("repaired" in n for n in robot.rigid.notes) == 2


def test_a_deeply_nested_file_is_one_line(tmp_path):
    """200 000 nested elements: refused in one line before any recursive walk of the tree."""
    path = tmp_path / "deep.urdf"
    path.write_text('<robot name="x">' + "<a>" * 200_000 + "</a>" * 200_000 + "</robot>")
    with pytest.raises(ModelLoadError, match="nests elements more than 64 deep"):
        fj.load_robot(str(path))


def _gripper(dynamics: str = "") -> str:
    return U.gripper(dynamics)


def test_coulomb_friction_is_named_once_at_load_on_every_path(tmp_path):
    """<dynamics friction> is not modelled: said in one warning and one note (inspect lists
    it) on the URDF and pin.Model paths; damping is taken as F; attributes that are not URDF
    are named as ignored; no friction, no word."""
    from fjrobots.cli.inspect import describe

    path = U.write(tmp_path, _gripper('<dynamics damping="0.3" friction="0.7" K="5"/>'))
    lock = {"ja": 0.0, "jb": 0.1}
    for source in (str(path), pin.buildModelFromUrdf(str(path))):
        with pytest.warns(UserWarning, match=r"friction> \(Coulomb\) is not modelled.*j1=0\.7"):
            robot = load_robot(source, lock=lock)
        assert sum("Coulomb" in n for n in robot.rigid.notes) == 1
        np.testing.assert_allclose(robot.F, [0.3])
    text = describe(str(path), lock=lock)
    assert "j1=0.7" in text and "not URDF, ignored: K" in text, text
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plain = load_robot(str(U.write(tmp_path, _gripper('<dynamics damping="0.3"/>'))),
                           lock=lock)  # fmt: skip
    assert not any("dynamics" in n for n in plain.rigid.notes)


def test_a_mimic_model_survives_pickling_and_a_mismatch(tmp_path):
    """A copy sent to a worker process has working mimic joints (Pinocchio's serialisation
    loses their extended dimension; the loader's spec restores them), and a mismatch scales
    the follower's body with its leader's factor, the payload on the chain's last body."""
    import pickle

    from fjrobots.model.mismatch import ModelMismatch

    robot = load_robot(str(U.write(tmp_path, _gripper())), tip="fa")
    plant = ModelMismatch(payload=0.5, mass_scale=[1.0, 3.0]).apply(robot)
    m = plant.rigid.model
    jb, ja = m.getJointId("jb"), m.getJointId("ja")
    assert m.inertias[jb].mass == pytest.approx(3.0) and m.inertias[ja].mass == 3.5
    copy = pickle.loads(pickle.dumps(plant.rigid))
    assert [copy.model.joints[j].nvExtended for j in copy.model.mimicking_joints] == [1]
    q, v, tau = np.random.default_rng(1).normal(size=(3, 2))
    np.testing.assert_array_equal(copy.create_dynamics().forward_dynamics(q, v, tau),
                                  plant.rigid.create_dynamics().forward_dynamics(q, v, tau))


def test_a_mimic_joint_is_locked_with_a_locked_leader(tmp_path):
    """A locked leader: its mimic is locked at multiplier * value + offset."""
    path = U.write(tmp_path, _gripper())
    m = load_rigid_model(str(path), lock={"ja": 0.05})
    assert any("'jb' locked at 0" in n for n in m.notes), m.notes  # -2 * 0.05 + 0.1 = 0
    m = load_rigid_model(str(path), lock={"ja": 0.2})
    assert any("'jb' locked at -0.3" in n for n in m.notes), m.notes


def _eliminated(path, rigid, follower: str, leader: str, mult: float, off: float):
    """The full model of ``path`` read without its mimic tag (every joint independent) and
    q_full(q) = G q + c: the controlled joints' coordinates, the follower's mult * q_leader +
    off. The dynamics of the follower's dof eliminated by hand: M_r = G^T M G,
    nle_r = G^T nle(q_full, G v)."""
    full = pin.buildModelFromUrdf(str(path))
    G, c = np.zeros((full.nv, rigid.nv)), np.zeros(full.nv)
    for k, name in enumerate(rigid.joint_names):
        G[full.idx_vs[full.getJointId(name)], k] = 1.0
    i = full.idx_vs[full.getJointId(follower)]
    G[i, rigid.joint_names.index(leader)], c[i] = mult, off
    data = full.createData()

    def terms(q, v):
        M = pin.crba(full, data, G @ q + c)
        M = np.triu(M) + np.triu(M, 1).T
        return G.T @ M @ G, G.T @ pin.nonLinearEffects(full, data, G @ q + c, G @ v)

    return terms


@pytest.mark.parametrize("case", ["branch", "serial"])
def test_a_mimic_joint_follows_its_controlled_leader_in_the_dynamics(tmp_path, case):
    """A mimic joint whose leader is controlled follows it: the model's M, nle, G, inverse and
    forward dynamics equal those of the same robot without mimic joints, the follower's dof
    eliminated by hand (q_follower = multiplier * q_leader + offset), at random states.
    "branch": finger b of a gripper mimics finger a (-2, 0.1), on the chain to finger a;
    "serial": j2 mimics j1 (2, 0.1) in the middle of the chain."""
    if case == "branch":
        path, kw, mimic = U.write(tmp_path, _gripper()), {"tip": "fa"}, ("jb", "ja", -2, 0.1)
        names = ("j1", "ja")
    else:
        path, kw, mimic = U.write(tmp_path, _mimic_serial()), {}, ("j2", "j1", 2, 0.1)
        names = ("j1", "j3")
    rigid = load_rigid_model(str(path), **kw)
    assert rigid.joint_names == names and rigid.has_mimic
    assert any(f"'{mimic[0]}' follows '{mimic[1]}'" in n for n in rigid.notes)
    terms = _eliminated(path, rigid, *mimic)
    dyn, rng = rigid.create_dynamics(), np.random.default_rng(3)
    for q in random_q(rigid, rng):
        v, a, tau = rng.normal(size=(3, rigid.nv))
        M, nle = terms(q, v)
        np.testing.assert_allclose(dyn.mass_matrix(q), M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(dyn.nonlinear_effects(q, v), nle, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(dyn.gravity(q), terms(q, 0 * v)[1], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(dyn.inverse_dynamics(q, v, a), M @ a + nle, rtol=1e-12,
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(dyn.forward_dynamics(q, v, tau),
                                   np.linalg.solve(M, tau - nle), rtol=1e-10, atol=1e-12)
        C, h = dyn.coriolis_matrix(q, v), 1e-6  # Ṁ - 2C skew, Ṁ from the eliminated M
        M_dot = (terms(q + h * v, v)[0] - terms(q - h * v, v)[0]) / (2 * h)
        np.testing.assert_allclose(C @ v + dyn.gravity(q), nle, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(M_dot - 2 * C, -(M_dot - 2 * C).T, atol=1e-7)


DATA = Path(__file__).parent / "data"


def _same_model(a, b, *, velocity: bool = True) -> None:
    """Two rigid models alike: joints (kind, axis, placement), limits, masses, centres of
    mass, inertias, and M(q), G(q) at random poses."""
    ma, mb = a.model, b.model
    assert a.joint_names == b.joint_names
    for j in range(1, ma.njoints):
        assert ma.joints[j].shortname() == mb.joints[j].shortname()
        np.testing.assert_allclose(ma.jointPlacements[j].homogeneous,
                                   mb.jointPlacements[j].homogeneous, atol=1e-12)  # fmt: skip
        for attr in ("mass", "lever", "inertia"):
            np.testing.assert_allclose(getattr(ma.inertias[j], attr),
                                       getattr(mb.inertias[j], attr), atol=1e-12)  # fmt: skip
    limits = ["lowerPositionLimit", "upperPositionLimit", "effortLimit", "damping"]
    for attr in limits + (["velocityLimit"] if velocity else []):
        np.testing.assert_allclose(getattr(ma, attr), getattr(mb, attr), atol=1e-12)
    da, db = a.create_dynamics(), b.create_dynamics()
    for q in random_q(a, np.random.default_rng(3)):
        np.testing.assert_allclose(da.mass_matrix(q), db.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(da.gravity(q), db.gravity(q), atol=1e-12)


def test_a_xacro_loads_the_model_of_its_urdf_with_find_through_package_dirs(tmp_path, capfd):
    """tests/data/arm.urdf.xacro (a macro included through $(find fjrobots_test_arm)) is the
    paper arm's URDF; without the package's folder it is one line naming --package-dir."""
    from fjrobots.cli import main

    xacro_file = DATA / "arm.urdf.xacro"
    dirs = {"fjrobots_test_arm": str(DATA)}
    _same_model(load_rigid_model(paper_urdf_path()),
                load_rigid_model(str(xacro_file), package_dirs=dirs))  # fmt: skip
    with pytest.raises(ModelLoadError, match=r"\$\(find fjrobots_test_arm\).*--package-dir "
                       r"fjrobots_test_arm=FOLDER"):  # fmt: skip
        load_rigid_model(str(xacro_file))
    assert main(["inspect", str(xacro_file)]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "--package-dir fjrobots_test_arm=FOLDER" in err, err
    assert main(["inspect", str(xacro_file), "--package-dir",
                 f"fjrobots_test_arm={DATA}"]) == 0  # fmt: skip


def test_an_mjcf_loads_the_model_of_its_urdf_and_sdf_is_one_line(tmp_path):
    """tests/data/arm_mjcf.xml (Pinocchio's MJCF reader) is the paper arm's URDF, with its
    visual geometry; MJCF has no velocity limit (inf). An SDF file is refused in one line
    (this Pinocchio build reads none)."""
    import pinocchio

    from fjrobots.cli.inspect import describe

    mjcf = load_rigid_model(str(DATA / "arm_mjcf.xml"))
    _same_model(load_rigid_model(paper_urdf_path()), mjcf, velocity=False)
    assert np.all(np.isinf(mjcf.model.velocityLimit)) and mjcf.visual_model.ngeoms == 3
    assert "joint3  revolute" in describe(str(DATA / "arm_mjcf.xml"))
    sdf = U.write(tmp_path, "<sdf version='1.6'><model name='m'/></sdf>", "m.sdf")
    if not pinocchio.WITH_SDFORMAT:
        with pytest.raises(ModelLoadError, match="reads no SDF"):
            load_rigid_model(str(sdf))


@pytest.mark.parametrize("lock", [None, {"j1": 0.3}])
def test_a_fixed_joint_with_a_mimic_tag_stays_fixed(tmp_path, lock):
    """Some files (TALOS's gripper) tag fixed joints with <mimic>: such a joint does not move,
    whether its leader is controlled or locked, and the chain loads."""
    mimic = '<mimic joint="j1" multiplier="2" offset="0.1"/>'
    text = U.robot('<link name="base"/>', U.link("l1"), U.link("l2"), U.link("l3"),
                   U.joint("j1", "base", "l1", z=0.0),
                   U.joint("j2", "l1", "l2", jtype="fixed", extra=mimic),
                   U.joint("j3", "l2", "l3", axis="1 0 0"))  # fmt: skip
    m = load_rigid_model(U.write(tmp_path, text), lock=lock)
    assert m.joint_names == (("j3",) if lock else ("j1", "j3")) and not m.has_mimic
