"""Lazy package attributes (PEP 562): a package's names are imported on first access.

``import fjrobots`` then costs the package's ``__init__`` files and nothing else; NumPy,
Pinocchio, SciPy, numba and matplotlib load when a name that needs them is first used. Every
name stays where it was: ``fjrobots.simulate``, ``from fjrobots import simulate``,
``fjrobots.control``, ``__all__`` and ``dir()`` all work as with eager imports.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Iterable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str,
    namespace: dict,
    exports: Mapping[str, str],
    submodules: Iterable[str] = (),
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Args:
        package: The package's ``__name__``.
        namespace: Its ``globals()``: a loaded name is stored there, so ``__getattr__`` runs
            once per name.
        exports: Public name -> absolute module that defines it.
        submodules: Subpackage/module names (relative) reachable as attributes.
    """
    subs = frozenset(submodules)
    _keep_exports_over_submodules(package, exports)

    def __getattr__(name: str) -> object:
        if name in exports:
            value = getattr(importlib.import_module(exports[name]), name)
        elif name in subs:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports) | subs)

    return __getattr__, __dir__


def _keep_exports_over_submodules(package: str, exports: Mapping[str, str]) -> None:
    """Importing ``pkg.simulate`` (the module) makes Python set ``pkg.simulate = <module>``,
    which would hide the exported function ``simulate`` of the same name; an eager
    ``from pkg.simulate import simulate`` in ``__init__`` used to overwrite it. The package's
    module class drops that one assignment, so the export wins as before."""
    clashing = frozenset(name for name, mod in exports.items() if mod == f"{package}.{name}")
    if not clashing:
        return

    class _Package(types.ModuleType):
        def __setattr__(self, name: str, value: object) -> None:
            if name in clashing and isinstance(value, types.ModuleType):
                return
            super().__setattr__(name, value)

    sys.modules[package].__class__ = _Package
