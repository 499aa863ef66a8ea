"""TOML scenario files: the shipped examples, every table, and the errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fjrobots import (
    GainRule,
    Gains,
    InvalidParameterError,
    ModelLoadError,
    RealisticLoop,
    ScenarioError,
)
from fjrobots.control.adaptive import AdaptationGains
from fjrobots.control.tuning import default_gains
from fjrobots.model import ModelMismatch, paper_urdf_path
from fjrobots.reference.joint import (
    QuinticReference,
    ReferenceLimitWarning,
    SinusoidReference,
    SplineReference,
    default_reference,
    home_pose,
)
from fjrobots.simulation.scenario import IntegratorOptions
from fjrobots.simulation.scenario_file import load_scenario, load_scenario_file

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def paper_robot_table(extra: str = "") -> str:
    return f'[robot]\nsource = "{paper_urdf_path()}"\nJ = 0.5\nB = 0.02\nKm = 15.0\n{extra}\n'


def test_example_ur5_loads_with_defaults():
    sf = load_scenario_file(ROOT / "examples" / "ur5.toml")
    s = sf.scenario
    assert s.robot.n == 6 and s.t_final == 10.0 and s.name == "UR5, default reference"
    assert sf.out_dir == Path("runs/ur5") and sf.figures  # default: runs/<stem>
    ref = default_reference(s.robot.rigid)
    np.testing.assert_array_equal(s.reference.sample(1.3).q, ref.sample(1.3).q)
    init = s.initial.resolve(6)
    # at rest on q_d(0), springs holding the links: Km (qm - q) = G(q)
    np.testing.assert_allclose(init["q"], ref.sample(0.0).q)
    G = s.robot.create_dynamics().gravity(init["q"])
    np.testing.assert_allclose(s.robot.Km * (init["qm"] - init["q"]), G, atol=1e-12)
    dyn = s.robot.create_dynamics()
    qdd = s.robot.link_acceleration(dyn, init["q"], init["v"], init["qm"])
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)
    assert s.initial.observer == "measured"
    assert s.integrator == IntegratorOptions()  # the file leaves the defaults
    assert s.loop is None and sf.check == {} and sf.html  # no [loop]: the ideal loop
    # an empty [gains]: the rule, designed for the scenario's loop (the ideal one here)
    assert s.rule == GainRule()
    assert s.gains == default_gains(s.robot, reference=s.reference)


def test_example_panda_quintic_loads():
    s = load_scenario(ROOT / "examples" / "panda_quintic.toml")
    assert s.robot.n == 7 and isinstance(s.reference, QuinticReference)
    np.testing.assert_allclose(s.reference.q0, home_pose(s.robot.rigid))
    assert s.reference.t0 == 0.5 and s.reference.t1 == 3.0


def test_every_table(tmp_path):
    text = f"""
name = "all"
t_final = 1.5
{paper_robot_table('F = [0.1, 0.2, 0.3]')}
[gains]
k1 = 100.0
tau2 = 2e-3

[reference]
kind = "sinusoid"
amplitude = [0.1, 0.2, 0.3]
omega = 2.0

[initial]
q = [0.4, 0.5, 0.6]
qm = 0.5
observer = "zero"

[integrator]
method = "BDF"
rtol = 1e-5
max_step = 0.01

[output]
dir = "out/here"
figures = false
dt = 0.002
"""
    sf = load_scenario_file(write(tmp_path, text))
    s = sf.scenario
    assert s.name == "all" and s.t_final == 1.5
    np.testing.assert_array_equal(s.robot.F, [0.1, 0.2, 0.3])
    # partial [gains]: overrides of the design (which follows the reference)
    assert s.rule == GainRule(overrides={"k1": 100.0, "tau2": 2e-3})
    default = default_gains(s.robot, reference=s.reference)
    assert s.gains == default.replace(k1=100.0, tau2=2e-3)
    assert isinstance(s.reference, SinusoidReference)
    np.testing.assert_array_equal(s.reference.offset, home_pose(s.robot.rigid))
    np.testing.assert_array_equal(s.reference.amplitude, [0.1, 0.2, 0.3])
    init = s.initial.resolve(3)
    np.testing.assert_array_equal(init["q"], [0.4, 0.5, 0.6])
    np.testing.assert_array_equal(init["qm"], [0.5] * 3)
    np.testing.assert_array_equal(init["z"], 0.0)
    assert (s.integrator.method, s.integrator.rtol, s.integrator.max_step) == ("BDF", 1e-5, 0.01)
    # a given [output] dir is relative to the file, as every path in it
    assert sf.out_dir == tmp_path / "out" / "here" and not sf.figures and s.output_dt == 0.002
    assert sf.html and sf.check == {} and s.loop is None


def test_loop_check_and_adaptation_tables(tmp_path):
    """[loop] keys are RealisticLoop's option names (the mismatch's among them) and make the
    run sampled; [check] holds fjrobots.run's force, max_error and settle; [adaptation] the
    AdaptationGains of dsc-adaptive; [output] html turns the playback page off."""
    text = paper_robot_table() + """
[loop]
controller = "dsc-adaptive"
rate = 2000.0
counts_per_rev = 4096
delay = 1
torque_limit = [300.0, 200.0, 100.0]
noise_q = 1e-5
payload = 0.5
Km_scale = 1.1
mass_scale = [1.0, 1.2, 1.0]

[adaptation]
gamma_payload = 5e3

[check]
force = true
max_error = 1e-3
settle = 1.0

[output]
html = false
"""
    sf = load_scenario_file(write(tmp_path, text))
    loop = sf.scenario.loop
    assert loop == RealisticLoop(
        controller="dsc-adaptive", rate=2000.0, counts_per_rev=4096, delay=1,
        torque_limit=(300.0, 200.0, 100.0), noise_q=1e-5,
        mismatch=ModelMismatch(payload=0.5, Km_scale=1.1, mass_scale=(1.0, 1.2, 1.0)),
        adaptation=AdaptationGains(gamma_payload=5e3),
    )  # fmt: skip
    assert sf.scenario.controller == "dsc-adaptive" and sf.scenario.rate == 2000.0
    assert sf.check == {"force": True, "max_error": 1e-3, "settle": 1.0} and not sf.html
    # the rule is designed for the loop's rate: its filters fit in a 2 kHz period
    s = sf.scenario
    assert s.rule == GainRule() and s.gains == default_gains(s.robot, reference=s.reference,
                                                             rate=2000.0)  # fmt: skip
    # all thirteen gains given: the gains themselves, not a rule
    full = "[gains]\n" + "".join(f"{k} = {v}\n" for k, v in Gains.paper().as_dict().items())
    s2 = load_scenario(write(tmp_path, paper_robot_table() + full, name="full.toml"))
    assert s2.gains == Gains.paper() and s2.rule is None


def test_initial_q_given_keeps_springs_preloaded(tmp_path):
    s = load_scenario(write(tmp_path, paper_robot_table() + "[initial]\nq = 0.3\n"))
    init = s.initial.resolve(3)
    G = s.robot.create_dynamics().gravity(init["q"])
    np.testing.assert_allclose(15.0 * (init["qm"] - init["q"]), G, atol=1e-12)


def test_csv_reference_relative_to_file(tmp_path):
    (tmp_path / "wp.csv").write_text((DATA / "waypoints_3.csv").read_text())
    text = paper_robot_table() + '[reference]\nkind = "csv"\nfile = "wp.csv"\nbc = "natural"\n'
    s = load_scenario(write(tmp_path, text))
    assert isinstance(s.reference, SplineReference) and s.reference.bc_type == "natural"
    np.testing.assert_allclose(s.reference.sample(1.0).q, [0.9, 0.2, 0.8])


def test_urdf_path_relative_to_file(tmp_path):
    (tmp_path / "arm.urdf").write_text(paper_urdf_path().read_text())
    s = load_scenario(write(tmp_path, '[robot]\nsource = "arm.urdf"\nJ = 0.5\nB = 0.1\nKm = 50\n'))
    assert s.robot.n == 3 and s.robot.B.tolist() == [0.1] * 3


def test_lock_in_file(tmp_path):
    text = '[robot]\nsource = "panda"\nlock = { panda_finger_joint1 = 0.01 }\n'
    s = load_scenario(write(tmp_path, text))
    assert s.robot.n == 7


def test_malformed_toml_names_the_line(tmp_path):
    p = write(tmp_path, 't_final = 2.0\n[robot]\nsource = "ur5\n')
    with pytest.raises(ScenarioError, match=r"s\.toml is not valid TOML: .*line 3"):
        load_scenario(p)


@pytest.mark.parametrize(
    "text,match",
    [
        ("t_finl = 2.0\n" + paper_robot_table(),
         r"unknown key 't_finl' in the top level; allowed keys: name, t_final, robot"),
        (paper_robot_table("stifness = 3.0"),
         r"unknown key 'stifness' in \[robot\]; allowed keys: source, root, tip, lock, J, B"),
        (paper_robot_table() + "[gains]\nk5 = 1.0\n",
         r"unknown key 'k5' in \[gains\]; allowed keys: l1, l2, D1"),
        (paper_robot_table() + "[output]\nformat = 'png'\n",
         r"unknown key 'format' in \[output\]; allowed keys: dir, figures, html, dt"),
        (paper_robot_table() + "[check]\nforced = true\n",
         r"unknown key 'forced' in \[check\]; allowed keys: force, max_error, settle"),
        # [loop] keys are the option names (km_scale and counts were the old flags' names)
        (paper_robot_table() + "[loop]\nkm_scale = 1.1\ncounts = 4096\n",
         r"\[loop\]: unknown key\(s\) counts, km_scale; allowed: controller, rate, .*Km_scale"),
    ],
)
def test_unknown_key_is_named(tmp_path, text, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(write(tmp_path, text))


@pytest.mark.parametrize(
    "text,match",
    [
        ("t_final = 1.0\n", r"\[robot\] source is missing"),
        ('t_final = "ten"\n' + paper_robot_table(), r"t_final = 'ten' must be a number"),
        (paper_robot_table() + '[reference]\nkind = "spiral"\n', r"kind = 'spiral' is unknown"),
        (paper_robot_table() + '[reference]\nkind = "quintic"\nq1 = 1.0\nomega = 2.0\n',
         r"omega do not apply to kind = 'quintic'; it takes: q0, q1, t0, t1"),
        (paper_robot_table() + '[reference]\nkind = "quintic"\nq1 = 1.0\n', r"needs 't1'"),
        (paper_robot_table() + '[reference]\nkind = "sinusoid"\namplitude = [1, 2]\nomega = 1\n',
         r"amplitude has 2 values but the robot has 3 controlled joints \(joint1, joint2"),
        (paper_robot_table() + '[initial]\nobserver = "perfect"\n', r"observer = 'perfect'"),
        (paper_robot_table() + '[reference]\nkind = "csv"\nfile = "none.csv"\n', r"not found"),
        # [loop] values: the options' own messages, after the file and the table
        (paper_robot_table() + "[loop]\nnoise_q = -1e-3\n",
         r"s\.toml: \[loop\]: noise_q is -0.001; it must be a number >= 0 \[rad\]\.$"),
        (paper_robot_table() + "[loop]\ndelay = 1.5\n",
         r"\[loop\]: delay is 1.5; it must be a whole number >= 0 \[samples\]\.$"),
        (paper_robot_table() + '[loop]\ntorque_limit = "effort"\n',
         r"\[loop\]: torque_limit is 'effort'; .*, or 'urdf', or left out \(off\)"),
        (paper_robot_table() + '[loop]\ncontroller = "pid"\n', r"controller 'pid' is unknown"),
        ("t_final = 1.0005\n" + paper_robot_table() + "[loop]\nrate = 1000.0\n",
         r"t_final = 1.0005 s is 1000.5 control periods at 1000 Hz, not a whole number"),
        (paper_robot_table() + "[adaptation]\ngamma_payload = 1.0\n",
         r"\[adaptation\] needs a \[loop\] table with controller = \"dsc-adaptive\""),
        (paper_robot_table() + '[loop]\ncontroller = "dsc"\n[adaptation]\ngamma_payload = 1.0\n',
         r"adaptation gains apply to dsc-adaptive only, not to 'dsc'"),
        (paper_robot_table() + '[loop]\ncontroller = "dsc-adaptive"\n[adaptation]\ngama = 1\n',
         r"s\.toml: \[adaptation\]: unknown key\(s\) gama; allowed: gamma_payload"),
        (paper_robot_table() + "[check]\nforce = 1\n", r"\[check\]\.force = 1 must be a bool"),
        (paper_robot_table() + "[output]\nhtml = 1\n", r"\[output\]\.html = 1 must be a bool"),
    ],
)
def test_bad_values(tmp_path, text, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(write(tmp_path, text))


def test_wrong_length_robot_parameter(tmp_path):
    with pytest.raises(InvalidParameterError, match=r"s\.toml: Km has shape \(2,\).*joint1"):
        load_scenario(write(tmp_path, paper_robot_table().replace("Km = 15.0", "Km = [1, 2]")))


def test_robot_errors_keep_their_type_and_name_the_file(tmp_path):
    with pytest.raises(ModelLoadError, match=r"s\.toml: .*'ur55'.*Known robot names"):
        load_scenario(write(tmp_path, '[robot]\nsource = "ur55"\n'))


def test_reference_outside_limits_warns(tmp_path):
    text = paper_robot_table() + '[reference]\nkind = "quintic"\nq1 = [4.0, 0.0, 0.0]\nt1 = 1.0\n'
    with pytest.warns(ReferenceLimitWarning, match=r"joint 'joint1' at t = "):
        load_scenario(write(tmp_path, text))


def test_missing_file():
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario("/nonexistent/x.toml")


def test_per_joint_gains_in_a_file_and_their_errors(tmp_path):
    """[gains] takes one number or a list of one per joint; a list of the wrong length names
    the gain and the robot's joints."""
    gains = "[gains]\ntau3 = [1e-3, 2e-3, 3e-3]\nk2 = 20.0\n"
    sf = load_scenario_file(write(tmp_path, paper_robot_table() + gains))
    g = sf.scenario.gains
    np.testing.assert_array_equal(g.tau3, [1e-3, 2e-3, 3e-3])
    assert g.k2 == 20.0 and g.as_dict()["tau3"] == [1e-3, 2e-3, 3e-3]
    bad = paper_robot_table() + "[gains]\ntau3 = [1e-3, 2e-3]\n"
    with pytest.raises(InvalidParameterError, match=r"gains\.tau3 has shape \(2,\).*3 controlled"):
        load_scenario_file(write(tmp_path, bad, name="bad.toml"))
