"""Command-line options shared by several subcommands: which chain of a robot, and the
sampled (hardware-like) loop's options."""

from __future__ import annotations

import argparse

from fjrobots.cli import floats

__all__ = ["adaptation_from_args", "add_adaptation_options", "add_chain_options",
           "add_loop_options", "chain_from_args", "lock_pairs", "loop_from_args",
           "loop_options_given", "start_from_args"]  # fmt: skip


def lock_pairs(text: str) -> dict[str, float]:
    """Parse ``name=value,name2=value2`` (for ``--lock``)."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, sep, value = part.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not NAME=VALUE (e.g. --lock panda_finger_joint1=0.0)"
            ) from None
    if not out:
        raise argparse.ArgumentTypeError("expected NAME=VALUE[,NAME=VALUE...]")
    return out


def table_entry(text: str) -> tuple[str, object]:
    """Parse ``KEY=VALUE`` with a TOML value (``0.3``, ``[0.1, 0.2]``, ``true``); a value that
    is not TOML is the text itself (``kind=sinusoid``, ``file=path.csv``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise argparse.ArgumentTypeError(
            f"{text!r} is not KEY=VALUE (e.g. --reference kind=sinusoid)")
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover (Python 3.10)
        import tomli as tomllib
    try:
        return key.strip(), tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key.strip(), value.strip()


def add_chain_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lock", type=lock_pairs, default=None, metavar="NAME=VAL,...",
                   help="joints to freeze at a position [rad or m], e.g. the Panda's fingers")
    p.add_argument("--root", default=None, metavar="LINK",
                   help="link fixed to the world (default: the URDF's root link)")
    p.add_argument("--tip", default=None, metavar="LINK",
                   help="last link of the chain to control; other moving joints are locked")
    p.add_argument("--repair-inertia", action="store_true",
                   help="replace each inertia no rigid body has (a broken triangle "
                   "inequality) with the nearest consistent one, noted, instead of refusing")
    from fjrobots.model.meshes import parse_package_dir

    p.add_argument("--package-dir", action="append", default=[], metavar="NAME=FOLDER",
                   type=parse_package_dir,
                   help="the folder of package NAME: a xacro file's $(find NAME), "
                   "package://NAME/... meshes (repeat the option); meshes are read only from "
                   "the robot file's folder and these")


def chain_from_args(args: argparse.Namespace) -> dict:
    """The loader's keywords of :func:`add_chain_options`' flags (``lock``, ``root``, ``tip``,
    ``repair_inertia``, ``package_dirs``)."""
    return {"lock": args.lock, "root": args.root, "tip": args.tip,
            "repair_inertia": args.repair_inertia, "package_dirs": dict(args.package_dir)}


def add_loop_options(p: argparse.ArgumentParser, *, controller: bool = True) -> None:
    """The :class:`~fjrobots.simulation.loop.RealisticLoop` options as flags, one per declared
    option (:mod:`fjrobots.options`); ``controller`` False leaves out ``--controller``."""
    from fjrobots.options import add_flags
    from fjrobots.simulation.loop import RealisticLoop, StartOptions

    g = p.add_argument_group("sampled loop (a flag given runs it; every effect off by default)")
    add_flags(g, RealisticLoop, skip=() if controller else ("controller",))
    add_flags(p.add_argument_group("start (either loop)"), StartOptions)


def start_from_args(args: argparse.Namespace, scenario):
    """``scenario`` with the :class:`~fjrobots.simulation.loop.StartOptions` flags given laid
    over its start (they do not run the sampled loop)."""
    from fjrobots.options import from_flags

    return scenario.replace(start=from_flags(args, scenario.start))


def loop_options_given(args: argparse.Namespace) -> list[str]:
    """The loop flags given on the command line, as ``--name``."""
    from fjrobots.options import given_flags
    from fjrobots.simulation.loop import RealisticLoop

    return given_flags(args, RealisticLoop)


def loop_from_args(args: argparse.Namespace, base=None):
    """The :class:`~fjrobots.simulation.loop.RealisticLoop` of the flags (and the adaptation
    flags); a flag not given keeps ``base``'s value (default: the paper's loop)."""
    from fjrobots.options import from_flags
    from fjrobots.simulation.loop import RealisticLoop

    loop = from_flags(args, RealisticLoop() if base is None else base)
    adaptation = adaptation_from_args(args)
    return loop if adaptation is None else loop.replace(adaptation=adaptation)


#: The dsc-adaptive flags: (flag, AdaptationGains field, type, help).
ADAPTATION_FLAGS = (
    ("--gamma-payload", "gamma_payload", float,
     "prior covariance of the links' parameters [1/(N m)^2], >= 0, 0 keeps them fixed (1e4)"),
    ("--gamma-km", "gamma_km", float,
     "prior covariance of Km, relative to Km^2 [1/(N m)^2], >= 0, 0 keeps Km fixed (1e4)"),
    ("--km-min", "km_min", floats, "lower end of the Km interval [N m/rad], one value or one "
     "per joint (0.5 x nominal)"),
    ("--km-max", "km_max", floats, "upper end of the Km interval [N m/rad] (2 x nominal)"),
    ("--adapt-filter", "filter_bandwidth", float,
     "pole of the identifier's filter lambda^2/(s + lambda)^2 [1/s] (10)"),
    ("--adapt-forget", "forgetting", float,
     "time constant of the identifier's forgetting factor [s] (1)"),
    ("--adapt-bandwidth", "estimate_bandwidth", float,
     "pole of the low-pass from the identified to the applied estimate [1/s] (20)"),
    ("--adapt-start", "start_time", float, "the identifier's filters start this long after "
     "the start [s] (0.2)"),
)


def add_adaptation_options(p: argparse.ArgumentParser) -> None:
    """The :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive`` as flags."""
    g = p.add_argument_group("dsc-adaptive (docs/adaptive.md; only with that controller)")
    for flag, field, kind, text in ADAPTATION_FLAGS:
        g.add_argument(flag, dest=f"adapt_{field}", type=kind, default=None, help=text)


def adaptation_from_args(args: argparse.Namespace):
    """The :class:`~fjrobots.control.adaptive.AdaptationGains` of the flags given (the others
    at their defaults), or None if none is given."""
    given = {f: getattr(args, f"adapt_{f}") for _, f, _, _ in ADAPTATION_FLAGS
             if getattr(args, f"adapt_{f}", None) is not None}  # fmt: skip
    if not given:
        return None
    from fjrobots.control.adaptive import AdaptationGains

    return AdaptationGains(**given)
