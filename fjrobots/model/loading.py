"""Any serial robot, from a URDF, xacro or MJCF file, an ``example-robot-data`` name or
Pinocchio objects, checked and reduced.

:func:`load_rigid_model` turns a robot description into the rigid-body model of a fixed-base
serial chain whose coordinates are one angle (or length) per controlled joint, and
:func:`load_robot` wraps it into a :class:`~fjrobots.model.plant.FlexibleJointRobot`.

What happens to each kind of joint, before Pinocchio sees the XML:

- ``revolute`` and ``prismatic`` joints are controlled;
- ``fixed`` joints fold into their parent body (Pinocchio does that);
- ``continuous`` joints are rewritten as revolute joints with limits ±:data:`UNBOUNDED_LIMIT`,
  so q is the angle and nq == nv (Pinocchio would otherwise give them two coordinates,
  cos and sin);
- joints named in ``lock`` are frozen at the given position (``pin.buildReducedModel``: the
  bodies they carry stay, rigidly attached, so the dynamics keep their mass);
- a ``mimic`` joint whose leader is controlled follows it (``pin.JointModelMimic``, q_mimic =
  multiplier * q_leader + offset: its body moves in the dynamics, it has no coordinate, motor
  or spring of its own); one whose leader is locked is locked where the mimic rule puts it;
- ``floating`` and ``planar`` joints, floating-base robots and branching trees are refused
  unless a serial chain is chosen with ``root`` (the link fixed to the world) and ``tip``:
  everything above ``root`` is dropped, every other moving joint below ``root`` is locked
  (at the value in ``lock``, else at 0 clipped into its limits) and the notes say which.

A xacro file is expanded to URDF first (:func:`fjrobots.model.urdf.expand_xacro`); an MJCF
file is read by Pinocchio's MJCF reader and goes the way of a ``pin.Model``. Nothing is done
silently: every conversion, lock, drop and inertia repair is recorded in
:attr:`PinocchioModel.notes`. Mesh files are never opened (dynamics need none).
"""

from __future__ import annotations

import copyreg
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from fjrobots._validation import ArrayLike, per_joint
from fjrobots.exceptions import InvalidParameterError, ModelLoadError, first_line
from fjrobots.model.actuators import default_flexible_joint_parameters
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.model.rigid_body import PinocchioModel, independent_joint_names
from fjrobots.model.urdf import (
    MAX_JOINTS,
    check_inertias,
    check_urdf_tree,
    link_inertia,
    parse_xml,
    quiet_stderr,
    set_link_inertia,
)

__all__ = [
    "UNBOUNDED_LIMIT",
    "LoadPlan",
    "RobotAliasWarning",
    "RobotSource",
    "build_model",
    "dynamics_notes",
    "example_robot_names",
    "load_rigid_model",
    "load_robot",
    "is_mjcf",
    "mjcf_models",
    "kinematic_record",
    "model_from_record",
    "pinocchio_record",
    "plan_model",
    "resolve_source",
    "restore_mimic_model",
]

#: Limit given to a continuous joint rebuilt as revolute [rad] (urdfdom rejects "inf").
UNBOUNDED_LIMIT = 1e3 * np.pi

_ONE_DOF = ("revolute", "prismatic", "continuous")
_MULTI_DOF = ("floating", "planar")
_SUFFIXES = (".urdf", ".xml", ".xacro", ".mjcf", ".sdf")
_NO_SDF = ("this Pinocchio build reads no SDF (pin.WITH_SDFORMAT is False). Convert it to "
           "URDF (gz sdf -p, or sdformat_urdf) or MJCF and give that file.")
_ERD_HINT = (
    "install the example-robot-data loaders (pip install 'fjrobots[robots]', i.e. "
    "example-robot-data-loaders) or give the path of a URDF file"
)


# ----------------------------------------------------------------------------------------
# Where the URDF is
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotSource:
    """A resolved robot description.

    Attributes:
        path: The URDF file.
        label: How reports name it: the example-robot-data name or the path.
        robot_name: The example-robot-data name, or ``None`` for a plain file.
        floating_base: True if example-robot-data gives the robot a free-flyer root joint
            (a legged robot, a humanoid, a drone...).
        alias_of: Other example-robot-data names that load the same file, when the file is
            not named after this one (``ur3`` loads the UR5's ``ur5_robot.urdf``); the loader
            notes it and warns.
        package_dirs: ``{NAME: folder}`` of a xacro file's ``$(find NAME)``.
    """

    path: Path
    label: str
    robot_name: str | None = None
    floating_base: bool = False
    alias_of: tuple[str, ...] = ()
    package_dirs: Mapping[str, str] | None = None


def _erd_robots() -> dict:
    try:
        from example_robot_data.robots_loader import ROBOTS
    except ImportError:
        return {}
    return dict(ROBOTS)


def example_robot_names() -> tuple[str, ...]:
    """Names of the robots example-robot-data knows (empty if it is not installed)."""
    return tuple(sorted(_erd_robots()))


def resolve_source(source: str | os.PathLike,
                   package_dirs: Mapping[str, str] | None = None) -> RobotSource:
    """Find the URDF of ``source``: a file path (URDF, xacro or MJCF), or an
    example-robot-data robot name. ``package_dirs``: see :class:`RobotSource`.

    The file is located through the example-robot-data loader classes (their ``path``,
    ``urdf_subpath``, ``urdf_filename``) without building their model.

    Raises:
        ModelLoadError: no such file or robot name (the message lists the known names).
    """
    text = os.fspath(source)
    p = Path(text).expanduser()
    if p.suffix.lower() in (".sdf", ".world") and p.is_file():
        raise ModelLoadError(f"{text}: an SDF file; {_NO_SDF}")
    if p.is_file():
        return RobotSource(path=p, label=str(p), package_dirs=package_dirs)
    looks_like_path = p.suffix.lower() in _SUFFIXES or os.sep in text or "/" in text
    if looks_like_path:
        raise ModelLoadError(f"URDF file not found: {text!r}. Check the path.")
    robots = _erd_robots()
    if not robots:
        raise ModelLoadError(
            f"{text!r} is neither a file nor a robot name that can be looked up: {_ERD_HINT}."
        )
    cls = robots.get(text)
    if cls is None:
        raise ModelLoadError(
            f"{text!r} is neither a URDF file nor an example-robot-data robot. "
            f"Known robot names: {', '.join(sorted(robots))}."
        )
    if not getattr(cls, "urdf_filename", ""):
        raise ModelLoadError(f"example-robot-data describes {text!r} with an SDF file; "
                             f"{_NO_SDF}")  # fmt: skip
    from example_robot_data.utils import getModelPath

    sub = os.path.join(cls.path, cls.urdf_subpath, cls.urdf_filename)
    try:
        base = cls.model_path or getModelPath(sub)
    except OSError as e:
        raise ModelLoadError(
            f"example-robot-data knows {text!r} but its file {sub} is not installed: {e}. "
            "Reinstall example-robot-data."
        ) from e
    path = Path(base, sub).resolve()
    return RobotSource(
        path=path, label=text, robot_name=text, floating_base=bool(cls.free_flyer),
        alias_of=_alias_of(text, cls, robots),
    )


def _alias_of(name: str, cls, robots: Mapping) -> tuple[str, ...]:
    """The other example-robot-data names that load the same file as ``name``, when the file
    is not named after ``name`` (``ur3`` loads ``ur5_robot.urdf``, as ``ur5`` does): the name
    then loads another robot. Empty otherwise."""
    key = (cls.path, cls.urdf_subpath, cls.urdf_filename)
    if name.replace("_", "").lower() in Path(cls.urdf_filename).stem.replace("_", "").lower():
        return ()
    return tuple(sorted(k for k, c in robots.items() if k != name and
                        (c.path, c.urdf_subpath, getattr(c, "urdf_filename", ""))
                        == key))  # fmt: skip


# ----------------------------------------------------------------------------------------
# The URDF tree, and what to do with each joint
# ----------------------------------------------------------------------------------------


@dataclass
class _Tree:
    xml: ET.Element
    source: str
    links: dict[str, ET.Element]
    joints: dict[str, ET.Element]  # by name, document order
    parent_joint: dict[str, str]  # child link -> joint name
    child_joints: dict[str, list[str]]  # link -> joint names
    root: str
    shipped: bool = False  # a file of example-robot-data, loaded by its name

    @classmethod
    def parse(cls, xml: ET.Element, source: str) -> _Tree:
        links = {lk.get("name"): lk for lk in xml.findall("link")}
        joints = {j.get("name"): j for j in xml.findall("joint")}
        parent_joint, child_joints = {}, {name: [] for name in links}
        for name, j in joints.items():
            parent_joint[_child(j)] = name
            child_joints[_parent(j)].append(name)
        roots = [lk for lk in links if lk not in parent_joint]
        if len(roots) != 1:
            raise ModelLoadError(
                f"{source}: a URDF must be one tree with one root link; it has "
                f"{len(roots)} root links: {roots[:10]}."
                + (" A joint must connect them." if roots else " Its joints form a loop.")
            )
        return cls(xml, source, links, joints, parent_joint, child_joints, roots[0])

    def jtype(self, name: str) -> str:
        return self.joints[name].get("type")

    def subtree(self, link: str) -> list[str]:
        """Links below ``link`` (itself included), depth first."""
        out, stack = [], [link]
        while stack:
            lk = stack.pop()
            out.append(lk)
            stack.extend(_child(self.joints[j]) for j in reversed(self.child_joints[lk]))
        return out

    def path_joints(self, root: str, tip: str) -> list[str]:
        """Joints from ``root`` down to ``tip``, in order."""
        out, lk = [], tip
        while lk != root:
            j = self.parent_joint.get(lk)
            if j is None:
                raise ModelLoadError(
                    f"{self.source}: tip link {tip!r} is not below root link {root!r}. "
                    f"The links below {root!r} are: {_names(self.subtree(root))}."
                )
            out.append(j)
            lk = _parent(self.joints[j])
        return out[::-1]

    def limits(self, name: str) -> tuple[float, float]:
        j = self.joints[name]
        if j.get("type") == "continuous":
            return -np.inf, np.inf
        lim = j.find("limit")
        lo = _float_attr(lim, "lower", 0.0, self.source, name)
        hi = _float_attr(lim, "upper", 0.0, self.source, name)
        return lo, hi


def _child(j: ET.Element) -> str:
    return j.find("child").get("link")


def _parent(j: ET.Element) -> str:
    return j.find("parent").get("link")


def _names(items, limit: int = 25) -> str:
    items = list(items)
    shown = ", ".join(repr(x) for x in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def _float_attr(el, attr, default, source, what) -> float:
    if el is None or el.get(attr) is None:
        return default
    try:
        return float(el.get(attr))
    except ValueError as e:
        raise ModelLoadError(
            f"{source}: {attr}={el.get(attr)!r} of {what!r} is not a number."
        ) from e


@dataclass
class LoadPlan:
    """What the loader does with the URDF: the XML Pinocchio will see, and the report.

    Attributes:
        xml: URDF text Pinocchio builds the full model from (continuous joints rebuilt as
            revolute, links above ``root`` dropped).
        source: How reports name the robot.
        controlled: The controlled joints, base to tip.
        locks: One-coordinate joints locked, ``{name: position}`` [rad or m].
        locked_multi: Floating or planar joints locked at their neutral placement.
        original_types: Each kept joint's type in the file.
        notes: What was converted, locked or dropped (one sentence each).
        pinocchio_names: Locked joints renamed in ``xml``, ``{file name: name in xml}``: a
            locked joint named like a link (so100's joint and link ``gripper``) makes
            Pinocchio's model reduction find two frames of that name and stop.
        warnings: What the loader warns about once (notes too): what the plant leaves out.
        mimics: The mimic joints that follow a controlled leader, ``{mimic: leader}``; the
            ``<mimic>`` tag of every other joint is dropped from ``xml`` (it is locked).
    """

    xml: str
    source: str
    controlled: list[str]
    locks: dict[str, float]  # joint -> position, 1-dof joints
    locked_multi: list[str]  # floating/planar joints locked at their neutral placement
    original_types: dict[str, str]
    notes: list[str] = field(default_factory=list)
    pinocchio_names: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    mimics: dict[str, str] = field(default_factory=dict)


def plan_model(
    src: RobotSource,
    lock: Mapping[str, float] | None,
    root: str | None,
    tip: str | None,
    repair_inertia: bool = False,
) -> LoadPlan:
    """Read and check the URDF of ``src`` and decide what to control, lock and drop (see the
    module docstring); nothing is built yet (:func:`build_model` does that).
    ``repair_inertia``: as :func:`load_rigid_model`.

    Raises:
        ModelLoadError, InvalidParameterError: as :func:`load_rigid_model`.
    """
    label = src.label
    xml = parse_xml(src.path, src.package_dirs)
    check_urdf_tree(xml, label)
    tree = _Tree.parse(xml, label)
    tree.shipped = src.robot_name is not None
    notes: list[str] = []
    if src.alias_of:
        notes.append(alias_note(src))
    locks = _user_locks(tree, lock, label)
    user_locks = dict(locks)
    base, kept_links, kept = _choose_root(tree, src, root, tip, locks, notes)
    _follow_mimics(tree, kept, locks, notes)
    locked_multi = _lock_off_chain(tree, base, kept, tip, locks, notes)
    asked = [f"{k}={v:g}" for k, v in user_locks.items() if k in locks]
    if asked:
        notes.insert(0, f"locked as asked: {', '.join(asked)}")
    active = [j for j in kept if tree.jtype(j) != "fixed" and j not in (*locks, *locked_multi)]
    active, mimics = _followers(tree, kept, active, notes)
    # base to tip (the order Pinocchio gives a chain), whatever the order in the file
    depth = {lk: k for k, lk in enumerate(tree.subtree(base))}
    active.sort(key=lambda j: depth[_child(tree.joints[j])])
    _refuse_unsupported(tree, base, kept, kept_links, active, locks)
    _check_inertias(tree, active, repair_inertia, notes)
    original_types = {j: tree.jtype(j) for j in kept}
    friction = {j: _float_attr(tree.joints[j].find("dynamics"), "friction", 0.0, label, j)
                for j in active}  # fmt: skip
    other = sorted({a for j in active for a in getattr(tree.joints[j].find("dynamics"),
                                                       "attrib", {})} - {"damping", "friction"})
    dynamics = dynamics_notes(friction, other)
    notes += dynamics
    xml_text = _pinocchio_xml(tree, base, kept, kept_links, active, notes)
    renamed = _rename_locked_clashes(tree, kept, active)
    if renamed:
        xml_text = ET.tostring(tree.xml, encoding="unicode")
    return LoadPlan(
        xml=xml_text,
        source=label,
        controlled=active,
        locks={k: v for k, v in locks.items() if k in kept},
        locked_multi=locked_multi,
        original_types=original_types,
        notes=notes,
        pinocchio_names=renamed,
        warnings=dynamics[:1] if any(friction.values()) else [],
        mimics=mimics,
    )


def _check_inertias(tree: _Tree, active: list[str], repair: bool, notes: list[str]) -> None:
    """The inertias of what the controlled joints move (:func:`_body_parts`), checked
    (:func:`~fjrobots.model.urdf.check_inertias`); with ``repair`` each impossible one is
    rewritten in ``tree.xml`` and noted."""
    bodies = {lk: link_inertia(tree.links[lk]) for name in active
              for lk in _body_parts(tree, name, active)}  # fmt: skip
    repairs = check_inertias({f"link {lk!r}": v for lk, v in bodies.items() if v is not None},
                             tree.source, repair=repair, shipped=tree.shipped)  # fmt: skip
    for lk in bodies:
        if f"link {lk!r}" in repairs:
            inertia, note = repairs[f"link {lk!r}"]
            set_link_inertia(tree.links[lk], inertia)
            notes.append(note)


def _rename_locked_clashes(tree: _Tree, kept: list[str], active: list[str]) -> dict[str, str]:
    """Rename, in ``tree.xml``, every kept locked joint whose name is also a link's (and the
    mimic tags that name it); returns ``{old: new}``. The controlled joints and every link
    keep their names (``tip=``, frames and reports use them)."""
    used = {el.get("name") for el in tree.xml if el.tag in ("link", "joint")}
    links = {el.get("name") for el in tree.xml if el.tag == "link"}
    renamed: dict[str, str] = {}
    for name in kept:
        if name in active or name not in links or tree.jtype(name) == "fixed":
            continue
        new = f"{name}__joint"
        while new in used:
            new += "_"
        used.add(new)
        renamed[name] = new
    for el in tree.xml:
        if el.tag != "joint":
            continue
        if el.get("name") in renamed:
            el.set("name", renamed[el.get("name")])
        mimic = el.find("mimic")
        if mimic is not None and mimic.get("joint") in renamed:
            mimic.set("joint", renamed[mimic.get("joint")])
    return renamed


def _user_locks(tree: _Tree, lock: Mapping[str, float] | None, label: str) -> dict[str, float]:
    """The user's locks: real one-coordinate joint names, numeric positions inside the limits."""
    moving = [j for j in tree.joints if tree.jtype(j) != "fixed"]
    locks: dict[str, float] = {}
    for name, value in dict(lock or {}).items():
        if name not in tree.joints or tree.jtype(name) == "fixed":
            what = "is fixed already" if name in tree.joints else "does not exist"
            raise ModelLoadError(
                f"{label}: cannot lock joint {name!r}: it {what}. Joints that can be locked: "
                f"{_names(j for j in moving if tree.jtype(j) in _ONE_DOF)}."
            )
        if tree.jtype(name) in _MULTI_DOF:
            raise ModelLoadError(
                f"{label}: joint {name!r} is {tree.jtype(name)}; only one-coordinate joints "
                "can be locked at a value. Choose root below it instead."
            )
        locks[name] = _lock_value(name, value, *tree.limits(name))
    return locks


def _lock_value(name: str, value, lo: float, hi: float) -> float:
    """The value [rad or m] a joint is locked at, checked: a finite number in [lo, hi]."""
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(
            f"lock value of joint {name!r} is {value!r}; it must be a number [rad or m]."
        ) from e
    if not np.isfinite(v) or not lo - 1e-12 <= v <= hi + 1e-12:
        raise InvalidParameterError(
            f"lock value {v:g} of joint {name!r} is outside its limits [{lo:g}, {hi:g}]."
        )
    return v


def _choose_root(tree: _Tree, src: RobotSource, root, tip, locks: dict, notes: list):
    """(base link, links kept, joints kept): the subtree below ``root``; locks above it are
    dropped (noted), a floating base needs a chosen chain."""
    label = src.label
    for what, link in (("root", root), ("tip", tip)):
        if link is not None and link not in tree.links:
            raise ModelLoadError(
                f"{label}: {what} link {link!r} does not exist. Links: {_names(tree.links)}."
            )
    base = root if root is not None else tree.root
    kept_links = set(tree.subtree(base))
    kept = [j for j in tree.joints if _parent(tree.joints[j]) in kept_links]
    if base != tree.root:
        dropped = [lk for lk in tree.links if lk not in kept_links]
        notes.append(
            f"root link {base!r} is fixed to the world; dropped {len(dropped)} link(s) above "
            f"or beside it: {_names(dropped, 8)}"
        )
        for name in list(locks):
            if name not in kept:
                notes.append(f"lock of {name!r} ignored: it is not below root {base!r}")
                del locks[name]
    if src.floating_base:
        if root is None and tip is None:
            raise ModelLoadError(
                f"{label!r} is a floating-base robot (example-robot-data gives it a free-flyer "
                "root joint); fjrobots controls fixed-base serial chains. Choose one: "
                f"tip=LINK (and root=LINK, default {tree.root!r}, which is then fixed to the "
                f"world). End links: {_names(_leaves(tree, base, kept))}."
            )
        notes.append(f"floating base of {label!r} fixed to the world at link {base!r}")
    return base, kept_links, kept


def _follow_mimics(tree: _Tree, kept: list[str], locks: dict, notes: list) -> None:
    """A mimic joint whose leader is locked is locked where the mimic rule puts it (a fixed
    joint with a ``<mimic>`` tag, as some files have, stays fixed)."""
    for name in kept:
        m = tree.joints[name].find("mimic")
        if m is None or name in locks or tree.jtype(name) == "fixed":
            continue
        leader = m.get("joint")
        if leader in locks:
            mult = _float_attr(m, "multiplier", 1.0, tree.source, name)
            off = _float_attr(m, "offset", 0.0, tree.source, name)
            locks[name] = mult * locks[leader] + off
            notes.append(
                f"mimic joint {name!r} locked at {locks[name]:g} with its leader {leader!r}"
            )


def _followers(tree: _Tree, kept: list[str], active: list[str], notes: list):
    """(the moving joints ``active`` but the followers, ``{mimic: leader}`` of the followers):
    the unlocked mimic joints whose leader is controlled (noted). The ``<mimic>`` tag of a
    locked one is dropped from ``tree.xml``, so Pinocchio reads it as an independent joint,
    locked where :func:`_follow_mimics` put it."""
    out: dict[str, str] = {}
    for name in kept:
        m = tree.joints[name].find("mimic")
        if m is not None and tree.jtype(name) == "fixed":
            tree.joints[name].remove(m)  # nothing to follow: a fixed joint does not move
            continue
        if m is None or m.get("joint") not in active:
            if m is not None and name not in active:
                tree.joints[name].remove(m)
            continue
        out[name] = m.get("joint")
        mult = _float_attr(m, "multiplier", 1.0, tree.source, name)
        off = _float_attr(m, "offset", 0.0, tree.source, name)
        notes.append(f"mimic joint {name!r} follows {out[name]!r} (q = {mult:g} q_leader "
                     f"{'+-'[off < 0]} {abs(off):g}): its body moves in the dynamics; it has "
                     "no motor, spring or damping of its own")  # fmt: skip
    return [j for j in active if j not in out], out


def _lock_off_chain(tree: _Tree, base: str, kept, tip, locks: dict, notes: list) -> list[str]:
    """With a ``tip``, lock every moving joint off the chain base -> tip (one-coordinate ones
    at 0 clipped into their limits, added to ``locks``); return the multi-dof ones locked."""
    locked_multi: list[str] = []
    if tip is None:
        return locked_multi
    chain = set(tree.path_joints(base, tip))
    auto = []
    for name in kept:
        jt = tree.jtype(name)
        if jt == "fixed" or name in chain or name in locks:
            continue
        if jt in _MULTI_DOF:
            locked_multi.append(name)
            auto.append(f"{name}=neutral")
        elif tree.joints[name].find("mimic") is not None:
            continue  # it follows its leader, locked or on the chain
        else:
            lo, hi = tree.limits(name)
            locks[name] = float(np.clip(0.0, lo, hi))
            auto.append(f"{name}={locks[name]:g}")
    if auto:
        notes.append(
            f"chain {base!r} -> {tip!r}: locked {len(auto)} joint(s) off the chain: "
            + ", ".join(auto[:12])
            + (f", ... ({len(auto)} in all)" if len(auto) > 12 else "")
        )
    _follow_mimics(tree, kept, locks, notes)
    return locked_multi


def _refuse_unsupported(tree: _Tree, base, kept, kept_links, active, locks) -> None:
    """Refuse what a serial chain of independent joints cannot be: a free joint left
    controlled, a branch, a mimic joint whose leader is not controlled, nothing to control, a
    moving body without mass, a revolute or prismatic joint without limits."""
    label = tree.source
    for name in active:
        jt = tree.jtype(name)
        if jt in _MULTI_DOF:
            child = _child(tree.joints[name])
            raise ModelLoadError(
                f"{label}: joint {name!r} is {jt} (a floating base or a free body); fjrobots "
                f"controls fixed-base serial chains. Pass root={child!r} to fix that link to "
                "the world (and tip=LINK to choose a chain if it branches)."
            )
    mimics = {
        name: tree.joints[name].find("mimic").get("joint")
        for name in active
        if tree.joints[name].find("mimic") is not None
    }
    _refuse_branches(tree, base, kept, active, label)
    for name, leader in mimics.items():
        raise ModelLoadError(
            f"{label}: joint {name!r} mimics {leader!r}, which is not a controlled joint of "
            f"the chain, so it cannot follow it. Lock it (lock={{{name!r}: value}}) or keep "
            "its leader in the chain (root=LINK above it)."
        )
    if not active:
        raise ModelLoadError(
            f"{label}: no revolute, prismatic or continuous joint is left to control"
            + (f" (locked: {_names(locks)})" if locks else "")
            + "."
        )
    for name in active:
        _check_body_mass(tree, name, active, label)
        jt = tree.jtype(name)
        if jt in ("revolute", "prismatic") and tree.joints[name].find("limit") is None:
            raise ModelLoadError(
                f"{label}: {jt} joint {name!r} has no <limit>. Add "
                '<limit lower="..." upper="..." effort="..." velocity="..."/>'
                + (", or make it continuous." if jt == "revolute" else ".")
            )
    for lk in kept_links:
        _check_no_negative_mass(tree.links[lk], label)


def _pinocchio_xml(tree: _Tree, base, kept, kept_links, active, notes: list) -> str:
    """The XML Pinocchio sees: the kept tree, continuous joints rebuilt as revolute (noted)."""
    xml = tree.xml
    converted = []
    for name in kept:
        j = tree.joints[name]
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            lim = j.find("limit")
            if lim is None:
                lim = ET.SubElement(j, "limit", effort="0", velocity="0")
            lim.set("lower", repr(-UNBOUNDED_LIMIT))
            lim.set("upper", repr(UNBOUNDED_LIMIT))
            if name in active:
                converted.append(name)
    if converted:
        notes.append(
            f"continuous joint(s) rebuilt as revolute with limits ±{UNBOUNDED_LIMIT:.6g} rad "
            f"(q is the angle): {', '.join(converted)}"
        )
    if base != tree.root:
        for el in list(xml):
            gone_link = el.tag == "link" and el.get("name") not in kept_links
            gone_joint = el.tag == "joint" and el.get("name") not in kept
            if gone_link or gone_joint:
                xml.remove(el)
    return ET.tostring(xml, encoding="unicode")


def dynamics_notes(friction: Mapping[str, float], other=()) -> list[str]:
    """What the plant takes of the controlled joints' ``<dynamics>``: ``damping`` is the link
    viscous friction F; Coulomb ``friction`` [N m or N] is not modelled (the note says so
    when one is > 0, first); ``other`` attributes (not URDF) are named as ignored."""
    out = []
    dropped = {j: f for j, f in friction.items() if f > 0}
    if dropped:
        out.append("<dynamics friction> (Coulomb) is not modelled, only damping (viscous, F): "
                   + ", ".join(f"{j}={f:g}" for j, f in dropped.items()))  # fmt: skip
    if other:
        out.append(f"<dynamics> attributes that are not URDF, ignored: {', '.join(other)}")
    return out


def alias_note(src: RobotSource) -> str:
    """The note (and warning) for a robot name that loads another robot's file."""
    return (f"robot name {src.label!r} loads {src.path.name}, the file example-robot-data "
            f"also gives {', '.join(repr(a) for a in src.alias_of)}: this is that robot's "
            f"model, not one named {src.label!r}. Give a URDF of the robot you mean.")  # fmt: skip


def _leaves(tree: _Tree, base: str, kept: list[str]) -> list[str]:
    """End links below ``base`` reached through at least one moving joint."""
    out = []
    for lk in tree.subtree(base):
        if tree.child_joints[lk]:
            continue
        j, moving = tree.parent_joint.get(lk), False
        while j is not None and _child(tree.joints[j]) != base:
            moving |= tree.jtype(j) != "fixed"
            j = tree.parent_joint.get(_parent(tree.joints[j]))
        if moving:
            out.append(lk)
    return out


def _refuse_branches(tree: _Tree, base, kept, active, label) -> None:
    """A link with two child subtrees that each hold a controlled joint is a branch point."""
    active_set = set(active)
    has_active: dict[str, bool] = {}
    for lk in reversed(tree.subtree(base)):  # children before parents
        has_active[lk] = any(
            j in active_set or has_active[_child(tree.joints[j])]
            for j in tree.child_joints[lk]
            if j in kept
        )
    for lk in tree.subtree(base):
        branches = [
            j
            for j in tree.child_joints[lk]
            if j in kept and (j in active_set or has_active[_child(tree.joints[j])])
        ]
        if len(branches) >= 2:
            raise ModelLoadError(
                f"{label}: the tree branches at link {lk!r} (joints {_names(branches)}), so it "
                "is not one serial chain. Choose the chain with tip=LINK (and root=LINK); the "
                "joints off it are then locked. End links: "
                f"{_names(_leaves(tree, base, kept))}. Or lock the other branches' joints "
                "with lock={name: value}."
            )


def _link_mass(link: ET.Element, source: str) -> float | None:
    inertial = link.find("inertial")
    if inertial is None or inertial.find("mass") is None:
        return None
    return _float_attr(inertial.find("mass"), "value", None, source, link.get("name"))


def _check_no_negative_mass(link: ET.Element, source: str) -> None:
    m = _link_mass(link, source)
    if m is not None and not m >= 0.0:
        raise ModelLoadError(
            f"{source}: link {link.get('name')!r} has mass {m:g} kg; masses must be > 0 "
            "(fix the <mass value>)."
        )


def _check_body_mass(tree: _Tree, joint: str, active: list[str], source: str) -> None:
    """What a controlled joint moves must have mass.

    The body rigidly attached to the joint (its child link and what hangs on it through fixed
    or locked joints) may be massless when the joint moves massive links further out: a
    3-DoF hip made of three revolute joints has two massless links between them. What matters
    physically is that M(q) is positive definite (the subtree each joint moves has inertia
    about its axis), which :func:`_check_mass_matrix` checks on the built model. Refused here:
    a joint whose whole subtree has no mass."""
    child = _child(tree.joints[joint])
    body = _body_masses(tree, joint, active)
    total = sum(body.values())
    if total > 0.0 or _subtree_mass(tree, child, source) > 0.0:
        return
    m = _link_mass(tree.links[child], source)
    if m is None:
        raise ModelLoadError(
            f"{source}: link {child!r}, moved by joint {joint!r}, has no <inertial> with a "
            "<mass>, and nothing beyond it has mass. Add its mass, centre of mass and inertia, "
            "or lock or fix the joint."
        )
    raise ModelLoadError(
        f"{source}: link {child!r}, moved by joint {joint!r}, has mass {m:g} kg and nothing "
        "beyond it has mass; what a controlled joint moves needs a mass > 0. Fix its "
        "<mass value>, or lock the joint."
    )


def _body_masses(tree: _Tree, joint: str, active: list[str]) -> dict[str, float]:
    """``{link: mass}`` of the body a controlled joint moves: its child link and what hangs on
    it through fixed or locked joints (links without a mass left out)."""
    stack, active_set, body = [_child(tree.joints[joint])], set(active), {}
    while stack:
        lk = stack.pop()
        m = _link_mass(tree.links[lk], tree.source)
        if m is not None:
            _check_no_negative_mass(tree.links[lk], tree.source)
            body[lk] = m
        stack.extend(
            _child(tree.joints[j]) for j in tree.child_joints[lk] if j not in active_set
        )
    return body


def _body_parts(tree: _Tree, joint: str, active: list[str]) -> list[str]:
    """The links of a controlled joint's body whose inertia must be possible: its own link
    and any part weighing 1 % of the body or more (files put placeholder inertias on
    microgram sensor frames)."""
    body = _body_masses(tree, joint, active)
    child, total = _child(tree.joints[joint]), sum(body.values())
    return [lk for lk, m in body.items() if lk == child or m >= 0.01 * total]


def _subtree_mass(tree: _Tree, link: str, source: str) -> float:
    """Total mass [kg] of ``link`` and every link beyond it (through any joint)."""
    total, stack = 0.0, [link]
    while stack:
        lk = stack.pop()
        total += _link_mass(tree.links[lk], source) or 0.0
        stack.extend(_child(tree.joints[j]) for j in tree.child_joints[lk])
    return total


# ----------------------------------------------------------------------------------------
# Building the Pinocchio model
# ----------------------------------------------------------------------------------------


def _full_model(plan: LoadPlan) -> pin.Model:
    try:
        with quiet_stderr():
            return pin.buildModelFromXML(plan.xml, mimic=bool(plan.mimics))
    except (RuntimeError, ValueError) as e:
        raise ModelLoadError(f"Pinocchio could not build {plan.source}: {e}") from e


def _locking(plan: LoadPlan, full: pin.Model) -> tuple[list[int], np.ndarray]:
    """Joint ids to lock and the configuration they are locked at."""
    q_ref = pin.neutral(full)
    def jid(name: str) -> int:
        return full.getJointId(plan.pinocchio_names.get(name, name))

    for name, value in plan.locks.items():
        q_ref[full.idx_qs[jid(name)]] = value
    return [jid(name) for name in (*plan.locks, *plan.locked_multi)], q_ref


def build_model(plan: LoadPlan, spec: dict | None = None) -> PinocchioModel:
    """The reduced Pinocchio model of ``plan`` (locked joints frozen), its mass matrix checked.

    Args:
        spec: The loader's record (:attr:`PinocchioModel.spec`) to store with it.
    """
    full = _full_model(plan)
    ids, q_ref = _locking(plan, full)
    model = pin.buildReducedModel(full, ids, q_ref) if ids else full
    names = independent_joint_names(model)
    if names != plan.controlled or model.nq != model.nv:
        raise ModelLoadError(  # a bug of this loader, not of the file: say so
            f"{plan.source}: internal error, the reduced model has joints {names} "
            f"(nq={model.nq}, nv={model.nv}) instead of {plan.controlled}."
        )
    _check_mass_matrix(model, plan.source)
    return PinocchioModel(model, source=plan.source, notes=tuple(plan.notes), spec=spec)


def _reduce_model(rigid: PinocchioModel):
    """How a :class:`PinocchioModel` pickles (registered with :mod:`copyreg`): as any object,
    but one with mimic joints as its state restored by :func:`restore_mimic_model`: Pinocchio
    4.1's serialisation of a ``JointModelMimic`` loses its extended dimension (``nvExtended``
    -1: the first algorithm run on the copy crashes the process)."""
    if not rigid.has_mimic:
        return object.__reduce_ex__(rigid, 2)
    return restore_mimic_model, (rigid.__getstate__(),)


def restore_mimic_model(state: dict) -> PinocchioModel:
    """A pickled model with mimic joints (:func:`_reduce_model`): its state, the mimic joints
    taken again from the model the loader builds from its ``spec``."""
    rigid = object.__new__(PinocchioModel)
    rigid.__dict__.update(state)
    spec = rigid.spec
    if spec is None:
        raise ModelLoadError(f"Model {rigid.name!r} has mimic joints and no loader record "
                             "(spec): Pinocchio cannot copy it.")  # fmt: skip
    keys = ("lock", "root", "tip", "repair_inertia", "package_dirs")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # said when the model was loaded
        fresh = load_rigid_model(spec["urdf"], **{k: spec.get(k) for k in keys}).model
    for j in rigid.model.mimicking_joints:
        rigid.model.joints[j] = fresh.joints[j]
    return rigid


copyreg.pickle(PinocchioModel, _reduce_model)


def load_model_xml(spec: Mapping) -> tuple[pin.Model, str, Path, list[int], np.ndarray]:
    """What :func:`load_rigid_model` builds for ``spec`` (a ``PinocchioModel.spec``), before
    locking: the full Pinocchio model, the URDF text it was built from (continuous joints
    rewritten), the URDF file, the joint ids to lock and the configuration to lock them at.
    For playback, which needs the geometry of exactly the model that was simulated."""
    src = resolve_source(spec.get("urdf") or spec["source"], spec.get("package_dirs"))
    plan = plan_model(src, spec.get("lock") or None, spec.get("root"), spec.get("tip"),
                      bool(spec.get("repair_inertia")))  # fmt: skip
    full = _full_model(plan)
    ids, q_ref = _locking(plan, full)
    return full, plan.xml, src.path, ids, q_ref


def _check_mass_matrix(model: pin.Model, source: str) -> None:
    """M(q) must be positive definite: refuse bodies whose inertia about the axis is 0."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    with np.errstate(invalid="ignore"):  # -inf + inf of an unlimited joint: not chosen
        q = np.where(np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 2 * np.pi), (lo + hi) / 2, 0.0)
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    w, V = np.linalg.eigh(M)
    if not w[0] > 1e-12 * max(w[-1], 1e-300):
        i = int(np.argmax(np.abs(V[:, 0])))
        raise ModelLoadError(
            f"{source}: the mass matrix is singular at q = {np.array2string(q, precision=3)} "
            f"(smallest eigenvalue {w[0]:.3g} kg m^2): what joint "
            f"{independent_joint_names(model)[i]!r} moves "
            "(its link and everything beyond it) has no inertia about its axis. Give those "
            "links an inertia, or lock the joint."
        )


def _is_pinocchio(source) -> bool:
    return isinstance(source, pin.Model) or isinstance(getattr(source, "model", None), pin.Model)


def is_mjcf(path: Path) -> bool:
    """True if ``path`` is an MJCF file (its root element is ``<mujoco>``)."""
    if path.suffix.lower() not in (".xml", ".mjcf"):
        return False
    try:
        return next(ET.iterparse(path, events=("start",)))[1].tag == "mujoco"
    except (ET.ParseError, StopIteration):
        return False


def mjcf_models(path: Path) -> tuple[pin.Model, pin.GeometryModel]:
    """The model and visual model Pinocchio's MJCF reader builds from ``path`` (meshes read
    by its geometry reader)."""
    try:
        with quiet_stderr():
            model = pin.buildModelFromMJCF(str(path))
            visual = pin.buildGeomFromMJCF(model, str(path), pin.GeometryType.VISUAL)
    except (RuntimeError, ValueError) as e:
        raise ModelLoadError(f"Pinocchio could not read the MJCF file {path}: {e}") from e
    return model, visual


def _from_pinocchio(source, visual_model, lock, root, tip, repair,
                    label: str | None = None) -> PinocchioModel:  # fmt: skip
    """A PinocchioModel from a ``pin.Model`` or a ``RobotWrapper`` (and its visual model):
    the named joints locked (``pin.buildReducedModel``, geometry too), then checked to be a
    fixed-base serial chain of one-coordinate joints."""
    model = source if isinstance(source, pin.Model) else source.model
    if visual_model is None and not isinstance(source, pin.Model):
        visual_model = getattr(source, "visual_model", None)
    label = label or f"Pinocchio model {model.name!r}"
    if root is not None or tip is not None:
        raise InvalidParameterError(
            f"{label}: root/tip choose a chain in a URDF; for a Pinocchio model, lock the "
            "joints off the chain (lock={name: value}) or reduce the model yourself."
        )
    if visual_model is not None and not isinstance(visual_model, pin.GeometryModel):
        raise InvalidParameterError(
            f"visual_model is a {type(visual_model).__name__}; it must be a pin.GeometryModel."
        )
    notes, ids = [], []
    q_ref = pin.neutral(model)
    for name, value in dict(lock or {}).items():
        if not model.existJointName(name):
            raise ModelLoadError(f"{label}: cannot lock joint {name!r}: it does not exist. "
                                 f"Joints: {_names(model.names[1:])}.")  # fmt: skip
        jid = model.getJointId(name)
        if model.nqs[jid] != 1:
            raise ModelLoadError(f"{label}: joint {name!r} has {model.nqs[jid]} coordinates; "
                                 "only 1-coordinate joints can be locked at a value.")  # fmt: skip
        i = model.idx_qs[jid]
        q_ref[i] = _lock_value(name, value, model.lowerPositionLimit[i],
                              model.upperPositionLimit[i])  # fmt: skip
        ids.append(jid)
    if ids:
        asked = ", ".join(f"{k}={float(v):g}" for k, v in lock.items())
        notes.append(f"locked as asked: {asked}")
        if visual_model is not None:
            model, visual_model = pin.buildReducedModel(model, visual_model, ids, q_ref)
        else:
            model = pin.buildReducedModel(model, ids, q_ref)
    _check_pinocchio_chain(model, label)
    model = pin.Model(model)  # a repair must not change the caller's model
    bodies = {_body_name(model, j): j for j in range(1, model.njoints)
              if model.inertias[j].mass > 0}  # fmt: skip
    repairs = check_inertias({k: model.inertias[j].inertia for k, j in bodies.items()}, label,
                             repair=repair)  # fmt: skip
    for what, (inertia, note) in repairs.items():
        Y = model.inertias[bodies[what]]
        model.inertias[bodies[what]] = pin.Inertia(Y.mass, Y.lever, inertia)
        notes.append(note)
    dropped = dynamics_notes(dict(zip(model.names[1:], model.friction)))
    notes += dropped
    for text in dropped:
        warnings.warn(text, stacklevel=3)
    _check_mass_matrix(model, label)
    return PinocchioModel(model, source=label, notes=tuple(notes), spec=None,
                          visual_model=visual_model)  # fmt: skip


def _body_name(model: pin.Model, jid: int) -> str:
    """How messages name the body joint ``jid`` moves: its link (the first body frame on the
    joint) and the joint."""
    links = [f.name for f in model.frames if f.parentJoint == jid and f.type == pin.BODY]
    return (f"link {links[0]!r} (the body of joint {model.names[jid]!r})" if links
            else f"the body of joint {model.names[jid]!r}")


def _check_pinocchio_chain(model: pin.Model, label: str) -> None:
    """One coordinate per joint (revolute or prismatic), each joint the child of the previous."""
    if model.njoints < 2:
        raise ModelLoadError(f"{label}: no joint is left to control.")
    for jid in range(1, model.njoints):
        name, kind = model.names[jid], model.joints[jid].shortname()
        if model.nqs[jid] != 1 or model.nvs[jid] != 1:
            raise ModelLoadError(
                f"{label}: joint {name!r} is a {kind} ({model.nqs[jid]} coordinates); fjrobots "
                "controls chains of one-coordinate joints. Lock it (lock={name: value}) or load "
                "the robot from its URDF (continuous joints are rewritten there)."
            )
        if model.parents[jid] != jid - 1:
            raise ModelLoadError(
                f"{label}: joint {name!r} hangs from {model.names[model.parents[jid]]!r}, not "
                f"from {model.names[jid - 1]!r}: the model branches. Lock the joints off the "
                "chain (lock={name: value})."
            )


_MESH_SUFFIXES = (".dae", ".stl", ".obj")


def _shape_record(geometry) -> dict | None:
    """A coal primitive as {"type", dimensions}; ``None`` for a mesh or anything else."""
    import coal

    kinds = {coal.Box: ("box", lambda g: {"half": g.halfSide.tolist()}),
             coal.Sphere: ("sphere", lambda g: {"radius": g.radius}),
             coal.Cylinder: ("cylinder", lambda g: {"radius": g.radius, "half": g.halfLength}),
             coal.Capsule: ("capsule", lambda g: {"radius": g.radius, "half": g.halfLength}),
             coal.Cone: ("cone", lambda g: {"radius": g.radius, "half": g.halfLength}),
             coal.Ellipsoid: ("ellipsoid", lambda g: {"radii": g.radii.tolist()})}  # fmt: skip
    for cls, (name, dims) in kinds.items():
        if type(geometry) is cls:
            return {"type": name, **dims(geometry)}
    return None


def _shape(rec: dict):
    import coal

    t = rec["type"]
    if t == "box":
        return coal.Box(*(2 * np.asarray(rec["half"], float)))
    if t == "sphere":
        return coal.Sphere(rec["radius"])
    if t == "ellipsoid":
        return coal.Ellipsoid(*rec["radii"])
    cls = {"cylinder": coal.Cylinder, "capsule": coal.Capsule, "cone": coal.Cone}[t]
    return cls(rec["radius"], 2 * rec["half"])


def pinocchio_record(rigid) -> dict | None:
    """A JSON-ready record of a model given as Pinocchio objects (``rigid.visual_model`` set):
    the kinematic model (:func:`kinematic_record`) and each visual object's frame,
    placement, primitive shape or mesh file, scale and colour, so that a saved result can be
    played back without the objects. ``None`` for a model without a visual model."""
    visual = getattr(rigid, "visual_model", None)
    if visual is None:
        return None
    objs = []
    for g in visual.geometryObjects:
        shape = _shape_record(g.geometry)
        mesh = "" if shape is not None else str(g.meshPath)
        if shape is None and not mesh.lower().endswith(_MESH_SUFFIXES):
            continue  # neither a primitive nor a mesh file: not drawable from a record
        objs.append({"name": g.name, "joint": int(g.parentJoint), "frame": int(g.parentFrame),
                     "placement": g.placement.homogeneous.tolist(), "shape": shape,
                     "mesh": mesh, "scale": g.meshScale.tolist(), "color": g.meshColor.tolist(),
                     "override_material": bool(g.overrideMaterial)})  # fmt: skip
    return {"kinematics": kinematic_record(rigid.model), "visuals": objs}


#: The one-coordinate joints a record may name, and how to rebuild each from its axis.
_RECORD_JOINTS = {
    **{f"JointModel{k}{a}": getattr(pin, f"JointModel{k}{a}") for k in ("R", "P") for a in "XYZ"},
    "JointModelRevoluteUnaligned": pin.JointModelRevoluteUnaligned,
    "JointModelPrismaticUnaligned": pin.JointModelPrismaticUnaligned,
}
_FRAME_TYPES = dict(pin.FrameType.names)
#: Most joints, frames and visual objects a record may describe (as many joints as a URDF may
#: move; example-robot-data's largest robot has about 300 frames and 100 visuals).
RECORD_LIMITS = {"joints": MAX_JOINTS, "frames": 5000, "visuals": 2000}


def _record_size_problem(record) -> str | None:
    """What makes ``record`` (a :func:`pinocchio_record`) too big or not a record of lists,
    counted before anything is built from it; ``None`` if nothing does."""
    if not isinstance(record.get("kinematics"), Mapping):
        return "its 'kinematics' is not a table"
    lists = {"joints": record["kinematics"].get("joints"),
             "frames": record["kinematics"].get("frames"), "visuals": record.get("visuals")}
    for what, items in lists.items():
        if not isinstance(items, list):
            return f"its {what} are not a list"
        if len(items) > RECORD_LIMITS[what]:
            return f"it has {len(items)} {what}; at most {RECORD_LIMITS[what]} are read"
    return None


def kinematic_record(model: pin.Model) -> dict:
    """The kinematic tree and inertias of ``model`` as plain numbers and names, read back by
    :func:`model_from_record`. It replaces Pinocchio's own serialisation (a Boost archive,
    which is not meant to be read from files a user did not write: a result file may come from
    anyone)."""
    joints = []
    for jid in range(1, model.njoints):
        j, Y = model.joints[jid], model.inertias[jid]
        kind = j.shortname()
        joints.append({"name": model.names[jid], "parent": int(model.parents[jid]), "type": kind,
                       "axis": np.asarray(j.extract().axis, float).tolist()
                       if "Unaligned" in kind else None,
                       "placement": model.jointPlacements[jid].homogeneous.tolist(),
                       "inertia": [float(Y.mass), Y.lever.tolist(), Y.inertia.tolist()]})
    frames = [{"name": f.name, "joint": int(f.parentJoint), "frame": int(f.parentFrame),
               "type": str(f.type).rsplit(".", 1)[-1],
               "placement": f.placement.homogeneous.tolist()}
              for f in list(model.frames)[1:]]  # fmt: skip
    return {"name": model.name, "joints": joints, "frames": frames}


def _se3(value) -> pin.SE3:
    """An SE3 from a 4 x 4 homogeneous list whose rotation is orthonormal."""
    H = np.asarray(value, float)
    if H.shape != (4, 4) or not np.all(np.isfinite(H)):
        raise ValueError("a placement is not a finite 4 x 4 matrix")
    R = H[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("a placement's rotation is not a rotation")
    return pin.SE3(R, H[:3, 3])


def _unit_axis(value, jid: int) -> np.ndarray:
    """A joint's axis: three finite numbers of norm 1 (a record writes Pinocchio's unit axis)."""
    axis = np.asarray(value, float)
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or abs(
            np.linalg.norm(axis) - 1.0) > 1e-6:  # fmt: skip
        raise ValueError(f"joint {jid} has axis {axis.tolist()}; an axis is a finite unit vector")
    return axis


def _model_from_kinematics(rec: Mapping) -> pin.Model:
    """Rebuild a :func:`kinematic_record`, checking every name, index and number."""
    joints, frames = list(rec["joints"]), list(rec["frames"])
    model = pin.Model()
    model.name = str(rec.get("name", ""))
    for jid, r in enumerate(joints, start=1):
        make, parent = _RECORD_JOINTS.get(str(r["type"])), int(r["parent"])
        if make is None or not 0 <= parent < jid:
            raise ValueError(f"joint {jid} has type {r['type']!r} or parent {parent}")
        jm = make(_unit_axis(r["axis"], jid)) if r["axis"] is not None else make()
        model.addJoint(parent, jm, _se3(r["placement"]), str(r["name"]))
        mass, lever, inertia = (float(r["inertia"][0]),
                                *(np.asarray(x, float) for x in r["inertia"][1:]))
        if not (np.isfinite(mass) and mass >= 0 and lever.shape == (3,) and inertia.shape == (3, 3)
                and np.all(np.isfinite(lever)) and np.all(np.isfinite(inertia))):  # fmt: skip
            raise ValueError(f"joint {jid} has an invalid inertia")
        model.appendBodyToJoint(jid, pin.Inertia(mass, lever, inertia), pin.SE3.Identity())
    for fid, r in enumerate(frames, start=1):
        joint, parent, kind = int(r["joint"]), int(r["frame"]), _FRAME_TYPES.get(str(r["type"]))
        if kind is None or not 0 <= joint < model.njoints or not 0 <= parent < fid:
            raise ValueError(f"frame {fid} has type {r['type']!r}, joint {joint}, parent {parent}")
        model.addFrame(pin.Frame(str(r["name"]), joint, parent, _se3(r["placement"]), kind),
                       False)  # fmt: skip
    return model


def model_from_record(record: Mapping) -> tuple[pin.Model, pin.GeometryModel, list[str]]:
    """The model and visual model of a :func:`pinocchio_record`, and the mesh files that were
    not found (their objects are left out). Each mesh is the file
    :func:`~fjrobots.model.meshes.safe_mesh` hands the loaders (the files it names held to
    its own folder); one it refuses is left out (it warns).

    Raises:
        ModelLoadError: the record is not one this version reads (a result saved before
            :func:`kinematic_record` holds a Boost archive, which is not read) or it is
            malformed.
    """
    import coal

    from fjrobots.model.meshes import safe_mesh

    if not isinstance(record, Mapping) or "kinematics" not in record:
        raise ModelLoadError(
            "the result's record of its Pinocchio model is in an older format that fjrobots no "
            "longer reads (a serialised archive, unsafe to load from a file); pass the robot "
            "(robot=...) or its URDF (--urdf PATH)."
        )
    too_big = _record_size_problem(record)
    if too_big:
        raise ModelLoadError(f"the result's record of its Pinocchio model is refused: {too_big}; "
                             "pass the robot (robot=...) or its URDF (--urdf PATH).")  # fmt: skip
    try:
        model = _model_from_kinematics(record["kinematics"])
        geom, dropped = pin.GeometryModel(), []
        for r in record["visuals"]:
            if r["shape"] is None and not Path(r["mesh"]).is_file():
                dropped.append(r["mesh"])
                continue
            joint, frame = int(r["joint"]), int(r["frame"])
            if not (0 <= joint < model.njoints and 0 <= frame < model.nframes):
                raise ValueError(f"visual {r['name']!r} names joint {joint}, frame {frame}")
            if not np.all(np.isfinite(np.asarray([*r["scale"], *r["color"]], float))):
                raise ValueError(f"visual {r['name']!r} has a non-finite scale or colour")
            mesh = str(r["mesh"]) if r["shape"] is not None else safe_mesh(str(r["mesh"]))
            if mesh is None:
                continue
            shape = coal.BVHModelOBBRSS() if r["shape"] is None else _shape(r["shape"])
            go = pin.GeometryObject(str(r["name"]), joint, frame, _se3(r["placement"]), shape,
                                    str(mesh), np.asarray(r["scale"], float),
                                    bool(r["override_material"]),
                                    np.asarray(r["color"], float))  # fmt: skip
            geom.addGeometryObject(go)
    except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
        raise ModelLoadError(
            f"the result's record of its Pinocchio model cannot be read ({first_line(e)}); "
            "pass the robot "
            "(robot=...) or its URDF (--urdf PATH)."
        ) from e
    return model, geom, dropped


def load_rigid_model(
    source,
    *,
    lock: Mapping[str, float] | None = None,
    root: str | None = None,
    tip: str | None = None,
    visual_model=None,
    repair_inertia: bool = False,
    package_dirs: Mapping[str, str] | None = None,
) -> PinocchioModel:
    """Rigid-body model of a fixed-base serial chain, from a file, a name or Pinocchio objects.

    Args:
        source: Path of a URDF, xacro or MJCF file, the name of an example-robot-data robot
            (``"ur5"``, ``"panda"``, ``"kinova"``...; see :func:`example_robot_names`), a
            ``pinocchio.RobotWrapper`` (its visual model comes along) or a ``pin.Model``.
        visual_model: The visual ``pin.GeometryModel`` of a ``pin.Model`` source (for
            playback); overrides a RobotWrapper's.
        lock: Joints to freeze, ``{name: position}`` [rad] or [m]; e.g. the Panda's fingers
            ``{"panda_finger_joint1": 0.0}`` (the mimic finger follows).
        root: The link fixed to the world (default: the URDF's root link); links above it
            are dropped.
        tip: The last link of the chain to control; every other moving joint below ``root``
            is locked (at its ``lock`` value, else at 0 clipped into its limits).
        repair_inertia: Replace each inertia no rigid body has with the nearest consistent
            one (:func:`fjrobots.model.urdf.consistent_inertia`), noted; else it is refused.
        package_dirs: ``{NAME: folder}``: where a xacro file's ``$(find NAME)`` is.

    Returns:
        A :class:`PinocchioModel` of the controlled joints, base to tip, with its ``notes``.

    Raises:
        ModelLoadError: unknown file or name, malformed file, a moving link without mass, an
            unknown joint or link name, a floating-base, branching or mimic model without a
            chosen chain (the message says what to pass).
        InvalidParameterError: a lock value that is not a number inside the joint's limits.
    """
    if _is_pinocchio(source):
        return _from_pinocchio(source, visual_model, lock, root, tip, repair_inertia)
    if visual_model is not None:
        raise InvalidParameterError(
            "visual_model applies to a pin.Model source; a file brings its own visuals.")
    if not isinstance(source, (str, os.PathLike)):
        raise InvalidParameterError(
            f"a robot source is a file path, an example-robot-data name, a RobotWrapper or a "
            f"pin.Model; got a {type(source).__name__}.")
    src = resolve_source(source, package_dirs)
    if is_mjcf(src.path):
        return _from_pinocchio(*mjcf_models(src.path), lock, root, tip, repair_inertia,
                               str(src.path))  # fmt: skip
    spec = {"source": str(source), "urdf": str(src.path), "lock": dict(lock or {}),
            "root": root, "tip": tip, "repair_inertia": bool(repair_inertia),
            "package_dirs": {k: str(v) for k, v in (package_dirs or {}).items()}}  # fmt: skip
    if src.alias_of:
        warnings.warn(alias_note(src), RobotAliasWarning, stacklevel=2)
    plan = plan_model(src, lock, root, tip, repair_inertia)
    for text in plan.warnings:
        warnings.warn(text, stacklevel=2)
    return build_model(plan, spec)


class RobotAliasWarning(UserWarning):
    """An example-robot-data name loads another robot's file (e.g. ``ur3`` loads the UR5)."""


def load_robot(
    source,
    *,
    J: ArrayLike | None = None,
    B: ArrayLike | None = None,
    Km: ArrayLike | None = None,
    F: ArrayLike | None = None,
    lock: Mapping[str, float] | None = None,
    root: str | None = None,
    tip: str | None = None,
    visual_model=None,
    repair_inertia: bool = False,
    package_dirs: Mapping[str, str] | None = None,
) -> FlexibleJointRobot:
    """A flexible-joint robot from a URDF, an example-robot-data name, a
    ``pinocchio.RobotWrapper`` or a ``pin.Model`` (with ``visual_model`` for playback).

    Args:
        source, lock, root, tip, visual_model, repair_inertia, package_dirs: As in
            :func:`load_rigid_model`.
        J: Motor inertia [kg m^2], scalar or one per controlled joint; default: the
            toolkit's default for this robot and its F
            (:func:`fjrobots.model.actuators.default_flexible_joint_parameters`).
        B: Motor damping [N m s/rad]; same default.
        Km: Joint stiffness [N m/rad]; same default (it accounts for F).
        F: Link viscous friction [N m s/rad]; default: the URDF's ``<dynamics damping>``.

    Raises:
        ModelLoadError: see :func:`load_rigid_model`.
        InvalidParameterError: a parameter with the wrong length (the message lists the
            joints) or sign.
    """
    rigid = load_rigid_model(source, lock=lock, root=root, tip=tip, visual_model=visual_model,
                             repair_inertia=repair_inertia, package_dirs=package_dirs)
    F = np.array(rigid.model.damping) if F is None else F
    need = [k for k, v in (("J", J), ("B", B), ("Km", Km)) if v is None]
    if need:
        F_arr = per_joint(F, rigid.nv, "F", nonnegative=True, joint_names=rigid.joint_names)
        defaults = default_flexible_joint_parameters(rigid, F=F_arr)
    else:
        defaults = {}
    return FlexibleJointRobot(
        rigid,
        J=defaults["J"] if J is None else J,
        B=defaults["B"] if B is None else B,
        Km=defaults["Km"] if Km is None else Km,
        F=F,
    )
