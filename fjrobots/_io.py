"""Atomic file writing: a temporary file in the same folder, then a rename.

A crash or Ctrl-C mid-write leaves the old file (or none), never a half-written one. A command
that writes several files into a folder writes them into a temporary folder beside it
(:func:`staged_dir`) and moves them in only when everything succeeded. Output paths are
checked before the work starts (:func:`check_output_dir`, :func:`check_output_file`).
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

__all__ = [
    "atomic_open",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "staged_dir",
]


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", **kwargs) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; rename it to ``path`` on success.

    The file gets the permissions of any new file (0666 less the umask), not mkstemp's 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return Path(path)


def _error(message: str):
    from fjrobots.exceptions import InvalidParameterError

    return InvalidParameterError(message)


def _existing_ancestor(path: Path) -> Path:
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path(".")


def _check_writable_folder(path: Path, option: str) -> None:
    """The folder ``path`` (or, if it does not exist yet, its nearest existing ancestor) must
    be a folder this process can create files in (probed: root ignores permission bits)."""
    anc = _existing_ancestor(path)
    if not anc.is_dir():
        raise _error(f"{option} {path}: {anc} is a file, not a folder. Choose another "
                     f"{option}.")  # fmt: skip
    try:
        fd, probe = tempfile.mkstemp(dir=anc, prefix=".fjrobots-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise _error(f"{option} {path}: cannot write into {anc} ({e.strerror or e}). Choose a "
                     f"writable {option}.") from None  # fmt: skip


def check_output_dir(path: str | os.PathLike, option: str = "--out",
                     files: Iterable[str] = ()) -> Path:  # fmt: skip
    """Check, before any work, that ``path`` can be an output folder: not a file, inside a
    folder that can be written, and holding nothing but regular files where the command
    writes its ``files`` (names or glob patterns: ``"*.png"``). Raises
    :class:`~fjrobots.exceptions.InvalidParameterError`."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise _error(f"{option} {path} is a file; it must be a folder (the outputs go into it). "
                     f"Choose another {option}, e.g. {path.with_suffix('')}_out.")  # fmt: skip
    _check_writable_folder(path, option)
    for target in (t for pattern in files for t in path.glob(pattern)):
        _check_replaceable(target, option)
    return path


def _check_replaceable(target: Path, option: str) -> None:
    if target.is_symlink() or not target.is_file():
        raise _error(f"{option}: {target} is a folder or not a regular file, where a file of "
                     f"the outputs goes; move it away or choose another {option}.")  # fmt: skip


def check_output_file(path: str | os.PathLike, option: str) -> Path:
    """Check, before any work, that ``path`` can be written as a file: not a folder, in a
    folder that can be written (an existing file is replaced)."""
    path = Path(path)
    if path.is_dir():
        raise _error(f"{option} {path} is a folder; give a file name, e.g. "
                     f"{path / 'out.json'}.")  # fmt: skip
    if os.path.lexists(path) and not path.is_file():
        raise _error(f"{option} {path} exists and is not a regular file; choose another "
                     f"{option}.")  # fmt: skip
    _check_writable_folder(path.parent, option)
    return path


@contextlib.contextmanager
def staged_dir(out: str | os.PathLike) -> Iterator[Path]:
    """A temporary folder beside ``out`` to write the outputs into; on success its files are
    moved into ``out`` (created if needed; files of the same name replaced), on any error it
    is removed with the parent folders made for it: nothing is left behind."""
    out = Path(out)
    check_output_dir(out)
    made = [p for p in (out.parent, *out.parent.parents) if not os.path.lexists(p)]
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_orphans(out)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.{os.getpid()}.",
                                suffix=".tmp"))  # fmt: skip
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # a new folder's mode, not mkdtemp's 0700
        yield tmp
        if not os.path.lexists(out):
            os.rename(tmp, out)
        else:
            _merge(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made:  # deepest first
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
    shutil.rmtree(tmp, ignore_errors=True)


def _remove_orphans(out: Path) -> None:
    """Remove the temporary folders beside ``out`` of :func:`staged_dir` calls whose process
    is gone (killed before it could clean up: SIGKILL, a power cut)."""
    for tmp in out.parent.glob(f".{glob.escape(out.name)}.*.*.tmp"):
        pid = tmp.name[len(out.name) + 2:].split(".", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or not tmp.is_dir():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(tmp, ignore_errors=True)
        except OSError:  # alive, another user's
            pass


def _merge(src: Path, dst: Path) -> None:
    """Move the files of ``src`` into ``dst``: refused before any is moved if one would
    replace a folder (or a folder a file)."""
    for entry in src.rglob("*"):
        target = dst / entry.relative_to(src)
        if os.path.lexists(target) and (entry.is_dir() != (target.is_dir()
                                                           and not target.is_symlink())):
            _check_replaceable(target, "--out")
            raise _error(f"--out: {target} is a file where a folder of the outputs goes; move "
                         "it away or choose another --out.")  # fmt: skip
    _move(src, dst)


def _move(src: Path, dst: Path) -> None:
    dst.mkdir(exist_ok=True)
    for entry in src.iterdir():
        target = dst / entry.name
        if entry.is_dir() and not entry.is_symlink():
            _move(entry, target)
        else:
            os.replace(entry, target)
