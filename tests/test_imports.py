"""The package's import cost: ``import fjrobots`` loads its names lazily (PEP 562)."""

import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "meshcat", "numba", "scipy.integrate", "scipy.optimize", "pinocchio")


def _loaded_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport sys; print(' '.join(sorted(sys.modules)))"],
        capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    return set(out.stdout.split())


def test_import_fjrobots_loads_no_heavy_dependency():
    loaded = _loaded_after("import fjrobots")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_cli_parser_loads_no_heavy_dependency():
    """``fjrobots --help`` builds every subcommand's parser: none may pull the solvers in, nor
    NumPy (a third of a bare ``--help``)."""
    loaded = _loaded_after("from fjrobots.cli import build_parser; build_parser()")
    assert not loaded & {*HEAVY, "numpy"}, loaded & {*HEAVY, "numpy"}


def test_a_bounded_command_runs_without_the_cycle_collector_and_a_long_one_with_it():
    """`fjrobots CMD` (:func:`fjrobots.cli.run`) turns the cyclic garbage collector off for a
    command of bounded work and back on for the long ones (play, sweep, tune)."""
    code = ("import gc, sys\n"
            "from fjrobots import cli\n"
            "cli.main = lambda argv=None: print(sys.argv[1], gc.isenabled()) or 0\n"
            "cli.run()")  # fmt: skip
    from fjrobots.cli import LONG_COMMANDS, build_parser

    seen = {}
    for name in build_parser()._subparsers._group_actions[0].choices:
        out = subprocess.run([sys.executable, "-c", code, name], capture_output=True,
                             text=True, timeout=120, check=True)  # fmt: skip
        seen[name] = out.stdout.split()
    assert all(v[1] == "False" for v in seen.values()), seen  # off before the command's parse
    import gc

    from fjrobots import cli

    class Parsed(Exception):
        pass

    def stop(args):
        raise Parsed(gc.isenabled())

    enabled = gc.isenabled()
    try:
        for argv in (["play", "x.npz"], ["sweep", "paper"], ["tune", "paper"],
                     ["paper"]):  # fmt: skip
            gc.disable()
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(cli, "configure_logging", stop)  # right after the parse
                with pytest.raises(Parsed) as e:
                    cli.main(argv)
            assert e.value.args[0] == (argv[0] in LONG_COMMANDS), argv
    finally:
        (gc.enable if enabled else gc.disable)()


def test_lazy_names_resolve_to_the_defining_objects():
    import fjrobots
    import fjrobots.simulation.runner  # the module import must not hide the function
    from fjrobots import run, simulate
    from fjrobots.simulation.runner import run as defined

    assert simulate is defined and run is defined and fjrobots.simulation.run is defined
    assert set(fjrobots.__all__) <= set(dir(fjrobots))
    for name in fjrobots.__all__:
        assert getattr(fjrobots, name) is not None
    assert "viz" in dir(fjrobots) and fjrobots.viz.write_html is fjrobots.write_html


@pytest.mark.parametrize("pkg", ["control", "model", "reference", "simulation", "studies", "viz"])
def test_subpackage_exports_all_resolve(pkg):
    import importlib

    mod = importlib.import_module(f"fjrobots.{pkg}")
    for name in mod.__all__:
        assert hasattr(mod, name), f"fjrobots.{pkg}.{name}"
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError):
        _ = mod.no_such_name
