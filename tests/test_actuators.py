"""Default flexible-joint parameters from the model and its friction; joint kinds and units."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import urdf_snippets as U

import fjrobots as fj
from fjrobots.model.actuators import default_flexible_joint_parameters, joint_kinds, joint_units


def one_link(tmp_path, damping: float, jtype: str = "revolute"):
    """One link on a vertical axis, its centre of mass on the axis: M = izz = 0.01 kg m^2
    (or the mass, 1 kg, for a prismatic joint), whatever q."""
    axis = "0 0 1"
    text = U.robot('<link name="base"/>', U.link("l1", U.inertial(mass=1.0, z=0.1, i=0.01)),
                   U.joint("j1", "base", "l1", jtype=jtype, z=0.0, axis=axis,
                           extra=f'<dynamics damping="{damping}"/>'))  # fmt: skip
    return U.write(tmp_path, text, f"{jtype}{damping}.urdf")


@pytest.mark.parametrize("F", [0.0, 0.05, 2.0])
def test_km_follows_the_link_impedance_at_the_stated_frequency(tmp_path, F):
    w, m = 20.0, 0.01
    robot = fj.load_robot(one_link(tmp_path, F))  # F from the URDF's <dynamics damping>
    assert robot.F == pytest.approx([F])
    Km = w * abs(m * 1j * w + F)  # |k(jω)| of k(s) = m s + F, times ω
    assert robot.Km == pytest.approx([Km], rel=1e-9)
    assert robot.J == pytest.approx([0.1 * m]) and robot.B == pytest.approx(
        [2 * 0.01 * np.sqrt(Km * 0.1 * m)])
    # the limits the rule is built for: ω² m without friction, ω F when it dominates
    if F == 0.0:
        assert robot.Km[0] == pytest.approx(w**2 * m)
    if F == 2.0:
        assert robot.Km[0] / robot.F[0] == pytest.approx(w, rel=1e-2)  # corner Km/F ≈ ω_j
    # a user's F replaces the URDF's, in the rule too
    assert fj.load_robot(one_link(tmp_path, F), F=0.0).Km == pytest.approx([w**2 * m])


def test_prismatic_joint_kind_units_and_parameters(tmp_path):
    rigid = fj.model.load_rigid_model(one_link(tmp_path, 0.0, "prismatic"))
    assert joint_kinds(rigid) == ("prismatic",)
    u = joint_units(rigid)[0]
    assert (u.position, u.velocity, u.effort, u.stiffness) == ("m", "m/s", "N", "N/m")
    p = default_flexible_joint_parameters(rigid)
    assert p["Km"] == pytest.approx([400.0 * 1.0])  # ω² × 1 kg
    assert joint_kinds(fj.paper_robot(backend="analytic").rigid) == ("revolute",) * 3


def test_old_import_path_and_no_model_to_control_import():
    from fjrobots.control import default_flexible_joint_parameters as from_control

    assert from_control is default_flexible_joint_parameters
    model_dir = Path(fj.__file__).parent / "model"
    for f in model_dir.glob("*.py"):
        assert "fjrobots.control" not in f.read_text(), f.name
    with pytest.raises(fj.InvalidParameterError, match="F must be"):
        default_flexible_joint_parameters(fj.paper_robot().rigid, F=-1.0)
