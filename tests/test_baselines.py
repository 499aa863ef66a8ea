"""Baseline controllers and ``fjrobots compare-controllers``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import urdf_snippets as U

import fjrobots
from fjrobots import RealisticLoop
from fjrobots.cli import main
from fjrobots.control import MotorPD, RigidComputedTorque
from fjrobots.simulation.controllers import CONTROLLERS, build_controller


@pytest.fixture(scope="module")
def robot():
    return fjrobots.paper_robot(F=0.1)


def constant_reference(q):
    return fjrobots.SinusoidReference(offset=q, amplitude=0.0, omega=0.0)


def test_motor_pd_holds_the_static_equilibrium(robot):
    """At q = q_d, qm = q_d + Km^-1 G(q_d), at rest, the law gives u = G(q_d) and the plant's
    accelerations are zero: the gravity compensation and qm_d are right."""
    qd = np.array([0.4, -0.7, 1.1])
    c = MotorPD(robot, constant_reference(qd))
    dyn = robot.create_dynamics()
    qm = qd + dyn.gravity(qd) / robot.Km
    c.reset(qd, qm, 0.0)
    u = c.step(0.001, qd, qm)
    np.testing.assert_allclose(u, dyn.gravity(qd), rtol=1e-12)
    acc = robot.plant_derivative(dyn, qd, np.zeros(3), qm, np.zeros(3), u)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_rigid_ct_is_rigid_inverse_dynamics_on_the_motor_position(robot):
    """u = (M(qm) + J) a + C(qm, vm) vm + G(qm) + (B + F) vm, checked with the mass matrix and
    the nonlinear effects (another Pinocchio algorithm than the RNEA the law uses)."""
    ref = fjrobots.SinusoidReference.paper()
    c = RigidComputedTorque(robot, ref, omega=4.0, zeta=0.8)
    dyn = robot.create_dynamics()
    h, w = 1e-3, np.array([0.3, -0.5, 0.2])  # the motor moves at constant speed w
    qm0 = np.array([0.5, 0.1, 0.9])
    c.reset(qm0, qm0, 0.0)
    for k in range(1, 200):
        u = c.step(k * h, qm0, qm0 + w * k * h)
    t, qm = 199 * h, qm0 + w * 199 * h
    vm = c.estimates()[1]
    np.testing.assert_allclose(vm, w, rtol=1e-12)  # filtered difference of a ramp -> w
    s = ref.sample(t)
    a = s.a + 2 * 0.8 * 4.0 * (s.v - vm) + 16.0 * (s.q - qm)
    expect = (dyn.mass_matrix(qm) + np.diag(robot.J)) @ a + dyn.nonlinear_effects(qm, vm) + (
        robot.B + robot.F) * vm  # fmt: skip
    np.testing.assert_allclose(u, expect, rtol=1e-10)


def test_velocity_filter_is_a_first_order_low_pass(robot):
    """After a step in speed the estimate approaches it as 1 - exp(-t / tau_v)."""
    c = MotorPD(robot, constant_reference(np.zeros(3)), tau_v=5e-3)
    c.reset(np.zeros(3), np.zeros(3))
    w = 2.0
    for k in range(1, 11):
        c.step(k * 1e-3, np.zeros(3), np.full(3, w * k * 1e-3))
    np.testing.assert_allclose(c.estimates()[1], w * (1 - np.exp(-10e-3 / 5e-3)), rtol=1e-12)


def test_only_the_full_state_baseline_sees_true_velocities():
    sc = fjrobots.paper_scenario(t_final=1.0)
    flags = {n: build_controller(n, sc, RealisticLoop()).uses_true_velocity for n in CONTROLLERS}
    assert flags == {"dsc": False, "dsc-aw": False, "dsc-adaptive": False,
                     "dsc-full-state": True, "motor-pd": False, "rigid-ct": False}  # fmt: skip


def test_every_controller_runs_in_the_sampled_loop():
    sc = fjrobots.paper_scenario(t_final=0.05)
    for name in CONTROLLERS:
        r = fjrobots.simulate_sampled(sc, RealisticLoop(torque_limit=50.0), controller=name)
        assert r.controller == name and r.success
        assert np.all(np.abs(r.u) <= 50.0) and np.all(np.isfinite(r.z))


def test_cli_compare_controllers_writes_table_and_figure(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare-controllers", "--t-final", "0.1", "--settle", "0.05", "--controllers",
               "dsc,motor-pd", "--torque-limit", "30", "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    assert "dsc" in text and "motor-pd" in text and "saturated [s]" in text
    assert (out / "compare.png").stat().st_size > 10_000
    data = json.loads((out / "compare.json").read_text())
    assert set(data["metrics"]) == {"dsc", "motor-pd"}
    assert data["metrics"]["dsc"]["peak_abs_torque"] <= 30.0
    assert data["metrics"]["dsc"]["time_saturated_max"] > 0


def test_cli_compare_controllers_default_leaves_out_only_the_slow_adaptive_one(tmp_path):
    """By default every registered controller but dsc-adaptive (several times slower); it is
    in with an adaptation flag or ``all``."""
    from fjrobots.cli.compare import _controller_names

    assert _controller_names(None, adaptive=False) == tuple(
        c for c in CONTROLLERS if c != "dsc-adaptive")  # fmt: skip
    assert _controller_names(None, adaptive=True)[-1] == "dsc-adaptive"
    assert _controller_names("all", adaptive=False) == tuple(CONTROLLERS)
    assert _controller_names("dsc, motor-pd", adaptive=True) == ("dsc", "motor-pd")
    out = tmp_path / "cmp"
    assert main(["compare-controllers", "--t-final", "0.01", "--settle", "0.005",
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    data = json.loads((out / "compare.json").read_text())
    assert set(data["metrics"]) == set(CONTROLLERS) - {"dsc-adaptive"}


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--controllers", "dsc,pid"], "controller 'pid' is unknown"),
        (["nosuch"], "'nosuch' is neither a URDF file nor an example-robot-data robot"),
        (["--t-final", "0.0105", "--rate", "1000"], "not a whole number"),
        (["--noise-q", "-1"], "--noise-q is -1.0; it must be a number >= 0"),
        (["--torque-limit", "0"], "--torque-limit is 0.0; it must be a number or one per joint"),
        (["--torque-limit", "lots"], "--torque-limit"),
    ],
)
def test_cli_compare_bad_input_is_one_line(argv, match, tmp_path, capsys):
    rc = main(["compare-controllers", "--t-final", "0.01", "--out", str(tmp_path), "--quiet",
               *argv])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("fjrobots: error:") and match in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_motor_pd_default_gains_give_the_motor_mode_its_damping_ratio():
    """Default Kp = 8 Km and Kd such that the motor with its link held, J s^2 + Kd s + Kp + Km,
    has the damping ratio MOTOR_PD_DAMPING_RATIO (read off its roots), on a robot with unequal
    joints; on the paper's arm they are the tuned Kp = 120, Kd = 5."""
    from fjrobots.control.baselines import MOTOR_PD_DAMPING_RATIO, motor_pd_gains

    robot = fjrobots.paper_robot().replace(J=[0.5, 0.02, 0.003], Km=[15.0, 300.0, 4.0])
    c = MotorPD(robot, constant_reference(np.zeros(3)))
    np.testing.assert_allclose(c.Kp, 8.0 * np.array([15.0, 300.0, 4.0]), rtol=1e-12)
    for J, Kp, Kd, Km in zip(robot.J, c.Kp, c.Kd, robot.Km):
        root = np.roots([J, Kd, Kp + Km])[0]
        np.testing.assert_allclose(-root.real / abs(root), MOTOR_PD_DAMPING_RATIO, rtol=1e-9)
    Kp, Kd = motor_pd_gains(fjrobots.paper_robot())
    np.testing.assert_allclose(Kp, 120.0, rtol=1e-12)
    np.testing.assert_allclose(Kd, 5.0, rtol=1e-12)


def test_comparison_table_shows_no_steady_error_for_a_diverged_run():
    from fjrobots.studies.compare_controllers import format_comparison_table

    base = {
        "settle": 2.0,
        "rms_tracking_error": 1e-3,
        "max_abs_tracking_error": 2e-3,
        "max_abs_tracking_error_all": 0.1,
        "peak_abs_torque": 10.0,
        "rms_torque": 1.0,
        "time_saturated_max": 0.0,
        "t_end": 10.0,
    }
    table = format_comparison_table({
        "a": {**base, "success": True},
        "b": {**base, "rms_tracking_error": 7e-9, "success": False, "t_end": 0.03},
    }, markdown=True)  # fmt: skip
    row_a, row_b = table.splitlines()[2:]
    assert "1.000e-03" in row_a
    assert "7.000e-09" not in row_b and "| - | - |" in row_b and "diverged at 0.03 s" in row_b


def test_cli_compare_controllers_runs_a_robot_with_a_locked_chain(tmp_path, capsys):
    """A robot name with --lock: the Panda's 7 arm joints (the mimic finger follows the locked
    one), default scenario; a branching tree is one clear error."""
    out = tmp_path / "cmp"
    rc = main(["compare-controllers", "panda", "--lock", "panda_finger_joint1=0",
               "--t-final", "0.02", "--settle", "0.01", "--controllers", "dsc,motor-pd",
               "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0
    data = json.loads((out / "compare.json").read_text())
    assert all(len(m["rms_tracking_error_joint"]) == 7 and m["success"]
               for m in data["metrics"].values())
    capsys.readouterr()
    tree = U.write(tmp_path, U.branching(), "branch.urdf")
    rc = main(["compare-controllers", str(tree), "--t-final", "0.02", "--out", str(out),
               "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "branches at link 'torso'" in err and "Traceback" not in err
    assert "--lock NAME=VALUE" in err and len(err.strip().splitlines()) == 1


def test_every_registered_controller_follows_the_protocol():
    """The sampled loop treats every controller alike: each has every method of
    RealTimeController (reset, step, applied, estimates, internal_state, parameter_estimates)."""
    import inspect

    from fjrobots.control.realtime import RealTimeController

    sc = fjrobots.paper_scenario(t_final=0.01)
    methods = [m for m, _ in inspect.getmembers(RealTimeController, inspect.isfunction)
               if not m.startswith("_")]  # fmt: skip
    assert "parameter_estimates" in methods and "applied" in methods
    for name in CONTROLLERS:
        ctrl = build_controller(name, sc, RealisticLoop())
        missing = [m for m in methods if not callable(getattr(ctrl, m, None))]
        assert not missing, f"{name} lacks {missing}"
        ctrl.reset(np.full(3, 0.5), np.full(3, 0.5), 0.0)
        assert isinstance(ctrl.parameter_estimates(), dict)


@pytest.mark.parametrize(("rate", "substeps"), [(1000, 1), (4000, 3)])
def test_full_state_baseline_compiled_and_plain_agree(rate, substeps):
    """dsc-full-state runs the DSC's compiled path with an exact observer (z set to the true
    [q, v, qm, vm] at each sample and held): against its plain code, sample by sample, also
    when a period has several substeps (the law again at the held true velocities)."""
    from fjrobots.control import FullStateDSC

    sc, loop = fjrobots.paper_scenario(t_final=0.1), RealisticLoop(rate=rate)
    fast, plain = (fjrobots.simulate_sampled(sc, loop, controller=FullStateDSC(
        sc.nominal, sc.gains, sc.reference, rate=rate, substeps=substeps, fast=f))
        for f in (True, False))  # fmt: skip
    assert np.abs(plain.u).max() > 1e5  # the paper's start
    np.testing.assert_allclose(fast.u, plain.u, rtol=0, atol=1e-11 * np.abs(plain.u).max())
    np.testing.assert_allclose(fast.xf, plain.xf, rtol=0, atol=1e-11 * np.abs(plain.xf).max())
    np.testing.assert_array_equal(fast.v_hat, fast.v)  # the exact observer: the truth
