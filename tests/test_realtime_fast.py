"""The real-time DSC's fast path (preallocated affine maps) against the plain observer and
controller code: the same torques, estimates and internal states over hundreds of steps.

Both implementations round differently, and the DSC law amplifies rounding (1/tau^2 terms),
so "the same" is judged against the plain code's own sensitivity: moving one measurement by
one ulp moves its torques by ~1e-13 of their peak over the run; the fast path must stay
within 1e-12 of the peak, and within 20 times that one-ulp sensitivity.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.control.design import design_gains
from fjrobots.simulation import RealisticLoop, simulate_sampled


@pytest.fixture(scope="module")
def chain7(tmp_path_factory):
    path = fj.model.write_serial_chain_urdf(tmp_path_factory.mktemp("chain") / "chain7.urdf", 7)
    return fj.load_robot(path)


def _measurements(sc, noise=1e-6):
    """Measured positions of a sampled run (plain controller), 0.3 s at 1 kHz."""
    ctrl = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, fast=False)
    res = simulate_sampled(sc, RealisticLoop(noise_q=noise, noise_qm=noise), controller=ctrl)
    return res.t, res.q_meas, res.qm_meas, sc.initial.resolve(sc.robot.n)["z"]


def _drive(sc, meas, *, fast, times=None, nudge=False, torque_limit=None, cls=fj.RealTimeDSC,
           **kw):  # fmt: skip
    """Drive the controller as the sampled loop does: step, then report the applied torque
    (the command clipped to ``torque_limit``, if given)."""
    t, q, qm, z0 = meas
    c = cls(sc.nominal, sc.gains, sc.reference, fast=fast, **kw)
    assert c.fast == fast
    c.reset(q[0], qm[0], 0.0, z=z0)
    out = {k: [] for k in ("u", "cmd", "v_hat", "vm_hat", "z", "xf")}
    if hasattr(c, "aux_state"):
        out["xi"] = []
    for k in range(len(t)) if times is None else times:
        qk = np.nextafter(q[k], np.inf) if nudge and k == 1 else q[k]
        cmd = c.step(t[k], qk, qm[k])
        u = cmd if torque_limit is None else np.clip(cmd, -torque_limit, torque_limit)
        c.applied(u)
        out["u"].append(u)
        out["cmd"].append(cmd)
        vh, vmh = c.estimates()
        out["v_hat"].append(vh)
        out["vm_hat"].append(vmh)
        z, xf = c.internal_state()
        out["z"].append(z)
        out["xf"].append(xf)
        if "xi" in out:
            out["xi"].append(c.aux_state())
    return {k: np.array(v) for k, v in out.items()}


def _gap(a, b):
    """Largest difference of each output, relative to that output's peak over the run (the
    applied torque relative to the command's: a clipped torque carries the command's
    rounding)."""
    scale = {k: np.abs(b[k]).max() for k in a}
    scale["u"] = scale["cmd"]
    return {k: np.abs(a[k] - b[k]).max() / scale[k] for k in a}


def _check(sc, meas, *, tol=1e-12, ulp_factor=20.0, **kw):
    fast = _drive(sc, meas, fast=True, **kw)
    plain = _drive(sc, meas, fast=False, **kw)
    nudged = _drive(sc, meas, fast=False, nudge=True, **kw)
    gap, ulp = _gap(fast, plain), _gap(nudged, plain)
    assert len(fast["u"]) > 100
    for k in gap:
        assert gap[k] < tol, (k, gap[k])
        if ulp_factor is not None:
            assert gap[k] <= ulp_factor * max(ulp[k], 1e-15), (k, gap[k], ulp[k])
    return fast, plain


@pytest.mark.parametrize("which", ["paper", "chain7"])
def test_fast_step_matches_plain_step(which, chain7):
    robot = fj.paper_robot() if which == "paper" else chain7
    sc = fj.default_scenario(robot, t_final=0.3)
    fast, plain = _check(sc, _measurements(sc))
    assert np.array_equal(fast["u"], fast["cmd"])  # no limit: command = applied torque


@pytest.mark.parametrize("discretisation", ["semi-implicit", "euler"])
def test_fast_step_matches_plain_step_with_link_friction(discretisation, tmp_path):
    """Link friction on every joint, F/m up to 1.1e3 1/s on the third joint (the
    semi-implicit z2 step through (M + hF)^-1 M is active: compiled Cholesky against
    numpy's solve)."""
    path = fj.model.write_serial_chain_urdf(tmp_path / "c4.urdf", 4, tip_mass=0.2)
    robot = fj.load_robot(path, F=[0.5, 0.3, 0.2, 0.1])
    sc = fj.default_scenario(robot, t_final=0.3, warn_limits=False)
    sc = sc.replace(gains=design_gains(robot, reference=sc.reference, rate=1000.0).gains)
    c = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, discretisation=discretisation)
    assert c.fast and (c._fp.F_implicit is not None) == (discretisation == "semi-implicit")
    _check(sc, _measurements(sc), discretisation=discretisation, tol=3e-12)  # two solvers


def test_fast_step_block_wise_maps(tmp_path):
    """16 joints (the maps as block-diagonal kernels, (7, 20, 16) coefficients for E: the 7
    state blocks' rates over the 20 blocks of X): same answers."""
    robot = fj.load_robot(fj.model.write_serial_chain_urdf(tmp_path / "c.urdf", 16))
    sc = fj.default_scenario(robot, t_final=0.3)
    assert fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference)._fp.C["E"].shape == (7, 20, 16)
    _check(sc, _measurements(sc))


def test_fast_step_with_torque_limit():
    """The law saturates at 200 N m for a third of the run: clipped torques, and the observer
    fed the clipped torque, agree too. (Saturated, the observer no longer cancels the
    command's rounding, so z drifts apart faster than under a one-ulp nudge: 1e-12, not
    20 ulp-sensitivities.)"""
    sc = fj.default_scenario(fj.paper_robot(), t_final=0.3)
    fast, _ = _check(sc, _measurements(sc), torque_limit=200.0, tol=5e-12, ulp_factor=None)
    assert np.abs(fast["u"]).max() == 200.0
    assert (np.abs(fast["cmd"]) > 200.0).mean() > 0.2


@pytest.mark.parametrize(("which", "limit"), [("paper", 200.0), ("chain7", 2.0)])
def test_fast_anti_windup_step_matches_its_plain_step_when_saturated(which, limit, chain7):
    """dsc-aw under a torque limit that binds (ξ != 0 then drives every stage): the compiled
    path (the ξ terms from law_forms, w_x = M^-1 Km ξ3 by crba and a compiled Cholesky solve)
    against the plain code (the ξ terms of DynamicSurfaceController, numpy's solve)."""
    import functools

    from fjrobots.control.antiwindup import AntiWindupDSC

    robot = fj.paper_robot() if which == "paper" else chain7
    sc = fj.default_scenario(robot, t_final=0.3)
    cls = functools.partial(AntiWindupDSC, torque_limit=limit)
    meas = _measurements(sc)
    fast, _ = _check(sc, meas, torque_limit=limit, cls=cls, tol=5e-12, ulp_factor=None)
    assert np.abs(fast["u"]).max() == limit
    assert (np.abs(fast["cmd"]) > limit).mean() > 0.2
    c = cls(sc.nominal, sc.gains, sc.reference)
    c.reset(meas[1][0], meas[2][0], 0.0, z=meas[3])
    for k in range(1, 50):
        c.applied(np.clip(c.step(meas[0][k], meas[1][k], meas[2][k]), -limit, limit))
    assert np.abs(c.aux_state()).max() > 1e-3  # ξ really moved


def test_fast_step_generic_reference_gaps_and_substeps():
    """A non-sinusoid reference (generic sampling path), calls that skip samples (several
    Euler substeps per call) and substeps=2."""
    base = fj.default_scenario(fj.paper_robot(), t_final=0.3)
    q0 = np.asarray(base.reference.sample(0.0).q)
    sc = base.replace(reference=fj.QuinticReference(q0=q0, q1=q0 + 0.3, t1=0.3))
    meas = _measurements(sc)
    times = [0, 1, 2, 4, 5, 8, *range(9, len(meas[0]))]
    _check(sc, meas, times=times, tol=3e-12)
    _check(sc, meas, substeps=2, tol=3e-12)


def test_fast_step_on_the_analytic_backend():
    sc = fj.default_scenario(fj.paper_robot(backend="analytic"), t_final=0.3)
    _check(sc, _measurements(sc))


def test_fast_is_euler_and_semi_implicit_only_and_restarts_cleanly(chain7):
    sc = fj.default_scenario(chain7, t_final=0.3)
    assert not fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, discretisation="rk4").fast
    assert fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference, discretisation="euler").fast
    c = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference)
    q0 = np.asarray(sc.reference.sample(0.0).q)
    c.reset(q0, q0)
    u0 = c.step(0.0, q0, q0)
    for k in range(1, 20):
        c.step(k * 1e-3, q0 + 1e-3, q0)
    c.reset(q0, q0)  # a reset forgets everything
    np.testing.assert_array_equal(c.step(0.0, q0, q0), u0)
    twin = fj.RealTimeDSC(sc.nominal, sc.gains, sc.reference)
    twin.reset(q0, q0)
    twin.step(0.0, q0, q0)
    u = c.step(0.001, q0, q0)
    twin.step(0.001, q0, q0)
    u[:] = 1e9  # the returned torque is the caller's copy
    np.testing.assert_array_equal(c.step(0.002, q0, q0), twin.step(0.002, q0, q0))
    assert np.abs(c.step(0.003, q0, q0)).max() < 1e9
    assert dataclasses.is_dataclass(c.estimate)
