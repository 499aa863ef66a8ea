"""Fuzz (issue 15): a seeded generator of broken URDFs and scenario files, run through
``fjrobots inspect`` and ``fjrobots simulate --t-final 0.01`` in this process.

Every input must end in exit 0, or exit 2 with exactly one ``fjrobots: error:`` line: no
traceback, no C++ text from Pinocchio (stderr is read at the file descriptor), no other
stderr line than ``fjrobots: ...``, and no file left behind by a failed command. A few
inputs also go through a real subprocess (``python -m fjrobots``).
"""

from __future__ import annotations

import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fjrobots.cli import main
from fjrobots.model import paper_urdf_path

#: The generator's seed; FJROBOTS_FUZZ_SEED=N runs another sample of inputs.
SEED = int(os.environ.get("FJROBOTS_FUZZ_SEED", "15"))
N_URDF = 200  # mutated URDFs, each through inspect, a quarter of them through simulate too
N_TOML = 100  # mutated scenario files through simulate

NASTY = ["nan", "inf", "-inf", "1e308", "-1e308", "-1", "0", "", "abc", "1e-300", "1 2",
         "0x10", "1e400", "  3 ", "-0", "1e6", "99999999999999999999", "\u00e9", "1,5"]  # fmt: skip
TYPES = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "ball", ""]


def _numeric_attrs(text: str) -> list[re.Match]:
    return list(re.finditer(r'(\w+)="([-+0-9.eE ]+)"', text))


def mutate_urdf(text: str, rng: random.Random) -> str:
    """One to three random breakages of a valid URDF."""
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(9)
        attrs = _numeric_attrs(text)
        if op <= 2 and attrs:  # a number replaced by a nasty one
            m = rng.choice(attrs)
            text = text[: m.start(2)] + rng.choice(NASTY) + text[m.end(2) :]
        elif op == 3:  # an element removed
            tag = rng.choice(["inertial", "mass", "inertia", "limit", "origin", "axis", "parent",
                              "child", "visual", "dynamics"])  # fmt: skip
            found = list(re.finditer(rf"<{tag}\b[^>]*/>|<{tag}\b.*?</{tag}>", text, re.DOTALL))
            if found:
                m = rng.choice(found)
                text = text[: m.start()] + text[m.end() :]
        elif op == 4:  # a joint type changed
            found = list(re.finditer(r'type="(\w*)"', text))
            if found:
                m = rng.choice(found)
                text = text[: m.start(1)] + rng.choice(TYPES) + text[m.end(1) :]
        elif op == 5:  # a link name broken or duplicated
            found = list(re.finditer(r'link="(\w+)"|<link name="(\w+)"', text))
            if found:
                m = rng.choice(found)
                g = 1 if m.group(1) else 2
                new = rng.choice(["nope", "link1", "base_link", ""])
                text = text[: m.start(g)] + new + text[m.end(g) :]
        elif op == 6:  # truncated
            text = text[: rng.randrange(len(text))]
        elif op == 7:  # limits swapped or absurd
            text = text.replace('lower="-3.14159265" upper="3.14159265"',
                                rng.choice(['lower="3" upper="-3"', 'lower="-1e300" upper="1e300"',
                                            'lower="nan" upper="1"']), 1)  # fmt: skip
        else:  # junk inserted
            pos = rng.randrange(len(text))
            junk = rng.choice(["<", "&bogus;", "\x00", "<robot>", "</link>", '<link name="x"/>',
                               '<mesh filename="../../../etc/passwd"/>', "\u202e"])  # fmt: skip
            text = text[:pos] + junk + text[pos:]
    return text


def mutate_toml(urdf: Path, csv: Path, rng: random.Random) -> str:
    """A scenario file with random (often wrong) keys and values."""
    vals = [0, -1, 1e308, "nan", "x", [1, 2], [0.1, 0.2, 0.3], True, 1e-12, 0.5, [], {}]

    def v() -> str:
        x = rng.choice(vals)
        if isinstance(x, str):
            return f'"{x}"'
        if isinstance(x, bool):
            return "true"
        if isinstance(x, dict):
            return "{}"
        return repr(x).replace("'", '"')

    horizons = ["0.01", "0", "-1", "1e9", "nan", '"a"']
    lines = [f"t_final = {rng.choice(horizons)}"]
    lines += ["[robot]", f'source = "{rng.choice([str(urdf), "no_such_robot", "", "ur5x"])}"']
    if rng.random() < 0.3:
        lines.append(f"{rng.choice(['J', 'B', 'Km', 'F', 'tip', 'lock', 'mass'])} = {v()}")
    if rng.random() < 0.5:
        lines += ["[gains]", f"{rng.choice(['k1', 'l1', 'tau2', 'bogus'])} = {v()}"]
    if rng.random() < 0.6:
        kind = rng.choice(["default", "sinusoid", "quintic", "csv", "spiral"])
        lines += ["[reference]", f'kind = "{kind}"']
        if kind == "csv":
            lines.append(f'file = "{rng.choice([csv.name, "missing.csv", "/etc/passwd"])}"')
        elif kind != "default":
            lines.append(f"{rng.choice(['amplitude', 'omega', 'q1', 't1', 'phase'])} = {v()}")
    if rng.random() < 0.4:
        lines += ["[initial]", f"{rng.choice(['q', 'v', 'qm', 'observer'])} = {v()}"]
    if rng.random() < 0.4:
        lines += ["[output]", f"dt = {rng.choice(['1e-12', '0', '0.001', '-1'])}"]
    text = "\n".join(lines) + "\n"
    if rng.random() < 0.1:
        text = text[: rng.randrange(len(text))] + rng.choice(["[", "=", '"', "\x00"])
    return text


def random_csv(rng: random.Random) -> str:
    rows = ["t,q1,q2,q3"]
    t = 0.0
    for _ in range(rng.randint(0, 5)):
        t += rng.choice([0.5, 0.0, -1.0, 1e308])
        cells = [
            rng.choice(["0.1", "1e308", "nan", "x", "0"]) for _ in range(rng.choice([3, 3, 2]))
        ]
        rows.append(",".join([repr(t), *cells]))
    return "\n".join(rows) + "\n"


def _check(rc: int, err: str, argv: list[str]) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    where = f"{argv}: rc {rc}, stderr {err[-1500:]!r}"
    assert rc in (0, 2), where
    assert "Traceback" not in err, where
    assert all(ln.startswith("fjrobots: ") for ln in lines), where  # no C++ text, no noise
    errors = [ln for ln in lines if ln.startswith("fjrobots: error:")]
    assert len(errors) == (1 if rc == 2 else 0), where


def _run(argv: list[str], capfd) -> tuple[int, str]:
    capfd.readouterr()
    rc = main(argv)
    return rc, capfd.readouterr().err


def _inputs(tmp_path: Path):
    rng = random.Random(SEED)
    base = paper_urdf_path().read_text()
    (tmp_path / "inputs").mkdir()
    for k in range(N_URDF):
        p = tmp_path / "inputs" / f"u{k}.urdf"
        p.write_text(mutate_urdf(base, rng), errors="surrogateescape")
        yield "urdf", p, k % 4 == 0
    good = tmp_path / "inputs" / "good.urdf"
    good.write_text(base)
    for k in range(N_TOML):
        csv = tmp_path / "inputs" / f"r{k}.csv"
        csv.write_text(random_csv(rng))
        p = tmp_path / "inputs" / f"s{k}.toml"
        p.write_text(mutate_toml(good, csv, rng))
        yield "toml", p, True


@pytest.mark.timeout(300)
def test_fuzzed_urdfs_and_scenario_files(tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a scenario file's default output folder goes here
    out = tmp_path / "out"
    counts = {0: 0, 2: 0}
    for kind, path, simulate in _inputs(tmp_path):
        if kind == "urdf":
            argv = ["inspect", str(path)]
            rc, err = _run(argv, capfd)
            _check(rc, err, argv)
            counts[rc] += 1
        if simulate:
            argv = ["simulate", str(path), "--t-final", "0.01", "--quiet", "--no-figures",
                    "--no-html", "--out", str(out)]  # fmt: skip
            rc, err = _run(argv, capfd)
            _check(rc, err, argv)
            counts[rc] += 1
            if rc == 2:
                assert not out.exists(), f"{argv} failed and left {list(out.iterdir())}"
            shutil.rmtree(out, ignore_errors=True)
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == ["inputs"], f"{path} left {left}"
    assert counts[0] > 10 and counts[2] > 100, counts  # both outcomes are exercised


@pytest.mark.timeout(300)
def test_a_few_fuzzed_inputs_in_a_real_process(tmp_path):
    """The same contract through the console entry point: fd-level stderr of a fresh
    interpreter (Pinocchio's C++ messages would land there)."""
    rng = random.Random(SEED + 1)
    base = paper_urdf_path().read_text()
    for k in range(4):
        p = tmp_path / f"u{k}.urdf"
        p.write_text(mutate_urdf(base, rng), errors="surrogateescape")
        argv = [sys.executable, "-m", "fjrobots", "inspect", str(p)]
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False,
                              stdin=subprocess.DEVNULL)  # fmt: skip
        _check(proc.returncode, proc.stderr, argv)
