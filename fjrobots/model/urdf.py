"""Loading a URDF into a :class:`~fjrobots.model.rigid_body.PinocchioModel`, checked first.

Pinocchio's parser reports broken files with terse C++ errors and accepts some broken models,
so every file is checked here before Pinocchio sees it: XML syntax (with the line), the
``<robot>`` root, links and joints that refer to each other, an ``<inertial>`` with a positive
mass on every link moved by a joint, and every number Pinocchio would read
(:func:`check_urdf_values`): finite, of a plausible size, a physically possible inertia, joint
limits in order. Pinocchio's parser drops an inertial it cannot read (``inf``, ``nan``) with a C++
message and goes on, so without these checks a different robot than the file's would be simulated
without a word. Mesh files are never opened: dynamics need none.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from fjrobots.exceptions import ModelLoadError
from fjrobots.model.rigid_body import PinocchioModel

__all__ = [
    "MAX_JOINTS",
    "MAX_LIMIT",
    "MAX_MAGNITUDE",
    "check_inertias",
    "consistent_inertia",
    "expand_xacro",
    "check_urdf_tree",
    "check_urdf_values",
    "inertia_problem",
    "link_inertia",
    "paper_urdf_path",
    "parse_xml",
    "quiet_stderr",
    "set_link_inertia",
    "shipped_urdf",
]

_MOVING = ("revolute", "prismatic", "continuous")

#: Largest magnitude accepted for any number of a URDF (mass [kg], length [m], inertia
#: [kg m^2], joint limit [rad or m]): far above any robot, far below what breaks the numerics.
MAX_MAGNITUDE = 1e6

#: Largest magnitude of a ``<limit>`` attribute: files write 1e16 for "no limit".
MAX_LIMIT = 1e18

#: Most moving (non-fixed) joints a URDF may have: loading a chain of 200 takes ~0.7 GB and
#: 7 s here, one of ~300 runs out of memory in Pinocchio's createData; example-robot-data's
#: largest file, tiago_dual, has 101.
MAX_JOINTS = 200

#: Deepest nesting of elements a URDF may have (a URDF needs 5): checked before any recursive
#: walk of the tree, so a hostile file ends in one line, not a RecursionError.
MAX_DEPTH = 64


def shipped_urdf(name: str) -> Path:
    """Path of a robot description the project ships (``three_link_arm.urdf``,
    ``scara.urdf``): the checkout's top-level ``urdf/`` folder, which an installed wheel
    carries as the package ``fjrobots.urdf``."""
    package = Path(__file__).resolve().parents[1]
    for folder in (package / "urdf", package.parent / "urdf"):  # installed, checkout
        if (folder / name).is_file():
            return folder / name
    raise ModelLoadError(f"fjrobots ships no robot description {name!r}; reinstall fjrobots.")


def paper_urdf_path() -> Path:
    """Path of the shipped URDF of the paper's three-link arm (Table 1)."""
    return shipped_urdf("three_link_arm.urdf")


def expand_xacro(path: Path, package_dirs: Mapping[str, str] | None = None) -> str:
    """The URDF text of the xacro file ``path`` (the ``xacro`` package), each
    ``$(find NAME)`` the folder ``package_dirs[NAME]`` (``--package-dir NAME=FOLDER``).

    A xacro file is a program: it may include files, load YAML and read the environment. Here
    it reads files only inside its own folder and the ``package_dirs`` folders (the rule of
    meshes, docs/security.md), and ``$(env ...)`` / ``$(optenv ...)`` are refused. A mesh
    ``$(find NAME)/...`` is written ``package://NAME/...``: the folder rule reaches a package
    folder that way only."""
    import xacro

    dirs = {k: str(Path(v).expanduser().resolve()) for k, v in (package_dirs or {}).items()}
    try:
        with _xacro_sandbox(path, dirs), quiet_stderr():
            doc = xacro.process_file(str(path))
    except Exception as e:  # xacro wraps a refusal of ours as it likes: keep ours
        _raise_ours(path, e)
    for mesh in doc.getElementsByTagName("mesh"):  # the folder rule reaches a package folder
        name = mesh.getAttribute("filename")  # by package:// only: $(find NAME)/x is that
        for pkg, folder in dirs.items():
            if name.startswith(folder + "/"):
                mesh.setAttribute("filename", f"package://{pkg}/{name[len(folder) + 1:]}")
    return doc.toxml()


def _raise_ours(path: Path, e: Exception) -> None:
    """Raise the ModelLoadError of ours that xacro wrapped ``e`` around, else one for ``e``."""
    cause, seen = e, 0
    while cause is not None and seen < 8:  # down the chain xacro wraps ours in
        if isinstance(cause, ModelLoadError):
            raise cause from None
        cause, seen = getattr(cause, "exc", None) or cause.__context__, seen + 1
    raise ModelLoadError(f"{path}: xacro could not expand it: {e}") from e


@contextlib.contextmanager
def _xacro_sandbox(path: Path, dirs: dict[str, str]) -> Iterator[None]:
    """xacro's ``$(find)``, file reads and environment lookups, held to ``path``'s folder and
    ``dirs`` while it expands ``path`` (its module functions swapped, then restored)."""
    import xacro
    import xacro.substitution_args as subst

    folders = [path.resolve().parent, *(Path(d) for d in dirs.values())]

    def find(name: str) -> str:
        if name not in dirs:
            raise ModelLoadError(
                f"{path}: $(find {name}) names a package whose folder is not given; pass "
                f"--package-dir {name}=FOLDER (package_dirs={{{name!r}: FOLDER}}).")
        return dirs[name]

    def guarded_open(name, *args, **kwargs):
        real = Path(name).resolve()
        if not any(real == f or real.is_relative_to(f) for f in folders):
            raise ModelLoadError(
                f"{path}: xacro reads {str(name)!r}, outside the file's folder and the "
                "--package-dir folders; copy it beside the file or give its package's folder "
                "with --package-dir NAME=FOLDER.")
        return open(name, *args, **kwargs)

    def no_env(*_args, **_kwargs):
        raise ModelLoadError(
            f"{path}: $(env ...) / $(optenv ...) reads the environment, which fjrobots does "
            "not expand; write the value into the file (or a xacro:arg default).")

    swaps = [(subst, "_eval_find", find), (subst, "_env", no_env), (subst, "_optenv", no_env),
             (xacro, "open", guarded_open)]
    entries = [(subst._eval_dict, key, fn) for key, fn in
               (("find", find), ("env", no_env), ("optenv", no_env))]  # fmt: skip
    saved = [(m, a, getattr(m, a, None)) for m, a, _ in swaps]
    saved_entries = [(d, k, d.get(k)) for d, k, _ in entries]
    for m, a, fn in swaps:
        setattr(m, a, fn)
    for d, k, fn in entries:
        d[k] = fn
    try:
        yield
    finally:
        for m, a, old in saved:
            if old is None:
                delattr(m, a)
            else:
                setattr(m, a, old)
        for d, k, old in saved_entries:
            d[k] = old


def parse_xml(path: Path, package_dirs: Mapping[str, str] | None = None) -> ET.Element:
    """The ``<robot>`` element of the URDF (or xacro, :func:`expand_xacro`) at ``path``;
    :class:`ModelLoadError` (with the line and column) if it is not well-formed XML, nests
    deeper than :data:`MAX_DEPTH` or is not a URDF."""
    try:
        if path.suffix.lower() == ".xacro":
            root = ET.fromstring(expand_xacro(path, package_dirs))
        else:
            root = ET.parse(path).getroot()
    except ET.ParseError as e:
        line, col = e.position
        raise ModelLoadError(
            f"{path} is not well-formed XML (line {line}, column {col}): {e}. "
            "Fix the file, or export it again from its source."
        ) from e
    if root.find("/".join(["*"] * MAX_DEPTH)) is not None:
        raise ModelLoadError(f"{path} nests elements more than {MAX_DEPTH} deep; a URDF needs 5.")
    if root.tag != "robot" or not root.get("name"):
        raise ModelLoadError(
            f"{path} is not a URDF: its root element is <{root.tag}>"
            + ("" if root.tag != "robot" else " without a name attribute")
            + "; a URDF starts with <robot name=\"...\">."
        )
    return root


def check_urdf_tree(root: ET.Element, source: str) -> None:
    """Structural checks that Pinocchio skips; raise :class:`ModelLoadError` on the first.
    Masses and inertias are checked by the loader (:mod:`fjrobots.model.loading`) on the
    bodies that stay controlled after locking."""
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
    moving = sum(j.get("type") != "fixed" for j in joints)
    if moving > MAX_JOINTS:
        raise ModelLoadError(
            f"{source} has {moving} moving joints; fjrobots handles at most {MAX_JOINTS} "
            "(beyond that Pinocchio runs out of memory). Fix the joints you do not control "
            "(type=\"fixed\") or choose a chain."
        )
    check_urdf_values(root, source)


def _numbers(el: ET.Element | None, attr: str, source: str, what: str, count: int = 1,
             bound: float = MAX_MAGNITUDE) -> np.ndarray | None:
    """``count`` finite numbers of plausible size from ``el.attr`` (None if absent)."""
    text = None if el is None else el.get(attr)
    if text is None:
        return None
    try:
        vals = np.array([float(x) for x in text.split()], dtype=float)
    except ValueError:
        vals = None
    if vals is None or vals.shape != (count,):
        raise ModelLoadError(
            f"{source}: {what}: {attr}={text!r} is not "
            + ("a number." if count == 1 else f"{count} numbers separated by spaces.")
        )
    if not np.all(np.isfinite(vals)) or np.any(np.abs(vals) > bound):
        raise ModelLoadError(
            f"{source}: {what}: {attr}={text!r} is "
            + ("not finite" if not np.all(np.isfinite(vals)) else "absurdly large")
            + f"; it must be a finite number within ±{bound:g}."
        )
    return vals if count > 1 else vals[:1]


def _check_origin(el: ET.Element, source: str, what: str) -> None:
    origin = el.find("origin")
    for attr in ("xyz", "rpy"):
        _numbers(origin, attr, source, f"{what} <origin>", 3)


@contextlib.contextmanager
def quiet_stderr() -> Iterator[io.StringIO]:
    """Capture what C++ code (urdfdom, Pinocchio, assimp) writes to the stderr file
    descriptor, and Python's ``sys.stderr``, into the yielded buffer: such text never reaches
    the user, errors are reported as one line instead."""
    import sys
    import tempfile

    buf = io.StringIO()
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no stderr descriptor (embedded interpreters)
        with contextlib.redirect_stderr(buf):
            yield buf
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            with contextlib.redirect_stderr(buf):
                yield buf
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            buf.write(tmp.read().decode("utf-8", "replace"))


def check_urdf_values(root: ET.Element, source: str) -> None:
    """Every number Pinocchio reads, checked; raise :class:`ModelLoadError` naming the first
    bad link or joint.

    Inertials: mass >= 0, all six inertia moments given. Joints: a non-zero axis, limits
    lower <= upper, effort and velocity >= 0, damping and friction >= 0. Every number finite
    and within ±:data:`MAX_MAGNITUDE`. Whether an inertia is physically possible is
    :func:`check_inertias`'s job, for the links that move (real robot files carry impossible
    placeholder inertias on sensor frames that never move, or weigh a microgram).
    """
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            _check_inertial_values(inertial, source, f"link {link.get('name')!r}")
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                _check_geometry(el, source, f"link {link.get('name')!r} <{tag}>")
    for j in root.findall("joint"):
        what = f"joint {j.get('name')!r}"
        _check_origin(j, source, what)
        axis = _numbers(j.find("axis"), "xyz", source, f"{what} <axis>", 3)
        if axis is not None and j.get("type") != "fixed" and not np.linalg.norm(axis) > 0:
            raise ModelLoadError(f"{source}: {what} has axis 0 0 0; give its direction.")
        lim = j.find("limit")
        vals = {a: _numbers(lim, a, source, f"{what} <limit>", bound=MAX_LIMIT) for a in
                ("lower", "upper", "effort", "velocity")}  # fmt: skip
        for a in ("effort", "velocity"):
            if vals[a] is not None and vals[a][0] < 0:
                raise ModelLoadError(f"{source}: {what} has {a} limit {vals[a][0]:g}; it must "
                                     "be >= 0.")  # fmt: skip
        if j.get("type") in ("revolute", "prismatic") and lim is not None:
            lo = 0.0 if vals["lower"] is None else vals["lower"][0]
            hi = 0.0 if vals["upper"] is None else vals["upper"][0]
            if lo > hi:
                raise ModelLoadError(
                    f"{source}: {what} has lower limit {lo:g} > upper limit {hi:g}; swap them "
                    "(lower <= upper)."
                )
        for tag, attrs in (("dynamics", ("damping", "friction")),
                           ("mimic", ("multiplier", "offset"))):  # fmt: skip
            for a in attrs:
                v = _numbers(j.find(tag), a, source, f"{what} <{tag}>")
                if tag == "dynamics" and v is not None and v[0] < 0:
                    raise ModelLoadError(f"{source}: {what} has {a} {v[0]:g}; it must be >= 0.")


_SHAPES = {"box": (("size", 3),), "cylinder": (("radius", 1), ("length", 1)),
           "sphere": (("radius", 1),), "mesh": (("scale", 3),)}  # fmt: skip


def _check_geometry(el: ET.Element, source: str, what: str) -> None:
    """A visual or collision: its origin and shape sizes finite and plausible."""
    _check_origin(el, source, what)
    geom = el.find("geometry")
    for shape in [] if geom is None else list(geom):
        for attr, count in _SHAPES.get(shape.tag, ()):
            _numbers(shape, attr, source, f"{what} <{shape.tag}>", count)


def _check_inertial_values(inertial: ET.Element, source: str, what: str) -> None:
    _check_origin(inertial, source, f"{what} <inertial>")
    mass = _numbers(inertial.find("mass"), "value", source, f"{what} <mass>")
    if mass is not None and mass[0] < 0:
        raise ModelLoadError(f"{source}: {what} has mass {mass[0]:g} kg; masses must be >= 0 "
                             "(fix the <mass value>).")  # fmt: skip
    el = inertial.find("inertia")
    if el is None:
        return
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    for a in names:
        if _numbers(el, a, source, f"{what} <inertia>") is None:
            raise ModelLoadError(f"{source}: {what}: <inertia> has no {a}; give all of "
                                 f"{', '.join(names)} [kg m^2].")  # fmt: skip


_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def link_inertia(link: ET.Element) -> np.ndarray | None:
    """The (3, 3) inertia matrix of ``link`` about its centre of mass [kg m^2] (None if it has
    no ``<inertia>``); its values must have passed :func:`check_urdf_values`."""
    el = link.find("inertial/inertia")
    if el is None:
        return None
    v = {a: float(el.get(a)) for a in _INERTIA}
    return np.array([[v["ixx"], v["ixy"], v["ixz"]],
                     [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])  # fmt: skip


def set_link_inertia(link: ET.Element, inertia: np.ndarray) -> None:
    """Write ``inertia`` (3, 3) [kg m^2] into the ``<inertia>`` of ``link``."""
    el = link.find("inertial/inertia")
    for a, (i, k) in zip(_INERTIA, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        el.set(a, repr(float(inertia[i, k])))


def inertia_problem(inertia: np.ndarray) -> str | None:
    """Why no rigid body has the inertia (3, 3) [kg m^2] about its centre of mass, or None: a
    negative principal moment (an indefinite matrix), or principal moments that break the
    triangle inequality (the largest above the sum of the other two). Tolerance: 1e-6 of the
    largest moment plus 1e-12 kg m^2, for the rounding of CAD exports."""
    p = np.linalg.eigvalsh(inertia)
    tol = 1e-6 * float(np.abs(p).max()) + 1e-12
    moments = ", ".join(f"{x:.3g}" for x in p)
    if p[0] < -tol:
        return f"principal moments {moments} kg m^2, one negative: an indefinite matrix"
    if p[2] > p[0] + p[1] + tol:
        excess = 100 * (p[2] - p[0] - p[1]) / max(p[0] + p[1], 1e-300)
        return (f"principal moments {moments} kg m^2: the largest exceeds the sum of the other "
                f"two by {excess:.3g} %, against the triangle inequality")
    return None


def consistent_inertia(inertia: np.ndarray) -> np.ndarray:
    """The physically consistent inertia nearest to ``inertia`` (3, 3) [kg m^2].

    A body's inertia about its centre of mass is I = tr(S) 1 - S with S = int r r^T dm its
    second moments of mass, S = tr(I)/2 1 - I; I is some body's exactly when S is positive
    semidefinite (the triangle inequality of I's principal moments). The repair clips S's
    negative eigenvalues to 0 (same principal axes): the nearest consistent inertia in the
    Frobenius norm of S over all symmetric matrices (Wensing et al., RA-L 2018, measure
    consistency on S). On a broken triangle inequality p3 > p1 + p2 this raises the two
    smaller moments by (p3 - p1 - p2)/2 each and keeps the largest: also the least raise of
    the moments in the Euclidean norm that restores the inequality.
    """
    w, V = np.linalg.eigh(inertia)
    s = np.maximum(0.5 * w.sum() - w, 0.0)
    return (V * (s.sum() - s)) @ V.T


def check_inertias(bodies: dict[str, np.ndarray], source: str, *, repair: bool = False,
                   shipped: bool = False) -> dict[str, tuple[np.ndarray, str]]:
    """Every inertia of ``bodies`` (``{what: (3, 3) inertia}``) checked by
    :func:`inertia_problem`; the same rule and message on every load path.

    Returns ``{what: (repaired inertia, note)}`` for the offenders when ``repair``
    (:func:`consistent_inertia`); empty when none offends.

    Raises:
        ModelLoadError: one message naming every offender, unless ``repair``, or unless
            ``shipped`` (a file of example-robot-data, which the user cannot fix) and every
            offence is a broken triangle inequality: that is warned about instead.
    """
    bad = {what: text for what, inertia in bodies.items()
           if (text := inertia_problem(inertia)) is not None}  # fmt: skip
    if repair:
        out = {}
        for what in bad:
            new = consistent_inertia(bodies[what])
            moments = ", ".join(f"{x:.4g}" for x in np.linalg.eigvalsh(new))
            out[what] = (new, f"inertia of {what} repaired ({bad[what]}) to principal moments "
                              f"{moments} kg m^2, the nearest consistent inertia")
        return out
    if not bad:
        return {}
    listed = "; ".join(f"{what} ({text})" for what, text in bad.items())
    text = f"{source}: {len(bad)} inertia(s) no rigid body has: {listed}"
    if shipped and all("triangle" in t for t in bad.values()):
        import warnings

        warnings.warn(f"{text}; example-robot-data ships it so, simulated as given "
                      "(--repair-inertia makes each consistent).", stacklevel=3)  # fmt: skip
        return {}
    raise ModelLoadError(
        f"{text}. Fix each <inertia>, or load with --repair-inertia (repair_inertia=True; "
        "repair_inertia = true in a scenario's [robot]), which replaces each with the nearest "
        "consistent inertia and notes it."
    )


def build_pinocchio_model(xml: str, *, source: str, notes: tuple[str, ...] = ()) -> PinocchioModel:
    """Pinocchio model from checked URDF text; its C++ messages are turned into one line."""
    try:
        with quiet_stderr():
            model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as e:
        raise ModelLoadError(f"Pinocchio could not build {source}: {e}") from e
    if model.nv == 0:
        raise ModelLoadError(f"{source} has no revolute or prismatic joint to control.")
    logging.getLogger(__name__).debug("loaded %s: %d joints", source, model.nv)
    return PinocchioModel(model, source=source, notes=notes)
