"""``fjrobots simulate`` with the sampled loop's options, scenario files' [loop] table, the ideal
loop's effort-limit warning, the default soft start in both loops, and one-line errors for bad
limits."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli_simulate import assert_user_error, run

from fjrobots import SimulationResult, load_robot
from fjrobots.cli import main
from fjrobots.model import paper_urdf_path
from fjrobots.simulation.result import SampledResult

QUIET = ["--quiet", "--no-figures", "--no-html"]


def test_simulate_with_limits_runs_the_sampled_loop_and_keeps_both_torques(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run(["simulate", str(paper_urdf_path()), "--t-final", "0.05", "--out", str(out),
                        "--torque-limit", "40,30,20", "--torque-rate-limit", "2e4",
                        "--controller", "dsc-aw", *QUIET], capsys)  # fmt: skip
    assert code == 0, err
    r = SampledResult.load(out / "result.npz")
    assert isinstance(r, SampledResult) and r.controller == "dsc-aw"
    assert np.all(np.abs(r.u) <= [40, 30, 20])
    assert np.all(np.abs(np.diff(r.u, axis=0)) <= 2e4 * 1e-3 * (1 + 1e-12))
    assert r.metadata["loop"]["torque_rate_limit"] == [2e4] * 3


def test_loop_flags_are_the_option_names(tmp_path, capsys):
    """One flag per RealisticLoop option, its name with - for _ (the mismatch's included);
    the old spellings are gone."""
    out = tmp_path / "f"
    code, _, err = run(["simulate", "paper", "--t-final", "0.02", "--out", str(out),
                        "--counts-per-rev", "4096", "--Km-scale", "1.1", "--mass-scale",
                        "1,1.2,1", "--payload", "0.3", "--delay", "1", "--noise-q", "1e-6",
                        "--limit-known", "true", "--torque-limit", "urdf", *QUIET],
                       capsys)  # fmt: skip
    assert code == 0, err
    loop = SampledResult.load(out / "result.npz").metadata["loop"]  # urdf: the limits it read
    assert {k: loop[k] for k in ("counts_per_rev", "Km_scale", "mass_scale", "payload", "delay",
                                 "noise_q", "limit_known", "torque_limit", "controller")} == {
        "counts_per_rev": 4096, "Km_scale": 1.1, "mass_scale": [1.0, 1.2, 1.0], "payload": 0.3,
        "delay": 1, "noise_q": 1e-6, "limit_known": True, "torque_limit": [1000.0] * 3,
        "controller": "dsc"}  # fmt: skip
    with pytest.raises(SystemExit):  # argparse: unrecognized arguments
        run(["simulate", "paper", "--km-scale", "1.1"], capsys)
    assert "unrecognized arguments: --km-scale" in capsys.readouterr().err


def effort_lines(err):
    return [ln for ln in err.splitlines() if "effort limit" in ln]


@pytest.mark.parametrize("loop", [
    ["--method", "RK45", "--rtol", "1e-4", "--atol", "1e-6", "--soft-start", "0"],  # ideal
    ["--rate", "1000", "--soft-start", "0"],  # the sampled loop: its command, before any limit
])  # fmt: skip
def test_both_loops_warn_one_line_per_joint_above_the_urdf_effort(tmp_path, capsys, loop):
    """The run itself warns (kept in the result); the command prints each warning as one
    line on stderr, one per joint."""
    out = tmp_path / "u"
    code, _, err = run(["simulate", "ur5", "--t-final", "0.05", "--out", str(out), *loop,
                        *QUIET], capsys)  # fmt: skip
    assert code == 0, err
    lines = effort_lines(err)
    assert lines and lines[0].startswith("fjrobots: warning: joint shoulder_pan_joint")
    assert len({ln.split()[3] for ln in lines}) == len(lines)
    assert "150 N m" in lines[0] and (len(lines) == 1) == (loop[0] == "--method")
    r = SimulationResult.load(out / "result.npz")
    assert isinstance(r, SampledResult) == (loop[0] == "--rate")
    assert ["fjrobots: warning: " + w for w in r.warnings if "effort limit" in w] == lines


def test_no_effort_warning_where_the_loop_clips_at_the_urdf_limits(tmp_path, capsys):
    """--torque-limit urdf: the applied torque stays inside the URDF's effort limits, so the
    warning (whose advice is that very flag) has nothing to say."""
    code, _, err = run(["simulate", "ur5", "--t-final", "0.05", "--out", str(tmp_path / "u"),
                        "--rate", "1000", "--torque-limit", "urdf", "--controller", "dsc-aw",
                        *QUIET], capsys)  # fmt: skip
    assert code == 0, err
    r = SampledResult.load(tmp_path / "u" / "result.npz")
    assert np.all(np.abs(r.u) <= np.asarray(r.torque_limit) * (1 + 1e-12))
    assert effort_lines(err) == []


def test_scenario_file_loop_table(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(f'''t_final = 0.02
[robot]
source = "{paper_urdf_path()}"
[loop]
controller = "dsc-aw"
torque_limit = [60.0, 40.0, 20.0]
[start]
soft_start = 0.5
''')
    code, _, err = run(["simulate", str(f), "--out", str(tmp_path / "o"), *QUIET], capsys)
    assert code == 0, err
    r = SampledResult.load(tmp_path / "o" / "result.npz")
    assert r.controller == "dsc-aw" and r.metadata["soft_start"] == 0.5
    assert r.torque_limit.tolist() == [60.0, 40.0, 20.0]
    for table, says in (("soft_start = -1", "[start]: soft_start is -1"),
                        ("bogus = 1", "[start]: unknown key(s) bogus; allowed: soft_start.")):
        f.write_text(f't_final = 0.02\n[robot]\nsource = "{paper_urdf_path()}"\n[start]\n{table}\n')
        code, _, err = run(["simulate", str(f), "--out", str(tmp_path / "x"), *QUIET], capsys)
        assert_user_error(code, err, f"{f}: {says}")
        assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(("flags", "pattern"), [
    (["--torque-limit", "0"], "--torque-limit is 0.0; it must be a number or one per joint > 0 "
     "[N m], or 'urdf', or left out (off)."),
    (["--torque-limit", "40,0,20"], "--torque-limit[1] is 0.0; it must be a number"),
    (["--torque-limit", "effort"], "--torque-limit is 'effort'; it must be a number"),
    (["--torque-limit", "2"], "gravity needs at the start pose"),
    (["--torque-rate-limit", "0"], "--torque-rate-limit is 0.0; it must be a number or one per "
     "joint > 0 [N m/s], or left out (off)."),
    (["--torque-rate-limit", "-3"], "--torque-rate-limit is -3.0; it must be a number"),
])  # fmt: skip
def test_bad_limits_are_one_line_errors(tmp_path, capsys, flags, pattern):
    out = tmp_path / "bad"
    code, _, err = run(["simulate", str(paper_urdf_path()), "--t-final", "0.05", "--out",
                        str(out), *flags, *QUIET], capsys)  # fmt: skip
    assert_user_error(code, err, pattern)
    assert not out.exists()  # nothing half-written


def _printed_defaults():
    """(command, action, printed) for every option whose help states its default: the text
    after "default" (or in the closing parentheses), up to a ',', ';', ':', ' =' or ')'."""
    import re

    from fjrobots.cli import build_parser

    parser = build_parser()
    commands = next(a.choices for a in parser._actions if isinstance(a.choices, dict))
    for name, p in commands.items():
        for a in p._actions:
            text = (a.help or "") % {**vars(a), "prog": p.prog} if a.help else ""
            m = re.search(r"\(default:? ([^;,:)=]*)", text) or re.search(r"\(([^()\s]*)\)$", text)
            if m:
                yield name, a, m[1].strip()


def test_every_printed_default_is_the_codes_value():
    """Each default a --help states equals the value the code uses: the action's own default,
    or for an option whose default is resolved later (None here) the constant or declaration
    that resolves it. A printed default with no such source fails the test."""
    import dataclasses

    from fjrobots.cli import DEFAULT_T_FINAL
    from fjrobots.control.adaptive import AdaptationGains
    from fjrobots.options import declared
    from fjrobots.simulation.loop import RealisticLoop
    from fjrobots.simulation.methods import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL
    from fjrobots.simulation.metrics import DEFAULT_SETTLE

    later = {"t_final": DEFAULT_T_FINAL, "settle": DEFAULT_SETTLE, "method": DEFAULT_METHOD,
             "rtol": DEFAULT_RTOL, "atol": DEFAULT_ATOL,
             **{f"opt_{k}": v for k, _, v in declared(RealisticLoop)},
             **{f"adapt_{f.name}": f.default for f in dataclasses.fields(AdaptationGains)}}
    checked = 0
    for command, action, printed in _printed_defaults():
        value = action.default if action.default is not None else later.get(action.dest)
        try:
            number = float(printed)
        except ValueError:
            number = None
        if number is not None:
            assert isinstance(value, (int, float)) and number == pytest.approx(value), (
                command, action.option_strings, printed, value)
            checked += 1
        elif isinstance(value, str) or printed in ("off", "false"):
            assert printed == {None: "off", False: "false"}.get(value, value), (
                command, action.option_strings, printed, value)
            checked += 1
    assert checked > 80


@pytest.mark.parametrize("argv, hint", [
    (["simulat", "paper"], "did you mean simulate?"),
    (["simulate", "paper", "--t-finale", "1"], "did you mean --t-final?"),
    (["simulate", "paper", "--rat", "500"], "did you mean --rate?"),  # no abbreviation
    (["inspect", "paper", "--repair-inertie"], "did you mean --repair-inertia?"),
    (["simulate", "paper", "--method", "Radau8"], "did you mean Radau"),
])  # fmt: skip
def test_a_mistyped_subcommand_option_or_choice_gets_a_suggestion(argv, hint, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and hint in err.splitlines()[-1], err


def test_no_suggestion_for_a_word_like_nothing(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "paper", "--zzzz", "1"])
    assert "did you mean" not in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    [], ["simulat"], ["simulate"], ["simulate", "ur5", "--reference", "amp"],
    ["sweep", "paper", "--workers", "x"], ["gains", "ur5", "--rat", "500"],
])  # fmt: skip
def test_a_command_line_argparse_refuses_is_one_line(argv, capsys):
    """A mistyped command line ends as every error does: one ``fjrobots: error:`` line
    (no usage block), exit status 2."""
    from fjrobots.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("fjrobots: error: ") and err.count("\n") == 1, err


def test_a_designed_sampled_run_starts_softly_within_the_urdf_effort(tmp_path, capsys):
    """By default a sampled run of the design on a robot with URDF effort limits blends from
    the first measurement into the reference over 1 s, and says so: the UR5 at 1 kHz stays
    within its effort limits (from rest on the reference it asks 25 times them, above); the
    paper's arm with the paper's gains starts on its reference."""
    code, out, err = run(["simulate", "ur5", "--rate", "1000", "--t-final", "0.3", "--out",
                          str(tmp_path / "u"), "--no-figures", "--no-html"], capsys)  # fmt: skip
    assert code == 0, err
    assert effort_lines(err) == [] and "start: soft" in out and "over 1 s" in out
    r = SampledResult.load(tmp_path / "u" / "result.npz")
    assert r.metadata["soft_start"] == 1.0
    code, out, err = run(["simulate", "paper", "--rate", "1000", "--t-final", "0.05", "--out",
                          str(tmp_path / "p"), "--no-figures", "--no-html"], capsys)  # fmt: skip
    assert code == 0, err
    assert "start: soft" not in out
    assert SampledResult.load(tmp_path / "p" / "result.npz").metadata["soft_start"] == 0


def test_the_default_ideal_run_starts_softly_within_the_urdf_effort(tmp_path, capsys):
    """The ideal loop's default run of the design on the TIAGo arm blends from q(0) into the
    reference over 1 s and stays within the URDF effort limits, and says so; --soft-start 0
    (which does not run the sampled loop) starts on the reference and asks over twice the
    limits within 0.1 s."""
    arm = ["simulate", "tiago", "--tip", "arm_7_link", "--t-final", "0.1", "--no-figures",
           "--no-html"]  # fmt: skip
    code, out, err = run([*arm, "--out", str(tmp_path / "s")], capsys)
    assert code == 0, err
    assert effort_lines(err) == [] and "start: soft" in out and "over 1 s" in out
    r = SimulationResult.load(tmp_path / "s" / "result.npz")
    eff = np.asarray(load_robot("tiago", tip="arm_7_link").rigid.effort_limits)
    assert not isinstance(r, SampledResult) and r.metadata["soft_start"] == 1.0
    assert np.all(np.abs(r.u).max(axis=0) <= eff)
    np.testing.assert_array_equal(r.q_d[0], r.q[0])  # the tracked reference leaves q(0)
    code, out, err = run([*arm, "--soft-start", "0", "--out", str(tmp_path / "h")], capsys)
    assert code == 0, err
    r = SimulationResult.load(tmp_path / "h" / "result.npz")
    assert not isinstance(r, SampledResult) and r.metadata["soft_start"] == 0
    assert "start: soft" not in out and effort_lines(err)
    assert np.max(np.abs(r.u).max(axis=0) / eff) > 2.0


def test_the_soft_start_leaves_the_steady_run_as_it_is():
    """After the 1 s blend the ideal UR5 run tracks the reference itself: its RMS over
    [5, 10] s is that of the run without the soft start, and its recorded q_d is the
    reference from 1 s on; the paper's arm with its own gains gets no soft start."""
    import fjrobots as fj
    from fjrobots.simulation.metrics import rms_over
    from fjrobots.simulation.runner import soft_start_for

    sc = fj.default_scenario(fj.load_robot("ur5"), warn_limits=False)
    soft, hard = (fj.run(sc.replace(start=fj.StartOptions(soft_start=T))) for T in (None, 0.0))
    assert (soft.metadata["soft_start"], hard.metadata["soft_start"]) == (1.0, 0.0)
    late = soft.t >= 1.0
    np.testing.assert_allclose(soft.q_d[late], sc.reference.sample(soft.t[late]).q, atol=1e-15)
    assert np.abs(soft.q_d[~late] - hard.q_d[~late]).max() > 1e-2
    np.testing.assert_allclose(rms_over(soft.t, soft.q - soft.q_d, 5.0, 10.0),
                               rms_over(hard.t, hard.q - hard.q_d, 5.0, 10.0), rtol=1e-6)
    assert soft_start_for(fj.paper_scenario()) == 0.0


def test_a_full_disk_is_one_line_that_says_so_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    """ENOSPC while the outputs are written: one line naming the full device and the fix,
    exit 2, no --out folder left; another OSError keeps the guard's own line."""
    import errno

    from fjrobots.simulation.result import SimulationResult

    def full(self, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(SimulationResult, "save", full)
    out = tmp_path / "o"
    assert main(["simulate", "paper", "--t-final", "0.05", "--out", str(out), "--quiet",
                 "--no-figures", "--no-html"]) == 2  # fmt: skip
    err = _error_lines(capsys.readouterr().err)
    assert len(err) == 1 and "no space left on the device while writing" in err[0], err
    assert "free some space" in err[0] and not out.exists()

    def denied(self, path):
        raise OSError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(SimulationResult, "save", denied)
    assert main(["simulate", "paper", "--t-final", "0.05", "--out", str(out), "--quiet",
                 "--no-figures", "--no-html"]) == 2  # fmt: skip
    err = _error_lines(capsys.readouterr().err)
    assert len(err) == 1 and "PermissionError" in err[0] and "space" not in err[0], err


def _error_lines(err: str) -> list[str]:
    """The lines of ``err`` that are not warnings (the test fails on a traceback's too)."""
    return [ln for ln in err.splitlines() if not ln.startswith("fjrobots: warning: ")]
