"""MuJoCo on the paper's flexible-joint plant: the same system as fjrobots', and its speed.

    pip install -e ".[bench]"          # mujoco: a benchmark-only dependency
    python benchmarks/mujoco_plant.py [--t-final 10]

The MJCF model (:func:`mjcf`) is the three-link arm of ``urdf/three_link_arm.urdf`` (same
masses, centres of mass, inertias, joint axes, gravity) plus, per joint, a rotor:

* each link is a body with a hinge ``j<i>`` (the link position q_i);
* each rotor is a body of its own on the world with a hinge ``m<i>`` (the motor position
  qm_i) about the same axis, inertia J about it (mass at the axis: no gravity torque) and
  joint damping B. Rotors hang on the world, not on the links, because the paper's plant
  (Spong's model, eqs 3-6) has no inertial coupling between rotor and links;
* the joint spring is a **fixed tendon** L_i = qm_i - q_i with ``stiffness`` Km and rest
  length 0: MuJoCo adds the passive force -Km L_i along it, i.e. +Km (qm - q) on the link and
  -Km (qm - q) on the rotor, exactly eqs (3)-(4). A tendon is MuJoCo's native linear coupling
  of joints, so no Python callback runs inside a step (``mjcb_passive`` would call Python at
  every step and cost more than the step itself);
* the motor torque u_i drives the rotor hinge (``motor`` actuator, gear 1, unlimited).

Checks and timing, in one process:

1. **Agreement**: the same open-loop torque u(t) from the same state (at rest, springs
   pre-loaded), 1 s, MuJoCo RK4 at h = 1e-4 s against fjrobots' plant
   (``FlexibleJointRobot.plant_derivative``) integrated by ``solve_ivp`` (DOP853, rtol 1e-11).
2. **Speed**: a motor PD, u = Kp (qm_d - qm) - Kd vm + G(q_d) with qm_d = q_d + G(q_d)/Km
   (the gains of ``fjrobots.control.baselines.MotorPD``), as MuJoCo's own ``general`` actuator
   (u = Kp ctrl - Kp qm - Kd vm; ctrl = qm_d + G(q_d)/Kp set from Python at 1 kHz);
   h = 1e-4 s, MuJoCo's default Euler integrator. Steps per second and the run's wall time,
   against fjrobots on the same arm: the whole paper run (the ideal closed loop with observer
   and DSC, ``fjrobots.simulate``) and the sampled loop under its own motor-pd baseline
   (``simulate_sampled(..., controller="motor-pd")``, RK45 restarted every 1 ms). The PD
   tracks the paper's reference poorly on this very soft arm (Km = 15 N m/rad, below the
   gravity gradient; benchmarks/README.md has fjrobots' motor-pd at 3.5 rad max error): it is
   here to drive the plant, not to win. The two PD runs are not the same loop (MuJoCo's PD
   sees the true vm and starts at rest on q_d(0); fjrobots' filters the encoder and starts
   from the paper's initial state), so only their costs are compared.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import fjrobots as fj

# Table 1 of the paper, as in urdf/three_link_arm.urdf: (mass, com_y, ixx, length)
LINKS = ((1.0, 0.25, 43.33e-3, 0.5), (0.7, 0.2, 25.08e-3, 0.4), (1.4, 0.15, 32.67e-3, 0.3))


def mjcf(*, J: float, B: float, Km: float, h: float = 1e-4, integrator: str = "Euler",
         kp: float | None = None, kd: float = 0.0) -> str:  # fmt: skip
    """MJCF text of the arm with rotors and tendon springs (module docstring). With ``kp``,
    the rotor actuators are PD servos u = kp ctrl - kp qm - kd vm; else plain motors u = ctrl."""
    body, close = [], []
    y = 0.0
    for i, (m, cy, ixx, length) in enumerate(LINKS, start=1):
        body.append(
            f'<body name="l{i}" pos="0 {y} 0"><joint name="j{i}" type="hinge" axis="1 0 0"/>'
            f'<inertial pos="0 {cy} 0" mass="{m}" diaginertia="{ixx} 1e-4 {ixx}"/>'
        )
        close.append("</body>")
        y = length
    rotors = "".join(
        f'<body name="r{i}" pos="0 0 {-0.5 * i}"><joint name="m{i}" type="hinge" axis="1 0 0" '
        f'damping="{B}"/><inertial pos="0 0 0" mass="1" diaginertia="{J} {J} {J}"/></body>'
        for i in (1, 2, 3)
    )
    springs = "".join(
        f'<fixed name="k{i}" stiffness="{Km}" springlength="0">'
        f'<joint joint="m{i}" coef="1"/><joint joint="j{i}" coef="-1"/></fixed>'
        for i in (1, 2, 3)
    )
    if kp is None:
        acts = "".join(f'<motor joint="m{i}" gear="1" ctrllimited="false"/>' for i in (1, 2, 3))
    else:
        acts = "".join(
            f'<general joint="m{i}" ctrllimited="false" gainprm="{kp}" '
            f'biastype="affine" biasprm="0 {-kp} {-kd}"/>'
            for i in (1, 2, 3)
        )
    return (
        '<mujoco model="three_link_arm_flexible">'
        f'<option timestep="{h}" gravity="0 0 -9.81" integrator="{integrator}">'
        '<flag contact="disable"/></option>'
        f'<worldbody>{"".join(body)}{"".join(close)}{rotors}</worldbody>'
        f"<tendon>{springs}</tendon><actuator>{acts}</actuator></mujoco>"
    )


def _index(model, mujoco):
    """qpos/qvel addresses of the link hinges and the rotor hinges."""
    def adr(kind, name):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        return model.jnt_qposadr[jid] if kind == "q" else model.jnt_dofadr[jid]

    jq = np.array([adr("q", f"j{i}") for i in (1, 2, 3)])
    mq = np.array([adr("q", f"m{i}") for i in (1, 2, 3)])
    jv = np.array([adr("v", f"j{i}") for i in (1, 2, 3)])
    mv = np.array([adr("v", f"m{i}") for i in (1, 2, 3)])
    return jq, mq, jv, mv


def rest_state(robot, q0):
    """At rest at q0 with the springs pre-loaded: qm0 = q0 + G(q0)/Km, holding torque G(q0)."""
    g = robot.create_dynamics().gravity(q0)
    return q0 + g / robot.Km, g


def agreement(mujoco, t_final: float = 1.0, h: float = 1e-4) -> dict:
    from scipy.integrate import solve_ivp

    robot = fj.paper_robot()
    q0 = np.array([0.8, -0.4, 0.6])
    qm0, g0 = rest_state(robot, q0)

    def torque(t):  # the same open-loop input for both
        return g0 + np.array([2.0, -1.5, 1.0]) * np.sin(2 * np.pi * np.array([1.0, 1.5, 2.0]) * t)

    dyn = robot.create_dynamics()
    n = robot.n

    def f(t, x):
        return robot.plant_derivative(dyn, x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:], torque(t))

    t_out = np.arange(0.0, t_final + 1e-12, 1e-3)
    x0 = np.concatenate((q0, np.zeros(n), qm0, np.zeros(n)))
    ref = solve_ivp(f, (0.0, t_final), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=t_out)  # fmt: skip

    model = mujoco.MjModel.from_xml_string(
        mjcf(J=float(robot.J[0]), B=float(robot.B[0]), Km=float(robot.Km[0]), h=h,
             integrator="RK4")  # fmt: skip
    )
    data = mujoco.MjData(model)
    jq, mq, jv, mv = _index(model, mujoco)
    data.qpos[jq], data.qpos[mq] = q0, qm0
    mujoco.mj_forward(model, data)
    every = round(1e-3 / h)
    q_mj = [data.qpos[jq].copy()]
    qm_mj = [data.qpos[mq].copy()]
    for k in range(1, t_out.size):
        for j in range(every):
            # zero-order hold per MuJoCo step at its start time (RK4 holds ctrl over a step)
            data.ctrl[:] = torque(data.time + 0.5 * h)
            mujoco.mj_step(model, data)
        q_mj.append(data.qpos[jq].copy())
        qm_mj.append(data.qpos[mq].copy())
    q_mj, qm_mj = np.array(q_mj), np.array(qm_mj)
    q_ref, qm_ref = ref.y[:n].T, ref.y[2 * n:3 * n].T
    # the same integrator on fjrobots' plant, same step and same held input: isolates the model
    x = x0.copy()
    q_rk4 = [x[:n].copy()]
    t = 0.0
    for k in range(1, t_out.size):
        for j in range(every):
            u = torque(t + 0.5 * h)
            k1 = f_u(robot, dyn, x, u)
            k2 = f_u(robot, dyn, x + 0.5 * h * k1, u)
            k3 = f_u(robot, dyn, x + 0.5 * h * k2, u)
            k4 = f_u(robot, dyn, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        q_rk4.append(x[:n].copy())
    q_rk4 = np.array(q_rk4)
    return {
        "max |q_mujoco - q_fjrobots| [rad]": float(np.abs(q_mj - q_ref).max()),
        "max |qm_mujoco - qm_fjrobots| [rad]": float(np.abs(qm_mj - qm_ref).max()),
        "max |q_mujoco - q_fjrobots RK4, same h| [rad]": float(np.abs(q_mj - q_rk4).max()),
        "motion: max |q - q0| [rad]": float(np.abs(q_ref - q0).max()),
    }


def f_u(robot, dyn, x, u):
    n = robot.n
    return robot.plant_derivative(dyn, x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:], u)


def pd_runs(mujoco, t_final: float, h: float = 1e-4, rate: float = 1000.0):
    """The paper arm's plant in MuJoCo under the 1 kHz motor PD: ``(run, bare, steps)``, where
    ``run()`` -> (wall [s], max tracking error over the second half [rad]) is the PD loop and
    ``bare()`` -> wall [s] is MuJoCo stepping alone with ctrl fixed (the floor of the loop)."""
    robot = fj.paper_robot()
    ref = fj.SinusoidReference.paper()
    dyn = robot.create_dynamics()
    kp, kd = 120.0, 5.0  # fjrobots.control.baselines.MotorPD's defaults
    model = mujoco.MjModel.from_xml_string(
        mjcf(J=float(robot.J[0]), B=float(robot.B[0]), Km=float(robot.Km[0]), h=h, kp=kp, kd=kd)
    )
    data = mujoco.MjData(model)
    jq, mq, jv, mv = _index(model, mujoco)
    q0 = np.asarray(ref.sample(0.0).q)
    qm0, _ = rest_state(robot, q0)
    every = round(1.0 / rate / h)
    periods = round(t_final * rate)

    def run():
        mujoco.mj_resetData(model, data)
        data.qpos[jq], data.qpos[mq] = q0, qm0
        err = 0.0
        t0 = time.perf_counter()
        for k in range(periods):
            qd = ref.sample(k / rate).q
            g = dyn.gravity(qd)
            data.ctrl[:] = qd + g / robot.Km + g / kp  # qm_d, plus the feed-forward G(q_d)/kp
            mujoco.mj_step(model, data, nstep=every)
            if k * 2 >= periods:
                err = max(err, float(np.abs(data.qpos[jq] - ref.sample(data.time).q).max()))
        return time.perf_counter() - t0, err

    def bare():
        mujoco.mj_resetData(model, data)
        data.qpos[jq], data.qpos[mq] = q0, qm0
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=periods * every)
        return time.perf_counter() - t0

    return run, bare, periods * every


def speed(mujoco, t_final: float, h: float = 1e-4, rate: float = 1000.0) -> dict:
    run, bare, steps = pd_runs(mujoco, t_final, h, rate)
    walls, errs = zip(*(run() for _ in range(3)))
    wall = min(walls)
    bare_wall = min(bare() for _ in range(3))
    t_fj = []
    for _ in range(2):
        r = fj.simulate(fj.paper_scenario(t_final=t_final))
        t_fj.append(r.stats["wall_time"])
    from fjrobots.simulation import simulate_sampled

    t0 = time.perf_counter()
    sampled = simulate_sampled(fj.paper_scenario(t_final=t_final), controller="motor-pd")
    t_pd = time.perf_counter() - t0
    late = sampled.t >= t_final / 2
    return {
        "steps": steps,
        "mujoco PD loop wall [s]": wall,
        "mujoco PD loop steps/s": steps / wall,
        "mujoco bare stepping steps/s": steps / bare_wall,
        "mujoco PD tracking error, 2nd half [rad]": max(errs),
        "fjrobots paper run wall [s]": min(t_fj),
        "fjrobots motor-pd sampled loop wall [s]": t_pd,
        "fjrobots motor-pd tracking error, 2nd half [rad]":
            float(np.abs(sampled.q[late] - sampled.q_d[late]).max()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=10.0)
    args = ap.parse_args(argv)
    try:
        import mujoco
    except ImportError:
        print("mujoco is not installed: pip install -e '.[bench]'", file=sys.stderr)
        return 2
    print(f"mujoco {mujoco.__version__}")
    print("agreement, open-loop torque from rest, 1 s (MuJoCo RK4 h = 1e-4 s vs fjrobots):")
    for k, v in agreement(mujoco).items():
        print(f"  {k}: {v:.3g}")
    s = speed(mujoco, args.t_final)
    print(f"speed, {args.t_final:g} s, motor PD at 1 kHz, MuJoCo h = 1e-4 s (Euler):")
    for k, v in s.items():
        print(f"  {k}: {v:.4g}")
    print(f"  fjrobots paper run / MuJoCo PD run: "
          f"{s['fjrobots paper run wall [s]'] / s['mujoco PD loop wall [s]']:.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
