"""Loading a URDF into a :class:`~fjrobots.model.rigid_body.PinocchioModel`, checked first.

Pinocchio's parser reports broken files with terse C++ errors and accepts some broken models,
so every file is checked here before Pinocchio sees it: XML syntax (with the line), the
``<robot>`` root, links and joints that refer to each other, an ``<inertial>`` with a positive
mass on every link moved by a joint. Mesh files are never opened: dynamics need none.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pinocchio as pin

from fjrobots.exceptions import ModelLoadError
from fjrobots.model.rigid_body import PinocchioModel

__all__ = ["load_urdf", "paper_urdf_path"]

_MOVING = ("revolute", "prismatic", "continuous")


def paper_urdf_path() -> Path:
    """Path of the bundled URDF of the paper's three-link arm (package data of ``fjrobots``)."""
    from importlib import resources

    return Path(str(resources.files("fjrobots").joinpath("data", "three_link_arm.urdf")))


def _parse_xml(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        line, col = e.position
        raise ModelLoadError(
            f"{path} is not well-formed XML (line {line}, column {col}): {e}. "
            "Fix the file, or export it again from its source."
        ) from e
    if root.tag != "robot" or not root.get("name"):
        raise ModelLoadError(
            f"{path} is not a URDF: its root element is <{root.tag}>"
            + ("" if root.tag != "robot" else " without a name attribute")
            + "; a URDF starts with <robot name=\"...\">."
        )
    return root


def check_urdf_tree(root: ET.Element, source: str, *, inertials: bool = True) -> None:
    """Structural checks that Pinocchio skips; raise :class:`ModelLoadError` on the first.

    ``inertials=False`` skips the per-link mass checks (the generic loader in
    :mod:`fjrobots.loading` checks the bodies that stay controlled after locking instead).
    """
    links = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelLoadError(f"{source}: a <link> has no name attribute.")
        if name in links:
            raise ModelLoadError(f"{source}: link {name!r} is defined twice.")
        links[name] = link
    joints = root.findall("joint")
    children = {}
    for j in joints:
        jname, jtype = j.get("name"), j.get("type")
        if not jname:
            raise ModelLoadError(f"{source}: a <joint> has no name attribute.")
        if jtype not in (*_MOVING, "fixed", "floating", "planar"):
            raise ModelLoadError(
                f"{source}: joint {jname!r} has type {jtype!r}; URDF joint types are revolute, "
                "continuous, prismatic, fixed, floating and planar."
            )
        parent, child = j.find("parent"), j.find("child")
        for tag, el in (("parent", parent), ("child", child)):
            if el is None or el.get("link") not in links:
                ref = None if el is None else el.get("link")
                raise ModelLoadError(
                    f"{source}: joint {jname!r} names {tag} link {ref!r}, which is not defined. "
                    f"Defined links: {sorted(links)}."
                )
        if child.get("link") in children:
            raise ModelLoadError(
                f"{source}: link {child.get('link')!r} is the child of two joints "
                f"({children[child.get('link')]!r} and {jname!r}); a URDF must be a tree."
            )
        children[child.get("link")] = jname
        if inertials and jtype in _MOVING:
            _check_inertial(links[child.get("link")], jname, source)


def _check_inertial(link: ET.Element, joint: str, source: str) -> None:
    name = link.get("name")
    inertial = link.find("inertial")
    if inertial is None or inertial.find("mass") is None:
        raise ModelLoadError(
            f"{source}: link {name!r}, moved by joint {joint!r}, has no <inertial> with a <mass>. "
            "Add its mass, centre of mass and inertia (or make the joint fixed)."
        )
    try:
        mass = float(inertial.find("mass").get("value"))
    except (TypeError, ValueError) as e:
        raise ModelLoadError(f"{source}: link {name!r} has a <mass> without a numeric value.") from e
    if not mass > 0.0:
        raise ModelLoadError(
            f"{source}: link {name!r} has mass {mass:g} kg; every moving link needs a mass > 0."
        )


def load_urdf(path: str | os.PathLike) -> PinocchioModel:
    """Load and check a URDF of a serial chain with a fixed base.

    Args:
        path: URDF file. Meshes it names are never opened.

    Raises:
        ModelLoadError: the file is missing, not XML, not a URDF, or structurally broken.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelLoadError(f"URDF file not found: {str(p)!r}. Check the path.")
    root = _parse_xml(p)
    check_urdf_tree(root, str(p))
    xml = ET.tostring(root, encoding="unicode")
    return build_pinocchio_model(xml, source=str(p))


def build_pinocchio_model(xml: str, *, source: str, notes: tuple[str, ...] = ()) -> PinocchioModel:
    """Pinocchio model from checked URDF text; its C++ messages are turned into one line."""
    buf = io.StringIO()
    try:
        with contextlib.redirect_stderr(buf):
            model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as e:
        raise ModelLoadError(f"Pinocchio could not build {source}: {e}") from e
    if model.nv == 0:
        raise ModelLoadError(f"{source} has no revolute or prismatic joint to control.")
    logging.getLogger(__name__).debug("loaded %s: %d joints", source, model.nv)
    return PinocchioModel(model, source=source, notes=notes)
