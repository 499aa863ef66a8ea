"""Synthetic serial chains for benchmarks: n revolute joints, axes alternating z / y.

Each link is a rod along z of length a = length / n and mass m = mass / n, with the inertia
m a^2 / 12 about all three axes (as if a motor housing made it as thick as it is long): a
thin rod would have almost no inertia about the z joints, which spin it about its own axis.
"""

from __future__ import annotations

import numpy as np

import fjrobots
from fjrobots.model.urdf import build_pinocchio_model


def chain_urdf(n: int, *, length: float = 1.2, mass: float = 4.0) -> str:
    """URDF text of an n-joint chain of total ``length`` [m] and ``mass`` [kg] (uniform rods)."""
    a, m = length / n, mass / n
    ixx = m * a * a / 12.0
    parts = [f'<robot name="chain{n}">', '<link name="base"/>']
    parent = "base"
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        z0 = 0.0 if i == 0 else a
        parts.append(
            f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i + 1}"/><origin xyz="0 0 {z0}"/><axis xyz="{axis}"/>'
            f'<limit lower="-3.14" upper="3.14" effort="100" velocity="10"/></joint>'
            f'<link name="l{i + 1}"><inertial><origin xyz="0 0 {a / 2}"/><mass value="{m}"/>'
            f'<inertia ixx="{ixx}" iyy="{ixx}" izz="{ixx}" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )
        parent = f"l{i + 1}"
    parts.append("</robot>")
    return "".join(parts)


def chain_robot(n: int, **kw) -> fjrobots.FlexibleJointRobot:
    """A flexible-joint chain with the paper's J, B and a stiffer Km = 150 N m/rad."""
    rigid = build_pinocchio_model(chain_urdf(n, **kw), source=f"synthetic chain{n}")
    return fjrobots.FlexibleJointRobot(rigid, J=0.5, B=0.02, Km=150.0)


def chain_reference(n: int) -> fjrobots.SinusoidReference:
    i = np.arange(n)
    return fjrobots.SinusoidReference(
        offset=0.3 * np.cos(i), amplitude=0.3, omega=1.5, phase=0.5 * i
    )


def chain_scenario(n: int = 7, *, Km: float = 15.0, t_final: float = 6.0) -> fjrobots.Scenario:
    """The chain with the paper's J, B, Km (default) and gains, tracking
    :func:`chain_reference` from 0.1 rad off it, observer started from the measured positions."""
    ref = chain_reference(n)
    return fjrobots.Scenario(
        robot=chain_robot(n).replace(Km=Km),
        gains=fjrobots.Gains.paper(),
        reference=ref,
        initial=fjrobots.InitialState(q=np.asarray(ref.sample(0.0).q) + 0.1, observer="measured"),
        t_final=t_final,
        name=f"chain{n}",
    )
