"""The one description of the law (fjrobots.control.law) and the two fast paths built from it.

Both fast paths (the fused closed loop, the real-time DSC's fast path) must follow the plain
observer/controller code (the readable reference) whatever the gains: change any one gain
and both still agree with the plain law, and do change (the gain is not ignored). An edit of
the law in ``law_forms`` reaches both fast paths at once.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.control import law
from fjrobots.control.realtime import FAST_COLUMNS, fast_columns, fast_path_program
from fjrobots.simulation.fused import FusedClosedLoop

BASE = fj.Gains(l1=25.0, l2=20.0, D1=5.0, D2=1.5, D3=4.0, D4=0.7, k1=130.0, k2=15.0,
                k3=5.0, k4=120.0, tau2=1e-3, tau3=2e-3, tau4=3e-3)  # fmt: skip


def _scenario(gains):
    robot = fj.paper_robot(F=[0.3, 0.2, 0.1])
    return fj.Scenario(robot=robot, gains=gains, reference=fj.SinusoidReference.paper(),
                       initial=fj.InitialState(q=0.5))  # fmt: skip


def _fused_vs_plain(gains, rng):
    """Largest relative gap between the fused and the plain rhs and torque at random
    states, and the fused outputs (to see that a gain change changes them)."""
    plain = fj.simulation.build_closed_loop(_scenario(gains))
    fused = FusedClosedLoop(plain)
    gap, outs = 0.0, []
    for _ in range(5):
        y, t = rng.normal(size=plain.layout.size), rng.uniform(0, 10)
        a, b = plain(t, y), fused(t, y)
        u_p, u_f = plain.control(t, y)[0], fused.torque(t, y)
        gap = max(gap, np.abs(a - b).max() / np.abs(a).max(),
                  np.abs(u_p - u_f).max() / np.abs(u_p).max())  # fmt: skip
        outs.append(np.concatenate((b, u_f)))
    return gap, np.concatenate(outs)


def _realtime(gains, fast, steps=60):
    """Torques and internal states of RealTimeDSC over ``steps`` calls at 1 kHz, with
    measurements near the reference and a clipped torque reported back."""
    sc = _scenario(gains)
    c = fj.RealTimeDSC(sc.nominal, gains, sc.reference, fast=fast)
    assert c.fast == fast
    out = []
    for k in range(steps):
        t = k * 1e-3
        q = np.asarray(sc.reference.sample(t).q) + 0.01 * np.sin(3 * t + np.arange(3))
        qm = q + 0.02 * np.cos(5 * t + np.arange(3))
        if k == 0:
            c.reset(q, qm, t)
        u = c.step(t, q, qm)
        c.applied(np.clip(u, -300.0, 300.0))
        out.append(np.concatenate((u, *c.internal_state())))
    return np.array(out)


GAIN_NAMES = [f for f in BASE.as_dict()]
#: Each gain's changed value: 1.3 times its own, and μ (a share in [0, 1], 1 by default) 0.4.
SCALE = {name: 0.4 if name == "mu" else 1.3 for name in GAIN_NAMES}


@pytest.mark.parametrize("name", GAIN_NAMES)
def test_both_fast_paths_follow_the_plain_law_when_one_gain_changes(name, rng):
    changed = BASE.replace(**{name: SCALE[name] * getattr(BASE, name)})
    gap, out = _fused_vs_plain(changed, np.random.default_rng(1))
    _, out_base = _fused_vs_plain(BASE, np.random.default_rng(1))
    assert gap < 1e-10
    # the gain acts: it moves the outputs 100 times more than fused and plain differ
    assert np.abs(out - out_base).max() > 100 * max(gap, 1e-16) * np.abs(out_base).max()
    fast, plain = _realtime(changed, True), _realtime(changed, False)
    scale = np.abs(plain).max(axis=0) + 1e-300
    rt_gap = (np.abs(fast - plain) / scale).max()
    assert rt_gap < 1e-9
    base = _realtime(BASE, True)
    assert (np.abs(fast - base) / scale).max() > 100 * max(rt_gap, 1e-16)


@pytest.mark.parametrize("name", GAIN_NAMES)
def test_per_joint_gains_follow_the_plain_law_joint_by_joint(name, rng):
    """One gain given per joint (three different values): both fast paths still follow the
    plain law, and each joint's value acts (moving one joint's entry moves the outputs)."""
    value = getattr(BASE, name) * np.array([1.0, SCALE[name], 0.8])
    changed = BASE.replace(**{name: value})
    gap, out = _fused_vs_plain(changed, np.random.default_rng(1))
    assert gap < 1e-10
    moved = BASE.replace(**{name: value * np.array([1.0, 1.0, 1.2])})
    _, out_moved = _fused_vs_plain(moved, np.random.default_rng(1))
    assert np.abs(out - out_moved).max() > 100 * max(gap, 1e-16) * np.abs(out).max()
    fast, plain = _realtime(changed, True), _realtime(changed, False)
    assert (np.abs(fast - plain) / (np.abs(plain).max(axis=0) + 1e-300)).max() < 1e-9


def test_equal_per_joint_gains_are_the_scalar_gains_exactly(rng):
    """Every gain as a list of three equal entries gives bit for bit the scalar gains' fused
    rhs, plain rhs and real-time torques (fast and plain)."""
    lists = fj.Gains(**{k: [v] * 3 for k, v in BASE.as_dict().items()})
    assert lists.is_per_joint and not BASE.is_per_joint
    for a, b in zip(_fused_vs_plain(lists, np.random.default_rng(2)),
                    _fused_vs_plain(BASE, np.random.default_rng(2))):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    for fast in (True, False):
        np.testing.assert_array_equal(_realtime(lists, fast), _realtime(BASE, fast))


def test_per_joint_gains_are_validated():
    with pytest.raises(fj.InvalidParameterError, match=r"k2\[1\].*> 0"):
        BASE.replace(k2=[1.0, -2.0, 3.0])
    with pytest.raises(fj.InvalidParameterError, match="different lengths"):
        BASE.replace(k2=[1.0, 2.0, 3.0], tau3=[1e-3, 1e-3])
    with pytest.raises(fj.InvalidParameterError, match="gains.k2 has shape .4,.*3 controlled"):
        _scenario(BASE.replace(k2=[1.0, 2.0, 3.0, 4.0])).nominal and fj.RealTimeDSC(
            fj.paper_robot(), BASE.replace(k2=[1.0, 2.0, 3.0, 4.0]),
            fj.SinusoidReference.paper())
    g = BASE.replace(k2=[1.0, 2.0, 3.0])
    assert g.as_dict()["k2"] == [1.0, 2.0, 3.0] and g.as_dict()["k1"] == BASE.k1
    assert g == BASE.replace(k2=np.array([1.0, 2.0, 3.0])) and g != BASE


def test_an_edit_of_the_law_reaches_both_fast_paths(monkeypatch, rng):
    """Add 0.5 x̃3 to the torque u in ``law_forms`` only: the fused loop's torque and the
    real-time fast path's command both move by exactly that (the plain code does not)."""
    sc = _scenario(BASE)
    plain = fj.simulation.build_closed_loop(sc)
    before = FusedClosedLoop(plain)
    q, qm = np.full(3, 0.4), np.full(3, 0.45)
    rt_before = fj.RealTimeDSC(sc.nominal, BASE, sc.reference)
    rt_before.reset(q, qm, z=np.concatenate((q, np.zeros(3), qm - 0.01, np.zeros(3))))
    original = law.law_forms

    def edited(layout, gains, robot, compensation=None):
        f = original(layout, gains, robot, compensation)
        f.expr["u"] = f.num["u"] = f.expr["u"] + 0.5 * f.value["x3t"]  # u has no divisor
        f.value["u"] = f.expr["u"] if "u" not in layout.cols else f.value["u"]
        return f

    monkeypatch.setattr(law, "law_forms", edited)
    after = FusedClosedLoop(plain)
    rt_after = fj.RealTimeDSC(sc.nominal, BASE, sc.reference)
    z0 = np.concatenate((q, np.zeros(3), qm - 0.01, np.zeros(3)))
    rt_after.reset(q, qm, z=z0)
    y = rng.normal(size=plain.layout.size)
    x3t = y[2 * 3 : 3 * 3] - y[6 * 3 : 7 * 3]  # qm - z3
    u0 = before.torque(0.3, y)
    np.testing.assert_allclose(after.torque(0.3, y) - u0, 0.5 * x3t, rtol=0,
                               atol=1e-13 * np.abs(u0).max())  # fmt: skip
    np.testing.assert_allclose(rt_after.step(0.0, q, qm) - rt_before.step(0.0, q, qm),
                               np.full(3, 0.5 * 0.01), rtol=1e-9, atol=1e-9)  # fmt: skip


def test_the_first_stage_is_the_laws_x2f_rate_in_the_plain_order(rng):
    """The real-time path's first stage fills S1, x̄2 and x2f' from the law's own forms (no
    stage is written by hand), in the plain code's order of operations (S1 = q - q_d, then
    x̄2, then the difference divided by tau2): the plain arithmetic bit for bit, so a filter
    started on the plain x̄2 has a rate of exactly 0."""
    from fjrobots.control import kernels

    n, robot = 3, fj.paper_robot()
    prog = fast_path_program(BASE, robot)
    st = prog.stages[0]
    assert st.names == ("s1", "x2_bar", "x2f_dot") and st.terms == ("w_c",)
    X = rng.normal(size=(1, len(FAST_COLUMNS), n))
    i = {k: FAST_COLUMNS.index(k) for k in ("q", "q_d", "v_d", "x2f", "x2f_dot")}
    x2_bar = -BASE.k1 * (X[0, i["q"]] - X[0, i["q_d"]]) + X[0, i["v_d"]]  # the plain code's

    def run():
        kernels.rt_stage(X, kernels.block_diagonal(st.rows, n), st.first,
                         np.ascontiguousarray(st.div), kernels.block_diagonal(st.inputs, n),
                         np.zeros((2, n)))  # fmt: skip
        return X[0, i["x2f_dot"]].copy()

    np.testing.assert_array_equal(run(), (x2_bar - X[0, i["x2f"]]) / BASE.tau2)
    X[0, i["x2f"]] = x2_bar
    np.testing.assert_array_equal(run(), 0.0)


def test_zero_xi_the_compensated_forms_are_the_dscs_exactly():
    """The compensation adds columns (ξ, w_x) and nothing else: on the DSC's columns every
    signal's form is the DSC's, bit for bit. On the ξ columns the terms are the docs' algebra
    (docs/antiwindup.md: -k S̄ - c ξ = -k S + (k - c) ξ)."""
    robot = fj.paper_robot(F=[0.3, 0.2, 0.1])
    n, c = 3, law.compensation_gains(BASE, 3, 0.25)
    plain = law.law_forms(law.ColumnLayout(n, FAST_COLUMNS), BASE, robot)
    cols = fast_columns(True)
    comp = law.law_forms(law.ColumnLayout(n, cols), BASE, robot, c)
    keep = np.concatenate([np.arange(n) + cols.index(k) * n for k in FAST_COLUMNS])
    for name in law.SIGNALS:
        if name in ("km_xi3", *law.COMPENSATION_RATES):
            continue
        np.testing.assert_array_equal(comp.expr[name][:, keep], plain.expr[name], err_msg=name)
    blk = lambda form, col, cols=cols: np.diag(
        form[:, cols.index(col) * n : (cols.index(col) + 1) * n])  # fmt: skip
    np.testing.assert_allclose(blk(comp.expr["xi4_dot"], "u_applied"), 1 / robot.J)
    np.testing.assert_allclose(blk(comp.expr["xi4_dot"], "u"), -1 / robot.J)
    np.testing.assert_allclose(blk(comp.expr["xi2_dot"], "w_x"), 1.0)
    np.testing.assert_allclose(blk(comp.expr["km_xi3"], "xi3"), robot.Km)
    flat = (*law.INPUTS, *law.COMPENSATION)  # nothing cut: each signal down to the inputs
    ex = law.law_forms(law.ColumnLayout(n, flat), BASE, robot, c).expr
    for name, col, want in (("x2_bar", "xi1", BASE.k1 - c[0]), ("a_c", "xi2", BASE.k2 - c[1]),
                            ("x4_bar", "xi3", BASE.k3 - c[2]),
                            ("u", "xi4", robot.J * (BASE.k4 - c[3]))):  # fmt: skip
        np.testing.assert_allclose(blk(ex[name], col, flat), want, rtol=1e-15, err_msg=name)
    with pytest.raises(ValueError, match="go together"):
        law.law_forms(law.ColumnLayout(n, cols), BASE, robot)


def test_layout_checks():
    with pytest.raises(ValueError, match="input columns"):
        law.law_forms(law.ColumnLayout(2, ("q", "qm")), BASE, fj.paper_robot())
    with pytest.raises(ValueError, match="all of the compensation's columns"):
        law.law_forms(law.ColumnLayout(3, (*FAST_COLUMNS, "xi1")), BASE, fj.paper_robot())
    with pytest.raises(ValueError, match="repeat"):
        law.ColumnLayout(2, ("q", "q"))
    lay = law.ColumnLayout(2, ("a", "b", "c"))
    with pytest.raises(ValueError, match=r"\['c'\]"):
        lay.reads_only(lay.var("a") + lay.var("c"), "b")
    np.testing.assert_array_equal(lay.reads_only(lay.var("a"), "b"), np.eye(2, 2))


def test_import_fjrobots_does_not_import_numba():
    """The compiled kernels (control/kernels.py, simulation/radau_kernels.py) load on first
    use only: numba takes ~0.2 s to import."""
    import subprocess
    import sys

    code = ("import sys, fjrobots, fjrobots.control.realtime, fjrobots.simulation.fused; "
            "sys.exit('numba' in sys.modules)")  # fmt: skip
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
