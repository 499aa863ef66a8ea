"""Options declared once.

A field of an options dataclass (:class:`~fjrobots.simulation.loop.RealisticLoop`,
:class:`~fjrobots.model.mismatch.ModelMismatch`) is declared with :func:`option`: its kind,
unit, bounds and help text live in the field's metadata. From that one declaration come

- the validation (:func:`validate`, called by the dataclass's ``__post_init__``),
- the command-line flags (:func:`add_flags`, :func:`from_flags`: ``--noise-q`` for
  ``noise_q``),
- the scenario-file keys and their types (:func:`from_table`: ``noise_q = 1e-5``),
- the sweep's parameter values (:func:`parse_text`),
- the metadata written with a result (:func:`as_record`).

One name per option everywhere: the flag is the field's name with ``-`` for ``_``.

Kinds: ``float``, ``int``, ``bool``, ``str`` (one of ``choices``), ``per_joint`` (one number
or one per joint, kept as a float or a tuple of floats). ``words`` are strings accepted
besides numbers (``torque_limit = "urdf"``); ``nullable`` admits ``None`` (the option off).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fjrobots.exceptions import InvalidParameterError

__all__ = [
    "Option",
    "add_flags",
    "as_record",
    "declared",
    "from_flags",
    "from_table",
    "given_flags",
    "markdown_table",
    "nested",
    "option",
    "parse_text",
    "validate",
]

KINDS = ("float", "int", "bool", "str", "per_joint")

#: Most runs of a sweep (a day of the paper scenario on two cores), ``--max-runs``' default:
#: a grid or a sample is counted before it is made.
MAX_RUNS = 100_000


@dataclass(frozen=True)
class Option:
    """What one option is: its kind, unit, help and bounds (see the module doc)."""

    kind: str
    help: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    strict: bool = False  # low is excluded (> low rather than >= low)
    choices: tuple[str, ...] | Callable[[], Sequence[str]] = ()
    words: tuple[str, ...] = ()
    nullable: bool = False

    def allowed(self) -> tuple[str, ...]:
        c = self.choices
        return tuple(c() if callable(c) else c)

    def describe_bounds(self) -> str:
        """The range as text, e.g. ``> 0`` or ``>= 1``."""
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.strict else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        return " and ".join(parts)


def option(default: Any, help: str, *, kind: str = "float", **spec: Any) -> Any:
    """A dataclass field declared as an option (see :class:`Option` for ``spec``)."""
    if kind not in KINDS:
        raise ValueError(f"option kind {kind!r} is not one of {KINDS}")
    return dataclasses.field(default=default, metadata={"option": Option(kind, help, **spec)})


def declared(cls_or_obj) -> Iterator[tuple[str, Option, Any]]:
    """(name, option, default) of each declared option, in field order; a field holding an
    options dataclass (:func:`nested`) contributes its own options."""
    for f in dataclasses.fields(cls_or_obj):
        opt = f.metadata.get("option")
        if opt is not None:
            yield f.name, opt, f.default
        elif "options" in f.metadata:
            yield from declared(f.metadata["options"])


def nested(cls: type, help: str = "") -> Any:
    """A dataclass field holding another options dataclass (default: its defaults), whose
    options appear flat beside the holder's (flags, file keys)."""
    return dataclasses.field(default_factory=cls, metadata={"options": cls, "help": help})


def validate(obj) -> None:
    """Check and normalise every declared option of the frozen dataclass ``obj`` in place;
    raise :class:`InvalidParameterError` naming the option, the value and what is allowed."""
    for f in dataclasses.fields(obj):
        opt = f.metadata.get("option")
        if opt is not None:
            object.__setattr__(obj, f.name, _coerce(f.name, opt, getattr(obj, f.name)))
        elif "options" in f.metadata:
            kind, value = f.metadata["options"], getattr(obj, f.name)
            if not isinstance(value, kind):
                raise InvalidParameterError(
                    f"{f.name} must be a {kind.__name__}, got {type(value).__name__}."
                )


def _coerce(name: str, opt: Option, value: Any) -> Any:
    if value is None:
        if opt.nullable:
            return None
        raise InvalidParameterError(f"{name} must be given ({_expected(opt)}), not None.")
    if isinstance(value, str) and value in opt.words:
        return value
    if opt.kind == "bool":
        if isinstance(value, bool):
            return value
        raise InvalidParameterError(f"{name} is {value!r}; give true or false.")
    if opt.kind == "str":
        allowed = opt.allowed()
        if isinstance(value, str) and (not allowed or value in allowed):
            return value
        raise InvalidParameterError(
            f"{name} {value!r} is unknown; choose one of {', '.join(allowed)}."
        )
    if opt.kind == "per_joint" and not _is_scalar(value):
        items = _sequence(name, opt, value)
        return tuple(_number(f"{name}[{i}]", opt, x) for i, x in enumerate(items))
    return _number(name, opt, value)


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, list | tuple) and getattr(value, "ndim", 0) == 0


def _sequence(name: str, opt: Option, value: Any) -> list:
    try:
        items = list(value)
    except TypeError:
        items = []
    if not items or any(not _is_scalar(x) for x in items):
        raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.")
    return items


def _number(name: str, opt: Option, value: Any) -> float | int:
    if isinstance(value, bool) or isinstance(value, str):
        raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.") from None
    if opt.kind == "int":
        if not math.isfinite(x) or x != int(x) or abs(x) > 2**53:
            raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.")
    elif not math.isfinite(x):
        raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.")
    too_low = opt.low is not None and (x <= opt.low if opt.strict else x < opt.low)
    too_high = opt.high is not None and x > opt.high
    if too_low or too_high:
        raise InvalidParameterError(f"{name} is {value!r}; {_expected(opt)}.")
    return int(x) if opt.kind == "int" else x


def _expected(opt: Option) -> str:
    what = {"float": "a number", "int": "a whole number", "per_joint": "a number or one per "
            "joint", "bool": "true or false", "str": "a name"}[opt.kind]  # fmt: skip
    bounds = opt.describe_bounds()
    text = f"it must be {what}" + (f" {bounds}" if bounds else "")
    text += f" [{opt.unit}]" if opt.unit else ""
    if opt.words:
        text += ", or " + " / ".join(repr(w) for w in opt.words)
    if opt.nullable:
        text += ", or left out (off)"
    return text


def parse_text(name: str, opt: Option, text: str) -> Any:
    """The value of option ``name`` from command-line or sweep text (``1e-5``, ``1,2,3`` per
    joint, ``urdf``, ``true``, ``none``), validated."""
    t = text.strip()
    if opt.nullable and t.lower() in ("none", "off"):
        return None
    if t in opt.words:
        return t
    if opt.kind == "bool":
        if t.lower() in ("true", "1", "yes", "on"):
            return True
        if t.lower() in ("false", "0", "no", "off"):
            return False
        raise InvalidParameterError(f"{name} is {text!r}; give true or false.")
    if opt.kind == "str":
        return _coerce(name, opt, t)
    if opt.kind == "per_joint" and "," in t:
        return _coerce(name, opt, [_float_text(name, opt, p) for p in t.split(",") if p.strip()])
    return _coerce(name, opt, _float_text(name, opt, t))


def _float_text(name: str, opt: Option, t: str) -> float:
    try:
        return float(t)
    except ValueError:
        raise InvalidParameterError(f"{name} is {t!r}; {_expected(opt)}.") from None


def _shown(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value).lower() if isinstance(
        value, bool) else str(value)


def flag(name: str) -> str:
    """The command-line flag of option ``name``."""
    return "--" + name.replace("_", "-")


def add_flags(parser: argparse.ArgumentParser | Any, cls: type, skip: Sequence[str] = ()) -> None:
    """One flag per declared option of ``cls`` but ``skip`` (default None: not given keeps
    the base)."""
    for name, opt, default in declared(cls):
        if name in skip:
            continue
        shown = "off" if default is None else _shown(default)
        unit = f" [{opt.unit}]" if opt.unit else ""
        # a registry's names are read when parsing, not while the parser is built
        choices = opt.allowed() if opt.kind == "str" and not callable(opt.choices) else ()
        extra = (f"; one of {', '.join(choices)}" if choices
                 else "; a registered name" if opt.kind == "str" else "")  # fmt: skip
        parser.add_argument(flag(name), dest=f"opt_{name}", default=None,
                            metavar=name.upper() if not choices else "NAME",
                            help=f"{opt.help}{unit} (default {shown}{extra})")  # fmt: skip


def given_flags(args: argparse.Namespace, cls: type) -> list[str]:
    """The flags of ``cls``'s options given on the command line."""
    return [flag(n) for n, _, _ in declared(cls) if getattr(args, f"opt_{n}", None) is not None]


def from_flags(args: argparse.Namespace, base):
    """``base`` (an options dataclass instance) with the flags given laid over it."""
    given = {n: (o, getattr(args, f"opt_{n}", None)) for n, o, _ in declared(type(base))}
    changes = {n: parse_text(flag(n), o, text) for n, (o, text) in given.items()
               if text is not None}  # fmt: skip
    return replace_flat(base, changes)


def from_table(table: Mapping[str, Any], cls: type, where: str, base=None):
    """An instance of ``cls`` from a scenario file's table (keys = option names, flat),
    laid over ``base`` (default: the defaults). An unknown key names the allowed ones."""
    names = [n for n, _, _ in declared(cls)]
    extra = sorted(set(table) - set(names))
    if extra:
        raise InvalidParameterError(
            f"{where}: unknown key(s) {', '.join(extra)}; allowed: {', '.join(names)}."
        )
    base = cls() if base is None else base
    try:
        return replace_flat(base, dict(table))
    except InvalidParameterError as e:
        raise InvalidParameterError(f"{where}: {e}") from None


def replace_flat(obj, changes: Mapping[str, Any]):
    """``obj`` with ``changes`` (option name -> value) applied, nested options included."""
    own, inner = {}, {}
    for f in dataclasses.fields(obj):
        if "options" in f.metadata:
            sub = {k: v for k, v in changes.items()
                   if k in {n for n, _, _ in declared(f.metadata["options"])}}  # fmt: skip
            if sub:
                inner[f.name] = replace_flat(getattr(obj, f.name), sub)
        elif f.name in changes:
            own[f.name] = changes[f.name]
    return dataclasses.replace(obj, **own, **inner)


def as_record(obj) -> dict[str, Any]:
    """The declared options of ``obj`` as JSON-ready values (tuples as lists), flat."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if "options" in f.metadata:
            out.update(as_record(value))
        elif "option" in f.metadata:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def markdown_table(cls: type) -> str:
    """The declared options of ``cls`` as a Markdown table: flag, scenario-file key, meaning
    with its unit and bounds, default (``docs/sampled_loop.md`` holds this table)."""
    rows = ["| flag | file key | meaning | default |", "|---|---|---|---|"]
    for name, opt, default in declared(cls):
        unit = f" [{opt.unit}]" if opt.unit else ""
        bounds = opt.describe_bounds()
        extra = []
        if bounds:
            extra.append(bounds)
        if opt.kind == "str" and opt.allowed():
            extra.append("one of " + ", ".join(f"`{c}`" for c in opt.allowed()))
        if opt.words:
            extra.append("or " + ", ".join(f"`{w}`" for w in opt.words))
        shown = "off" if default is None else f"`{_shown(default)}`"
        what = opt.help.replace("|", "\\|") + unit + (f"; {'; '.join(extra)}" if extra else "")
        rows.append(f"| `{flag(name)}` | `{name}` | {what} | {shown} |")
    return "\n".join(rows)
