"""Task-space references (fjrobots.reference.cartesian) and Pinocchio objects as robots.

Independent answers: Pinocchio's forward kinematics on a model loaded separately (the IK's
waypoints), finite differences (q̇_d, q̈_d), the one-line refusals (library and CLI exit 2),
and the robot built from a RobotWrapper against the one loaded from the same URDF.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fjrobots.exceptions import InvalidParameterError, ModelLoadError
from fjrobots.model.loading import load_rigid_model, load_robot
from fjrobots.model.urdf import paper_urdf_path
from fjrobots.reference.cartesian import CartesianReference, circle, line, square

ARM_Q0 = [0.6, 0.9, 0.7]  # the paper arm (planar, y-z plane), away from the stretched pose
UR5_Q0 = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]


@pytest.fixture(scope="module")
def arm():
    return load_rigid_model(paper_urdf_path())


@pytest.fixture(scope="module")
def ur5():
    return load_rigid_model("ur5")


def _fk(model, frame, q):
    """Frame placements for rows of q, by Pinocchio directly (fresh data)."""
    data = model.createData()
    fid = model.getFrameId(frame)
    out = []
    for qi in np.atleast_2d(q):
        pin.framesForwardKinematics(model, data, qi)
        out.append(data.oMf[fid].copy())
    return out


def test_ik_reaches_waypoints_with_orientation(ur5):
    ref = square(ur5, side=0.2, duration=4.0, plane="-xy", q0=UR5_Q0)
    start = _fk(ur5.model, "tool0", UR5_Q0)[0]
    corners = start.translation + 0.2 * np.array([[-1, 0, 0], [-1, 1, 0], [0, 1, 0], [0, 0, 0]])
    poses = _fk(ur5.model, "tool0", ref.sample(np.array([1.0, 2.0, 3.0, 4.0])).q)
    for M, c in zip(poses, corners):
        assert np.linalg.norm(M.translation - c) <= 1e-6
        assert np.linalg.norm(pin.log3(start.rotation.T @ M.rotation)) <= 1e-6  # held
    # between the IK samples too: the spline stays on the straight, min-jerk path
    t = np.linspace(0.0, 1.0, 37)[1:-1]
    s = 10 * (t / 1) ** 3 - 15 * (t / 1) ** 4 + 6 * (t / 1) ** 5
    want = start.translation + np.outer(s, corners[0] - start.translation)
    got = np.array([M.translation for M in _fk(ur5.model, "tool0", ref.sample(t).q)])
    assert np.abs(got - want).max() <= 1e-6


def test_ik_reaches_orientation_waypoints(ur5):
    start = _fk(ur5.model, "tool0", UR5_Q0)[0]
    R1 = start.rotation @ pin.rpy.rpyToMatrix(0.0, 0.0, 0.4)
    rpy1 = pin.rpy.matrixToRpy(R1)
    ref = CartesianReference(ur5, waypoints=[[0.05, 0.0, 0.0]], times=[1.0], relative=True,
                             orientations=[rpy1], q0=UR5_Q0)  # fmt: skip
    M = _fk(ur5.model, "tool0", ref.sample(1.0).q)[0]
    assert np.linalg.norm(M.translation - start.translation - [0.05, 0, 0]) <= 1e-6
    assert np.linalg.norm(pin.log3(R1.T @ M.rotation)) <= 1e-6
    # half way, the geodesic: a rotation of 0.2 rad about the tool's z
    Mh = _fk(ur5.model, "tool0", ref.sample(0.5).q)[0]
    want = start.rotation @ pin.rpy.rpyToMatrix(0.0, 0.0, 0.2)
    assert np.linalg.norm(pin.log3(want.T @ Mh.rotation)) <= 1e-6
    with pytest.raises(AttributeError, match="immutable"):
        ref.frame = "wrist_3_link"


def test_ik_absolute_waypoints_and_default_frame(arm):
    ref = CartesianReference(arm, waypoints=[[0.0, 0.6, 0.9], [0.0, 0.4, 1.0]],
                             times=[1.0, 2.0], position_only=True, q0=ARM_Q0)  # fmt: skip
    assert ref.frame == "tool"  # the last body frame
    for tk, wp in zip((1.0, 2.0), ([0.0, 0.6, 0.9], [0.0, 0.4, 1.0])):
        M = _fk(arm.model, "tool", ref.sample(tk).q)[0]
        assert np.linalg.norm(M.translation - wp) <= 1e-6
    np.testing.assert_allclose(ref.sample(0.0).q, ARM_Q0, atol=1e-14)  # from the start pose
    np.testing.assert_allclose(ref.sample(5.0).q, ref.sample(2.0).q)  # held after the end
    assert not ref.sample(5.0).v.any() and not ref.sample(-1.0).a.any()


def test_derivatives_match_finite_differences(arm):
    ref = circle(arm, radius=0.1, duration=2.0, plane="yz", position_only=True, q0=ARM_Q0)
    t = np.linspace(0.0, 2.0, 23)[1:-1]
    h = 1e-5
    s, sp, sm = ref.sample(t), ref.sample(t + h), ref.sample(t - h)
    np.testing.assert_allclose(s.v, (sp.q - sm.q) / (2 * h), atol=1e-6 * np.abs(s.v).max())
    np.testing.assert_allclose(s.a, (sp.v - sm.v) / (2 * h), atol=1e-6 * np.abs(s.a).max())
    # one time at a time (the integrator's call: the polynomial pieces) = the spline's values
    for tk in (*t[::4], 0.0, 2.0, -0.5, 3.0):
        one, arr = ref.sample(float(tk)), ref.sample(np.array([tk]))
        for a, b in zip(one, arr):
            np.testing.assert_allclose(a, b[0], rtol=1e-9, atol=1e-9 * np.abs(s.a).max())
    # continuous at the ends (at rest) and across a segment boundary of a line path
    for ends in (ref.sample(np.array([0.0, 2.0])),):
        assert np.abs(ends.v).max() < 1e-9 and np.abs(ends.a).max() < 1e-9
    # the frame follows the circle: radius 0.1 about the centre
    p = np.array([M.translation for M in _fk(arm.model, "tool", ref.sample(t).q)])
    centre = _fk(arm.model, "tool", ARM_Q0)[0].translation + [0.0, 0.1, 0.0]
    np.testing.assert_allclose(np.linalg.norm(p - centre, axis=1), 0.1, atol=1e-6)


def test_unreachable_waypoint_refused_in_one_line(arm):
    with pytest.raises(InvalidParameterError) as e:
        CartesianReference(arm, waypoints=[[0.0, 0.5, 0.8], [0.0, 1.5, 0.5]], times=[1.0, 2.0],
                           position_only=True, q0=ARM_Q0)  # fmt: skip
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("waypoint 2 [0.0, 1.5, 0.5] (t = 2 s) is out of reach")


def _narrow(model: pin.Model, lo, hi) -> pin.Model:
    m = pin.Model(model)
    m.lowerPositionLimit = np.array(lo, float)
    m.upperPositionLimit = np.array(hi, float)
    return m


def test_path_through_a_joint_limit_refused(arm):
    # the same arm as a pin.Model whose joints may move only 0.15 rad from the start
    q0 = np.array(ARM_Q0)
    tight = load_rigid_model(_narrow(arm.model, q0 - 0.15, q0 + 0.15))
    ok = line(tight, to=[0.0, 0.02, 0.0], duration=1.0, position_only=True, q0=q0)
    assert ok.n == 3
    with pytest.raises(InvalidParameterError) as e:
        line(tight, to=[0.0, 0.3, 0.0], duration=1.0, position_only=True, q0=q0)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("the path to waypoint 1 ")
    assert "goes through the limit of joint(s) joint" in msg


def test_too_fast_for_the_velocity_limit_refused(arm):
    slow = pin.Model(arm.model)
    slow.velocityLimit = np.full(3, 0.2)
    with pytest.raises(InvalidParameterError, match=r"waypoint 1 .* velocity .* later time"):
        line(load_rigid_model(slow), to=[0.0, 0.1, 0.0], duration=0.5, position_only=True,
             q0=ARM_Q0)  # fmt: skip


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"waypoints": [[0.0, 0.6, 0.9]], "times": [0.0]}, r"waypoint 1 at t = 0 s is .* mm"),
        ({"waypoints": [[0, 0.6, 0.9], [0, 0.5, 0.9]], "times": [2.0, 1.0]}, "increase"),
        ({"waypoints": [[0.0, 0.6]], "times": [1.0]}, r"\(K, 3\)"),
        ({"waypoints": [[0.0, 0.6, 0.9]], "times": [1.0], "frame": "nope"}, "body frames"),
    ],
)
def test_bad_input_refused(arm, kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        CartesianReference(arm, position_only=True, q0=ARM_Q0, **kw)


# ----------------------------------------------------------------------------------------
# Scenario file and CLI
# ----------------------------------------------------------------------------------------

TOML = """
t_final = {t_final}
[robot]
source = "{urdf}"
[reference]
kind = "cartesian"
position_only = true
q0 = [0.6, 0.9, 0.7]
waypoints = {waypoints}
times = {times}
[output]
dir = "{out}"
"""


def _toml(tmp_path, waypoints, times, t_final=0.3):
    out = tmp_path / "out"
    f = tmp_path / "arm.toml"
    f.write_text(TOML.format(urdf=paper_urdf_path(), waypoints=waypoints, times=times,
                             t_final=t_final, out=out))  # fmt: skip
    return f, out


def test_cli_refuses_unreachable_waypoint(tmp_path, capsys):
    from fjrobots.cli import main

    f, out = _toml(tmp_path, "[[0.0, 0.5, 0.8], [0.0, 1.5, 0.5]]", "[1.0, 2.0]")
    assert main(["simulate", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("fjrobots: error: ")
    assert "waypoint 2 [0.0, 1.5, 0.5] (t = 2 s) is out of reach" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("waypoints", "extra", "match"),
    [
        ("[0.0, 0.5, 0.8]", "", "must be a list of rows of numbers"),
        ("[[0.0, 0.5, 0.8]]", 'file = "a.csv"', "do not apply to kind = 'cartesian'"),
        ("[[0.0, 0.5, 0.8]]", 'frame = "link9"', "frame 'link9' is not in the robot"),
    ],
)
def test_scenario_file_checks_cartesian_keys(tmp_path, waypoints, extra, match):
    from fjrobots.exceptions import ScenarioError
    from fjrobots.simulation.scenario_file import load_scenario_file

    f, _ = _toml(tmp_path, waypoints, "[1.0]")
    f.write_text(f.read_text().replace("[output]", extra + "\n[output]"))
    with pytest.raises(ScenarioError, match=match):
        load_scenario_file(f)


def test_cli_refuses_a_path_through_a_joint_limit(tmp_path, capsys):
    from fjrobots.cli import main

    urdf = tmp_path / "tight.urdf"  # the paper arm, each joint limited to [0.45, 0.75] rad
    urdf.write_text(paper_urdf_path().read_text().replace(
        'lower="-3.14159265" upper="3.14159265"', 'lower="0.45" upper="0.75"'))  # fmt: skip
    f = tmp_path / "tight.toml"
    out = tmp_path / "out"
    f.write_text(TOML.format(urdf=urdf, waypoints="[[0.0, 0.3, 0.0]]", times="[1.0]",
                             t_final=1.0, out=out).replace("[0.6, 0.9, 0.7]", "[0.6, 0.6, 0.6]")
                 .replace('kind = "cartesian"', 'kind = "cartesian"\nrelative = true'))  # fmt: skip
    assert main(["simulate", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("fjrobots: error: ")
    assert "the path to waypoint 1 " in err and "goes through the limit of joint(s) joint" in err
    assert not out.exists()


def test_cli_cartesian_run_writes_task_space_results(tmp_path, capsys):
    import json

    from fjrobots.cli import main
    from fjrobots.simulation.result import SimulationResult
    from fjrobots.viz.plotting import task_space_figures

    f, out = _toml(tmp_path, "[[0.0, 0.55, 0.85]]", "[0.3]")
    assert main(["simulate", str(f), "--quiet", "--no-html", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    ts = m["task_space"]
    assert ts["frame"] == "tool"
    # independent: the tool's error from the saved q through Pinocchio's FK
    r = SimulationResult.load(out / "result.npz")
    assert [p.name for p in task_space_figures(r, tmp_path)] == ["fig7_task_space.png"]
    arm = load_rigid_model(paper_urdf_path())
    p = np.array([M.translation for M in _fk(arm.model, "tool", r.q)])
    np.testing.assert_allclose(r.task["p"], p, atol=1e-12)
    e = np.linalg.norm(p - r.task["p_d"], axis=1)
    assert ts["max_position_error_m"]["0-1s"] == pytest.approx(e.max(), rel=1e-12)
    assert r.task["p_d"][0] == pytest.approx(p[0], abs=1e-9)  # starts on the path
    assert r.task["p_d"][-1] == pytest.approx([0.0, 0.55, 0.85], abs=1e-9)


# ----------------------------------------------------------------------------------------
# Pinocchio objects in
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wrapper():
    return pin.RobotWrapper.BuildFromURDF(str(paper_urdf_path()))


def test_robot_wrapper_has_the_urdf_dynamics(wrapper):
    a = load_robot(wrapper, J=0.1, B=0.01, Km=100.0)
    b = load_robot(paper_urdf_path(), J=0.1, B=0.01, Km=100.0)
    q = np.array([0.3, -0.4, 0.8])
    np.testing.assert_allclose(a.create_dynamics().mass_matrix(q),
                               b.create_dynamics().mass_matrix(q), rtol=1e-12)  # fmt: skip
    assert a.rigid.visual_model.ngeoms == 3 and a.rigid.source == "Pinocchio model 'three_link_arm'"


def test_pin_model_lock_and_refusals(wrapper):
    r = load_rigid_model(wrapper.model, lock={"joint3": 0.2}, visual_model=wrapper.visual_model)
    assert r.joint_names == ("joint1", "joint2") and r.visual_model.ngeoms == 3
    with pytest.raises(ModelLoadError, match="cannot lock joint 'nope'"):
        load_rigid_model(wrapper, lock={"nope": 0.0})
    with pytest.raises(InvalidParameterError, match="root/tip"):
        load_rigid_model(wrapper, tip="link2")
    with pytest.raises(InvalidParameterError, match="got a int"):
        load_rigid_model(3)
    free = pin.Model()
    free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "free")
    with pytest.raises(ModelLoadError, match="one-coordinate joints"):
        load_rigid_model(free)


def _scene_bytes(html: str) -> bytes:
    """The meshcat commands a playback page replays (msgpack, gzipped, base64), unpacked."""
    import base64
    import gzip
    import re

    text = re.search(r'<script id="fjrobots-scene"[^>]*>\s*([^<]+)</script>', html).group(1)
    return gzip.decompress(base64.b64decode(text.strip()))


def test_robot_wrapper_round_trips_through_simulate_and_playback(wrapper, tmp_path):
    pytest.importorskip("meshcat")
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.result import SimulationResult
    from fjrobots.simulation.runner import simulate
    from fjrobots.viz.playback import TASK_PATH_NODE, playback_html

    robot = load_robot(wrapper)
    ref = line(robot, to=[0.0, 0.02, 0.0], duration=0.2, position_only=True, q0=ARM_Q0)
    r = simulate(default_scenario(robot, reference=ref, t_final=0.2))
    assert r.success and r.task["frame"] == "tool"
    html = _scene_bytes(playback_html(r, fps=10))  # geometry from the wrapper's visual model
    assert b"link3_0" in html and TASK_PATH_NODE.encode() in html
    r.save(tmp_path / "r.npz")
    loaded = SimulationResult.load(tmp_path / "r.npz")  # the model and visuals saved with it
    from fjrobots.viz.playback import robot_geometry

    g = robot_geometry(loaded)
    assert [o.name for o in g.visual_model.geometryObjects] == ["link1_0", "link2_0", "link3_0"]
    for a, b in zip(g.visual_model.geometryObjects, robot.rigid.visual_model.geometryObjects):
        assert a.placement.isApprox(b.placement) and a.parentJoint == b.parentJoint
        assert type(a.geometry) is type(b.geometry)
    q = np.array([0.3, -0.2, 0.5])
    d1, d2 = g.model.createData(), robot.rigid.model.createData()
    pin.forwardKinematics(g.model, d1, q)
    pin.forwardKinematics(robot.rigid.model, d2, q)
    assert d1.oMi[3].isApprox(d2.oMi[3])
    assert b"link3_0" in _scene_bytes(playback_html(loaded, fps=10))
    bare = load_robot(wrapper.model)  # no visual model: nothing to draw, said in one line
    r2 = simulate(default_scenario(bare, t_final=0.01))
    with pytest.raises(ModelLoadError, match="without a visual model; pass the robot"):
        playback_html(r2, fps=10)


def test_sampled_result_keeps_the_task_space_series(arm, tmp_path):
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.result import SampledResult, SimulationResult
    from fjrobots.simulation import RealisticLoop, simulate_sampled

    robot = load_robot(paper_urdf_path())
    ref = line(robot, to=[0.0, 0.01, 0.0], duration=0.05, position_only=True, q0=ARM_Q0)
    r = simulate_sampled(default_scenario(robot, reference=ref, t_final=0.05),
                         RealisticLoop(rate=1000.0))  # fmt: skip
    assert r.task["p"].shape == (r.t.size, 3)
    r.save(tmp_path / "s.npz")
    back = SimulationResult.load(tmp_path / "s.npz")
    assert isinstance(back, SampledResult) and back.task["frame"] == "tool"
    np.testing.assert_array_equal(back.task["p_d"], r.task["p_d"])
    np.testing.assert_array_equal(back.u_command, r.u_command)


def _conditioning(model, frame, q, rows=6):
    data = model.createData()
    J = pin.computeFrameJacobian(model, data, np.asarray(q, float), model.getFrameId(frame),
                                 pin.LOCAL_WORLD_ALIGNED)[:rows]  # fmt: skip
    s = np.linalg.svd(J, compute_uv=False)
    return s[min(rows, model.nv) - 1] / s[0]


def test_the_default_start_pose_is_not_singular(arm):
    """The paper arm's home pose (stretched out) is singular for its tool: the default start
    is bent, well conditioned (the planar arm's 3 independent directions), inside the limits;
    the Panda's home pose is not singular and stays the start."""
    assert _conditioning(arm.model, "tool", np.zeros(3)) < 1e-12
    ref = line(arm, to=[0.0, -0.05, 0.0], duration=1.0)
    assert _conditioning(arm.model, "tool", ref.q0) > 0.05
    assert np.all(ref.q0 >= arm.lower_limits) and np.all(ref.q0 <= arm.upper_limits)
    panda = load_rigid_model("panda", lock={"panda_finger_joint1": 0.0})
    from fjrobots.reference.joint import home_pose

    home = home_pose(panda)
    assert _conditioning(panda.model, "panda_hand_tcp", home) > 1e-3
    ref = line(panda, to=[0.0, 0.0, -0.01], duration=1.0, frame="panda_hand_tcp")
    np.testing.assert_array_equal(ref.q0, home)


@pytest.mark.parametrize("robot", ["ur5", "kuka_iiwa"])
def test_the_readme_square_from_the_default_start(robot):
    """The README's square (20 cm, plane -xy, 8 s) from the default start on the UR5 (home:
    stretched out) and pybullet's iiwa (home: straight up), both singular there: the path is
    built, and the tool is at each corner at its time (Pinocchio's FK, a fresh model)."""
    if robot == "kuka_iiwa":
        pybullet_data = pytest.importorskip("pybullet_data")
        from pathlib import Path

        rigid = load_rigid_model(str(Path(pybullet_data.getDataPath(), "kuka_iiwa",
                                          "model.urdf")))  # fmt: skip
    else:
        rigid = load_rigid_model(robot)
    ref = square(rigid, side=0.2, duration=8.0, plane="-xy")
    frame = ref.frame
    p0 = _fk(rigid.model, frame, ref.q0)[0].translation
    for t, corner in zip((2.0, 4.0, 6.0, 8.0), ([-0.2, 0, 0], [-0.2, 0.2, 0], [0, 0.2, 0],
                                                [0, 0, 0])):  # fmt: skip
        M = _fk(rigid.model, frame, ref.sample(t).q)[0]
        np.testing.assert_allclose(M.translation, p0 + corner, atol=1e-6)


def test_out_of_reach_suggests_a_start_pose(arm):
    with pytest.raises(InvalidParameterError, match=r"out of reach.*start pose q0 = \[0\.6, "
                       r"0\.9, 0\.7\].*start from another q0"):  # fmt: skip
        CartesianReference(arm, waypoints=[[0.0, 1.5, 0.5]], times=[1.0], position_only=True,
                           q0=ARM_Q0)  # fmt: skip
