"""Metric windows: derived from settle and t_final, each computed over its own interval.

The result here is built by hand with a known signal, e(t) = q - q_d = (t, 1 - t/10, sin t):
every window's max and RMS has a closed form, so a window computed over the wrong interval
(shifted, or the wrong end) changes the numbers and fails.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjrobots as fj
from fjrobots.cli.paper import format_metrics_table
from fjrobots.simulation.metrics import metric_windows
from fjrobots.simulation.metrics import summary_metrics


def result_with_known_error(T: float, N: int = 20001, kinds=None) -> fj.SimulationResult:
    t = np.linspace(0.0, T, N)
    e = np.column_stack((t, 1.0 - t / 10.0, np.sin(t)))
    z = np.zeros((N, 3))
    meta = {"joint_names": ["a", "b", "c"]}
    if kinds:
        meta["joint_kinds"] = kinds
    return fj.SimulationResult(
        t=t, q=e + 0.3, v=z + 1.0, qm=z, vm=z, v_hat=z + 1.0 - np.exp(-t)[:, None],
        vm_hat=z, q_d=z + 0.3, v_d=z, u=np.column_stack((np.sin(t), t, -t)), z=np.zeros((N, 12)),
        xf=np.zeros((N, 9)), metadata=meta,
    )  # fmt: skip


def closed_form(a: float, b: float) -> tuple[list[float], list[float]]:
    """max |e| and RMS of e = (t, 1 - t/10, sin t) over [a, b]."""
    L = b - a
    rms0 = np.sqrt((b**3 - a**3) / (3 * L))
    f = lambda t: t - t**2 / 10 + t**3 / 300  # ∫ (1 - t/10)^2
    rms1 = np.sqrt((f(b) - f(a)) / L)
    g = lambda t: t / 2 - np.sin(2 * t) / 4  # ∫ sin^2
    rms2 = np.sqrt((g(b) - g(a)) / L)
    ts = np.linspace(a, b, 200001)
    return [b, max(abs(1 - a / 10), abs(1 - b / 10)), np.abs(np.sin(ts)).max()], [rms0, rms1, rms2]


@pytest.mark.parametrize(
    "T, settle, windows",
    [
        (10.0, 2.0, [(0, 1), (1, 2), (2, 10)]),  # the paper's windows, unchanged
        (2.0, 2.0, [(0, 0.5), (0.5, 1), (1, 2)]),  # t_final <= settle: its second half
        (1.5, 2.0, [(0, 0.375), (0.375, 0.75), (0.75, 1.5)]),
        (10.0, 5.0, [(0, 1), (1, 5), (5, 10)]),
        (10.0, 1.0, [(0, 0.5), (0.5, 1), (1, 10)]),
    ],
)
def test_windows_and_their_values_match_the_closed_form(T, settle, windows):
    w = metric_windows(T, settle)
    assert [w[k] for k in ("transient", "settling", "steady")] == [
        pytest.approx(x) for x in windows
    ]
    m = fj.compute_metrics(result_with_known_error(T), settle=settle)
    labels = [f"{a:g}-{b:g}s" for a, b in windows]
    assert list(m["max_abs_tracking_error"]) == labels
    for (a, b), lab in zip(windows, labels):
        mx, _ = closed_form(a, b)
        assert m["max_abs_tracking_error"][lab] == pytest.approx(mx, abs=1e-4)  # one sample spacing
    a, b = windows[-1]
    _, rms = closed_form(a, b)
    assert list(m["rms_tracking_error"]) == [labels[-1]]
    assert m["rms_tracking_error"][labels[-1]] == pytest.approx(rms, rel=1e-4)
    # observation error v - v_hat = e^-t: its max after t1 is e^-t1
    t1 = windows[0][1]
    (key, val), = m["max_abs_observation_error_v"].items()
    assert key == f"{t1:g}-{T:g}s" and val == pytest.approx([np.exp(-t1)] * 3, rel=1e-3)
    assert m["settle"] == pytest.approx(windows[-1][0])
    # the table shows the same windows, never "2-2 s" nor "n/a"
    table = format_metrics_table(m)
    assert "n/a" not in table and f"{a:g}-{b:g} s" in table
    assert f"{settle:g}-{settle:g} s" not in table
    # the sampled-loop metrics judge the same steady window
    rm = summary_metrics(result_with_known_error(T), settle=settle)
    assert rm["settle"] == pytest.approx(a)
    assert rm["rms_tracking_error_joint"] == pytest.approx(rms, rel=1e-4)


def test_bad_settle_is_refused():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(fj.InvalidParameterError, match="settle"):
            metric_windows(10.0, bad)


def test_prismatic_units_in_metrics_and_table():
    r = result_with_known_error(10.0, N=2001, kinds=["revolute", "prismatic", "revolute"])
    m = fj.compute_metrics(r)
    assert m["units"]["position"] == ["rad", "m", "rad"]
    assert m["units"]["effort"] == ["N m", "N", "N m"]
    table = format_metrics_table(m)
    assert "[rad or m]" in table and "[N m or N]" in table and "m; N" in table
    only_rev = format_metrics_table(fj.compute_metrics(result_with_known_error(10.0, N=2001)))
    assert "[rad]" in only_rev and "or m]" not in only_rev and "[N m]" in only_rev
