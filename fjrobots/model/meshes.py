"""Which mesh files a URDF may make fjrobots read: only those inside the folders it may read.

The playback page (:mod:`fjrobots.viz.playback`) embeds every mesh it draws, byte for byte, so a
mesh path is a way to copy a local file into a page that is then shared. A URDF (or a result
file naming one) comes from anywhere; its mesh paths are therefore resolved here, symlinks
followed, and a mesh is read only if it lies inside one of these *mesh roots*:

- the folder of the URDF file (and below): plain and ``file://`` paths, relative to it or
  absolute (a package folder is not reached by an absolute path, only by ``package://``);
- ``package://NAME/...``: the folder ``NAME`` beside the URDF, the URDF's own folder if it is
  named ``NAME``, a folder the user names (``package_dirs={"NAME": PATH}``, on the command
  line ``--package-dir NAME=PATH``), and for a URDF of example-robot-data its install folder
  (``package://example-robot-data/...``).

Nothing else: ``../``, an absolute path elsewhere or a symlink leading out is refused with one
line naming the mesh (:class:`~fjrobots.exceptions.ModelLoadError`), before any file is opened.
A mesh inside the roots that does not exist is reported as missing (the caller drops it).

The files a mesh names (textures, material libraries, buffers, other documents) are held to
the same roots: a loader is handed the copy :func:`safe_mesh` rewrites, which names only
copies of the allowed ones; the others are left out, unread, with a warning.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import re
import shutil
import struct
import tempfile
import threading
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

from fjrobots.exceptions import ModelLoadError

__all__ = ["MeshRoots", "check_meshes", "original_names", "parse_package_dir", "resolve_mesh",
           "resolve_meshes", "safe_mesh", "safe_mesh_file"]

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
        p = Path(text).expanduser()  # a plain path stays in the URDF's folder: a package
        # folder is reached by package://NAME/ only
        candidates.append((p if p.is_absolute() else roots.urdf_dir / p, roots.urdf_dir))
    inside, escaped = [], False
    for path, root in candidates:
        real = Path(os.path.realpath(path))
        if _inside(real, root):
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
    drawing it would do later); nothing is read but the URDF (a xacro: expanded)."""
    from fjrobots.model.urdf import parse_xml

    root = parse_xml(Path(urdf), package_dirs)
    resolve_meshes(root, MeshRoots.for_urdf(urdf, package_dirs), str(urdf))


def resolve_meshes(root: ET.Element, roots: MeshRoots, source: str, *,
                   safe: bool = False) -> list[str]:  # fmt: skip
    """Rewrite every ``<mesh filename>`` of the URDF tree ``root`` to its checked real path
    (:func:`resolve_mesh`); drop the ``<visual>``/``<collision>`` of a mesh that does not
    exist and return those file names (as written).

    ``safe``: each visual's mesh becomes the file :func:`safe_mesh` hands the loaders (the
    files it names held to the same roots), and a visual it refuses is dropped (it warns)."""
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
                if path.is_file() and safe and tag == "visual":
                    path = safe_mesh(path, roots.allowed(), what=f"{what} ({name})")
                    if path is None:
                        link.remove(el)
                        continue
                if path.is_file():
                    mesh.set("filename", str(path))
                else:
                    link.remove(el)
                    if tag == "visual":
                        missing.append(name)
    return missing


# --------------------------------------------------------------------------------------------
# The files a mesh pulls in: textures, materials, buffers, other documents
# --------------------------------------------------------------------------------------------
#
# A mesh file can name other files: a COLLADA texture (``<init_from>``) or another document
# (``url="other.dae#node"``), an OBJ's ``mtllib`` and its materials' textures (``map_Kd``), a
# glTF's ``buffers[].uri`` and ``images[].uri``, a PLY's ``comment TextureFile``. The loaders
# read them wherever they point: Pinocchio's COLLADA loader embeds every texture in the page,
# assimp (inside Pinocchio) reads an OBJ's materials and a glTF's buffers, whose bytes become
# the mesh drawn. So no loader is handed such a mesh as it is: :func:`safe_mesh` hands it a
# rewritten copy that names only copies, beside it, of files that pass the folder rule.

#: Mesh formats that name no other file: handed to the loaders as they are.
SELF_CONTAINED_FORMATS = (".stl", ".off")
#: Mesh formats :func:`safe_mesh` rewrites; a mesh of any other format is not drawn.
REWRITTEN_FORMATS = (".dae", ".obj", ".gltf", ".glb", ".ply")

#: A 1 x 1 white PNG: the texture a left-out one is replaced with (the mesh still loads).
_BLANK_PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c489"
    "0000000d49444154789c63f8ffffff7f0009fb03fd2a86e38a0000000049454e44ae426082"
)
_BLANK = "left-out.png"


class _Refused(Exception):
    """The mesh cannot be drawn safely; the message says why."""


class _Names:
    """The files one mesh names, as the rewritten copy in ``folder`` names them: each one
    inside ``allowed`` copied there under a plain name (``ref0.png``...), the others noted."""

    def __init__(self, base: Path, allowed: list[Path], folder: Path, outside: str) -> None:
        self.base, self.allowed, self.folder, self.outside = base, allowed, folder, outside
        self.copies: dict[Path, str] = {}
        self.left_out: list[str] = []

    def note(self, ref: str, why: str) -> None:
        ref = ref.strip()
        self.left_out.append(f"{ref if len(ref) <= 80 else ref[:77] + '...'!r} ({why})")

    def find(self, ref: str, bases: tuple[Path, ...] = ()) -> tuple[Path | None, str]:
        """(the real path of the file ``ref`` names, ""), or (None, why not): the first
        reading of ``ref`` (:func:`_readings`), relative to ``bases`` then the mesh's folder,
        that is a file inside the allowed folders (symlinks followed)."""
        readings, why = _readings(ref.strip())
        escaped = False
        for reading in readings:
            p = Path(reading)
            for base in (None,) if p.is_absolute() else (*bases, self.base):
                real = Path(os.path.realpath(p if base is None else base / p))
                if not any(_inside(real, r) for r in self.allowed):
                    escaped = True
                elif real.is_file():
                    return real, ""
        return None, why or (self.outside if escaped else "not found")

    def file(self, ref: str, bases: tuple[Path, ...] = ()) -> str | None:
        """The copy's name for the file ``ref`` names, or None (noted)."""
        if not ref.strip():
            return None
        real, why = self.find(ref, bases)
        if real is None:
            self.note(ref, why)
            return None
        return self.copy(real)

    def copy(self, real: Path) -> str:
        if real not in self.copies:
            ext = real.suffix.lower()
            ext = ext if re.fullmatch(r"\.[a-z0-9]{1,8}", ext) else ""
            name = f"ref{len(self.copies)}{ext}"
            self.write(name, real.read_bytes())
            self.copies[real] = name
        return self.copies[real]

    def write(self, name: str, data: bytes) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / name).write_bytes(data)

    def blank(self) -> str:
        self.write(_BLANK, _BLANK_PNG)
        return _BLANK


def _readings(text: str) -> tuple[list[str], str]:
    """([the paths a reference may mean to some loader], "") or ([], why it is refused): as
    written and percent-decoded, with backslashes as slashes, without a ``#fragment`` or
    ``?query``; a ``file://`` URL as its path; any other URL is refused (not a local file)."""
    scheme = re.match(r"([A-Za-z][A-Za-z0-9+.-]+):", text)  # one letter: a Windows drive
    if scheme:
        if scheme.group(1).lower() != "file":
            return [], "not a local file"
        text = text[len(scheme.group(0)) :]
        if text.startswith("//"):
            host, _, rest = text[2:].partition("/")
            if host.lower() not in ("", "localhost"):
                return [], "a file on another machine"
            text = "/" + rest
    out: list[str] = []
    for a in (text, unquote(text)):
        for b in (a, a.replace("\\", "/")):
            for c in (b, b.split("#")[0], b.split("?")[0]):
                if c and "\x00" not in c and c not in out:
                    out.append(c)
    return out, ""


_lock = threading.Lock()
_made: dict[tuple, Path | None] = {}
_work: list[Path] = []  # this process's folder of rewritten meshes, once made


def _work_folder() -> Path:
    if not _work or not _work[0].is_dir():
        folder = Path(os.path.realpath(tempfile.mkdtemp(prefix="fjrobots-meshes-")))
        atexit.register(_remove_work_folder, folder, os.getpid())
        _work[:] = [folder]
    return _work[0]


def _remove_work_folder(folder: Path, pid: int) -> None:
    if os.getpid() == pid:  # not in a forked worker: the folder is its parent's
        shutil.rmtree(folder, ignore_errors=True)


def safe_mesh(path: str | os.PathLike, allowed: Iterable[str | os.PathLike] | None = None, *,
              what: str | None = None) -> Path | None:  # fmt: skip
    """The file to hand a mesh loader for the mesh file ``path``: one that names no file but
    copies, beside it, of files inside the folders ``allowed`` (default: the mesh's own
    folder); ``None`` if the mesh cannot be drawn safely (a warning says why).

    An STL or OFF file names no other file: its real path is returned. A COLLADA (.dae), OBJ,
    glTF (.gltf, .glb) or PLY mesh is rewritten into a private temporary folder (one per
    process, removed at exit): each texture, material library, buffer or image it names is
    resolved against the mesh's folder (symlinks followed; a ``file://`` URL, an absolute
    path, ``..``, percent-encoding and backslashes read every way a loader may) and copied
    beside the rewritten mesh if it lies inside ``allowed``; the others are left out, unread:
    a texture replaced by a blank one, a reference into another COLLADA document dropped, any
    other URL dropped, and a glTF whose buffer is left out is not drawn. One warning per mesh
    names what was left out (never its content). A mesh of another format is not drawn.
    The same file rewritten again in this process is the first copy (no second warning).

    ``what`` names the mesh in the warnings (default: its path).
    """
    real = Path(os.path.realpath(path))
    if _work and _inside(real, _work[0]):
        return real  # a copy made here
    ext = real.suffix.lower()
    what = what or f"the mesh {str(path)!r}"
    too_big = _size_problem(real)
    if too_big:
        warnings.warn(f"{what} is not drawn: {too_big}; simplify it (e.g. with MeshLab or "
                      "trimesh) to draw it.", stacklevel=2)  # fmt: skip
        return None
    if ext in SELF_CONTAINED_FORMATS:
        return real
    if ext not in REWRITTEN_FORMATS:
        warnings.warn(f"{what} is not drawn: a {ext or 'suffix-less'} mesh file can name other "
                      "files, which fjrobots does not check; convert it to STL, COLLADA (.dae), "
                      "OBJ, glTF or PLY.", stacklevel=2)  # fmt: skip
        return None
    try:
        st = real.stat()
    except OSError:
        return real  # missing: the loader reports it
    roots = [Path(os.path.realpath(a)) for a in allowed] if allowed is not None else []
    key = (str(real), st.st_size, st.st_mtime_ns, tuple(map(str, roots)))
    with _lock:
        made = _made.get(key, False)
        if made is None or (made is not False and made.is_file()):
            return made
        _made[key] = _rewritten(real, key, roots, what)
        return _made[key]


#: Most triangles of a mesh that is drawn (the Panda's largest has 80 000; loading 2 million
#: takes minutes and GBs), counted from the header where the format has one (binary STL,
#: PLY), and most bytes of a mesh file of any format.
MAX_MESH_FACES = 1_000_000
MAX_MESH_BYTES = 2**27


def _size_problem(real: Path) -> str | None:
    """Why the mesh file ``real`` is too big to load, from its size and header; else None."""
    try:
        size = real.stat().st_size
        with open(real, "rb") as f:
            head = f.read(4096)
    except OSError:
        return None  # missing or unreadable: the loader reports it
    faces = None
    if real.suffix.lower() == ".stl" and len(head) >= 84 and not head.startswith(b"solid"):
        faces = struct.unpack_from("<I", head, 80)[0]
    elif head.startswith(b"ply"):
        m = re.search(rb"^element\s+face\s+(\d+)", head, re.MULTILINE)
        faces = int(m.group(1)) if m else None
    if faces is not None and faces > MAX_MESH_FACES:
        return f"its header says {faces:,} triangles, more than {MAX_MESH_FACES:,}"
    if size > MAX_MESH_BYTES:
        return f"it has {size:,} bytes, more than {MAX_MESH_BYTES:,}"
    return None


def original_names(text: str) -> str:
    """``text`` (a loader's message) with the path of each copy :func:`safe_mesh` made
    replaced by the path of the mesh it is a copy of."""
    with _lock:
        pairs = [(str(copy), key[0]) for key, copy in _made.items() if copy]
    for copy, original in pairs:
        text = text.replace(copy, original)
    return text


def _rewritten(real: Path, key: tuple, roots: list[Path], what: str) -> Path | None:
    """:func:`safe_mesh`'s rewrite of the mesh ``real`` into its own folder (or None)."""
    ext = real.suffix.lower()
    folder = _work_folder() / hashlib.sha256(repr(key).encode()).hexdigest()[:24]
    shutil.rmtree(folder, ignore_errors=True)
    outside = ("outside the folders the URDF may read from" if roots else
               "outside the mesh's folder")  # fmt: skip
    names = _Names(real.parent, roots or [real.parent], folder, outside)
    try:
        data = _REWRITERS[ext](real.read_bytes(), names)
    except (_Refused, OSError) as e:
        why = e if isinstance(e, _Refused) else f"it cannot be read or copied ({e})"
        warnings.warn(f"{what} is not drawn: {why}.", stacklevel=3)
        return None
    if names.left_out:
        more = len(names.left_out) - 3
        shown = names.left_out[:3] + ([f"and {more} more"] if more > 0 else [])
        warnings.warn(f"{what} names files that are left out, unread: {', '.join(shown)}.",
                      stacklevel=3)  # fmt: skip
    if data is None:
        return real
    names.write(f"mesh{ext}", data)
    return folder / f"mesh{ext}"


def safe_mesh_file(path: str | os.PathLike) -> str:
    """:func:`safe_mesh` of ``path`` with the mesh's own folder as the allowed one, for a
    loader: the file to hand it, or ModelLoadError if the mesh cannot be drawn (a warning
    said why)."""
    safe = safe_mesh(path)
    if safe is None:
        raise ModelLoadError(f"the mesh {str(path)!r} is not drawn (see the warning above)")
    return str(safe)


# -------------------------------------------------------------------------------- COLLADA

_XML_BASE = "{http://www.w3.org/XML/1998/namespace}base"


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _rewrite_dae(data: bytes, names: _Names) -> bytes:
    """The COLLADA document re-serialised (no DTD, its entities expanded, no comments), ASCII:
    each image file (the ``<init_from>``, or 1.5's ``<ref>``, of an ``<image>``) copied or
    blanked; each reference into another document (a ``url``, ``source`` or ``href``, an
    ``instance_*``'s ``target``, a ``<skeleton>``) removed with its element; ``xml:base``
    removed."""
    try:
        root = ET.fromstring(data)  # expat: reads no external entity or DTD
    except ET.ParseError as e:
        raise _Refused(f"it is not well-formed XML ({e})") from e
    parents = {c: p for p in root.iter() for c in p}

    def in_image(el) -> bool:
        while el in parents:
            el = parents[el]
            if _local(el.tag) in ("image", "library_images"):
                return True
        return False

    gone = []
    for el in list(root.iter()):
        tag = _local(el.tag)
        el.attrib.pop(_XML_BASE, None)
        if _names_another_document(el, tag, names):
            gone.append(el)
        if tag not in ("skeleton", "init_from", "ref"):
            continue
        text = "".join(el.itertext()).strip()
        if tag == "skeleton":
            if text and not text.startswith("#"):
                names.note(text, "another document: not followed")
                gone.append(el)
        elif in_image(el):
            if tag == "init_from" and any(_local(c.tag) in ("ref", "hex") for c in el):
                el.text = None  # COLLADA 1.5: <init_from><ref>file</ref>; each <ref> below
                el[:] = [c for c in el if _local(c.tag) in ("ref", "hex")]
                for c in el:
                    c.tail = None
                continue
            el[:] = []
            if text and not text.lower().startswith("data:"):
                text = names.file(text) or names.blank()
            el.text = text
        elif tag == "init_from" and re.search(r"[/\\:%]", text):  # an image's id, not a path
            names.note(text, "not an image id")
            el[:], el.text = [], ""
    for el in gone:
        if el is root:
            raise _Refused("its root element names another document")
        if el in parents and any(c is el for c in parents[el]):
            parents[el].remove(el)
    return _serialised(root)


def _names_another_document(el, tag: str, names: _Names) -> bool:
    """Whether an attribute of ``el`` (a ``url``, ``source``, ``href``, an ``instance_*``'s
    ``target``) refers outside this document (noted)."""
    for k, v in el.attrib.items():
        if ((_local(k) in ("url", "source", "href")
             or (_local(k) == "target" and tag.startswith("instance_")))
                and v.strip() and not v.strip().startswith("#")):  # fmt: skip
            names.note(v, "another document: not followed")
            return True
    return False


def _serialised(root) -> bytes:
    """The document, ASCII, COLLADA's namespace as the default one (not an "ns0:" prefix)."""
    ns = root.tag[1:].split("}")[0] if root.tag.startswith("{") else ""
    if ns:
        for el in root.iter():
            el.tag = el.tag[len(ns) + 2 :] if el.tag.startswith(f"{{{ns}}}") else el.tag
        root.set("xmlns", ns)
    return ET.tostring(root, encoding="us-ascii", xml_declaration=True)


# -------------------------------------------------------------------------------- OBJ, MTL

#: OBJ statements kept as they are (geometry, groups, material names). Every other line
#: (``call``, ``csh``, ``maplib``, ``usemap``, ``shadow_obj``, ``trace_obj``, unknown ones) is
#: dropped, and the ``mtllib`` lines become one, of the rewritten material library.
_OBJ_KEEP = frozenset(b"v vt vn vp f fo l p g o s mg usemtl cstype deg bmat step curv curv2 "
                      b"surf parm trim hole scrv sp end con lod ctech stech bevel c_interp "
                      b"d_interp".split())  # fmt: skip
_OBJ_FILES = frozenset(b"mtllib call csh maplib usemap shadow_obj trace_obj".split())
#: MTL statements of numbers (``Kd xyz ...`` and ``d -halo ...`` too), kept as they are.
_MTL_NUMBERS = frozenset("ka kd ks ke tf ns ni d tr illum sharpness pr pm ps pc pcr aniso "
                         "anisor".split())  # fmt: skip
#: MTL texture statements besides ``map_*``.
_MTL_MAPS = frozenset("bump disp decal refl norm".split())
#: Options of an MTL texture statement and how many values each takes (``-o``, ``-s`` and
#: ``-t``: up to three numbers).
_MTL_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                "-imfchan": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1,
                "-type": 1}  # fmt: skip


def _lines(data: bytes) -> list[bytes]:
    """The statements of an OBJ or MTL text: split at every line end some loader uses, a
    backslash at the end of a line joining the next."""
    return re.split(rb"\r\n|[\r\n\x00\x0b\x0c]", re.sub(rb"\\[ \t]*(?:\r\n|[\r\n])", b" ", data))


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _rewrite_obj(data: bytes, names: _Names) -> bytes | None:
    """The OBJ's geometry statements as they are, and one ``mtllib`` of its material libraries
    rewritten (:func:`_rewrite_mtl`); None if it names nothing (no other statement, and the
    word ``mtllib`` nowhere: trimesh looks for the word anywhere in the text)."""
    named = b"mtllib" in data.lower()
    keep: list[bytes] = []
    libs: list[bytes] = []
    rewrite = named or b"\\" in data
    for line in _lines(data):
        words = line.split()
        if named and b"mtllib" in line.lower():
            if words and words[0] == b"mtllib":
                libs.append(line.strip()[6:].strip())
            else:  # in a comment, a name, another case: dropped
                names.note(line.decode("latin-1"), "not read by fjrobots")
        elif not words or words[0].startswith(b"#") or words[0] in _OBJ_KEEP:
            keep.append(line)
        else:
            rewrite = True
            if words[0].lower() in _OBJ_FILES:
                names.note(line.decode("latin-1"), "not read by fjrobots")
    if not rewrite:
        return None
    mtl: list[bytes] = []
    read: set[Path] = set()
    for lib in libs:
        ref = lib.decode("utf-8", "replace")
        real, why = names.find(ref)
        found = [real] if real is not None else []
        if real is None and len(lib.split()) > 1:  # "mtllib a.mtl b.mtl": several libraries
            for word in ref.split():
                real, why = names.find(word)
                found += [real] if real is not None else []
                if real is None:
                    names.note(word, why)
        elif real is None and ref.strip():
            names.note(ref, why)
        for real in found:
            if real not in read:
                read.add(real)
                mtl.append(_rewrite_mtl(real.read_bytes(), names, real.parent))
    if mtl:
        names.write("materials.mtl", b"\n".join(mtl) + b"\n")
    return b"\n".join([b"mtllib materials.mtl"] * bool(mtl) + keep) + b"\n"


def _rewrite_mtl(data: bytes, names: _Names, folder: Path) -> bytes:
    """A material library's materials: names and numbers as they are; a texture statement as
    ``KEYWORD refN.EXT`` (options dropped) if its file is allowed (looked up beside the
    library, then beside the mesh), else dropped."""
    out = []
    for raw in _lines(data):
        line = raw.decode("latin-1").strip()
        words = line.split()
        key = words[0].lower() if words else "#"
        if key.startswith("#"):
            continue
        if key == "newmtl":
            out.append(line)
        elif key in _MTL_NUMBERS:
            if all(_is_number(w) or w.lower() in ("xyz", "-halo") for w in words[1:]):
                out.append(line)
            else:  # "Kd spectral file.rfl"
                names.note(line, "not read by fjrobots")
        elif key.startswith("map_") or key in _MTL_MAPS:
            args, i = words[1:], 0
            while i < len(args) and args[i].lower() in _MTL_OPTIONS:
                count = _MTL_OPTIONS[args[i].lower()]
                i += 1
                for _ in range(count):
                    if i < len(args) - 1 and (count < 3 or _is_number(args[i])):
                        i += 1
            refs = [r for r in (" ".join(args[i:]), args[-1] if args else "",
                                line[len(words[0]) :].strip()) if r]  # fmt: skip
            real, why = None, "no file named"
            for ref in dict.fromkeys(refs):
                real, why = names.find(ref, (folder,))
                if real is not None:
                    out.append(f"{words[0]} {names.copy(real)}")
                    break
            if real is None:
                names.note(refs[0] if refs else line, why)
    return "\n".join(out).encode("latin-1")


# -------------------------------------------------------------------------------- glTF, PLY


def _rewrite_gltf_json(doc, names: _Names):
    """The glTF document with each ``uri`` (of a buffer, an image, or anything an extension
    or glTF 1.0 names) copied, a ``data:`` one kept; an image left out is blank, any other
    ``uri`` left out is removed, and a buffer left out refuses the mesh (its geometry)."""
    if not isinstance(doc, dict):
        raise _Refused("it is not a glTF document (a JSON object)")

    def walk(x, top: str):
        if isinstance(x, list):
            return [walk(v, top) for v in x]
        if not isinstance(x, dict):
            return x
        out = {}
        for k, v in x.items():
            if k != "uri":
                out[k] = walk(v, top or k)
            elif isinstance(v, str) and v.strip().lower().startswith("data:"):
                out[k] = v
            elif isinstance(v, str):
                name = names.file(v)
                if name is None and top == "buffers":
                    raise _Refused(f"it names the buffer {v[:80]!r}, which is "
                                   f"{names.find(v)[1]}")  # fmt: skip
                name = names.blank() if name is None and top == "images" else name
                if name is not None:
                    out[k] = name
        return out

    return walk(doc, "")


def _rewrite_gltf(data: bytes, names: _Names) -> bytes:
    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except ValueError as e:  # UnicodeDecodeError too
        raise _Refused(f"it is not a glTF document ({e})") from e
    return json.dumps(_rewrite_gltf_json(doc, names)).encode("ascii")


def _rewrite_glb(data: bytes, names: _Names) -> bytes:
    """A binary glTF with its JSON chunk rewritten (:func:`_rewrite_gltf_json`), its other
    chunks (the embedded buffer) as they are."""
    if len(data) < 20 or data[:4] != b"glTF" or struct.unpack_from("<I", data, 4)[0] != 2:
        raise _Refused("it is not a binary glTF 2.0 file")
    chunks, off = [], 12
    while off + 8 <= len(data):
        n, kind = struct.unpack_from("<II", data, off)
        chunks.append((kind, data[off + 8 : off + 8 + n]))
        off += 8 + n
    if chunks[0][0] != 0x4E4F534A:  # "JSON"
        raise _Refused("its first chunk is not its JSON")
    try:
        doc = json.loads(chunks[0][1].decode("utf-8"))
    except ValueError as e:
        raise _Refused(f"its JSON chunk is not JSON ({e})") from e
    text = json.dumps(_rewrite_gltf_json(doc, names)).encode("ascii")
    body = b"".join(struct.pack("<II", len(c) + (-len(c) % 4), k) + c
                    + (b" " if k == 0x4E4F534A else b"\0") * (-len(c) % 4)
                    for k, c in [(0x4E4F534A, text), *chunks[1:]])  # fmt: skip
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _rewrite_ply(data: bytes, names: _Names) -> bytes | None:
    """A PLY with the ``TextureFile`` of its header copied or dropped; None if it names
    none."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise _Refused("it is not a PLY file (no header)")
    stop = data.find(b"\n", end)
    stop = len(data) if stop < 0 else stop + 1
    if b"texturefile" not in data[:stop].lower():
        return None
    lines = []
    for line in data[:stop].split(b"\n"):
        at = line.lower().find(b"texturefile")
        if at < 0:
            lines.append(line)
            continue
        name = names.file(line[at + 11 :].strip().decode("utf-8", "replace"))
        if name is not None:
            lines.append(f"comment TextureFile {name}".encode())
    return b"\n".join(lines) + data[stop:]


_REWRITERS = {".dae": _rewrite_dae, ".obj": _rewrite_obj, ".gltf": _rewrite_gltf,
              ".glb": _rewrite_glb, ".ply": _rewrite_ply}  # fmt: skip
