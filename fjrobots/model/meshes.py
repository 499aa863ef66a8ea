"""Which mesh files a URDF may make fjrobots read: only those inside the folders it may read.

The playback page (:mod:`fjrobots.viz.playback`) embeds every mesh it draws, byte for byte, so a
mesh path is a way to copy a local file into a page that is then shared. A URDF (or a result
file naming one) comes from anywhere; its mesh paths are therefore resolved here, symlinks
followed, and a mesh is read only if it lies inside one of these *mesh roots*:

- the folder of the URDF file (and below): plain and ``file://`` paths, relative to it or
  absolute;
- ``package://NAME/...``: the folder ``NAME`` beside the URDF, the URDF's own folder if it is
  named ``NAME``, a folder the user names (``package_dirs={"NAME": PATH}``, on the command
  line ``--package-dir NAME=PATH``), and for a URDF of example-robot-data its install folder
  (``package://example-robot-data/...``).

Nothing else: ``../``, an absolute path elsewhere or a symlink leading out is refused with one
line naming the mesh (:class:`~fjrobots.exceptions.ModelLoadError`), before any file is opened.
A mesh inside the roots that does not exist is reported as missing (the caller drops it).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

from fjrobots.exceptions import ModelLoadError

__all__ = ["MeshRoots", "check_meshes", "parse_package_dir", "resolve_mesh", "resolve_meshes"]

#: The package name example-robot-data's URDFs use for their meshes.
ERD_PACKAGE = "example-robot-data"


@dataclass(frozen=True)
class MeshRoots:
    """The folders a URDF's meshes may come from (all resolved, symlinks followed).

    Attributes:
        urdf_dir: The URDF file's folder.
        packages: ``package://NAME`` -> folder.
    """

    urdf_dir: Path
    packages: Mapping[str, Path] = field(default_factory=dict)

    @classmethod
    def for_urdf(cls, urdf: str | os.PathLike,
                 package_dirs: Mapping[str, str | os.PathLike] | None = None
                 ) -> MeshRoots:  # fmt: skip
        """The roots of the URDF file ``urdf``, with the user's ``package_dirs``."""
        here = Path(urdf).resolve().parent
        packages: dict[str, Path] = {}
        erd = _erd_root(here)
        if erd is not None:
            packages[ERD_PACKAGE] = erd
        for name, path in dict(package_dirs or {}).items():
            p = Path(path).expanduser().resolve()
            if not p.is_dir():
                raise ModelLoadError(
                    f"package folder {name}={path} is not a folder; give "
                    "--package-dir NAME=FOLDER of an existing folder.")  # fmt: skip
            packages[str(name)] = p
        return cls(urdf_dir=here, packages=packages)

    def allowed(self) -> list[Path]:
        return [self.urdf_dir, *self.packages.values()]


def _erd_root(folder: Path) -> Path | None:
    """example-robot-data's install folder (``.../share/example-robot-data``) if ``folder``
    is inside it."""
    for p in (folder, *folder.parents):
        if p.name == ERD_PACKAGE and (p / "robots").is_dir():
            return p
    return None


def parse_package_dir(text: str) -> tuple[str, str]:
    """``NAME=PATH`` (``--package-dir``) -> (name, path)."""
    name, sep, path = text.partition("=")
    if not sep or not name.strip() or not path.strip():
        import argparse

        raise argparse.ArgumentTypeError(
            f"{text!r} is not NAME=FOLDER (e.g. --package-dir my_robot_description=~/ws/src/"
            "my_robot_description)"
        )
    return name.strip(), path.strip()


def _inside(path: Path, root: Path) -> bool:
    return path == root or path.is_relative_to(root)


def resolve_mesh(filename: str, roots: MeshRoots, *, what: str = "a mesh") -> Path:
    """The real path of mesh ``filename`` (as written in the URDF), checked to lie inside
    ``roots``; it may not exist (the caller reports it missing).

    Raises:
        ModelLoadError: no reading of the name gives a file inside the roots, and one leads
            out of them (``../``, an absolute path elsewhere, a symlink leading out).
    """
    text = filename.strip()
    candidates: list[tuple[Path, Path]] = []  # (path, the root it must stay in)
    if text.startswith("package://"):
        name, _, rest = text[len("package://") :].partition("/")
        rest = unquote(rest)
        if name in roots.packages:
            candidates.append((roots.packages[name] / rest, roots.packages[name]))
        candidates.append((roots.urdf_dir / name / rest, roots.urdf_dir))
        if roots.urdf_dir.name == name:
            candidates.append((roots.urdf_dir / rest, roots.urdf_dir))
    else:
        if text.startswith("file://"):
            text = unquote(text[len("file://") :])
        p = Path(text).expanduser()
        candidates.append((p if p.is_absolute() else roots.urdf_dir / p, None))
    inside, escaped = [], False
    for path, root in candidates:
        real = Path(os.path.realpath(path))
        if any(_inside(real, r) for r in ([root] if root is not None else roots.allowed())):
            inside.append(real)
        else:
            escaped = True
    found = next((p for p in inside if p.is_file()), None)
    if found is not None:
        return found
    if escaped:  # nothing inside, and a reading of the name leads out: refuse, never probe it
        hint = (f" or name its package folder with --package-dir {text[10:].split('/')[0]}=FOLDER"
                if text.startswith("package://") else "")  # fmt: skip
        raise ModelLoadError(
            f"{what} {filename!r} lies outside the folders the URDF may read from "
            f"({', '.join(str(r) for r in roots.allowed())}); refused, nothing was read. Put the "
            f"mesh in the URDF's folder{hint}."
        )
    return inside[0]


def check_meshes(urdf: str | os.PathLike,
                 package_dirs: Mapping[str, str | os.PathLike] | None = None) -> None:  # fmt: skip
    """Refuse, before any long work, a URDF whose meshes lead outside its roots (what
    drawing it would do later); nothing is read but the URDF."""
    root = ET.parse(urdf).getroot()
    resolve_meshes(root, MeshRoots.for_urdf(urdf, package_dirs), str(urdf))


def resolve_meshes(root: ET.Element, roots: MeshRoots, source: str) -> list[str]:
    """Rewrite every ``<mesh filename>`` of the URDF tree ``root`` to its checked real path
    (:func:`resolve_mesh`); drop the ``<visual>``/``<collision>`` of a mesh that does not
    exist and return those file names (as written)."""
    missing: list[str] = []
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                mesh = el.find("geometry/mesh")
                if mesh is None or mesh.get("filename") is None:
                    continue
                name = mesh.get("filename")
                what = f"{source}: the mesh of link {link.get('name')!r}"
                path = resolve_mesh(name, roots, what=what)
                if path.is_file():
                    mesh.set("filename", str(path))
                else:
                    link.remove(el)
                    if tag == "visual":
                        missing.append(name)
    return missing
