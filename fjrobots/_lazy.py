"""Lazy package attributes (PEP 562): a package's names are imported on first access.

``import fjrobots`` then costs the package's ``__init__`` files and nothing else; NumPy,
Pinocchio, SciPy, numba and matplotlib load when a name that needs them is first used. Every
name stays where it was: ``fjrobots.simulate``, ``from fjrobots import simulate``,
``fjrobots.control``, ``__all__`` and ``dir()`` all work as with eager imports.

A package does not export a name that is also one of its modules (``fjrobots.simulation``'s
module ``simulate``): importing the module sets the package's attribute to it, so the name
would change meaning with what was imported before; such a name is exported one level up,
from its defining module (``fjrobots.simulate``).
"""

from __future__ import annotations

import importlib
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
