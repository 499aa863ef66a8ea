"""The Prothero-Robinson problem, shared by tests/test_radau.py and the suite's canary
(tests/conftest.py).

y' = λ (y - g(t)) + g'(t), y(0) = g(0), with the solution y = g(t) whatever the stiffness λ;
time-dependent, so a wrong stage time (a Radau node off by 1e-3, say) shows at once: the
error estimate no longer vanishes at the method's order and the step size creeps down to
~1e-6 s (the paper's run then takes hours). Runs are stopped by ``on_step`` after a step
limit of about three times the steps a correct integrator takes: a quick failure, not a
stall.
"""

from __future__ import annotations

import numpy as np

from fjrobots.simulation.radau import radau_integrate

LAMBDA = -1e6

#: (stages, rtol) -> step limit (measured: 13, 118, 9, 26 steps).
STEP_LIMITS = {(3, 1e-6): 40, (3, 1e-9): 350, (5, 1e-6): 30, (5, 1e-9): 80}


class TooManySteps(RuntimeError):
    pass


def g(t):
    return np.sin(t) + 0.5 * np.cos(3 * t)


def fun(t, y):
    return LAMBDA * (y - g(t)) + (np.cos(t) - 1.5 * np.sin(3 * t))


def run(s, rtol, limit, **kw):
    """(t_out, RadauResult, step points (k, 2) [t, y]) over [0, 10] s."""
    steps = []

    def on_step(t, y):
        steps.append((t, y[0]))
        if len(steps) > limit:
            raise TooManySteps(f"more than {limit} steps")

    t_out = np.linspace(0.0, 10.0, 101)
    r = radau_integrate(fun, lambda t, y: np.array([[LAMBDA]]), np.array([g(0.0)]), t_out,
                        rtol=rtol, atol=1e-2 * rtol, s=s, on_step=on_step, **kw)  # fmt: skip
    return t_out, r, np.array(steps).reshape(-1, 2)


def step_point_error(steps) -> float:
    return float(np.abs(steps[:, 1] - g(steps[:, 0])).max())


def problems() -> list[str]:
    """What is wrong with the integrator on the problem, for each tableau and tolerance."""
    out = []
    for (s, rtol), limit in STEP_LIMITS.items():
        _, r, steps = run(s, rtol, limit)
        if not r.success:
            out.append(f"{s} stages, rtol {rtol:g}: {r.message}")
        elif step_point_error(steps) >= 30 * rtol:
            out.append(f"{s} stages, rtol {rtol:g}: error {step_point_error(steps):.3g}")
    return out
