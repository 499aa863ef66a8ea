"""``fjrobots play``: watch a saved run in meshcat, live or as one standalone HTML file."""

from __future__ import annotations

import argparse
import signal
import sys

from fjrobots.model.meshes import parse_package_dir

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "play",
        help="play a saved run (result.npz) in meshcat, or write it as a standalone HTML file",
        description="Play RESULT.npz in a meshcat viewer in real time (it prints the URL; "
        "Ctrl-C stops it). The robot is solid, the reference q_d a translucent ghost, the "
        "motor positions qm a red ghost with --show-motor. With --html OUT.html it writes one "
        "self-contained page (no server, no network; play/pause/scrub under 'Animations') and "
        "exits. Needs meshcat: pip install \"fjrobots[viz]\".",
    )
    p.add_argument("result", metavar="RESULT.npz", help="a result written by fjrobots")
    p.add_argument("--speed", type=float, default=1.0,
                   help="simulated seconds per second (default %(default)g = real time)")
    p.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    p.add_argument("--show-motor", action="store_true", help="also draw the motor positions qm")
    p.add_argument("--html", metavar="OUT.html", default=None,
                   help="write a standalone HTML file instead of serving a live viewer")
    p.add_argument("--fps", type=float, default=30.0,
                   help="frames per second of the HTML animation / live updates "
                   "(default %(default)g)")
    p.add_argument("--urdf", default=None,
                   help="URDF to draw (default: the one the run was made with)")
    p.add_argument("--mesh-faces", type=int, default=4000, metavar="N",
                   help="HTML: draw each mesh simplified to at most N triangles "
                   "(default %(default)s; "
                   "0: the mesh files as they are, with their colours, a bigger page)")
    p.add_argument("--package-dir", action="append", default=[], metavar="NAME=FOLDER",
                   type=parse_package_dir,
                   help="where package://NAME/... meshes are (repeat the option); meshes are "
                   "read only from the URDF's folder and these")
    p.add_argument("--host", default="127.0.0.1",
                   help="address the live viewer listens on (default %(default)s: this machine "
                   "only; 0.0.0.0 shares it with the network, with a warning)")
    p.set_defaults(func=run)


def _where(args) -> dict:
    """Where meshes and the result's URDF may come from: the named package folders, and the
    result file's own folder (besides the current one)."""
    from pathlib import Path

    return {"package_dirs": dict(args.package_dir),
            "trusted_dirs": [Path(args.result).resolve().parent]}  # fmt: skip


def _terminate(signum, frame):  # SIGTERM / SIGHUP: unwind like Ctrl-C, so the server is shut
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from fjrobots.exceptions import InvalidParameterError
    from fjrobots.simulation.result import SimulationResult

    for name, val in (("--speed", args.speed), ("--fps", args.fps)):
        if not val > 0:
            raise InvalidParameterError(f"{name} is {val:g}; it must be > 0.")
    if args.mesh_faces < 0:
        raise InvalidParameterError(f"--mesh-faces is {args.mesh_faces}; give a triangle count "
                                    "per mesh (e.g. 4000), or 0 for the mesh files as they are.")
    import warnings

    from fjrobots.viz import playback

    if not args.html:
        playback.check_host(args.host)  # a name that does not resolve: at once, in a second
    # Warnings (a missing mesh, a vanished URDF) as one line each, like the errors.
    warnings.formatwarning = lambda msg, *a, **k: f"fjrobots: warning: {msg}\n"
    result = SimulationResult.load(args.result)

    if args.html:
        return _write_page(args, result)
    # Ctrl-C even when started with SIGINT ignored (e.g. `&` in a script); SIGTERM and SIGHUP
    # unwind the same way, so the meshcat server is always shut down.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _terminate)

    def announce(url: str) -> None:
        print(f"meshcat viewer: {url}", flush=True)
        print("playing in a loop; Ctrl-C to stop" if args.loop else
              "playing once, then the viewer stays up until Ctrl-C", flush=True)  # fmt: skip

    from fjrobots.viz.meshcat_bridge import is_loopback

    if not is_loopback(args.host):
        warnings.warn(f"--host {args.host}: the viewer is not on loopback; anyone who can reach "
                      "this machine on that address can open it (it has no password).")  # fmt: skip
    playback.play(result, speed=args.speed, loop=args.loop, show_motor=args.show_motor,
                  urdf=args.urdf, fps=args.fps, hold=not args.loop, on_url=announce,
                  host=args.host, **_where(args))  # fmt: skip
    return 0


def _write_page(args: argparse.Namespace, result) -> int:
    """``play --html``: the standalone page, its frame count checked before it is made."""
    from pathlib import Path

    from fjrobots._io import check_output_file
    from fjrobots.exceptions import InvalidParameterError
    from fjrobots.viz import playback

    playback.frame_times(result, args.fps)
    if Path(args.html).is_dir():
        raise InvalidParameterError(f"--html {args.html} is a directory; give a file name, "
                                    f"e.g. {Path(args.html) / 'playback.html'}.")  # fmt: skip
    check_output_file(args.html, "--html")
    try:
        path = playback.write_html(result, args.html, fps=args.fps,
                                   show_motor=args.show_motor, urdf=args.urdf,
                                   max_faces=args.mesh_faces or None,
                                   **_where(args))  # fmt: skip
    except OSError as e:
        raise InvalidParameterError(f"Cannot write {args.html}: {e.strerror or e}. Choose "
                                    "a writable place for --html.") from e  # fmt: skip
    size = path.stat().st_size
    print(f"wrote {path} ({size / 1e6:.2f} MB, {len(playback.frame_times(result, args.fps))} "
          f"frames at {args.fps:g} fps)")  # fmt: skip
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
