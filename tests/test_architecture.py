"""The package's layering, read from its source: layers import only downward, nothing in the
library imports the command line, no private name crosses a module boundary, no import cycle; and
no line of its source is longer than the project's line length."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "fjrobots"

#: Lowest first; a module may import from its own layer and the layers before it.
LAYERS = ("base", "model", "reference", "control", "simulation", "studies", "viz", "cli")

#: pyproject's ``[tool.ruff] line-length``.
LINE_LENGTH = 100


def module_name(path: Path, pkg: Path) -> str:
    parts = path.relative_to(pkg.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(pkg: Path = PKG) -> dict[str, Path]:
    return {module_name(p, pkg): p for p in sorted(pkg.rglob("*.py"))}


def layer(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "base"


def imports(path: Path, mods: dict[str, Path]) -> list[tuple[str, str, int]]:
    """(module imported from, name taken or "", line) for each package import in ``path``;
    ``from pkg.sub import mod`` counts as importing the module ``pkg.sub.mod``."""
    root = next(iter(mods)).split(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: use absolute imports")
            if node.module and node.module.split(".")[0] == root:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    out.append((sub, "", node.lineno) if sub in mods else
                               (node.module, a.name, node.lineno))  # fmt: skip
        elif isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names
                    if a.name.split(".")[0] == root]  # fmt: skip
    return out


def upward_imports(mods: dict[str, Path]) -> list[str]:
    root = next(iter(mods)).split(".")[0]
    bad = []
    for mod, path in mods.items():
        if mod in (root, f"{root}.__main__"):
            continue  # the package root re-exports every layer; __main__ runs the CLI
        for target, name, line in imports(path, mods):
            if target == root and name == "__version__":
                continue
            if LAYERS.index(layer(target)) > LAYERS.index(layer(mod)):
                bad.append(f"{mod}:{line} ({layer(mod)}) imports {target} ({layer(target)})")
    return bad


def private_crossings(mods: dict[str, Path]) -> list[str]:
    return [
        f"{mod}:{line} imports {name} from {target}"
        for mod, path in mods.items()
        for target, name, line in imports(path, mods)
        if name.startswith("_") and name != "__version__"
    ]


def import_cycle(mods: dict[str, Path]) -> list[str]:
    """One import cycle among the modules (a list of names, first == last), or []."""
    root = next(iter(mods)).split(".")[0]
    graph = {m: sorted({t for t, _, _ in imports(p, mods) if t in mods and t not in (m, root)})
             for m, p in mods.items()}  # fmt: skip
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str]:
        state[m] = 1
        stack.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in state and (found := visit(t)):
                return found
        stack.pop()
        state[m] = 2
        return []

    for m in graph:
        if m not in state and (found := visit(m)):
            return found
    return []


def long_lines(pkg: Path = PKG, limit: int = LINE_LENGTH) -> list[str]:
    """``file:line (length)`` for each line of a ``.py`` file under ``pkg`` longer than ``limit``
    characters."""
    return [
        f"{p.relative_to(pkg.parent)}:{i} ({len(line)} characters)"
        for p in sorted(pkg.rglob("*.py"))
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if len(line) > limit
    ]


def test_layers_import_only_downward():
    bad = upward_imports(modules())
    assert not bad, "imports that go up a layer:\n" + "\n".join(bad)


def test_no_private_name_crosses_a_module():
    bad = private_crossings(modules())
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    assert import_cycle(modules()) == []


def test_no_line_is_longer_than_the_line_length():
    bad = long_lines()
    assert not bad, f"lines longer than {LINE_LENGTH} characters:\n" + "\n".join(bad)


def test_long_lines_finds_a_planted_line(tmp_path):
    pkg = tmp_path / "fjrobots"
    (pkg / "model").mkdir(parents=True)
    # 100 characters (200 bytes) is fine; 101 is not
    text = "x = 1\n" + "# " + "é" * 98 + "\n" + "y = 2  # " + "." * 92 + "\n"
    (pkg / "model" / "a.py").write_text(text, encoding="utf-8")
    assert long_lines(pkg) == ["fjrobots/model/a.py:3 (101 characters)"]


def test_the_checks_find_planted_violations(tmp_path):
    pkg = tmp_path / "fjrobots"
    files = {
        "__init__.py": "",
        "model/__init__.py": "",
        "model/a.py": "from fjrobots.control.b import f\n",  # upward, and half of a cycle
        "control/__init__.py": "",
        "control/b.py": "from fjrobots.model.a import _hidden\n",  # private, closes the cycle
        "cli/__init__.py": "",
        "cli/c.py": "from fjrobots.model import a\n",  # downward: fine
    }
    for name, text in files.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(text)
    mods = modules(pkg)
    assert upward_imports(mods) == [
        "fjrobots.model.a:1 (model) imports fjrobots.control.b (control)"]
    assert private_crossings(mods) == ["fjrobots.control.b:1 imports _hidden from fjrobots.model.a"]
    assert import_cycle(mods) in (
        ["fjrobots.control.b", "fjrobots.model.a", "fjrobots.control.b"],
        ["fjrobots.model.a", "fjrobots.control.b", "fjrobots.model.a"],
    )


def test_the_layout_page_names_every_module():
    """docs/layout.md's Layout table lists, for each folder, exactly the modules in it."""
    import re

    text = (PKG.parent / "docs" / "layout.md").read_text()
    section = text[text.index("## Layout"):]
    rows = dict(re.findall(r"^\| `(\w+)/` \| ([^|]+) \|", section, flags=re.M))
    folders = sorted(p.name for p in PKG.iterdir() if (p / "__init__.py").is_file())
    assert sorted(rows) == folders
    for folder in folders:
        if folder == "cli":
            continue  # "one module per subcommand"
        listed = set(re.findall(r"`(\w+)`", rows[folder]))
        actual = {p.stem for p in (PKG / folder).glob("*.py") if p.stem != "__init__"}
        assert listed == actual, (f"{folder}/: docs/layout.md lists {sorted(listed)}, "
                                  f"tree has {sorted(actual)}")


def test_the_loop_options_table_is_the_declarations():
    """docs/sampled_loop.md's options tables are generated from RealisticLoop's and
    StartOptions' declarations."""
    from fjrobots.options import markdown_table
    from fjrobots.simulation.loop import RealisticLoop, StartOptions

    text = (PKG.parent / "docs" / "sampled_loop.md").read_text()
    for tag, cls in (("loop-options", RealisticLoop), ("start-options", StartOptions)):
        table = text.split(f"<!-- {tag} -->\n")[1].split(f"\n<!-- /{tag} -->")[0]
        assert table == markdown_table(cls)


def test_the_wheel_lists_every_package_and_the_urdf_folder():
    """pyproject lists the packages (the mapped urdf/ folder is not discovered): the list is
    the package's folders plus fjrobots.urdf, and that folder holds the paper's arm."""
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    conf = tomllib.loads((PKG.parent / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {module_name(p, PKG) for p in PKG.rglob("__init__.py")}
    assert set(conf["packages"]) == folders | {"fjrobots.urdf"}
    assert conf["package-dir"] == {"fjrobots.urdf": "urdf"}
    assert (PKG.parent / "urdf" / "three_link_arm.urdf").is_file()
