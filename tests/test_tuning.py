"""Proof gains (Appendix I) and the practical defaults."""

from __future__ import annotations

import json

import _robots
import numpy as np
import pytest

import fjrobots as fj
from fjrobots.cli import main
from fjrobots.control.bounds import ModelBounds, estimate_bounds
from fjrobots.control.tuning import (
    check_proof_conditions,
    default_flexible_joint_parameters,
    effective_inertias,
    home_pose,
    modal_frequencies,
    optimal_young_weight,
    proof_gains,
)
from fjrobots.simulation.metrics import rms_over


def _bounds(M_m=0.5, C_M=0.8, H_M=100.0, f_m=0.0, omega1=2.0) -> ModelBounds:
    return ModelBounds(M_m=M_m, M_M=3.0, C_M=C_M, H_M=H_M, f_m=f_m, omega1=omega1,
                       omega1_source="given", lower=np.zeros(3), upper=np.ones(3),
                       n_samples=1, seed=0, estimates={})  # fmt: skip


def test_proof_gains_follow_appendix_one_by_hand():
    b = _bounds()
    g = proof_gains(b, k_star=(1, 2, 3, 4), d=(5, 6, 7, 8), gamma=(10, 20, 30), omega2=0.5)
    l1 = (6 + 0.0 + 0.8 * (2.0 + 0.5) + 1.25) / (0.5 - 0.25)
    l2 = 4 / 3 * 8 + 5 / 3
    assert g.l1 == pytest.approx(l1) and g.l2 == pytest.approx(l2)
    assert (g.D1, g.D2, g.D3, g.D4) == (5, 1, 7, 1)
    assert g.k1 == pytest.approx(4) and g.k2 == pytest.approx(2 + 200 + l1 + 0.25)
    assert g.k3 == pytest.approx(3 + 25 + 3) and g.k4 == pytest.approx(4 + 0.25 + l2)
    assert 1 / g.tau2 == pytest.approx(11.25) and 1 / g.tau3 == pytest.approx(20 + 25 + 1)
    assert 1 / g.tau4 == pytest.approx(31.25)


def test_check_recovers_the_margins_of_a_proof_set():
    """Two directions of the same inequalities: check(proof_gains(margins)) = margins."""
    b = _bounds(M_m=0.03, f_m=0.2)
    eps = optimal_young_weight(b)
    g = proof_gains(b, k_star=(1, 2, 3, 4), d=(5, 6, 7, 8), gamma=(9, 10, 11), omega2=0.7,
                    young_weight=eps)  # fmt: skip
    chk = check_proof_conditions(b, g, omega2=0.7, young_weight=eps)
    got = {c.name: c.value for c in chk.conditions}
    want = {"k1*": 1, "k2*": 2, "k3*": 3, "k4*": 4, "d1": 5, "d2": 6, "d3": 7, "d4": 8,
            "γ2": 9, "γ3": 10, "γ4": 11, "D2": 1, "D4": 1}  # fmt: skip
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-9), k
    assert chk.satisfied and chk.any_young_weight_works
    # Lower k2 by 3: k2* becomes -1, the only violation.
    chk2 = check_proof_conditions(b, g.replace(k2=g.k2 - 3), omega2=0.7, young_weight=eps)
    assert [c.name for c in chk2.violated] == ["k2*"]


def test_small_inertia_is_refused_with_the_weight_that_works():
    b = _bounds(M_m=0.2)
    with pytest.raises(fj.InvalidParameterError, match=r"M_m > 1/4.*young_weight > 1\.25"):
        proof_gains(b)
    g = proof_gains(b, young_weight=optimal_young_weight(b))
    assert g.l1 > 0 and np.isfinite(g.l1)
    with pytest.raises(fj.InvalidParameterError, match="k_star"):
        proof_gains(_bounds(), k_star=(1, 2))
    with pytest.raises(fj.InvalidParameterError, match="gamma"):
        proof_gains(_bounds(), gamma=-1.0)


def test_the_optimal_weight_minimises_the_k2_price():
    b = _bounds(M_m=0.04)
    eps0 = optimal_young_weight(b)
    k2 = [proof_gains(b, young_weight=eps0 * f).k2 for f in (0.7, 1.0, 1.4)]
    assert k2[1] < k2[0] and k2[1] < k2[2]


@pytest.fixture(scope="module")
def paper_bounds():
    return estimate_bounds(fj.paper_robot(), n_samples=300, seed=0)


def test_paper_gains_against_the_proof(paper_bounds):
    """The paper's own gains break the proof's k2, k3 and l1 (d2) inequalities on its arm."""
    b = paper_bounds
    assert b.M_m < 0.25  # the paper's split cannot hold on its own arm
    chk = check_proof_conditions(b, fj.Gains.paper(), young_weight=optimal_young_weight(b))
    assert {c.name for c in chk.violated} == {"k2*", "k3*", "d2"}
    assert not chk.any_young_weight_works
    ok = {c.name: c.value for c in chk.conditions}
    assert ok["k1*"] == pytest.approx(127) and ok["d4"] == pytest.approx(13.75)


def test_default_parameters_definition():
    rigid = _robots.ur5()
    p = default_flexible_joint_parameters(rigid)
    M = rigid.create_dynamics().mass_matrix(home_pose(rigid))
    m = 1 / np.diag(np.linalg.inv(M))
    assert np.allclose(effective_inertias(rigid), m)
    assert np.allclose(np.sqrt(p["Km"] / m), 20.0)
    assert np.allclose(p["J"], 0.1 * m)
    assert np.allclose(p["B"], 0.02 * np.sqrt(p["Km"] * p["J"]))
    robot = fj.FlexibleJointRobot(rigid, **p)
    w = modal_frequencies(robot)
    assert np.all(np.diff(w) >= 0) and w.max() < 1.6 * 20.0


def test_default_gains_track_a_12_link_chain():
    """Shorter (3 s, RMS over [2, 3]): a 12-link run costs about 2 s per simulated second."""
    rigid = _robots.chain(12)
    r, rms = _tracks(rigid, t_final=3.0, t_from=2.0)
    assert np.all(rms < 1e-3), rms
    assert np.all(np.abs(r.u[r.t > 0.5]).max(axis=0) < np.asarray(rigid.effort_limits))


def _tracks(rigid, t_final=4.0, t_from=None):
    sc = _robots.default_scenario(rigid, t_final)
    r = fj.simulate(sc)
    assert r.status == "success", r.message  # the run's own verdict agrees
    rms = rms_over(r.t, r.q - r.q_d, t_final / 2 if t_from is None else t_from, t_final)
    return r, rms


@pytest.mark.parametrize("make", [_robots.ur5, _robots.panda_arm], ids=["ur5", "panda"])
def test_default_gains_track_a_new_robot(make):
    rigid = make()
    r, rms = _tracks(rigid)
    assert np.all(rms < 1e-3), rms
    # The torque after the start-up transient stays within the URDF's effort limits.
    late = r.t > 0.5
    assert np.all(np.abs(r.u[late]).max(axis=0) < np.asarray(rigid.effort_limits))


def test_paper_gains_spike_where_the_default_does_not():
    """Why the default is not the paper's set: on UR5 started at rest on a moving reference,
    the paper's gains ask for a start-up torque tens of times the effort limits."""
    rigid = _robots.ur5()
    sc = _robots.default_scenario(rigid, 0.3, gains=fj.Gains.paper())
    r = fj.simulate(sc)
    ratio = (np.abs(r.u).max(axis=0) / rigid.effort_limits).max()
    sc2 = _robots.default_scenario(rigid, 0.3)
    r2 = fj.simulate(sc2)
    ratio2 = (np.abs(r2.u).max(axis=0) / rigid.effort_limits).max()
    assert ratio > 30 and ratio2 < 2
    # the run itself says so, one warning per joint above its limit, kept in the result
    over = [w for w in r.warnings if "effort limit" in w]
    assert len(over) == int(np.sum(np.abs(r.u).max(axis=0) > rigid.effort_limits)) > 0
    assert all("a real drive would clip it" in w for w in over)


def test_cli_gains_paper(tmp_path, capsys):
    out = tmp_path / "gains.json"
    assert main(["gains", "paper", "--samples", "300", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "M_m" in text and "refused" in text and "300 random samples" in text
    rep = json.loads(out.read_text())
    # M_m, M_M against Appendix II's M over a dense (q2, q3) grid (the box is ±π).
    dyn = fj.model.ThreeLinkArmModel().create_dynamics()
    g = np.linspace(-np.pi, np.pi, 91)
    lam = np.array([np.linalg.eigvalsh(dyn.mass_matrix(np.array([0, a, c]))) for a in g for c in g])
    est = rep["bounds"]["estimates"]  # the search's values; the bounds add a 1 % margin
    assert est["M_m"]["value"] == pytest.approx(lam[:, 0].min(), rel=2e-3)
    assert est["M_M"]["value"] == pytest.approx(lam[:, -1].max(), rel=2e-3)
    assert rep["bounds"]["M_m"] <= lam[:, 0].min() * (1 + 1e-9)
    assert rep["proof_gains_paper_split"] is None
    # Its practical gain set, simulated on the paper's arm and reference, tracks.
    gains = fj.Gains(**rep["default_gains"])
    robot = fj.paper_robot()
    ref = fj.SinusoidReference.paper()
    q0 = ref.sample(0.0).q
    qm0 = q0 + robot.create_dynamics().gravity(q0) / robot.Km
    sc = fj.Scenario(robot=robot, gains=gains, reference=ref, t_final=2.5,
                     initial=fj.InitialState(q=q0, qm=qm0, observer="measured"))  # fmt: skip
    r = fj.simulate(sc)
    rms = rms_over(r.t, r.q - r.q_d, 1.5, 2.5)
    assert np.all(rms < 2e-3), rms


def test_cli_gains_user_errors(tmp_path, capsys):
    assert main(["gains", str(tmp_path / "missing.urdf")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fjrobots: error:") and "not found" in err and len(err.splitlines()) == 1
    assert main(["gains", "no_such_robot_xyz"]) == 2
    err = capsys.readouterr().err
    assert "no_such_robot_xyz" in err and len(err.splitlines()) == 1
    assert main(["gains", "paper", "--samples", "0"]) == 2
    assert "--samples" in capsys.readouterr().err
