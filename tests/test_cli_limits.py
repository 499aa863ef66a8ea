"""``fjrobots simulate`` with the sampled loop's options, scenario files' [loop] table, the ideal
loop's effort-limit warning, and one-line errors for bad limits."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli_simulate import assert_user_error, run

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


def test_ideal_loop_warns_one_line_per_joint_above_the_urdf_effort(tmp_path, capsys):
    code, _, err = run(["simulate", "ur5", "--t-final", "0.05", "--out", str(tmp_path / "u"),
                        "--method", "RK45", "--rtol", "1e-4", "--atol", "1e-6", *QUIET],
                       capsys)  # fmt: skip
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if "effort limit" in ln]
    assert len(lines) == 1 and "shoulder_pan_joint" in lines[0] and "150 N m" in lines[0]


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
    (["--torque-limit", "0"], "finite number > 0"),
    (["--torque-limit", "2"], "gravity needs at the start pose"),
    (["--torque-rate-limit", "0"], "rate limit must be a finite number > 0"),
    (["--torque-rate-limit", "-3"], "rate limit must be a finite number > 0"),
])  # fmt: skip
def test_bad_limits_are_one_line_errors(tmp_path, capsys, flags, pattern):
    out = tmp_path / "bad"
    code, _, err = run(["simulate", str(paper_urdf_path()), "--t-final", "0.05", "--out",
                        str(out), *flags, *QUIET], capsys)  # fmt: skip
    assert_user_error(code, err, pattern)
    assert not out.exists()  # nothing half-written
