"""``fjrobots simulate`` and ``fjrobots inspect``: outputs, and one-line errors (exit 2)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import urdf_snippets as U

import fjrobots as fj
from fjrobots import SimulationResult
from fjrobots.cli import main
from fjrobots.model import paper_urdf_path
from fjrobots.model.chains import write_serial_chain_urdf

FAST = ["--method", "RK45", "--rtol", "1e-4", "--atol", "1e-6", "--quiet"]


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_user_error(code, err, *patterns):
    assert code == 2
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("fjrobots: error: "), err
    for p in patterns:
        assert p in lines[0], (p, lines[0])


def test_simulate_robot_writes_paper_outputs(tmp_path, capsys):
    urdf = write_serial_chain_urdf(tmp_path / "c4.urdf", 4)
    out = tmp_path / "run"
    code, _, err = run(["simulate", str(urdf), "--t-final", "0.2", "--out", str(out),
                        "--J", "0.05", "--B", "1", "--Km", "2000", *FAST],
                       capsys)  # fmt: skip
    assert code == 0, err
    # the design passes the pre-run check, which predicts a steady error above 1e-3 on joint3
    # (its axis collinear with joint1's near q = 0): a warning, one line, not a refusal
    (line,) = [ln for ln in err.splitlines() if "pre-run check" in ln]
    assert re.match(r"fjrobots: warning: the pre-run check predicts a steady tracking error "
                    r"of .* rad RMS on joint 'joint3'", line), line  # fmt: skip
    m = json.loads((out / "metrics.json").read_text())
    assert m["joint_names"] == ["joint1", "joint2", "joint3", "joint4"] and m["success"]
    r = SimulationResult.load(out / "result.npz")
    assert r.metadata["check"]["passed"] and r.status == "success"
    assert any("predicts a steady tracking error" in w for w in r.warnings)
    assert r.t[-1] == pytest.approx(0.2) and r.n == 4
    assert r.metadata["Km"] == [2000.0] * 4 and r.metadata["F"] == [0.0] * 4
    assert sorted(p.name for p in out.glob("*.png")) == [
        "fig1_link_velocity.png", "fig2_motor_velocity.png", "fig3_observation_errors.png",
        "fig4_tracking.png", "fig5_tracking_errors.png", "fig6_torque.png",
    ]  # fmt: skip


def test_simulate_scenario_file_with_overrides(tmp_path, capsys, monkeypatch):
    """The file's paths, the output folder too, are relative to the file, wherever the command
    runs; [output] figures/html, [check] settle and [start] reach the run; flags override the
    file."""
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    (tmp_path / "wp.csv").write_text("t,a,b,c\n0,0.5,0.5,0.5\n1,0.6,0.4,0.5\n")
    (tmp_path / "s.toml").write_text(
        f'name = "csv"\nt_final = 5.0\n[robot]\nsource = "{paper_urdf_path()}"\n'
        'J = 0.5\nB = 0.02\nKm = 15.0\n[reference]\nkind = "csv"\nfile = "wp.csv"\n'
        '[output]\ndir = "from_file"\nfigures = false\nhtml = false\n[check]\nsettle = 0.2\n'
        '[start]\nsoft_start = 0\n'  # q_d is the file's reference from t = 0
    )
    code, out, err = run(["simulate", "../s.toml", "--t-final", "0.3", "--method", "Radau"],
                         capsys)  # fmt: skip
    assert code == 0, err
    assert "RMS" in out and "from_file" in out  # the metrics table, and where it wrote
    assert not (tmp_path / "cwd" / "from_file").exists()
    folder = tmp_path / "from_file"
    r = SimulationResult.load(folder / "result.npz")
    assert r.t[-1] == pytest.approx(0.3) and r.metadata["reference"] == "SplineReference"
    np.testing.assert_allclose(r.q_d[-1], [0.53, 0.47, 0.5], atol=0.01)
    assert not list(folder.glob("*.png")) and not (folder / "playback.html").exists()
    assert json.loads((folder / "metrics.json").read_text())["settle"] == 0.2  # [check]
    assert r.metadata["soft_start"] == 0
    code, _, err = run(["simulate", "../s.toml", "--t-final", "0.3", "--settle", "0.1",
                        "--out", str(tmp_path / "flags"), "--quiet"], capsys)  # fmt: skip
    assert code == 0, err
    assert json.loads((tmp_path / "flags" / "metrics.json").read_text())["settle"] == 0.1


def test_simulate_paper_runs_the_papers_scenario_in_the_sampled_loop(tmp_path, capsys):
    """``simulate paper`` is the paper's scenario (its gains, reference, start), here on the
    1 kHz loop under a 300 N m limit with dsc-aw: the limit holds on every sample."""
    out = tmp_path / "p"
    code, _, err = run(["simulate", "paper", "--t-final", "0.2", "--out", str(out),
                        "--controller", "dsc-aw", "--torque-limit", "300", "--no-html",
                        "--no-figures", "--quiet"], capsys)  # fmt: skip
    assert code == 0, err
    r = SimulationResult.load(out / "result.npz")
    assert r.metadata["gains"]["k1"] == 130.0 and r.metadata["loop"]["rate"] == 1000.0
    assert np.abs(r.u).max() <= 300.0 and np.abs(r.u_command).max() > 300.0
    code, _, err = run(["simulate", "paper", "--Km", "10", "--out", str(tmp_path / "q")], capsys)
    assert_user_error(code, err, "--Km apply to a robot, not to the paper scenario")


def test_inspect_lists_joints_and_changes(capsys):
    code, out, _ = run(["inspect", "kinova"], capsys)
    assert code == 0
    assert "6 controlled joints" in out
    assert "j2s6s200_joint_1  continuous->revolute" in out
    assert "continuous joint(s) rebuilt as revolute" in out
    code, out, _ = run(["inspect", "panda", "--lock", "panda_finger_joint1=0.0"], capsys)
    assert code == 0 and "panda_joint7" in out and "mimic joint 'panda_finger_joint2'" in out
    assert "effort" in out and "damping" in out and "body mass [kg]" in out


@pytest.mark.parametrize("command", ["simulate", "inspect"])
def test_unknown_robot_name(command, capsys):
    code, _, err = run([command, "ur55"], capsys)
    assert_user_error(code, err, "'ur55'", "Known robot names", "ur5")


def test_user_errors_are_one_line(tmp_path, capsys):
    cases = []
    missing_inertial = U.write(tmp_path, U.two_link(""), "noinertial.urdf")
    cases.append((["inspect", str(missing_inertial)], ["link 'l2'", "no <inertial>"]))
    zero_mass = U.write(tmp_path, U.two_link(U.inertial(mass=0.0)), "zero.urdf")
    cases.append((["simulate", str(zero_mass)], ["mass 0 kg"]))
    branching = U.write(tmp_path, U.branching(), "branch.urdf")
    cases.append((["simulate", str(branching)], ["branches at link 'torso'", "tip=LINK"]))
    floating = U.write(tmp_path, U.floating(), "float.urdf")
    cases.append((["inspect", str(floating)], ["floating", "root='body'"]))
    cases.append((["inspect", "anymal"], ["floating-base robot", "LF_FOOT"]))
    cases.append((["inspect", "ur5", "--lock", "elbow=0"], ["'elbow'", "elbow_joint"]))
    cases.append((["simulate", "ur5", "--Km", "1,2,3"], ["Km has shape (3,)", "wrist_3_joint"]))
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text('[robot\nsource = "ur5"\n')
    cases.append((["simulate", str(bad_toml)], ["not valid TOML", "line 1"]))
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('[robot]\nsource = "ur5"\n[reference]\nkind = "default"\nspeed = 2\n')
    cases.append((["simulate", str(unknown)], ["unknown key 'speed'", "allowed keys: kind"]))
    csv = tmp_path / "back.csv"
    csv.write_text("0,0,0,0\n1,1,1,1\n0.5,1,1,1\n")
    csv_toml = tmp_path / "csv.toml"
    csv_toml.write_text(f'[robot]\nsource = "{paper_urdf_path()}"\nJ = 0.5\nB = 0.02\n'
                        'Km = 15\n[reference]\nkind = "csv"\nfile = "back.csv"\n')  # fmt: skip
    cases.append((["simulate", str(csv_toml)], ["line 3", "not after"]))
    cases.append((["simulate", str(tmp_path / "none.toml")], ["scenario file not found"]))
    cases.append((["simulate", str(csv_toml), "--Km", "5"], ["--Km", "[robot]"]))
    for argv, patterns in cases:
        code, _, err = run(argv, capsys)
        assert_user_error(code, err, *patterns)


def test_bad_lock_syntax_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["inspect", "ur5", "--lock", "elbow_joint"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "NAME=VALUE" in err and "Traceback" not in err


def test_shipped_example_runs_briefly(tmp_path, capsys):
    from pathlib import Path

    example = Path(__file__).resolve().parent.parent / "examples" / "ur5.toml"
    out = tmp_path / "ur5"
    code, _, err = run(["simulate", str(example), "--t-final", "0.2", "--out", str(out),
                        "--no-figures", *FAST], capsys)  # fmt: skip
    assert code == 0, err
    r = SimulationResult.load(out / "result.npz")
    assert r.n == 6 and r.metadata["scenario"] == "UR5, default reference"
    assert np.all(np.isfinite(r.q))


def test_prismatic_joint_in_m_and_n_in_inspect_table_and_figures(tmp_path, capsys):
    text = U.robot('<link name="base"/>', U.link("l1"), U.link("l2"),
                   U.joint("j1", "base", "l1", z=0.0, axis="0 0 1"),
                   U.joint("slide", "l1", "l2", jtype="prismatic", axis="1 0 0"))  # fmt: skip
    urdf = U.write(tmp_path, text)
    code, out, _ = run(["inspect", str(urdf)], capsys)
    row = next(ln for ln in out.splitlines() if "slide" in ln)
    assert code == 0 and " m " in row and "50 N " in row and "3 m/s" in row and "N s/m" in row
    run_dir = tmp_path / "run"
    code, _, err = run(["simulate", str(urdf), "--t-final", "0.2", "--out", str(run_dir),
                        "--no-html", "--method", "RK45", "--rtol", "1e-4", "--atol", "1e-6"],
                       capsys)  # fmt: skip
    assert code == 0, err
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["units"]["position"] == ["rad", "m"] and m["units"]["effort"] == ["N m", "N"]
    r = SimulationResult.load(run_dir / "result.npz")
    assert r.joint_kinds == ["revolute", "prismatic"]
    import matplotlib

    matplotlib.use("Agg")
    from fjrobots.viz import plotting

    fig = plotting._tracking(r)
    assert [a.get_ylabel() for a in fig.axes] == ["joint 1 [rad]", "joint 2 [m]"]
    fig = plotting._torque(r)
    assert fig.axes[0].get_ylabel() == "|u| [N m or N]"


def test_a_scenario_file_says_what_the_flags_say(tmp_path):
    """The same run from flags and from a file that says the same: the same gains, loop, start
    and outputs (--gains / [gains], the loop's options / [loop], --settle / [check], --q0 and
    --observer-start / [initial], --package-dir / [output] package_dirs)."""
    urdf = fj.model.paper_urdf_path()
    flags = ["simulate", str(urdf), "--J", "0.5", "--B", "0.02", "--Km", "15", "--t-final",
             "0.4", "--rate", "1000", "--noise-q", "1e-5", "--gains", "k1=12", "--settle", "0.2",
             "--q0", "0.4", "--observer-start", "exact", "--no-figures", "--no-html",
             "--quiet"]  # fmt: skip
    assert main([*flags, "--out", str(tmp_path / "a")]) == 0
    (tmp_path / "meshes").mkdir()
    toml = tmp_path / "s.toml"
    toml.write_text(f't_final = 0.4\n[robot]\nsource = "{urdf}"\nJ = 0.5\nB = 0.02\nKm = 15.0\n'
                    "[gains]\nk1 = 12.0\n[loop]\nrate = 1000\nnoise_q = 1e-5\n"
                    "[check]\nsettle = 0.2\n[initial]\nq = 0.4\nobserver = \"exact\"\n"
                    '[output]\nfigures = false\nhtml = false\npackage_dirs = { arm = "meshes" }\n')
    from fjrobots.cli import build_parser
    from fjrobots.cli.simulate import scenario_from_args

    c = scenario_from_args(build_parser().parse_args(["simulate", str(toml)]))
    assert c.package_dirs == {"arm": str(tmp_path / "meshes")} and not c.figures and not c.html
    assert c.check == {"settle": 0.2} and c.scenario.gains.k1 == 12.0
    assert main(["simulate", str(toml), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    a = fj.SimulationResult.load(tmp_path / "a" / "result.npz")
    b = fj.SimulationResult.load(tmp_path / "b" / "result.npz")
    assert a.metadata["loop"] == b.metadata["loop"] and a.metadata["gains"]["k1"] == 12.0
    assert a.metadata["gains"] == b.metadata["gains"]  # the design at 1 kHz, k1 laid over it
    assert a.metadata["initial"] == b.metadata["initial"] and a.q[0] == pytest.approx(0.4)
    np.testing.assert_array_equal(a.z[0], np.concatenate((a.q[0], a.v[0], a.qm[0], a.vm[0])))
    np.testing.assert_array_equal(a.q, b.q)


def test_reference_flags_say_what_a_reference_table_says(tmp_path):
    """``--reference KEY=VALUE`` builds the reference a scenario file's [reference] table
    builds (the same sinusoid, the same start and design), and lays keys over a file's table;
    a key that does not fit its kind is refused in one line."""
    from fjrobots.cli import build_parser
    from fjrobots.cli.simulate import scenario_from_args

    urdf = fj.model.paper_urdf_path()
    table = "[reference]\nkind = \"sinusoid\"\namplitude = [0.3, 0.2, 0.1]\nomega = 2.0\n"
    toml = tmp_path / "s.toml"
    toml.write_text(f'[robot]\nsource = "{urdf}"\n{table}')
    parse = build_parser().parse_args
    by_file = scenario_from_args(parse(["simulate", str(toml)])).scenario
    by_flags = scenario_from_args(parse(
        ["simulate", str(urdf), "--reference", "kind=sinusoid", "--reference",
         "amplitude=[0.3, 0.2, 0.1]", "--reference", "omega=2"])).scenario
    for t in (0.0, 0.7, 3.1):
        np.testing.assert_array_equal(by_file.reference.sample(t).q,
                                      by_flags.reference.sample(t).q)
    np.testing.assert_array_equal(by_flags.initial.q, by_flags.reference.sample(0.0).q)
    assert by_file.gains == by_flags.gains
    faster = scenario_from_args(parse(["simulate", str(toml), "--reference", "omega=3"]))
    np.testing.assert_allclose(faster.scenario.reference.sample(0.5).q - urdf_home(by_file),
                               np.array([0.3, 0.2, 0.1]) * np.cos(1.5))
    with pytest.raises(fj.exceptions.ScenarioError, match="t1 do not apply to kind = 'sinusoid'"):
        scenario_from_args(parse(["simulate", str(toml), "--reference", "t1=2"]))
    with pytest.raises(SystemExit):
        parse(["simulate", str(urdf), "--reference", "omega"])


def urdf_home(scenario) -> np.ndarray:
    """The sinusoid's offset (the robot's home pose): q_d at a quarter period."""
    ref = scenario.reference
    return np.asarray(ref.sample(np.pi / 2 / np.asarray(ref.omega)[0]).q)


@pytest.mark.parametrize("rate", [None, "1000"])
def test_panda_left_finger_runs_with_the_right_finger_following(tmp_path, capsys, rate):
    """`simulate panda --tip panda_leftfinger`, ideal and sampled: the run tracks, the pre-run
    check says it cannot linearise, and the model the page draws (forward kinematics of the
    rebuilt model at the recorded q) opens the fingers together: both slide q_f from the
    same origin along ±y of the hand (mimic multiplier 1, offset 0), so they are 2 q_f apart,
    and the right finger's visual rides on the mimic joint."""
    import pinocchio as pin

    from fjrobots.viz.playback import robot_geometry

    out = tmp_path / "run"
    code, _, err = run(["simulate", "panda", "--tip", "panda_leftfinger", "--t-final", "0.5",
                        "--out", str(out), "--no-figures", "--no-html",
                        *(["--rate", rate, "--quiet"] if rate else FAST)], capsys)  # fmt: skip
    assert code == 0, err
    assert "cannot linearise a robot with mimic joints" in err
    result = SimulationResult.load(out / "result.npz")
    assert result.success and result.joint_names[-1] == "panda_finger_joint1"
    late = result.t >= 0.25
    e = np.abs(result.q - result.q_d)[late].max(axis=0)
    assert e[:7].max() < 5e-3 and e[7] < 5e-5, e  # rad; m (q_d of the finger: 0.02 ± 2e-3)
    geometry = robot_geometry(result)
    model, visual = geometry.model, geometry.visual_model
    data = model.createData()
    left, right = (model.getFrameId(f"panda_{s}finger") for s in ("left", "right"))
    mimic = model.getJointId("panda_finger_joint2")
    assert model.frames[right].parentJoint == mimic
    assert any(o.parentJoint == mimic for o in visual.geometryObjects)
    for q in result.q[:: len(result.t) // 5]:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        gap = data.oMf[left].translation - data.oMf[right].translation
        assert np.linalg.norm(gap) == pytest.approx(2 * q[7], abs=1e-12)


def test_gains_and_dsc_adaptive_say_what_a_mimic_joint_stops(tmp_path, capsys):
    """A robot with a mimic joint: `gains` designs but does not run the linearised check,
    `dsc-adaptive` (Pinocchio's regressor) is refused in one line."""
    path = str(U.write(tmp_path, U.gripper()))
    code, out, err = run(["gains", path, "--tip", "fa"], capsys)
    assert code == 0, err
    assert out.count("check: not run, the loop of a robot with mimic joints") == 1
    code, _, err = run(["simulate", path, "--tip", "fa", "--controller", "dsc-adaptive",
                        "--rate", "1000", "--t-final", "0.1", "--quiet",
                        "--out", str(tmp_path / "a")], capsys)  # fmt: skip
    last = err.strip().splitlines()[-1]  # after the pre-run check's warning
    assert code == 2 and "Traceback" not in err
    assert last.startswith("fjrobots: error: dsc-adaptive takes no mimic joint"), err
