"""The plant alone over one sample period under a held torque: a lean Dormand–Prince 5(4).

The sampled loop restarts its plant integrator at every sample (the held torque jumps there),
so most of a run is short integrations of a 4n-state ODE whose right-hand side is one
rigid-body call. scipy's ``RK45`` spends most of that time in Python: its stepping, its
error norm and four layers of plant methods per evaluation. :class:`LeanRK45` is the same
method with the same step control (:mod:`fjrobots.simulation.plant_rk_kernels`, compiled), so
that it takes the same steps and returns the same states to round-off, and its right-hand side
is the plant's derivative formed in the kernel around one ``pin.aba`` call: the kernel applies
the plant's affine maps (:func:`plant_maps`, from the one description
:meth:`~fjrobots.model.plant.FlexibleJointRobot.forms`) as coefficients.

Plants whose derivative is not :class:`~fjrobots.model.plant.FlexibleJointRobot`'s own over a
Pinocchio model (the analytic backend) keep the generic right-hand side,
``plant.plant_derivative``, under the same compiled stepper.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pinocchio as pin

from fjrobots.control.law import ColumnLayout
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.model.rigid_body import PinocchioModel

__all__ = ["PLANT_COLUMNS", "LeanRK45", "lean_rk45_supports", "plant_maps", "plant_uses_aba"]

#: scipy clips rtol to this from below, with a warning; the lean stepper leaves such runs to it.
_SMALLEST_RTOL = 100 * np.finfo(float).eps

#: FlexibleJointRobot's methods the acceleration path takes the maps of (in the kernel).
_PLANT_METHODS = ("plant_derivative", "link_acceleration", "forms")

#: The columns of the plant's maps: its state, the torque and the link acceleration a (what the
#: rigid-body model returns for the link torque).
PLANT_COLUMNS = ("q", "v", "qm", "vm", "u", "a")


def plant_maps(plant: FlexibleJointRobot) -> tuple[ColumnLayout, np.ndarray, np.ndarray]:
    """The plant's one description as affine maps over :data:`PLANT_COLUMNS`.

    Returns:
        The layout, the link torque (n, 6n) (reads no a) and d/dt [q, v, qm, vm] (4n, 6n).
    """
    layout = ColumnLayout(plant.n, PLANT_COLUMNS)
    tau, rates = plant.forms(*(layout.var(c) for c in PLANT_COLUMNS))
    layout.reads_only(tau, "a")  # raises if the torque read the acceleration it yields
    return layout, tau, rates


def lean_rk45_supports(rtol: float, atol: float) -> bool:
    """Whether :class:`LeanRK45` reproduces scipy's RK45 at these tolerances: scalar ones,
    rtol not below the 100 eps that scipy raises it to (with a warning)."""
    return np.ndim(rtol) == 0 and np.ndim(atol) == 0 and float(rtol) >= _SMALLEST_RTOL


def plant_uses_aba(plant) -> bool:
    """True if the plant's derivative is FlexibleJointRobot's own over a Pinocchio model: its
    link acceleration is then exactly one ``pin.aba`` of its link torque (a model without
    mimic joints, which Pinocchio's ABA does not take)."""
    cls = type(plant)
    own = isinstance(plant, FlexibleJointRobot) and all(
        getattr(cls, name) is getattr(FlexibleJointRobot, name) for name in _PLANT_METHODS
    )
    return own and isinstance(plant.rigid, PinocchioModel) and not plant.rigid.has_mimic


class LeanRK45:
    """scipy's RK45 for the plant ẋ = f(x, u) with u held, compiled.

    One instance per run: it owns the workspace (and a ``pin.Data``). Set :attr:`u` (the held
    torque, (n,)) before :meth:`advance`.

    Args:
        plant: The :class:`~fjrobots.model.plant.FlexibleJointRobot` integrated.
        rtol, atol: scipy's tolerances (scalars; see :func:`lean_rk45_supports`).

    Attributes:
        u: The held torque (n,), a view into the workspace: write into it.
        uses_aba: Whether the right-hand side is the lean one (one ``pin.aba`` per
            evaluation) or the plant's generic ``plant_derivative``.
        t, y: Where the last :meth:`advance` stopped (t_bound, or where it failed).
        nfev: Right-hand-side evaluations of the last :meth:`advance`, counted as scipy does.
        step_size: Its last step (scipy's ``step_size``), to seed the next period's first.
        message: Why it failed (scipy's words), or None.
    """

    #: scipy's failure message (``OdeSolver.TOO_SMALL_STEP``).
    TOO_SMALL_STEP = "Required step size is less than spacing between numbers."

    def __init__(self, plant, rtol: float, atol: float) -> None:
        from fjrobots.simulation import plant_rk_kernels as K  # numba: imported on first use

        n = plant.n
        self.K, self.n = K, n
        self.W = np.zeros((K.ROWS, 4 * n))
        self.S = np.zeros(K.SCALARS)
        self.S[K.S_RTOL], self.S[K.S_ATOL] = float(rtol), float(atol)
        self.u = self.W[K.R_U, :n]
        self.uses_aba = plant_uses_aba(plant)
        if self.uses_aba:
            self._coefficients(plant)
        self.S[K.S_MODE] = K.MODE_ACCELERATION if self.uses_aba else K.MODE_DERIVATIVE
        self._plant_at = self._evaluation(plant)
        self._nothing = np.zeros(0)
        self.t, self.y = 0.0, self.W[K.R_Y]
        self.nfev, self.step_size, self.message = 0, None, None

    def _coefficients(self, plant) -> None:
        """The plant's maps as the kernel's coefficients (rows ``R_C`` on of the workspace)."""
        from fjrobots.control.kernels import block_diagonal

        K, n = self.K, self.n
        _, tau, rates = plant_maps(plant)
        c = block_diagonal(np.vstack((tau, rates)), n)  # (C_ROWS, C_COLS, n)
        self.W[K.R_C :, :n] = c.reshape(K.C_ROWS * K.C_COLS, n)

    def _evaluation(self, plant):
        """The call that returns what the kernel asks for at the state ``W[R_XS]``: the link
        acceleration ``pin.aba(q, v, tau)`` (tau formed by the kernel), or the generic
        ``plant.plant_derivative`` (4n,)."""
        K, n, W = self.K, self.n, self.W
        xs = W[K.R_XS]
        q, v, qm, vm = xs[:n], xs[n : 2 * n], xs[2 * n : 3 * n], xs[3 * n :]
        if self.uses_aba:
            model = plant.rigid.model
            data, tau = model.createData(), W[K.R_TAU, :n]
            return partial(pin.aba, model, data, q, v, tau)  # no Python frame per call
        dyn, u = plant.create_dynamics(), self.u
        return lambda: plant.plant_derivative(dyn, q, v, qm, vm, u)

    def _run(self, phase: float) -> int:
        """Resume the kernel from ``phase`` until it is done or fails; returns its last code."""
        K, W, S, plant_at = self.K, self.W, self.S, self._plant_at
        resume = K.plant_rk_resume
        S[K.S_PHASE], S[K.S_NFEV] = phase, 0.0
        code = resume(W, S, self._nothing)
        while code == K.EVALUATE:
            code = resume(W, S, plant_at())
        return code

    def advance(self, t: float, t1: float, x: np.ndarray, first_step: float | None = None) -> bool:
        """Integrate from (t, x) to t1 > t (scipy's RK45 with ``first_step``, or its own choice
        of the first step when None). Returns False if the step size fell below the spacing
        of floats (:attr:`message` says so, :attr:`t` where); the state is :attr:`y`.

        Raises:
            ValueError: x is not finite (scipy's check and words; :attr:`y` is then x).
        """
        K, S = self.K, self.S
        self.W[K.R_Y] = x
        S[K.S_T], S[K.S_TB] = t, t1
        S[K.S_HABS] = 0.0 if first_step is None else first_step
        code = self._run(K.PHASE_START)
        if code == K.NOT_FINITE:
            raise ValueError("All components of the initial state `y0` must be finite.")  # scipy's
        self.t, self.nfev = float(S[K.S_T]), int(S[K.S_NFEV])
        self.step_size = float(S[K.S_LAST])
        self.message = self.TOO_SMALL_STEP if code == K.FAILED else None
        return code == K.DONE

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """The right-hand side the stepper integrates, d/dt [q, v, qm, vm] at x under the held
        :attr:`u` (4n,): the same evaluation as one stage's."""
        K = self.K
        self.W[K.R_XS] = x
        self._run(K.PHASE_RATES)
        return self.W[K.R_SCRATCH].copy()
