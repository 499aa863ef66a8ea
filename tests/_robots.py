"""Robots for the gains tests, built directly (the general loader lives on another branch).

``default_reference`` is a copy of the agreed formula of ``fjrobots.reference.default_reference``
(to be replaced by it once that lands).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import fjrobots as fj


def erd_model(name: str) -> fj.PinocchioModel:
    import example_robot_data as erd

    return fj.PinocchioModel(erd.load(name).model, source=f"example-robot-data:{name}")


def ur5() -> fj.PinocchioModel:
    return erd_model("ur5")


def panda_arm() -> fj.PinocchioModel:
    """Panda with both fingers locked at their neutral position."""
    import example_robot_data as erd

    m = erd.load("panda").model
    ids = [m.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    red = pin.buildReducedModel(m, ids, pin.neutral(m))
    return fj.PinocchioModel(red, source="example-robot-data:panda (fingers locked)")


def chain_urdf(n: int = 12) -> str:
    """A serial chain of n revolute joints, axes alternating y / x, links shrinking 10 %."""
    links, joints = ['<link name="base"/>'], []
    for i in range(n):
        length, mass = 0.3 * 0.9**i, 2.0 * 0.85**i
        axis = "0 1 0" if i % 2 == 0 else "1 0 0"
        parent = "base" if i == 0 else f"l{i - 1}"
        z = 0.0 if i == 0 else 0.3 * 0.9 ** (i - 1)
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            '<limit lower="-2.5" upper="2.5" effort="100" velocity="3"/></joint>'
        )
        ixx = mass * length**2 / 12
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 {length / 2}"/>'
            f'<mass value="{mass}"/><inertia ixx="{ixx}" iyy="{ixx}" izz="{mass * 4e-4 / 2}" '
            'ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
    return f'<robot name="chain{n}">' + "".join(links + joints) + "</robot>"


def chain(n: int = 12) -> fj.PinocchioModel:
    return fj.PinocchioModel(pin.buildModelFromXML(chain_urdf(n)), source=f"chain{n}")


def default_reference(rigid) -> fj.SinusoidReference:
    """home + amplitude sin(t + i π / n), amplitude = min(0.2 (upper - lower)/2, 0.3)."""
    n = rigid.nv
    lo = np.asarray(rigid.lower_limits, dtype=float)
    hi = np.asarray(rigid.upper_limits, dtype=float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < 1e10) & (np.abs(hi) < 1e10)
    ok &= (hi - lo) <= 2 * np.pi
    home = np.where(ok, 0.5 * (lo + hi), 0.0)
    amp = np.where(ok, np.minimum(0.2 * (hi - lo) / 2, 0.3), 0.3)
    # sin(x) = cos(x - π/2): SinusoidReference is a cosine.
    return fj.SinusoidReference(
        offset=home, amplitude=amp, omega=1.0, phase=np.arange(n) * np.pi / n - np.pi / 2
    )


def default_scenario(rigid, t_final: float, *, gains=None) -> fj.Scenario:
    """Default J/B/Km, default gains, default reference, at rest on q_d(0), springs loaded."""
    from fjrobots.tuning import default_flexible_joint_parameters, default_gains

    robot = fj.FlexibleJointRobot(rigid, **default_flexible_joint_parameters(rigid))
    ref = default_reference(rigid)
    q0 = ref.sample(0.0).q
    qm0 = q0 + rigid.create_dynamics().gravity(q0) / robot.Km
    return fj.Scenario(
        robot=robot,
        gains=default_gains(robot) if gains is None else gains,
        reference=ref,
        initial=fj.InitialState(q=q0, qm=qm0, observer="measured"),
        t_final=t_final,
        name=f"default gains: {rigid.name}",
    )
