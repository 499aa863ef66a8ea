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


def test_a_subpackage_name_means_one_thing_whatever_was_imported_before():
    """A module's name in a subpackage is the module, imported or not: no export of a
    subpackage is named like one of its modules (importing the module would replace it)."""
    import importlib
    import types

    import fjrobots

    code = ("import fjrobots.simulation as s, fjrobots.studies as st, types\n"
            "assert callable(s.run) and s.simulate is s.run\n"
            "assert isinstance(s.runner, types.ModuleType), s.runner\n"
            "assert isinstance(st.tune, types.ModuleType), st.tune\n"
            "assert isinstance(st.compare_controllers, types.ModuleType)")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    for pkg in ("", ".control", ".model", ".reference", ".simulation", ".studies", ".viz"):
        mod = importlib.import_module(f"fjrobots{pkg}")
        for name, defining in mod._EXPORTS.items():
            assert defining != f"{mod.__name__}.{name}", f"{mod.__name__}.{name}"
    import fjrobots.simulation.runner
    import fjrobots.studies.tune

    assert isinstance(fjrobots.simulation.runner, types.ModuleType)
    assert fjrobots.simulate is fjrobots.run and callable(fjrobots.studies.tune.tune)


@pytest.mark.parametrize("pkg", ["control", "model", "reference", "simulation", "studies", "viz"])
def test_subpackage_exports_all_resolve(pkg):
    import importlib

    mod = importlib.import_module(f"fjrobots.{pkg}")
    for name in mod.__all__:
        assert hasattr(mod, name), f"fjrobots.{pkg}.{name}"
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError):
        _ = mod.no_such_name
