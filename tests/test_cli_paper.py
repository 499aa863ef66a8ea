"""`fjrobots paper`: outputs, and one clear line (exit 2, no traceback) for each bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.viz.plotting import FIGURES


def run_cli(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_paper_writes_metrics_result_and_figures(tmp_path, capsys):
    """The outputs; and on a stderr that is not a terminal (a log), no progress updates."""
    out = tmp_path / "run"
    code, stdout, err = run_cli(["paper", "--out", str(out), "--t-final", "0.3", "--no-html"],
                                capsys)  # fmt: skip
    assert code == 0
    assert "RMS" in stdout and "joint1" in stdout
    assert "\r" not in err and "%|" not in err  # no progress-bar updates in a log
    m = json.loads((out / "metrics.json").read_text())
    # a run shorter than --settle is judged on its second half: no "2-0.3s" window, no null
    assert set(m["max_abs_tracking_error"]) == {"0-0.075s", "0.075-0.15s", "0.15-0.3s"}
    assert len(m["rms_tracking_error"]["0.15-0.3s"]) == 3
    assert m["status"] == "success" and m["divergence"] is None
    assert "n/a" not in stdout and "2-0.3" not in stdout
    assert m["method"] == "Radau9" and m["nfev"] > 0 and m["wall_time"] > 0
    r = fj.SimulationResult.load(out / "result.npz")
    assert r.t[0] == 0 and r.t[-1] == pytest.approx(0.3) and r.q.shape == (r.t.size, 3)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(FIGURES)
    for p in out.glob("*.png"):
        assert p.stat().st_size > 10_000  # a real drawing, not an empty canvas


def test_backend_and_options_reach_the_scenario(tmp_path, capsys):
    out = tmp_path / "a"
    code, _, _ = run_cli(["paper", "--out", str(out), "--t-final", "0.05", "--backend", "analytic",
                          "--q0", "0.4,0.5,0.6", "--friction", "0.1", "--no-figures", "--quiet"],
                         capsys)  # fmt: skip
    assert code == 0
    r = fj.SimulationResult.load(out / "result.npz")
    assert r.metadata["backend"] == "analytic"
    np.testing.assert_allclose(r.q[0], [0.4, 0.5, 0.6])
    assert r.metadata["F"] == [0.1, 0.1, 0.1]


BAD_URDF = {
    "malformed": "<robot name='x'><link name='a'>",
    "not_a_robot": "<model name='x'/>",
    "no_inertial": """<robot name='x'><link name='base'/><link name='l1'/>
        <joint name='j1' type='revolute'><parent link='base'/><child link='l1'/>
        <axis xyz='1 0 0'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>""",
    "zero_mass": """<robot name='x'><link name='base'/><link name='l1'><inertial><mass value='0'/>
        <inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>
        <joint name='j1' type='revolute'><parent link='base'/><child link='l1'/>
        <axis xyz='1 0 0'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>""",
}


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--urdf", "/no/such/file.urdf"], "not found"),
        (["--t-final", "0"], "t_final"),
        (["--t-final", "-2"], "t_final"),
        (["--q0", "0.1,0.2"], "initial q"),
        (["--friction", "-1"], "F[0]"),
        (["--rtol", "0"], "rtol"),
        (["--urdf", "BAD:malformed"], "not well-formed XML (line 1"),
        (["--urdf", "BAD:not_a_robot"], "not a URDF"),
        (["--urdf", "BAD:no_inertial"], "no <inertial>"),
        (["--urdf", "BAD:zero_mass"], "mass 0"),
    ],
)
def test_bad_input_gives_one_clear_line(tmp_path, capsys, args, needle):
    args = list(args)
    for i, a in enumerate(args):
        if a.startswith("BAD:"):
            p = tmp_path / f"{a[4:]}.urdf"
            p.write_text(BAD_URDF[a[4:]])
            args[i] = str(p)
    out = tmp_path / "out"
    code, _, err = run_cli(["paper", "--out", str(out), "--quiet", *args], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fjrobots: error: "), err
    assert needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()  # nothing half-written


def test_wrong_joint_count_urdf_is_refused(tmp_path, capsys):
    two = fj.model.paper_urdf_path().read_text()
    # drop joint3/link3 and the tool: a two-link arm
    two = two[: two.index('<joint name="joint3"')] + "</robot>\n"
    p = tmp_path / "two.urdf"
    p.write_text(two)
    code, _, err = run_cli(["paper", "--urdf", str(p), "--out", str(tmp_path / "o"), "--quiet"],
                           capsys)  # fmt: skip
    assert code == 2 and "three-joint" in err and "2 controlled joints" in err


def test_diverging_run_is_one_line_and_writes_its_outputs_for_diagnosis(tmp_path, monkeypatch,
                                                                        capsys):  # fmt: skip
    import fjrobots.simulation.scenario as sc

    real = sc.Gains.paper
    monkeypatch.setattr(sc.Gains, "paper", classmethod(lambda cls: real().replace(k1=2000.0)))
    out = tmp_path / "out"
    argv = ["paper", "--out", str(out), "--t-final", "1", "--quiet", "--no-figures", "--no-html"]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 2 and err.startswith("fjrobots: error: the gains fail the pre-run check")
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    code, stdout, err = run_cli([*argv, "--force"], capsys)
    *said, last = err.strip().splitlines()
    assert code == 2 and last.startswith("fjrobots: error: ") and "diverged at t = " in last
    assert said and all(ln.startswith("fjrobots: warning: ") for ln in said)  # forced, effort
    assert "for diagnosis" in last and str(out) in last and stdout == ""
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["success"] is False
    assert m["divergence"]["reason"] in ("state bound", "error bound")
    r = fj.SimulationResult.load(out / "result.npz")
    assert r.status == "diverged" and not r.success and r.t[-1] < 1.0
    assert r.divergence["t"] == pytest.approx(m["divergence"]["t"])


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"J": 0.0}, "J[0] (joint 'joint1') is 0"),
        ({"Km": [15, -1, 15]}, "Km[1]"),
        ({"J": [0.5, 0.5]}, "shape (2,)"),
        ({"B": float("nan")}, "finite"),
    ],
)
def test_flexible_joint_parameters_are_validated(kwargs, needle):
    rigid = fj.model.ThreeLinkArmModel()
    params = {"J": 0.5, "B": 0.02, "Km": 15.0} | kwargs
    with pytest.raises(fj.InvalidParameterError) as e:
        fj.FlexibleJointRobot(rigid, **params)
    assert needle in str(e.value)


def test_console_script_runs_without_traceback(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "fjrobots", "paper", "--t-final", "-1", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 2 and "Traceback" not in p.stderr and "t_final" in p.stderr
    assert p.stderr.count("\n") == 1, p.stderr  # one line


def test_the_command_ends_with_its_output_flushed(tmp_path):
    """The command in its own interpreter, its figures drawn by the worker: what it printed
    into a pipe (block-buffered) and its exit status arrive whole; --verbose names the wait
    for the worker."""
    import os

    out = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # pipes buffered
    p = subprocess.run(
        [sys.executable, "-m", "fjrobots", "paper", "--t-final", "0.2", "--no-html", "-v",
         "--out", str(out)],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "RMS" in p.stdout and p.stdout.rstrip().endswith("figures)"), p.stdout
    assert re.search(r"fjrobots: figures \(worker process\): [0-9.]+ s", p.stderr), p.stderr
    assert len(list(out.glob("fig*.png"))) == 6


SHORT = ["--t-final", "0.1", "--no-html"]


def test_a_command_leaves_the_library_logger_as_it_found_it(tmp_path, capsys):
    """`main` prints the library's log lines on the stderr of its run only: afterwards the
    ``fjrobots`` logger has its handlers, level and propagation back (a caller's logging,
    e.g. pytest's caplog, still sees the records)."""
    import logging

    log = logging.getLogger("fjrobots")
    before = (list(log.handlers), log.level, log.propagate)
    for args, code in ((["paper", "--t-final", "-1", "--out", str(tmp_path)], 2),
                       (["inspect", str(fj.model.paper_urdf_path())], 0)):  # fmt: skip
        assert main(args) == code
        assert (list(log.handlers), log.level, log.propagate) == before, args
    capsys.readouterr()


def test_progress_on_a_terminal_quiet_and_verbose(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    code, _, err = run_cli(["paper", "--out", str(tmp_path / "b"), *SHORT], capsys)
    assert code == 0 and "\r" in err and "figures" in err  # simulation and output bars
    code, stdout, err = run_cli(["paper", "--out", str(tmp_path / "c"), *SHORT, "--quiet",
                                 "--no-figures"], capsys)  # fmt: skip
    assert code == 0 and stdout == "" and "\r" not in err
    code, _, err = run_cli(["paper", "--out", str(tmp_path / "d"), *SHORT, "--no-figures", "-v"],
                           capsys)  # fmt: skip
    assert code == 0 and re.search(r"fjrobots: simulation: [0-9.]+ s", err)


@pytest.mark.parametrize("command", ["paper", "simulate", "sweep", "play", "plot", "compare",
                                     "compare-controllers", "inspect", "gains"])  # fmt: skip
def test_every_subcommand_takes_quiet_and_verbose(command):
    from fjrobots.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices
    if command not in sub:
        pytest.skip(f"no {command} subcommand")
    opts = {o for a in sub[command]._actions for o in a.option_strings}
    assert {"--quiet", "-q", "--verbose", "-v"} <= opts


def test_kernel_compilation_is_announced_once_in_one_line(tmp_path, capsys, monkeypatch):
    """A first run (no kernel in numba's cache) says so in one line with its duration; a run
    with the kernels cached says nothing about them."""
    import importlib

    sim = importlib.import_module("fjrobots.simulation.ideal")
    code, _, err = run_cli(["paper", "--out", str(tmp_path / "a"), *SHORT, "--no-figures"],
                           capsys)  # fmt: skip
    assert code == 0 and "kernels" not in err
    monkeypatch.setattr(sim, "_has_cache", lambda d: False)
    code, _, err = run_cli(["paper", "--out", str(tmp_path / "b"), *SHORT, "--no-figures"],
                           capsys)  # fmt: skip
    lines = [ln for ln in err.splitlines() if "kernels" in ln]
    assert code == 0 and len(lines) == 1, err
    assert re.fullmatch(r"fjrobots: compiling the simulation kernels \(once after installing\)"
                        r" \.\.\. done in [0-9.]+ s", lines[0])  # fmt: skip
