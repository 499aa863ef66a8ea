"""The registry of controllers (fjrobots.control.registry): every registered controller keeps
the sampled loop's contract, a user's controller registers from its own module with the same
decorator and runs by name, and the entries say what the brief says they are."""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.control import registry
from fjrobots.control.registry import register_controller
from fjrobots.control.stepper import RealTimeController, SampledController
from fjrobots.exceptions import InvalidParameterError
from fjrobots.simulation.controllers import CONTROLLERS, build_controller
from fjrobots.simulation import RealisticLoop, simulate_sampled


@pytest.fixture(scope="module")
def paper():
    return fj.paper_scenario(t_final=0.02)


def _true(ctrl, n):
    """What a controller handed the true velocities takes besides the positions."""
    return {"v": np.zeros(n), "vm": np.zeros(n)} if ctrl.uses_true_velocity else {}


@pytest.mark.parametrize("name", registry.controller_names())
def test_every_registered_controller_keeps_the_contract(name, paper):
    """Built by name for a loop, each controller has the protocol's members, refuses calls
    out of order with one clear error, returns the caller's own copy of the torque, reports
    state of the documented shapes, and a reset forgets everything."""
    ctrl = build_controller(name, paper, RealisticLoop(rate=1000))
    n, q, qm = 3, np.full(3, 0.5), np.full(3, 0.52)
    assert isinstance(ctrl, RealTimeController) and ctrl.name == name and ctrl.n == n
    assert isinstance(ctrl.uses_true_velocity, bool)
    kw = _true(ctrl, n)
    with pytest.raises(InvalidParameterError, match="reset"):
        ctrl.step(0.0, q, qm, **kw)
    with pytest.raises(InvalidParameterError, match="reset"):
        ctrl.applied(np.zeros(n))
    ctrl.reset(q, qm, 0.0, **kw)
    u0 = ctrl.step(0.0, q, qm, **kw)
    assert u0.shape == (n,) and np.all(np.isfinite(u0))
    with pytest.raises(InvalidParameterError, match="shape"):
        ctrl.applied(np.zeros(n + 1))
    ctrl.applied(np.clip(u0, -50.0, 50.0))
    u1 = ctrl.step(1e-3, q + 1e-3, qm, **kw)
    u1[:] = np.nan  # the caller's copy
    with pytest.raises(InvalidParameterError, match="before the previous call"):
        ctrl.step(0.5e-3, q, qm, **kw)
    with pytest.raises(InvalidParameterError, match="shape"):
        ctrl.step(2e-3, q[:2], qm, **kw)
    v, vm = ctrl.estimates()
    z, xf = ctrl.internal_state()
    assert v.shape == vm.shape == (n,) and z.shape == (4 * n,) and xf.shape == (3 * n,)
    assert np.all(np.isfinite(np.concatenate((v, vm, z, xf))))
    est = ctrl.parameter_estimates()
    assert isinstance(est, dict) and all(isinstance(a, np.ndarray) for a in est.values())
    ctrl.reset(q, qm, 0.0, **kw)  # a reset forgets everything: the first torque again
    np.testing.assert_array_equal(ctrl.step(0.0, q, qm, **kw), u0)


def test_the_entries_are_the_briefs():
    """Names in order, summaries as the table shows them, which ones the pre-run check
    covers (dsc, dsc-aw: unsaturated it is the DSC; dsc-adaptive at its nominal estimates)
    and which one is slow (dsc-adaptive)."""
    entries = registry.controllers()
    assert tuple(entries) == ("dsc", "dsc-aw", "dsc-adaptive", "dsc-full-state", "motor-pd",
                              "rigid-ct")  # fmt: skip
    assert {k for k, e in entries.items() if e.checked} == {"dsc", "dsc-aw", "dsc-adaptive"}
    assert {k for k, e in entries.items() if e.slow} == {"dsc-adaptive"}
    assert registry.controller_names(slow=False) == ("dsc", "dsc-aw", "dsc-full-state",
                                                     "motor-pd", "rigid-ct")  # fmt: skip
    assert dict(CONTROLLERS) == {k: e.summary for k, e in entries.items()}
    info = registry.controller_info("dsc-aw")
    assert info.cls is fj.control.AntiWindupDSC and info.cls.name == "dsc-aw"
    lines = registry.controllers_table().splitlines()
    assert lines[:2] == ["| controller | what it is |", "|---|---|"]
    assert lines[2:] == [f"| `{k}` | {e.summary} |" for k, e in entries.items()]
    with pytest.raises(InvalidParameterError, match="controller 'pid' is unknown; choose one"):
        registry.controller_info("pid")


def test_a_controller_of_ones_own_registers_where_it_is_defined_and_runs_by_name(tmp_path):
    """A user's controller: one class, here, with the decorator. It is built by
    build_controller (through its from_loop), runs a sampled run by name, and is listed
    with the others; nothing else names it."""

    @register_controller("mine", summary="motor-side PD at a fixed gain (a user's own)")
    class Mine(SampledController):
        def __init__(self, robot, reference, *, rate=1000.0, gain=40.0) -> None:
            super().__init__(robot, reference, rate=rate)
            self.gain, self._dyn = gain, robot.create_dynamics()

        @classmethod
        def from_loop(cls, model, gains, reference, loop, **options):
            return cls(model, reference, rate=loop.rate, **options)

        def _start(self, t, q, qm, **start):
            self._qm = qm

        def _evaluate(self, t, q, qm):
            vm, self._qm = (qm - self._qm) / self.dt, qm
            qd = self.reference.sample(t).q
            g = self._dyn.gravity(qd)
            return self.gain * (qd + g / self.robot.Km - qm) - 2.0 * vm + g

    try:
        sc = fj.paper_scenario(t_final=0.2, observer="measured")
        assert "mine" in CONTROLLERS and CONTROLLERS["mine"].startswith("motor-side PD")
        assert "| `mine` | motor-side PD at a fixed gain" in registry.controllers_table()
        assert registry.controller_names()[-1] == "mine"  # after the built-in ones
        ctrl = build_controller("mine", sc, RealisticLoop(rate=1000))
        assert isinstance(ctrl, Mine) and ctrl.name == "mine" and ctrl.dt == 1e-3
        r = simulate_sampled(sc, RealisticLoop(rate=1000), controller="mine")
        assert r.success and r.controller == "mine" and len(r.t) == 201
        # its law, recomputed from the recorded measurements (one sample's velocity lag)
        k = 100
        vm = (r.qm_meas[k] - r.qm_meas[k - 1]) / 1e-3
        qd = np.asarray(sc.reference.sample(r.t[k]).q)
        g = sc.nominal.create_dynamics().gravity(qd)
        np.testing.assert_allclose(r.u_command[k],
                                   40.0 * (qd + g / sc.nominal.Km - r.qm_meas[k]) - 2.0 * vm + g,
                                   rtol=1e-12)  # fmt: skip
        with pytest.raises(InvalidParameterError, match="applies to dsc-adaptive only, not"):
            build_controller("mine", sc, RealisticLoop(), adaptation=object())
        _runs_through_the_command_line_and_a_sweep(tmp_path, r)
    finally:
        registry.unregister_controller("mine")
    assert "mine" not in CONTROLLERS


def _runs_through_the_command_line_and_a_sweep(tmp_path, r) -> None:
    """The CLI's simulate and a one-row sweep run the user's controller by name, as the
    entry point does: the same samples, a warning that the pre-run check does not cover it."""
    import csv

    from fjrobots.cli import main

    out = tmp_path / "sim"
    assert main(["simulate", "paper", "--controller", "mine", "--t-final", "0.2", "--out",
                 str(out), "--no-figures", "--no-html", "--quiet"]) == 0  # fmt: skip
    cli = fj.SimulationResult.load(out / "result.npz")
    assert cli.controller == "mine" and any("does not cover" in w for w in cli.warnings)
    np.testing.assert_array_equal(cli.u, r.u)
    table = tmp_path / "s.csv"
    assert main(["sweep", "paper", "-p", "loop.controller=mine", "--t-final", "0.2",
                 "--settle", "0.1", "--workers", "0", "--out", str(table), "--quiet"]) == 0
    row = next(csv.DictReader(table.open()))
    assert row["loop.controller"] == "mine" and row["status"] in ("success", "inaccurate")
    assert "does not cover the controller 'mine'" in row["warnings"]


def test_bad_registrations_are_refused():
    with pytest.raises(InvalidParameterError, match="taken by fjrobots.control.realtime"):
        register_controller("dsc", summary="another")(type("Other", (SampledController,), {}))
    with pytest.raises(InvalidParameterError, match="without spaces or commas"):
        register_controller("a,b", summary="x")
    with pytest.raises(InvalidParameterError, match="one non-empty line"):
        register_controller("ok", summary="two\nlines")
    with pytest.raises(InvalidParameterError, match="has no from_loop"):
        register_controller("plain", summary="no from_loop")(type("Plain", (), {}))
    assert "plain" not in CONTROLLERS and registry.controller_info("dsc").cls is fj.RealTimeDSC


def test_reading_the_names_loads_the_controllers_not_importing_the_module():
    """``import fjrobots.simulation.controllers`` (what the command line imports to build its
    parser) imports neither NumPy nor the controllers; reading CONTROLLERS does."""
    import subprocess
    import sys

    code = ("import sys; import fjrobots.simulation.controllers as c; "
            "a = 'numpy' in sys.modules or 'fjrobots.control.realtime' in sys.modules; "
            "names = list(c.CONTROLLERS); "
            "print(a, 'fjrobots.control.baselines' in sys.modules, names[0])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()  # fmt: skip
    assert out == ["False", "True", "dsc"]
