"""``fjrobots simulate`` with the sampled loop's options, scenario files' [loop] table, the ideal
loop's effort-limit warning, and one-line errors for bad limits."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli_simulate import assert_user_error, run

from fjrobots import SimulationResult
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
    ["--method", "RK45", "--rtol", "1e-4", "--atol", "1e-6"],  # the ideal loop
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
soft_start = 0.5
''')
    code, _, err = run(["simulate", str(f), "--out", str(tmp_path / "o"), *QUIET], capsys)
    assert code == 0, err
    r = SampledResult.load(tmp_path / "o" / "result.npz")
    assert r.controller == "dsc-aw" and r.metadata["loop"]["soft_start"] == 0.5
    assert r.torque_limit.tolist() == [60.0, 40.0, 20.0]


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
    assert r.metadata["loop"]["soft_start"] == 1.0
    code, out, err = run(["simulate", "paper", "--rate", "1000", "--t-final", "0.05", "--out",
                          str(tmp_path / "p"), "--no-figures", "--no-html"], capsys)  # fmt: skip
    assert code == 0, err
    assert "start: soft" not in out
    assert SampledResult.load(tmp_path / "p" / "result.npz").metadata["loop"]["soft_start"] == 0
