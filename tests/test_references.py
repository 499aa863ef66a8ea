"""References: derivatives against finite differences, boundary conditions, waypoints, limits."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from fjrobots import InvalidParameterError, ScenarioError
from fjrobots.reference.joint import (
    QuinticReference,
    ReferenceLimitWarning,
    SinusoidReference,
    SplineReference,
    check_reference_limits,
    default_reference,
    home_pose,
)


def fake_rigid(lower, upper):
    lower, upper = np.array(lower, float), np.array(upper, float)
    return SimpleNamespace(
        nv=lower.size, lower_limits=lower, upper_limits=upper,
        joint_names=tuple(f"j{i + 1}" for i in range(lower.size)),
    )  # fmt: skip


# joints: bounded narrow, bounded wide (range 5 rad), range > 2π, "unbounded" (continuous)
RIGID = fake_rigid([-0.5, 0.0, -6.3, -3141.6], [0.5, 5.0, 6.3, 3141.6])


def assert_derivatives(ref, ts, h=1e-5, rtol=1e-6, atol=1e-7):
    """q̇_d and q̈_d equal central differences of q_d and q̇_d."""
    s, sp, sm = ref.sample(ts), ref.sample(ts + h), ref.sample(ts - h)
    np.testing.assert_allclose(s.v, (sp.q - sm.q) / (2 * h), rtol=rtol, atol=atol)
    np.testing.assert_allclose(s.a, (sp.v - sm.v) / (2 * h), rtol=rtol, atol=atol)


def test_default_reference_formula():
    ref = default_reference(RIGID)
    np.testing.assert_allclose(home_pose(RIGID), [0.0, 2.5, 0.0, 0.0])
    # A_i = min(0.2 (upper - lower) / 2, 0.3), 0.3 where unbounded or range > 2π
    np.testing.assert_allclose(ref.amplitude, [0.1, 0.3, 0.3, 0.3])
    t = np.linspace(0, 7, 50)
    n = 4
    expected = home_pose(RIGID) + ref.amplitude * np.sin(np.outer(t, np.ones(n))
                                                         + np.arange(n) * np.pi / n)  # fmt: skip
    np.testing.assert_allclose(ref.sample(t).q, expected, atol=1e-14)
    assert ref.omega.tolist() == [1.0] * n
    assert_derivatives(ref, np.linspace(0.1, 6.0, 13))


def test_default_reference_stays_inside_the_limits_of_real_robots():
    from fjrobots.model.loading import load_rigid_model

    for source, kw in (("panda", {"lock": {"panda_finger_joint1": 0.0}}), ("kinova", {}),
                       ("ur5", {})):  # fmt: skip
        m = load_rigid_model(source, **kw)
        ref = default_reference(m)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert check_reference_limits(ref, m, 2 * np.pi) == []


def test_quintic_boundary_conditions_and_derivatives():
    q0, q1 = np.array([0.2, -1.0, 0.0]), np.array([1.2, 0.5, 0.0])
    ref = QuinticReference(q0=q0, q1=q1, t0=0.5, t1=2.5)
    for t, q in ((0.5, q0), (2.5, q1)):
        s = ref.sample(t)
        np.testing.assert_allclose(s.q, q, atol=1e-15)
        np.testing.assert_allclose(s.v, 0.0, atol=1e-15)
        np.testing.assert_allclose(s.a, 0.0, atol=1e-15)
    # constant outside [t0, t1]
    s = ref.sample(np.array([0.0, 0.3, 3.0, 9.0]))
    np.testing.assert_allclose(s.q, [q0, q0, q1, q1])
    assert np.all(s.v == 0) and np.all(s.a == 0)
    # midpoint by symmetry, peak speed 15/8 (q1 - q0)/T
    np.testing.assert_allclose(ref.sample(1.5).q, (q0 + q1) / 2)
    np.testing.assert_allclose(ref.sample(1.5).v, 15 / 8 * (q1 - q0) / 2.0)
    assert_derivatives(ref, np.linspace(0.6, 2.4, 11))


def test_quintic_rejects_backward_time():
    with pytest.raises(InvalidParameterError, match="t1 = 1 s must be after t0 = 2 s"):
        QuinticReference(q0=[0.0], q1=[1.0], t0=2.0, t1=1.0)


def write_csv(tmp_path, text, name="w.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


WAYPOINTS = "t,a,b\n0,0.0,1.0\n0.5,0.4,0.8\n1.2,0.1,0.9\n2.0,-0.3,1.2\n"


@pytest.mark.parametrize("bc", ["clamped", "natural"])
def test_spline_passes_through_waypoints_and_is_c2(tmp_path, bc):
    ref = SplineReference.from_csv(write_csv(tmp_path, WAYPOINTS), bc_type=bc)
    assert ref.n == 2
    data = np.array([[0, 0.0, 1.0], [0.5, 0.4, 0.8], [1.2, 0.1, 0.9], [2.0, -0.3, 1.2]])
    np.testing.assert_allclose(ref.sample(data[:, 0]).q, data[:, 1:], atol=1e-14)
    eps = 1e-9
    for tk in data[1:-1, 0]:  # interior knots: q, q̇, q̈ continuous
        lo, hi = ref.sample(tk - eps), ref.sample(tk + eps)
        for x, y in zip(lo, hi):
            np.testing.assert_allclose(x, y, atol=1e-6)
    assert_derivatives(ref, np.array([0.2, 0.7, 1.0, 1.6, 1.9]), rtol=1e-5, atol=1e-6)
    end = ref.sample(np.array([2.0, 3.0, 50.0]))
    np.testing.assert_allclose(end.q, [data[-1, 1:]] * 3, atol=1e-14)
    assert np.all(end.v[1:] == 0) and np.all(end.a[1:] == 0)
    s0 = ref.sample(0.0)
    if bc == "clamped":
        np.testing.assert_allclose(s0.v, 0.0, atol=1e-12)
    else:
        np.testing.assert_allclose(s0.a, 0.0, atol=1e-12)


def test_spline_csv_without_header(tmp_path):
    ref = SplineReference.from_csv(write_csv(tmp_path, "0,1\n1,2\n2,0\n"))
    assert ref.n == 1 and ref.sample(1.0).q[0] == pytest.approx(2.0)


def test_spline_csv_non_monotone_time(tmp_path):
    p = write_csv(tmp_path, "t,a\n0,0\n1,1\n0.8,2\n")
    with pytest.raises(ScenarioError, match=r"line 4: time 0.8 s is not after .* 1 s"):
        SplineReference.from_csv(p)


def test_spline_csv_wrong_column_count(tmp_path):
    p = write_csv(tmp_path, "t,a,b\n0,0,1\n1,1\n")
    with pytest.raises(ScenarioError, match=r"line 3: 2 columns, but the file has 3"):
        SplineReference.from_csv(p)


def test_spline_csv_other_errors(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        SplineReference.from_csv(tmp_path / "none.csv")
    with pytest.raises(ScenarioError, match=r"line 3: .* not a row of numbers"):
        SplineReference.from_csv(write_csv(tmp_path, "t,a\n0,0\n1,x\n"))
    with pytest.raises(ScenarioError, match="at least 2 rows"):
        SplineReference.from_csv(write_csv(tmp_path, "t,a\n0,0\n"))


def test_limit_warning_names_joint_and_first_time():
    rigid = fake_rigid([-1.0, -1.0], [1.0, 1.0])
    # joint 1 = 0.5 cos(t) stays inside; joint 2 = 2 cos(t - π/2) = 2 sin(t) does not
    ref = SinusoidReference(offset=[0.0, 0.0], amplitude=[0.5, 2.0], omega=1.0,
                            phase=[0.0, -np.pi / 2])  # fmt: skip
    # joint 2 = 2 sin(t) leaves [-1, 1] first at t = arcsin(1/2) = π/6
    with pytest.warns(ReferenceLimitWarning, match=r"joint 'j2' at t = 0\.52\d* s"):
        found = check_reference_limits(ref, rigid, 5.0)
    assert [name for name, _ in found] == ["j2"]
    assert found[0][1] == pytest.approx(np.pi / 6, abs=1e-3)


def test_limit_check_silent_inside():
    rigid = fake_rigid([-1.0], [1.0])
    ref = SinusoidReference(offset=[0.0], amplitude=[0.9], omega=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_reference_limits(ref, rigid, 10.0) == []


def test_default_reference_of_a_model_without_limits():
    from fjrobots.model.analytic import ThreeLinkArmModel

    ref = default_reference(ThreeLinkArmModel())
    np.testing.assert_allclose(ref.offset, 0.0)
    np.testing.assert_allclose(ref.amplitude, 0.3)
