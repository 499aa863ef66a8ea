"""Synthetic serial chains of any length, written as URDF (for tests and studies).

Link i (0-based) is a solid cylinder of length ``link_length`` along its own z axis, hanging
from joint i at its base; joint axes alternate z, y, z, y... (yaw, pitch), so the chain moves
in 3-D. At q = 0 the chain stands straight up. Masses decrease geometrically from
``base_mass`` (link 0) to ``tip_mass`` (the last link), as in real arms whose distal motors
are smaller; radii shrink with the square root of the mass ratio.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fjrobots._io import atomic_write_text
from fjrobots.exceptions import InvalidParameterError

__all__ = ["serial_chain_urdf", "write_serial_chain_urdf"]


def serial_chain_urdf(
    n_links: int,
    *,
    link_length: float = 0.2,
    base_mass: float = 4.0,
    tip_mass: float = 0.4,
    base_radius: float = 0.05,
    joint_range: float = np.pi,
    effort: float = 200.0,
    velocity: float = 3.0,
    damping: float = 0.0,
    name: str | None = None,
) -> str:
    """URDF text of an n-link serial chain with revolute joints (written by yourdfpy).

    Args:
        n_links: Number of links = number of revolute joints, >= 1.
        link_length: Length of every link [m].
        base_mass: Mass of the first link [kg].
        tip_mass: Mass of the last link [kg] (masses in between are geometric).
        base_radius: Radius of the first link's cylinder [m].
        joint_range: Joint limits are ±joint_range [rad].
        effort: ``<limit effort>`` [N m] of the first joint; scaled with the mass beyond it.
        velocity: ``<limit velocity>`` [rad/s].
        damping: ``<dynamics damping>`` [N m s/rad] of every joint.
        name: Robot name (default ``chain<n_links>``).
    """
    import yourdfpy as ud

    if int(n_links) != n_links or n_links < 1:
        raise InvalidParameterError(f"n_links is {n_links!r}; it must be an integer >= 1.")
    for label, x in (("link_length", link_length), ("base_mass", base_mass),
                     ("tip_mass", tip_mass), ("base_radius", base_radius),
                     ("joint_range", joint_range)):  # fmt: skip
        if not (np.isfinite(x) and x > 0):
            raise InvalidParameterError(f"{label} is {x!r}; it must be a finite number > 0.")
    n, L = int(n_links), float(link_length)
    masses = base_mass * ((tip_mass / base_mass) ** (1.0 / max(n - 1, 1))) ** np.arange(n)
    radii = base_radius * np.sqrt(masses / base_mass)
    beyond = np.cumsum(masses[::-1])[::-1]  # mass carried by each joint
    links, joints = [ud.Link(name="base_link")], []
    for i in range(n):
        parent = links[-1].name
        links.append(_cylinder_link(ud, f"link{i + 1}", float(masses[i]), float(radii[i]), L))
        joints.append(ud.Joint(
            name=f"joint{i + 1}", type="revolute", parent=parent, child=f"link{i + 1}",
            origin=_translation(0.0 if i == 0 else L), axis=np.array([0.0, 0, 1] if i % 2 == 0
                                                                     else [0.0, 1, 0]),
            limit=ud.Limit(effort=float(effort * beyond[i] / beyond[0]), velocity=velocity,
                           lower=-joint_range, upper=joint_range),
            dynamics=ud.Dynamics(damping=damping, friction=0.0)))  # fmt: skip
    robot = ud.Robot(name=name or f"chain{n}", links=links, joints=joints)
    from lxml import etree

    tree = ud.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml()
    return etree.tostring(tree, pretty_print=True, xml_declaration=True,
                          encoding="UTF-8").decode()  # fmt: skip


def _translation(z: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = z
    return T


def _cylinder_link(ud, name: str, m: float, r: float, L: float):
    """A solid cylinder of mass m [kg], radius r and length L [m] along z from the joint."""
    ixx, izz = m * (3 * r**2 + L**2) / 12, m * r**2 / 2
    return ud.Link(
        name=name,
        inertial=ud.Inertial(origin=_translation(L / 2), mass=m,
                             inertia=np.diag([ixx, ixx, izz])),
        visuals=[ud.Visual(origin=_translation(L / 2),
                           geometry=ud.Geometry(cylinder=ud.Cylinder(radius=r, length=L)))],
    )  # fmt: skip


def write_serial_chain_urdf(path: str | os.PathLike, n_links: int, **kwargs) -> Path:
    """Write :func:`serial_chain_urdf` to ``path`` (atomically) and return the path."""
    return atomic_write_text(path, serial_chain_urdf(n_links, **kwargs))
