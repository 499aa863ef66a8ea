"""Synthetic serial chains of any length, written as URDF (for tests and studies).

Link i (0-based) is a solid cylinder of length ``link_length`` along its own z axis, hanging
from joint i at its base; joint axes alternate z, y, z, y... (yaw, pitch), so the chain moves
in 3-D. At q = 0 the chain stands straight up. Masses decrease geometrically from
``base_mass`` (link 0) to ``tip_mass`` (the last link), as in real arms whose distal motors
are smaller; radii shrink with the square root of the mass ratio.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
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
    """URDF text of an n-link serial chain with revolute joints.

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
    if int(n_links) != n_links or n_links < 1:
        raise InvalidParameterError(f"n_links is {n_links!r}; it must be an integer >= 1.")
    for label, x in (("link_length", link_length), ("base_mass", base_mass),
                     ("tip_mass", tip_mass), ("base_radius", base_radius),
                     ("joint_range", joint_range)):  # fmt: skip
        if not (np.isfinite(x) and x > 0):
            raise InvalidParameterError(f"{label} is {x!r}; it must be a finite number > 0.")
    n = int(n_links)
    ratio = (tip_mass / base_mass) ** (1.0 / max(n - 1, 1))
    masses = base_mass * ratio ** np.arange(n)
    radii = base_radius * np.sqrt(masses / base_mass)
    beyond = np.cumsum(masses[::-1])[::-1]  # mass carried by each joint

    robot = ET.Element("robot", name=name or f"chain{n}")
    ET.SubElement(robot, "link", name="base_link")
    parent = "base_link"
    for i in range(n):
        link = f"link{i + 1}"
        j = ET.SubElement(robot, "joint", name=f"joint{i + 1}", type="revolute")
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=link)
        z = 0.0 if i == 0 else link_length
        ET.SubElement(j, "origin", xyz=f"0 0 {z:.17g}", rpy="0 0 0")
        ET.SubElement(j, "axis", xyz="0 0 1" if i % 2 == 0 else "0 1 0")
        ET.SubElement(
            j, "limit", lower=f"{-joint_range:.17g}", upper=f"{joint_range:.17g}",
            effort=f"{effort * beyond[i] / beyond[0]:.6g}", velocity=f"{velocity:.6g}",
        )  # fmt: skip
        ET.SubElement(j, "dynamics", damping=f"{damping:.6g}", friction="0")
        m, r, L = masses[i], radii[i], link_length
        ixx = m * (3 * r**2 + L**2) / 12
        izz = m * r**2 / 2
        lk = ET.SubElement(robot, "link", name=link)
        inertial = ET.SubElement(lk, "inertial")
        ET.SubElement(inertial, "origin", xyz=f"0 0 {L / 2:.17g}", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{m:.17g}")
        ET.SubElement(
            inertial, "inertia", ixx=f"{ixx:.17g}", ixy="0", ixz="0", iyy=f"{ixx:.17g}",
            iyz="0", izz=f"{izz:.17g}",
        )  # fmt: skip
        visual = ET.SubElement(lk, "visual")
        ET.SubElement(visual, "origin", xyz=f"0 0 {L / 2:.17g}", rpy="0 0 0")
        geom = ET.SubElement(visual, "geometry")
        ET.SubElement(geom, "cylinder", radius=f"{r:.6g}", length=f"{L:.17g}")
        parent = link
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_serial_chain_urdf(path: str | os.PathLike, n_links: int, **kwargs) -> Path:
    """Write :func:`serial_chain_urdf` to ``path`` (atomically) and return the path."""
    return atomic_write_text(path, serial_chain_urdf(n_links, **kwargs))
