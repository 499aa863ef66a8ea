"""The controllers a sampled run can use, by name (``dsc``, ``motor-pd``, ...): thin wrappers
over :mod:`fjrobots.control.registry`, where each controller registers where it is defined.

:data:`CONTROLLERS` maps each name to its one-line summary (read from the registry when it is
read: a controller registered later shows too); :func:`build_controller` makes the real-time
stepper for a scenario (its nominal model, gains and reference) and a sampled loop (rate,
discretisation, torque limit). Studies and the command line list and pick controllers
through this module. Importing it imports neither the controllers nor NumPy: the command
line's help lists the names without them.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

from fjrobots.control import registry
from fjrobots.control.registry import resolve_torque_limit

if TYPE_CHECKING:  # annotations only
    from fjrobots.control.stepper import RealTimeController

__all__ = ["CONTROLLERS", "build_controller", "controller_info", "resolve_torque_limit"]


class _Summaries(Mapping):
    """Name -> one-line summary of every registered controller, read from the registry."""

    def __getitem__(self, name: str) -> str:
        entries = registry.controllers()
        if name not in entries:
            raise KeyError(name)
        return entries[name].summary

    def __iter__(self) -> Iterator[str]:
        return iter(registry.controllers())

    def __len__(self) -> int:
        return len(registry.controllers())

    def __contains__(self, name: object) -> bool:
        return name in registry.controllers()

    def __repr__(self) -> str:
        return repr(dict(self))


#: Controller names accepted by :func:`build_controller` and the CLI, with one-line summaries.
CONTROLLERS: Mapping[str, str] = _Summaries()


def controller_info(name: str) -> registry.ControllerInfo:
    """The registry's entry for ``name`` (its summary, class, whether the pre-run check
    covers it, whether its run is slow); an unknown name is refused in one line."""
    return registry.controller_info(name)


def build_controller(name: str, scenario, loop, *, adaptation=None) -> RealTimeController:
    """The controller ``name`` for ``scenario`` (nominal model, gains, reference) and ``loop``
    (rate, discretisation; ``loop.limit_known``: the DSC's observer integrates the applied,
    clipped torque the loop reports through ``applied``, else its own command). ``dsc-aw``
    always knows the loop's torque limit and torque rate limit: that is its design.
    ``adaptation``: :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive``
    (default its defaults); given with a controller that takes none, it is refused."""
    options = {} if adaptation is None else {"adaptation": adaptation}
    return registry.make_controller(name, scenario.nominal, scenario.gains, scenario.reference,
                                    loop, **options)  # fmt: skip
