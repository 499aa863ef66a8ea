"""Fuzz: a seeded generator of broken URDFs and scenario files, run through
``fjrobots inspect`` and ``fjrobots simulate --t-final 0.01`` in this process.

Every input must end in exit 0, or exit 2 with exactly one ``fjrobots: error:`` line: no
traceback, no C++ text from Pinocchio (stderr is read at the file descriptor), no other
stderr line than ``fjrobots: ...``, and no file left behind by a failed command. A few
inputs also go through a real subprocess (``python -m fjrobots``).
"""

from __future__ import annotations

import io
import json
import os
import random
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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


# ------------------------------------------------------------------- hypothesis: more doors
#
# Each test below draws a few hostile inputs (derandomized: the same ones every run) for one
# door the generator above does not reach, and holds them to the same contract (_check).

def _run_new(argv: list[str], capfd) -> tuple[int, str]:
    """:func:`_run`, with argparse's own refusals held to the same contract."""
    try:
        return _run(argv, capfd)
    except SystemExit as e:
        return e.code, capfd.readouterr().err


def _foreseen(rc: int, err: str, argv: list[str]) -> None:
    """:func:`_check`, and the error is one a check foresaw: not the command line's last
    guard naming an exception that escaped (``TYPE: ... (--traceback shows ...)``)."""
    _check(rc, err, argv)
    assert "--traceback shows the traceback" not in err, f"{argv}: {err}"


FEW = settings(max_examples=12, deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.function_scoped_fixture,
                                      HealthCheck.too_slow])  # fmt: skip

#: JSON values of any depth and size: deep nesting, huge integers, non-finite numbers.
JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**30, 10**30)
                    | st.floats() | st.text(max_size=8),
                    lambda kids: st.lists(kids, max_size=3)
                    | st.dictionaries(st.text(max_size=5), kids, max_size=3),
                    max_leaves=20)  # fmt: skip


def _npy_header(shape, descr: str) -> bytes:
    import numpy as np

    b = io.BytesIO()
    np.lib.format.write_array_header_1_0(b, {"descr": descr, "fortran_order": False,
                                             "shape": tuple(shape)})  # fmt: skip
    return b.getvalue()


MEMBER = st.sampled_from(["t.npy", "q.npy", "u.npy", "z.npy", "metadata.npy", "extra.npy"])
DAMAGE = st.one_of(
    st.tuples(st.just("bytes"), st.binary(max_size=64)),
    st.tuples(st.just("header"), st.tuples(
        st.lists(st.integers(0, 2**40), max_size=3),
        st.sampled_from(["<f8", ">f4", "<i8", "|b1", "|O", "<U4", "<c16", "|V8"]),
        st.integers(0, 4096))),
    st.tuples(st.just("truncate"), st.integers(0, 400)),
    st.tuples(st.just("metadata"), st.tuples(JSON, st.integers(0, 3000))),
)


def _damaged(members: dict[str, bytes], name: str, damage) -> dict[str, bytes]:
    import numpy as np

    kind, arg = damage
    out = dict(members)
    if kind == "bytes":
        out[name] = arg
    elif kind == "header":
        shape, descr, pad = arg
        out[name] = _npy_header(shape, descr) + bytes(pad)
    elif kind == "truncate":
        out[name] = out.get(name, b"")[:arg]
    else:
        value, depth = arg
        text = "[" * depth + json.dumps(value) + "]" * depth
        meta = json.loads(str(np.load(io.BytesIO(members["metadata.npy"]))))
        meta["metadata"]["fuzz"] = None
        text = json.dumps(meta).replace("null", text, 1) if depth < 50 else text
        b = io.BytesIO()
        np.save(b, np.array(text))
        out["metadata.npy"] = b.getvalue()
    return out


@pytest.mark.timeout(120)
@FEW
@given(name=MEMBER, damage=DAMAGE, command=st.sampled_from(["plot", "play", "compare"]))
def test_fuzzed_result_files(name, damage, command, tmp_path_factory, capfd):
    from playback_support import short_run_file

    good = short_run_file()
    d = tmp_path_factory.mktemp("r")
    with zipfile.ZipFile(good) as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    bad = d / "bad.npz"
    with zipfile.ZipFile(bad, "w") as z:
        for k, v in _damaged(members, name, damage).items():
            z.writestr(k, v)
    out = d / "out"
    argv = {"plot": ["plot", str(bad), "--out", str(out)],
            "play": ["play", str(bad), "--html", str(out / "p.html")],
            "compare": ["compare", str(bad), str(good), "--out", str(out)]}[command]
    rc, err = _run_new([*argv, "--quiet"], capfd)
    _foreseen(rc, err, argv)
    assert rc == 0 or not out.exists(), argv


MESHES = {
    ".obj": b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    ".stl": b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
            b"vertex 0 1 0\nendloop\nendfacet\nendsolid t\n",
    ".ply": b"ply\nformat ascii 1.0\ncomment TextureFile t.png\nelement vertex 3\nproperty float x"
            b"\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int "
            b"vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    ".dae": b'<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" '
            b'version="1.4.1"><library_images><image id="i"><init_from>/etc/passwd</init_from>'
            b"</image></library_images></COLLADA>",
}
NASTY_BYTES = [b"\x00", b"<", b"../../../etc/passwd", b"file:///etc/passwd", b"99999999999",
               b"element face 4000000000\n", b"-1", b"nan", b"\xff\xfe", b"<!ENTITY x SYSTEM "
               b'"file:///etc/passwd">']  # fmt: skip


@pytest.mark.timeout(120)
@settings(FEW, max_examples=6)
@given(ext=st.sampled_from(sorted(MESHES)), cut=st.integers(0, 300),
       junk=st.sampled_from(NASTY_BYTES), faces=st.sampled_from(["0", "4000"]))
def test_fuzzed_mesh_contents_in_pages(ext, cut, junk, faces, tmp_path_factory, capfd):
    pytest.importorskip("meshcat")
    from playback_support import short_run_file

    d = tmp_path_factory.mktemp("m")
    data = MESHES[ext]
    (d / f"m{ext}").write_bytes(data[:cut] + junk + data[cut:])
    text = paper_urdf_path().read_text()
    (d / "arm.urdf").write_text(text.replace("<cylinder", f'<mesh filename="m{ext}"/><!--', 1)
                                .replace("/></geometry>", "--></geometry>", 1))  # fmt: skip
    page = d / "p.html"
    argv = ["play", str(short_run_file()), "--urdf", str(d / "arm.urdf"), "--html", str(page),
            "--mesh-faces", faces]  # fmt: skip
    rc, err = _run_new(argv, capfd)
    _foreseen(rc, err, argv)
    assert rc == 0 or not page.exists()
    if page.exists():
        assert b"root:" not in page.read_bytes()  # /etc/passwd never embedded as it is


NUMBERS = st.sampled_from(["nan", "inf", "-1", "0", "1e308", "1e-300", "x", "500", "2000"])


@pytest.mark.timeout(120)
@settings(FEW, max_examples=6)
@given(controller=st.sampled_from(["dsc", "dsc-aw", "pd", "bogus"]), rate=NUMBERS,
       flag=st.sampled_from(["--noise-q", "--delay", "--torque-limit", "--counts-per-rev",
                             "--soft-start"]), value=NUMBERS)  # fmt: skip
def test_fuzzed_sampled_controllers(controller, rate, flag, value, tmp_path_factory, capfd):
    out = tmp_path_factory.mktemp("s") / "out"
    argv = ["simulate", "paper", "--t-final", "0.01", "--controller", controller, "--rate",
            rate, flag, value, "--quiet", "--no-figures", "--no-html", "--out", str(out)]
    rc, err = _run_new(argv, capfd)
    _foreseen(rc, err, argv)
    assert rc == 0 or not out.exists(), argv


SWEEP_NAMES = st.sampled_from(["gains.k1", "gains.tau", "loop.rate", "robot.Km", "bogus",
                               "loop", "gains.k1.x"])  # fmt: skip
SWEEP_VALUES = st.sampled_from(["100,130", "1:2:100000000", "1:2", "nan", "1:2:0log",
                                "0:1:3log", "x", ",", "1e308", "9" * 5000, "500:2000:2"])


@pytest.mark.timeout(120)
@FEW
@given(name=SWEEP_NAMES, values=SWEEP_VALUES,
       extra=st.sampled_from([[], ["--random", "1000000000"], ["--workers", "99"],
                              ["--max-runs", "-1"], ["--t-final", "nan"]]))  # fmt: skip
def test_fuzzed_sweeps(name, values, extra, tmp_path_factory, capfd):
    out = tmp_path_factory.mktemp("w") / "s.csv"
    argv = ["sweep", "-p", f"{name}={values}", *extra, "--workers", "0", "--max-runs", "2",
            "--t-final", "0.02", "--settle", "0.01", "--quiet", "--out", str(out)]
    argv = argv[:3] + extra + argv[3:] if extra[:1] == ["--workers"] else argv
    rc, err = _run_new(argv, capfd)
    _foreseen(rc, err, argv)
    assert rc == 0 or not out.exists() or out.read_text().count("\n") <= 1, argv


@pytest.mark.timeout(120)
@FEW
@given(flag=st.sampled_from(["--workers", "--iterations", "--t-final", "--rate",
                             "--torque-limit", "--J", "--Km"]),
       value=st.sampled_from(["0", "-1", "nan", "inf", "1e308", "x", "99", "9" * 5000]))
def test_fuzzed_tune_options(flag, value, tmp_path_factory, capfd):
    out = tmp_path_factory.mktemp("t") / "t.toml"
    argv = ["tune", "paper", "--iterations", "1", "--t-final", "0.05", "--workers", "1",
            flag, value, "--quiet", "--out", str(out)]  # fmt: skip
    if value not in ("0", "-1", "nan", "inf", "1e308", "x", "9" * 5000) and flag != "--workers":
        return  # a valid value would run a whole search: the door is its refusals
    rc, err = _run_new(argv, capfd)
    _foreseen(rc, err, argv)
    assert rc == 0 or not out.exists(), argv


@pytest.mark.timeout(120)
@FEW
@given(depth=st.integers(1, 20_000), where=st.sampled_from(["array", "table", "inline"]),
       big=st.sampled_from(["1", "9" * 5000, "1e308", "-0x7fffffffffffffff1"]))
def test_fuzzed_deep_and_huge_scenario_files(depth, where, big, tmp_path_factory, capfd):
    d = tmp_path_factory.mktemp("n")
    value = {"array": "[" * depth + big + "]" * depth,
             "table": "{ a = " * depth + big + " }" * depth,
             "inline": big}[where]
    (d / "s.toml").write_text(f't_final = {big}\n[robot]\nsource = "paper"\n[gains]\n'
                              f"k1 = {value}\n")  # fmt: skip
    argv = ["simulate", str(d / "s.toml"), "--quiet", "--no-figures", "--no-html", "--out",
            str(d / "out")]  # fmt: skip
    rc, err = _run_new(argv, capfd)
    _foreseen(rc, err, argv)
    assert not (d / "out").exists()
