"""The controllers a sampled run can use, by name: each one registers where it is defined.

A controller is one class in one file, registered with a decorator::

    from fjrobots.control.registry import register_controller
    from fjrobots.control.stepper import SampledController

    @register_controller("mine", summary="my controller, in one line")
    class Mine(SampledController):
        ...

Registering sets the class's ``name`` and records one entry (:class:`ControllerInfo`): the
name, the one-line summary, the class, whether the pre-run linearised check covers it
(``checked``), whether it is slow (``slow``: left out of the default set of
``compare-controllers``) and the keyword options its ``from_loop`` takes besides the loop
(``options``). The class builds itself for a run with
``from_loop(model, gains, reference, loop, **options)`` (the nominal model, the gains, the
reference, the sampled loop's options; the default is
:meth:`fjrobots.control.stepper.SampledController.from_loop`); :func:`make_controller` calls
it by name.

The built-in controllers register in their own modules (:data:`BUILTIN_MODULES`); this module
imports them the first time the registry is read, and nothing heavy before (the command line
builds its parser without NumPy, and lists the names when its help is printed). A user's
controller registers the same way, from the user's module, once that module is imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING

from fjrobots.exceptions import InvalidParameterError

if TYPE_CHECKING:  # annotations only
    import numpy as np

__all__ = [
    "BUILTIN_MODULES",
    "ControllerInfo",
    "controller_info",
    "controller_names",
    "controllers",
    "controllers_table",
    "make_controller",
    "register_controller",
    "resolve_torque_limit",
    "unregister_controller",
]

#: The modules that define (and register) the built-in controllers, in the order they are
#: listed.
BUILTIN_MODULES = (
    "fjrobots.control.realtime",
    "fjrobots.control.antiwindup",
    "fjrobots.control.adaptive",
    "fjrobots.control.baselines",
)


@dataclass(frozen=True)
class ControllerInfo:
    """One registered controller.

    Attributes:
        name: The name runs, tables and the command line use.
        summary: What it is, in one line.
        cls: The class; ``cls.from_loop(model, gains, reference, loop, **options)`` builds it.
        checked: Whether the pre-run linearised check (of the DSC's loop,
            :mod:`fjrobots.simulation.linear_check`) covers it.
        slow: Whether it is left out of the default set of ``compare-controllers``.
        options: The keyword options ``from_loop`` takes besides the loop (e.g.
            ``"adaptation"``).
    """

    name: str
    summary: str
    cls: type
    checked: bool = False
    slow: bool = False
    options: tuple[str, ...] = ()


_REGISTRY: dict[str, ControllerInfo] = {}
_loaded = False


def _check_entry(name, summary) -> None:
    if not isinstance(name, str) or not name or any(c.isspace() or c == "," for c in name):
        raise InvalidParameterError(
            f"a controller's name must be a non-empty string without spaces or commas (a list "
            f"on the command line is comma-separated); got {name!r}."
        )
    if not isinstance(summary, str) or not summary.strip() or "\n" in summary:
        raise InvalidParameterError(
            f"controller {name!r}: summary must be one non-empty line; got {summary!r}."
        )


def register_controller(name: str, *, summary: str, checked: bool = False, slow: bool = False,
                        options: tuple[str, ...] = ()):  # fmt: skip
    """Class decorator: register a sampled controller under ``name`` (module docstring).

    The class must have ``from_loop`` (a
    :class:`~fjrobots.control.stepper.SampledController` has it). Registering a class under
    a name another class holds is refused; the same class again (its module reloaded)
    replaces the entry.

    Raises:
        InvalidParameterError: a bad name or summary, the name already taken, or no
            ``from_loop``.
    """
    _check_entry(name, summary)

    def register(cls: type) -> type:
        if not callable(getattr(cls, "from_loop", None)):
            raise InvalidParameterError(
                f"controller {name!r}: {cls.__qualname__} has no from_loop(model, gains, "
                "reference, loop); derive it from fjrobots.control.stepper.SampledController."
            )
        old = _REGISTRY.get(name)
        if old is not None and (old.cls.__module__, old.cls.__qualname__) != (
                cls.__module__, cls.__qualname__):  # fmt: skip
            raise InvalidParameterError(
                f"controller name {name!r} is taken by {old.cls.__module__}."
                f"{old.cls.__qualname__}; choose another name."
            )
        cls.name = name
        _REGISTRY[name] = ControllerInfo(name, summary.strip(), cls, bool(checked), bool(slow),
                                         tuple(options))  # fmt: skip
        return cls

    return register


def unregister_controller(name: str) -> None:
    """Remove ``name`` from the registry (a user's controller, e.g. at the end of a test)."""
    _REGISTRY.pop(name, None)


def _load() -> None:
    global _loaded
    if not _loaded:
        _loaded = True  # first, so that a module reading the registry as it loads sees it
        try:
            for module in BUILTIN_MODULES:
                import_module(module)
        except BaseException:
            _loaded = False
            raise


def controllers() -> dict[str, ControllerInfo]:
    """Every registered controller, name -> entry: the built-in ones first (in the order of
    :data:`BUILTIN_MODULES`, then of definition), then the others as registered."""
    _load()
    rank = {m: i for i, m in enumerate(BUILTIN_MODULES)}
    order = sorted(enumerate(_REGISTRY.values()),
                   key=lambda e: (rank.get(e[1].cls.__module__, len(rank)), e[0]))  # fmt: skip
    return {e.name: e for _, e in order}


def controller_names(*, slow: bool = True) -> tuple[str, ...]:
    """The registered names (``slow=False``: without the slow ones)."""
    return tuple(k for k, e in controllers().items() if slow or not e.slow)


def controller_info(name: str) -> ControllerInfo:
    """The entry of ``name``.

    Raises:
        InvalidParameterError: no controller has that name (the message lists them).
    """
    entries = controllers()
    if name not in entries:
        raise InvalidParameterError(
            f"controller {name!r} is unknown; choose one of {', '.join(entries)}."
        )
    return entries[name]


def controllers_table() -> str:
    """The Markdown table ``| controller | what it is |``, one row per controller."""
    rows = [f"| `{e.name}` | {e.summary} |" for e in controllers().values()]
    return "\n".join(["| controller | what it is |", "|---|---|", *rows])


def make_controller(name: str, model, gains, reference, loop, **options):
    """The controller ``name`` built by its class's ``from_loop`` on the nominal ``model`` with
    ``gains``, tracking ``reference``, for the sampled ``loop``; ``options`` must be among the
    entry's ``options``.

    Raises:
        InvalidParameterError: an unknown name, or an option the controller does not take.
    """
    info = controller_info(name)
    for key in options:
        if key not in info.options:
            takers = [e.name for e in controllers().values() if key in e.options]
            raise InvalidParameterError(
                f"the option {key!r} applies to {' and '.join(takers) or 'no controller'} "
                f"only, not to {name!r}; drop it"
                + (f" or choose {' or '.join(takers)}." if takers else ".")
            )
    return info.cls.from_loop(model, gains, reference, loop, **options)


def resolve_torque_limit(loop, plant) -> np.ndarray | None:
    """The per-joint torque limits [N m] (n,) of ``loop`` (its ``torque_limit``: None, a number,
    one per joint, or ``"urdf"``) for ``plant``, or None."""
    import numpy as np

    from fjrobots._validation import per_joint

    lim = loop.torque_limit
    if lim is None:
        return None
    if isinstance(lim, str):  # "urdf"
        eff = getattr(plant.rigid, "effort_limits", None)
        if eff is None:
            raise InvalidParameterError(
                "torque_limit='urdf' needs a URDF (Pinocchio) model; this robot has none. "
                "Give the limits as numbers."
            )
        eff = np.asarray(eff, dtype=float)
        if not np.all(np.isfinite(eff)) or np.any(eff <= 0):
            raise InvalidParameterError(
                f"The URDF's effort limits {eff.tolist()} are not all finite and > 0; give "
                "torque_limit as numbers."
            )
        return eff
    return np.array(per_joint(lim, plant.n, "torque_limit", positive=True,
                              joint_names=plant.joint_names))  # fmt: skip
