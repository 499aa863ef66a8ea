"""Command-line options shared by several subcommands: which chain of a robot, and the
sampled (hardware-like) loop's options."""

from __future__ import annotations

import argparse

from fjrobots.cli import floats

__all__ = ["adaptation_from_args", "add_adaptation_options", "add_chain_options",
           "add_loop_options", "lock_pairs", "loop_from_args", "loop_options_given"]  # fmt: skip


#: The loop flags and their defaults (those of RealisticLoop, the paper's assumptions). The
#: parser's defaults are None so that :func:`loop_options_given` can tell a given flag.
_LOOP_DEFAULTS = {"rate": 1000.0, "noise_q": 0.0, "noise_qm": 0.0, "counts": None, "delay": 0,
                  "torque_limit": None, "torque_rate_limit": None, "soft_start": 0.0,
                  "payload": 0.0, "mass_scale": 1.0, "km_scale": 1.0, "seed": 0}  # fmt: skip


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


def add_chain_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lock", type=lock_pairs, default=None, metavar="NAME=VAL,...",
                   help="joints to freeze at a position [rad or m], e.g. the Panda's fingers")
    p.add_argument("--root", default=None, metavar="LINK",
                   help="link fixed to the world (default: the URDF's root link)")
    p.add_argument("--tip", default=None, metavar="LINK",
                   help="last link of the chain to control; other moving joints are locked")


def add_loop_options(p: argparse.ArgumentParser) -> None:
    """The :class:`~fjrobots.simulation.sampled.RealisticLoop` options as command-line flags."""
    g = p.add_argument_group("sampled loop (all off by default, as in the paper)")
    g.add_argument("--rate", type=float, default=None, help="control rate [Hz] (1000)")
    g.add_argument("--noise-q", type=float, default=None, help="link encoder noise std [rad]")
    g.add_argument("--noise-qm", type=float, default=None, help="motor encoder noise std [rad]")
    g.add_argument("--counts", type=int, default=None, help="encoder counts per revolution")
    g.add_argument("--delay", type=int, default=None, help="measurement delay [samples]")
    g.add_argument(
        "--torque-limit",
        default=None,
        help="torque limit [N m]: one value, one per joint (a,b,c) or 'urdf'",
    )
    g.add_argument("--torque-rate-limit", type=floats, default=None,
                   help="torque rate limit [N m/s], one value or one per joint")  # fmt: skip
    g.add_argument("--soft-start", type=float, default=None, metavar="SECONDS",
                   help="start from the first measurement and blend into q_d over SECONDS "
                   "(0: the scenario's start)")  # fmt: skip
    g.add_argument(
        "--payload",
        type=float,
        default=None,
        help="payload at the tip that the controller does not know [kg]",
    )
    g.add_argument(
        "--mass-scale",
        type=floats,
        default=None,
        help="true/nominal link mass factor, one value or one per joint",
    )
    g.add_argument("--km-scale", type=floats, default=None, help="true/nominal Km factor")
    g.add_argument("--seed", type=int, default=None, help="noise seed (0)")


def loop_options_given(args: argparse.Namespace) -> list[str]:
    """The loop flags given on the command line, as ``--name``."""
    return [f"--{k.replace('_', '-')}" for k in _LOOP_DEFAULTS if getattr(args, k) is not None]


def loop_from_args(args: argparse.Namespace, base=None):
    """The :class:`~fjrobots.simulation.sampled.RealisticLoop` of the flags; a flag not given
    keeps ``base``'s value (default: the paper's loop)."""
    import dataclasses

    from fjrobots.simulation.sampled import RealisticLoop

    base = RealisticLoop() if base is None else base
    mm = base.mismatch

    def get(key, current):
        v = getattr(args, key)
        return current if v is None else v

    lim = args.torque_limit
    if lim is not None and lim != "urdf":
        try:
            lim = floats(lim)
        except argparse.ArgumentTypeError as e:
            from fjrobots.exceptions import InvalidParameterError

            raise InvalidParameterError(f"--torque-limit: {e}; or give 'urdf'.") from None
    return base.replace(
        rate=get("rate", base.rate),
        noise_q=get("noise_q", base.noise_q),
        noise_qm=get("noise_qm", base.noise_qm),
        counts_per_rev=get("counts", base.counts_per_rev),
        delay=get("delay", base.delay),
        torque_limit=base.torque_limit if lim is None else lim,
        torque_rate_limit=get("torque_rate_limit", base.torque_rate_limit),
        soft_start=get("soft_start", base.soft_start),
        mismatch=dataclasses.replace(
            mm, payload=get("payload", mm.payload), mass_scale=get("mass_scale", mm.mass_scale),
            Km_scale=get("km_scale", mm.Km_scale),
        ),
        seed=get("seed", base.seed),
    )


#: The dsc-adaptive flags: (flag, AdaptationGains field, type, help).
_ADAPTATION_FLAGS = (
    ("--gamma-payload", "gamma_payload", float,
     "prior covariance of the payload parameters [1/(N m)^2], >= 0, 0 turns it off (1e4)"),
    ("--gamma-km", "gamma_km", float,
     "prior covariance of Km, relative to Km^2 [1/(N m)^2], >= 0, 0 keeps Km fixed (1e4)"),
    ("--km-min", "km_min", floats, "lower end of the Km interval [N m/rad], one value or one "
     "per joint (0.5 x nominal)"),
    ("--km-max", "km_max", floats, "upper end of the Km interval [N m/rad] (2 x nominal)"),
    ("--adapt-filter", "filter_bandwidth", float,
     "low-pass pole of the identifier's regression [1/s] (5)"),
    ("--adapt-bandwidth", "estimate_bandwidth", float,
     "pole of the low-pass from the identified to the applied estimate [1/s] (20)"),
    ("--adapt-start", "start_time", float, "the identifier starts this long after the start "
     "[s] (0.2)"),
)


def add_adaptation_options(p: argparse.ArgumentParser) -> None:
    """The :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive`` as flags."""
    g = p.add_argument_group("dsc-adaptive (docs/adaptive.md; only with that controller)")
    for flag, field, kind, text in _ADAPTATION_FLAGS:
        g.add_argument(flag, dest=f"adapt_{field}", type=kind, default=None, help=text)


def adaptation_from_args(args: argparse.Namespace):
    """The :class:`~fjrobots.control.adaptive.AdaptationGains` of the flags given (the others
    at their defaults), or None if none is given."""
    given = {f: getattr(args, f"adapt_{f}") for _, f, _, _ in _ADAPTATION_FLAGS
             if getattr(args, f"adapt_{f}", None) is not None}  # fmt: skip
    if not given:
        return None
    from fjrobots.control.adaptive import AdaptationGains

    return AdaptationGains(**given)
