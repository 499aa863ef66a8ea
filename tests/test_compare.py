"""Comparing two runs: differences checked against perturbations known in closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fjrobots import ResultFileError, SimulationResult
from fjrobots.cli import main
from fjrobots.studies.compare import COMPARED, compare_runs, format_differences


def _synthetic(t, q):
    """A result whose series are all built from q (N, n): enough for comparisons."""
    N, n = q.shape
    z = np.zeros((N, 4 * n))
    return SimulationResult(t=t, q=q, v=q, qm=q, vm=q, v_hat=2 * q, vm_hat=3 * q, q_d=q, v_d=q,
                            u=-q, z=z, xf=np.zeros((N, 3 * n)))  # fmt: skip


def test_a_run_against_itself_differs_nowhere(short_result):
    d = compare_runs(short_result, short_result)
    for key, *_ in COMPARED:
        assert np.all(d.max_abs[key] == 0.0)


def test_a_known_perturbation_is_recovered(short_result):
    delta = 1e-3 * np.sin(2 * np.pi * short_result.t)
    q = short_result.q.copy()
    q[:, 1] += delta
    d = compare_runs(short_result, dataclasses.replace(short_result, q=q))
    np.testing.assert_allclose(d.max_abs["q"], [0.0, np.max(np.abs(delta)), 0.0], rtol=1e-12)
    np.testing.assert_allclose(d.diff["q"][:, 1], delta, atol=1e-15)
    assert np.all(d.max_abs["u"] == 0.0)


def test_different_time_grids_are_interpolated():
    t = np.linspace(0.0, 2.0, 201)
    a = _synthetic(t, np.column_stack([t, 1 - 2 * t]))
    tb = np.linspace(0.0, 1.5, 7)  # coarser and shorter: linear data interpolates exactly
    b = _synthetic(tb, np.column_stack([tb, 1 - 2 * tb]) + 0.25)
    d = compare_runs(a, b)
    assert not d.same_grid and d.t[-1] == pytest.approx(1.5)
    np.testing.assert_allclose(d.diff["q"], 0.25, atol=1e-12)
    np.testing.assert_allclose(d.max_abs["u"], 0.25, atol=1e-12)  # u = -q
    assert "interpolated" in format_differences(d)


def test_runs_of_different_robots_are_refused():
    t = np.linspace(0, 1, 5)
    with pytest.raises(ResultFileError, match="3 and 2 joints"):
        compare_runs(_synthetic(t, np.zeros((5, 3))), _synthetic(t, np.zeros((5, 2))))


def test_cli_compare(short_result_path, tmp_path, capsys):
    assert main(["compare", str(short_result_path), str(short_result_path),
                 "--out", str(tmp_path / "cmp")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "max|Δq| [rad]" in out and "0.000e+00" in out
    names = sorted(p.name for p in (tmp_path / "cmp").glob("compare_*.png"))
    assert names == sorted(f"compare_{k}.png" for k, *_ in COMPARED)
