"""Real-time (sampled-data) controllers: ``reset(...)`` once, then ``step(t, q, qm) -> u``.

This is the interface a user calls from a robot loop running at a fixed rate. A controller
receives the time and the measured link and motor positions, returns the torque to hold until
the next call, and keeps its own state in between::

    ctrl = fjrobots.RealTimeDSC(robot, fjrobots.Gains.paper(), reference, rate=1000.0)
    ctrl.reset(q_meas, qm_meas, t=0.0)
    while running:                      # every 1 ms
        t, q_meas, qm_meas = read_encoders()
        u = ctrl.step(t, q_meas, qm_meas)
        ctrl.applied(send_torque(u))    # the torque the drives really apply (saturated, say)

:class:`RealTimeDSC` is the paper's output-feedback controller (the observer (7)-(14) and the
dynamic surface law (20)-(32)) turned into such a stepper. Its internal state
``w = [z (4n), xf (3n)]`` obeys the continuous laws with the measurements and the applied
torque held constant over a period (they are all it knows between samples). A call at
``t_k`` first advances ``w`` from ``t_{k-1}`` to ``t_k`` with the previous measurement and the
previous torque held, then evaluates the law with the new measurement. How ``w`` is advanced
(``discretisation``), measured on the paper's arm against the ideal continuous loop
(``benchmarks/README.md``, "Discretising the controller"):

``"semi-implicit"`` (default)
    ``"euler"`` below, except that the observer's link friction is taken at the end of the
    step. Why: eq (12) reads z2' = M(q)^-1 [-F v̂ + ...] with v̂ = z2 + l1 x̃1, so over a
    period (q held) ∂z2'/∂z2 = -M^-1 F - M^-1 ∂(C(q, v̂) v̂)/∂v̂; the first term dominates
    where a URDF's ``<dynamics damping>`` sits on a light link. For one joint of inertia m
    it is the eigenvalue -F/m (several joints: the eigenvalues of -M^-1 F, real and <= 0
    since M is symmetric positive definite and F >= 0 diagonal). Forward Euler multiplies
    that mode by 1 - hF/m per step: stable only for h < 2m/F, i.e. a rate above F/(2m),
    and oscillating (multiplier below 0) already for h > m/F; F/m on URDF arms reaches
    1e4 1/s on a light last joint (``benchmarks/results/all_robots.md``), beyond 1 kHz. The
    rest of w is not stiff in this way (the filter constants are designed for the rate,
    :mod:`fjrobots.control.design`), so only this term is implicit. With a = z2' + M^-1 F v̂
    (the other terms, explicit) and Δz2 = z2(t_k) - z2(t_k-1)::

        Δz2 = h [a - M^-1 F (v̂ + Δz2)]   <=>   (M + h F) Δz2 = M h z2'(t_k-1)
        Δz2 = (M + h F)^-1 M · h z2'(t_k-1) = (I + h M^-1 F)^-1 · h z2'(t_k-1)

    (v̂ moves with z2 one for one; z1, x̃1 and the rest of w are advanced by forward Euler
    with the held inputs). The friction mode's multiplier becomes
    1 / (1 + hF/m), in (0, 1) for every h > 0 (backward Euler on that mode), so the rate
    need not outrun F/m for the observer to be stable. (That alone does not make such a
    joint track at the rate: the sampled loop keeps a slow motor-side mode there that the
    gains must outrun; ``benchmarks/README.md``, ``all_robots.py``.) Cost: M(q) at the
    held q (one ``crba``) and one n x n Cholesky solve of the symmetric positive definite
    M + hF per step. As h -> 0,
    (I + h M^-1 F)^-1 = I - h M^-1 F + O(h^2), so Δz2 = h z2' + O(h^2): the same
    first-order method as forward Euler with the same limit, the ideal loop; with F = 0
    it is forward Euler exactly (the same code runs, bit for bit: the paper's arm has
    F = 0). The motor side's B/J in z4' is the analogous term and stays explicit: the
    default B = 2 ζ sqrt(Km J), ζ = 0.01, makes B/J = 0.02 sqrt(Km/J), far below the rate.
``"euler"``
    one forward-Euler step of the continuous observer and filter laws per period,
    w <- w + h dw/dt(t_k-1). The filter update x_f <- x_f + (h/tau)(x̄ - x_f) has its pole at
    1 - h/tau: at 1 kHz with the paper's tau = 1 ms it is dead-beat (x_f takes the previous
    x̄, and x_f' becomes the backward difference of x̄), and it is unstable for h > 2 tau
    (below 500 Hz). The sampled loop converges to the ideal one at first order in h.
``"rk4"``
    the classic Runge-Kutta 4 of the same laws, ``substeps`` per period. More accurate for
    the frozen-input ODE, but that ODE is not the continuous loop: with q, qm held, the
    filters catch up with a stale x̄ and lose the lag they have in the continuous loop
    (the h^2 term f_x f is kept, its partner f_q q' is not), and the loop is worse for it.
    Kept for study, not for use.
``"zoh"``
    the filters discretised exactly for an input held over the period,
    x_f <- x̄ + (x_f - x̄) exp(-h/tau) (a first-order low-pass with pole exp(-h/tau)), the
    observer by forward Euler; stable for any h on its own, first-order too, but further
    from the ideal loop than Euler.

More ``substeps`` (rk4, euler, semi-implicit) integrate the frozen-input ODE more exactly
and so, by the same argument, make the loop worse. The measurements of each:
``benchmarks/README.md``, ``discretisation.py``.

Fast path (``fast=True``, the default, for ``"semi-implicit"`` and ``"euler"``): the observer
and filter rates and the law are affine in X = [w, q, qm, q_d, q̇_d, the law's cut signals]
with a few rigid-body terms, the observer's w_o = aba(q, v̂, τ_o) (eq 12) and the law's
w_c = rnea(q, v̂, a_c) (eq 24) (and, compensated, w_x = M(q)^-1 Km ξ3). The program comes from
the one description of the law, :func:`fjrobots.control.law.law_forms` (which also builds
:class:`~fjrobots.simulation.fused.FusedClosedLoop`), over the layout :func:`fast_columns`:
each run of cut signals in it is one compiled stage, each rigid-body term one Pinocchio call
(:func:`fast_path_program`). A call is then: one ``aba`` (the rate at the previous sample),
ẇ = E X, w += h ẇ (semi-implicit: the z2 part through (M + hF)^-1 M, one ``crba`` and a
compiled Cholesky solve), the new measurement and reference into X, the first stage
(S1, x̄2, x2f'), one ``rnea``, the second stage (x3f', x4f', u); all in preallocated buffers.
A stage computes each quotient as the plain code does (the sum, then the division), so a
filter started on its input has a zero rate exactly. It computes the same numbers as the
plain code (``fast=False``) up to rounding (tests: 1e-12 relative over hundreds of steps;
3e-12 with friction, where a Cholesky solve meets numpy's LU).

The anti-windup DSC (:class:`~fjrobots.control.antiwindup.AntiWindupDSC`) is this stepper
with the compensation on: ξ joins the state w, the law's ξ terms and rates join the forms, and
the same program runs; with ξ = 0 it is this controller's step, number for number.

The loop tells the controller what torque the actuators really applied after each step
(:meth:`RealTimeDSC.applied`, part of the :class:`RealTimeController` protocol); the observer
integrates that torque over the next period (or, with ``observe_applied=False``, its own
command). Checks, substeps and ``applied`` come from
:class:`~fjrobots.control.stepper.SampledController`.
"""


from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from fjrobots.control import law
from fjrobots.control.controller import DynamicSurfaceController, LawTerms
from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.control.registry import register_controller
from fjrobots.control.stepper import (  # DISCRETISATIONS and the protocol: also from here
    DISCRETISATIONS,
    RealTimeController,
    SampledController,
    implicit_friction,
    sampled_step,
)
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import Reference, SinusoidReference

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "DISCRETISATIONS",
    "FAST_COLUMNS",
    "FAST_DISCRETISATIONS",
    "FastProgram",
    "RealTimeController",
    "RealTimeDSC",
    "Stage",
    "fast_columns",
    "fast_path_program",
    "implicit_friction",
    "program_maps",
]

#: The discretisations that run on the fast path.
FAST_DISCRETISATIONS = ("semi-implicit", "euler")


@register_controller("dsc", summary="output-feedback DSC with the velocity observer (the paper)",
                     checked=True)  # fmt: skip
class RealTimeDSC(SampledController):
    """The output-feedback dynamic surface controller as a real-time stepper.

    Args:
        robot: The nominal model (what the controller believes in).
        gains: Observer and controller gains.
        reference: q_d(t) with q̇_d(t) (q̈_d is not used by the law).
        rate: Nominal call rate [Hz]; sets the substep length (h = 1/rate / substeps).
        discretisation: ``"semi-implicit"`` (default), ``"euler"``, ``"rk4"`` or ``"zoh"``
            (module docstring).
        substeps: Integration steps per nominal period (rk4, euler, semi-implicit), >= 1.
        observe_applied: Whether the observer integrates the torque reported by
            :meth:`applied` (True: a controller told what the actuators did, e.g. after
            saturation) or always its own command, ignoring :meth:`applied` (False: the
            paper's controller, which knows nothing of limits).
        fast: Run ``"semi-implicit"`` and ``"euler"`` on the preallocated affine fast path
            (module docstring); False runs the plain observer/controller code (the reference
            the fast path is tested against). ``"rk4"`` and ``"zoh"`` always run the plain
            code.

    ``step`` accepts any increasing times; a longer gap than 1/rate is covered with
    proportionally more substeps, so the cost per call is fixed at the nominal rate.
    """

    discretisations = DISCRETISATIONS
    #: Whether the observer is exact (its state set to the true [q, v, qm, vm] at every
    #: sample and held, not integrated: the full-state baseline).
    exact_observer = False

    def __init__(
        self,
        robot: FlexibleJointRobot,
        gains: Gains,
        reference: Reference,
        *,
        rate: float = 1000.0,
        discretisation: Literal["semi-implicit", "euler", "rk4", "zoh"] = "semi-implicit",
        substeps: int = 1,
        observe_applied: bool = True,
        fast: bool = True,
    ) -> None:
        super().__init__(robot, reference, rate=rate, discretisation=discretisation,
                         substeps=substeps, observe_applied=observe_applied)  # fmt: skip
        self.gains = gains
        self.compensation = self._compensation()  # None: no anti-windup compensation
        self.observer = VelocityObserver(robot, gains)
        self.controller = DynamicSurfaceController(robot, gains, compensation=self.compensation)
        n = self.n
        self._tau = np.concatenate([np.full(n, gains.tau2), np.full(n, gains.tau3),
                                    np.full(n, gains.tau4)])  # fmt: skip
        # the observer's sampled step (an exact observer's state is held: forward Euler)
        self._sampled = sampled_step(robot, "euler" if self.exact_observer else self.discretisation)
        self.fast = bool(fast) and self.discretisation in FAST_DISCRETISATIONS
        self._fp = _FastPath(self) if self.fast else None

    def _compensation(self) -> np.ndarray | None:
        """The anti-windup gains c (4, n), or None (the paper's law)."""
        return None

    def rigid_body_calls(self):
        """(aba, rnea, crba) of the model the fast path's rigid-body terms come from: the
        nominal's (Pinocchio's own functions when it is a Pinocchio model)."""
        return (*_rigid_body_calls(self.robot), _mass_matrix_call(self.robot))

    @property
    def compensated(self) -> bool:
        """Whether the state carries the anti-windup compensation ξ (w = [z, xf, ξ])."""
        return self.compensation is not None

    # -- state -------------------------------------------------------------------------------
    def _start(self, t: float, q, qm, *, z: np.ndarray | None = None,
               xf: np.ndarray | None = None) -> None:  # fmt: skip
        """``reset(q_meas, qm_meas, t, *, z=None, xf=None)``: start at ``t`` from the measured
        positions; ``z`` the observer start (4n,), default ``[q_meas, 0, qm_meas, 0]`` (positions
        from the sensors, velocities assumed zero: what a real robot at rest gives); ``xf`` the
        filter start [x2f, x3f, x4f] (3n,) (e.g. from :meth:`internal_state`), default each
        filter on its input (the law's own start); ξ(0) = 0."""
        n = self.n
        z = self.observer.initial_state(q, qm) if z is None else np.array(z, dtype=float)
        if z.shape != (4 * n,):
            raise InvalidParameterError(f"z has shape {z.shape}; it must be (4n,) = ({4 * n},).")
        if xf is None:
            est = self.observer.estimate(z, q, qm)
            xf = self.controller.initial_state(q, qm, est, self.reference.sample(t))
        xf = np.array(xf, dtype=float)
        if xf.shape != (3 * n,):
            raise InvalidParameterError(f"xf has shape {xf.shape}; it must be (3n,) = ({3 * n},).")
        w = np.concatenate((z, xf, np.zeros(4 * n if self.compensated else 0)))
        if self.fast:
            self._fp.w[:] = w
        else:
            self._w = w
        self._evaluate(t, q, qm)

    def _evaluate(self, t: float, q: np.ndarray, qm: np.ndarray) -> np.ndarray:
        if self.fast:
            fp = self._fp
            fp.q[:] = q
            fp.qm[:] = qm
            fp.law(t)
            fp.u_applied[:] = self._limit(t, fp.u)
            return fp.u.copy()
        self._q, self._qm = q, qm
        self._plain_law(t)
        self._set_applied(self._limit(t, self._terms.u))
        return self._terms.u.copy()

    def _limit(self, t: float, u: np.ndarray) -> np.ndarray:
        """The torque integrated for the command ``u`` until :meth:`applied` says otherwise:
        the command itself."""
        return u

    def _set_applied(self, u: np.ndarray) -> None:
        if self.fast:
            self._fp.u_applied[:] = u
        else:
            self._u_applied = np.array(u, dtype=float)

    def _applied_torque(self) -> np.ndarray:
        """The torque the state integrates over the next period [N m] (n,), a copy."""
        return (self._fp.u_applied if self.fast else self._u_applied).copy()

    def _hold(self, u: np.ndarray) -> None:
        if self.observe_applied:
            self._set_applied(u)

    # -- the plain code ------------------------------------------------------------------------
    def _split(self, w: np.ndarray):
        """(z, xf, ξ or None) of a state w."""
        n = self.n
        return w[: 4 * n], w[4 * n : 7 * n], (w[7 * n :] if self.compensated else None)

    def _plain_law(self, t: float) -> None:
        """The law at (t, w, q, qm): the estimate and the terms, kept for the step."""
        z, xf, xi = self._split(self._w)
        self._est = self.observer.estimate(z, self._q, self._qm)
        self._terms = self.controller.terms(self._q, self._qm, self._est, xf,
                                            self.reference.sample(t), xi)  # fmt: skip

    def _rates(self, w, q, qm, u, est: ObserverEstimate, terms: LawTerms) -> np.ndarray:
        """dw/dt with q, qm and the applied torque u held, from the law's terms at w."""
        z, _, xi = self._split(w)
        zdot = (np.zeros(4 * self.n) if self.exact_observer
                else self.observer.derivative(z, q, qm, u, est))  # fmt: skip
        parts = [zdot, terms.xf_dot]
        if xi is not None:
            parts.append(self.controller.xi_derivative(q, xi, u - terms.u))
        return np.concatenate(parts)

    def _rhs_now(self) -> np.ndarray:
        """dw/dt at the last call's (t, w, q, qm, u), from the values the law computed."""
        return self._rates(self._w, self._q, self._qm, self._u_applied, self._est, self._terms)

    def _rhs(self, t: float, w: np.ndarray, q, qm, u) -> np.ndarray:
        """dw/dt of the continuous observer and filters (and ξ) with q, qm and u held."""
        z, xf, xi = self._split(w)
        est = self.observer.estimate(z, q, qm)
        terms = self.controller.terms(q, qm, est, xf, self.reference.sample(t), xi)
        return self._rates(w, q, qm, u, est, terms)

    # -- one (sub)step -------------------------------------------------------------------------
    def _advance(self, t0: float, t1: float) -> None:
        m, h = self.substeps_over(t1 - t0, 1 if self.discretisation == "zoh" else None)
        if m == 1 and self.fast:  # the usual call, one step: straight to the compiled step
            self._fp.euler(h)
            return
        for i in range(m):
            self._substep(t0 + i * h, h, i)

    def _substep(self, t: float, h: float, i: int) -> None:
        if self.fast:
            if i > 0:  # the rates at an intermediate time: the law again (held q, qm, u)
                self._fp.law(t)
            self._fp.euler(h)
            return
        w, q, qm, u = self._w, self._q, self._qm, self._u_applied
        k1 = self._rhs_now() if i == 0 else self._rhs(t, w, q, qm, u)
        if self.discretisation == "rk4":
            k2 = self._rhs(t + h / 2, w + h / 2 * k1, q, qm, u)
            k3 = self._rhs(t + h / 2, w + h / 2 * k2, q, qm, u)
            k4 = self._rhs(t + h, w + h * k3, q, qm, u)
            self._w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        elif self.discretisation == "zoh":  # exact low-pass for held x̄, Euler for the observer
            n4 = 4 * self.n
            xf, xf_dot = w[n4:], k1[n4:]
            x_bar = xf + self._tau * xf_dot
            self._w = np.concatenate(
                (w[:n4] + h * k1[:n4], x_bar + (xf - x_bar) * np.exp(-h / self._tau))
            )
        else:  # euler, semi-implicit (the observer's friction implicit)
            self._w = w + self._sampled.increment(q, h, k1)

    # -- what the loop reads -------------------------------------------------------------------
    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        e = self.estimate
        return e.v_hat.copy(), e.vm_hat.copy()

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        n4 = 4 * self.n
        w = self._fp.w if self.fast else self._w
        return w[:n4].copy(), w[n4 : n4 + 3 * self.n].copy()

    @property
    def estimate(self) -> ObserverEstimate:
        """The observer's estimate at the last call."""
        if self.fast:
            fp = self._fp
            return self.observer.estimate(fp.w[: 4 * self.n].copy(), fp.q.copy(), fp.qm.copy())
        return self._est

    @property
    def terms(self) -> LawTerms:
        """The law's terms at the last call (u, filter rates, x̄_j, S̄_i), from the plain law."""
        if not self.fast:
            return self._terms
        fp = self._fp
        _, xf, xi = self._split(fp.w.copy())
        return self.controller.terms(fp.q.copy(), fp.qm.copy(), self.estimate, xf,
                                     self.reference.sample(self._t), xi)  # fmt: skip


# -- the fast path ---------------------------------------------------------------------------
#: The fast path's state blocks (the compensated stepper adds ξ after them).
FAST_STATE = ("z1", "z2", "z3", "z4", "x2f", "x3f", "x4f")
#: The law's cut signals and rigid-body terms, in the order they are filled: a stage per run
#: of signals, a Pinocchio call per term; ``u_applied`` is the loop's (set after the law),
#: the terms after it feed the state's rates.
FAST_FILLED = ("s1", "x2_bar", "x2f_dot", "w_c", "x3f_dot", "x4f_dot", "u", "u_applied", "w_o")
#: Blocks of the DSC's fast path: state, measurement, reference sample, filled blocks.
FAST_COLUMNS = (*FAST_STATE, "q", "qm", "q_d", "v_d", *FAST_FILLED)


def fast_columns(compensated: bool = False) -> tuple[str, ...]:
    """The fast path's blocks: :data:`FAST_COLUMNS`, with ξ in the state and w_x last if
    ``compensated``."""
    if not compensated:
        return FAST_COLUMNS
    return (*FAST_STATE, "xi1", "xi2", "xi3", "xi4", *FAST_COLUMNS[len(FAST_STATE) :], "w_x")


class Stage(NamedTuple):
    """One compiled stage of the fast path: rows ``names`` filled into X's blocks from
    ``first`` on (row i = rows[i] X / div[i], reading only the blocks before it), then the
    inputs of the rigid-body ``terms`` (their velocity and third argument, in order)."""

    names: tuple[str, ...]
    first: int
    rows: np.ndarray  # (len(names) n, (first + len(names)) n)
    div: np.ndarray  # (len(names), n)
    terms: tuple[str, ...]
    inputs: np.ndarray  # (k n, (first + len(names)) n)


class FastProgram(NamedTuple):
    """The fast path's program (:func:`fast_path_program`)."""

    layout: law.ColumnLayout
    stages: tuple[Stage, ...]
    E: np.ndarray  # the state's rates over the whole layout


def _stage(forms: law.LawForms, names: list[str], terms: tuple[str, ...]) -> Stage:
    lay = forms.layout
    first = lay.index(names[0]) if names else lay.index(terms[0])
    if tuple(names) != lay.cols[first : first + len(names)]:
        raise ValueError(f"a stage's rows {names} must be consecutive blocks")
    width = (first + len(names)) * lay.n
    pad = lambda f: np.pad(f, ((0, 0), (0, width - f.shape[1])))  # noqa: E731
    rows = [pad(lay.reads_only(forms.num[k], first + i)) for i, k in enumerate(names)]
    inputs = [lay.reads_only(forms.value[a], first + len(names))
              for t in terms for a in law.RIGID_BODY_TERMS[t][1:] if a is not None]  # fmt: skip
    return Stage(tuple(names), first, np.vstack(rows or [np.zeros((0, width))]),
                 np.array([forms.div[k] for k in names]).reshape(len(names), lay.n),
                 terms, np.vstack(inputs or [np.zeros((0, width))]))  # fmt: skip


def fast_path_program(gains: Gains, robot: FlexibleJointRobot,
                      compensation: np.ndarray | None = None) -> FastProgram:  # fmt: skip
    """The real-time fast path's stages over :func:`fast_columns`, from the one description of
    the law (:func:`fjrobots.control.law.law_forms`): the law's filled blocks in order, a
    stage per run of signals and the inputs of the rigid-body term after it; the last stage
    also feeds the rates' terms (after ``u_applied``). ``E``: the rates of w."""
    cols = fast_columns(compensation is not None)
    forms = law.law_forms(law.ColumnLayout(robot.n, cols), gains, robot, compensation)
    loop = cols.index("u_applied")
    stages, run = [], []
    for name in cols[cols.index("s1") : loop]:
        if name in law.RIGID_BODY_TERMS:
            stages.append(_stage(forms, run, (name,)))
            run = []
        else:
            run.append(name)
    stages.append(_stage(forms, run, cols[loop + 1 :]))
    rates = law.OBSERVER_RATES + law.FILTER_RATES
    rates += law.COMPENSATION_RATES if compensation is not None else ()
    return FastProgram(forms.layout, tuple(stages), forms.stack(rates))


class _FastPath:
    """Preallocated buffers and compiled stages of one :class:`RealTimeDSC` ("euler" or
    "semi-implicit").

    X holds the blocks of :func:`fast_columns`; the law at a sample is the reference into X,
    then each stage of :func:`fast_path_program` (a compiled kernel,
    :func:`~fjrobots.control.kernels.rt_stage`) followed by its Pinocchio call::

        [S1, x̄2, x2f'] and [v̂, a_c]     w_c = rnea(q, v̂, a_c)  (eq 24)
        [x3f', x4f', u] and [v̂, τ_o] (and Km ξ3)

    The rate of w with u_applied held: ``w_o = aba(q, v̂, τ_o)`` (eq 12) (and w_x = M^-1 Km ξ3
    by ``crba`` and a Cholesky solve, skipped while ξ3 = 0), ẇ = E X.
    """

    def __init__(self, c: RealTimeDSC) -> None:
        from fjrobots.control import kernels  # numba: imported on first use

        n = c.n
        self.n, self.K = n, kernels
        prog = fast_path_program(c.gains, c.robot, c.compensation)
        self._buffers(prog.layout.cols, 11 * n if c.compensated else 7 * n)
        self.aba, self.rnea, self.mass = c.rigid_body_calls()
        #: the compiled maps, in place: each stage's rows and inputs, then the rates' E
        self.maps = program_maps(prog, exact_observer=c.exact_observer)
        self.law_ops, self.rate_ops = [], []
        self._M = None
        for i, st in enumerate(prog.stages):
            self._add_stage(st, prog.layout.cols, self.maps[2 * i], self.maps[2 * i + 1])
        if c.exact_observer:  # z is held (set to the truth at each sample): no rate, no w_o
            self.rate_ops = []
        self.C = {"E": self.maps[-1]}
        self._reference(c.reference)
        friction = c._sampled.friction
        self.F_implicit = None if friction is None else friction.F  # None: forward Euler
        self.S, self.b = np.zeros((n, n)), np.zeros(n)

    def _buffers(self, cols: tuple[str, ...], nw: int) -> None:
        n = self.n
        X = self.X = np.zeros(len(cols) * n)
        self.blk = {k: X[i * n : (i + 1) * n] for i, k in enumerate(cols)}
        self.w = X[:nw]
        self.q, self.qm, self.q_d, self.v_d = (self.blk[k] for k in ("q", "qm", "q_d", "v_d"))
        self.u, self.u_applied = self.blk["u"], self.blk["u_applied"]
        self.iqd, self.ivd = cols.index("q_d"), cols.index("v_d")
        self.X3 = X.reshape(1, len(cols), n)
        self.dw = np.zeros(nw)

    def _add_stage(self, st: Stage, cols: tuple[str, ...], rows: np.ndarray,
                   inputs: np.ndarray) -> None:  # fmt: skip
        """The stage's kernel (its compiled ``rows`` and ``inputs``), then its Pinocchio calls
        (the law's, or after ``u_applied`` the rates')."""
        K, n = self.K, self.n
        p = np.zeros((st.inputs.shape[0] // n, n))
        self.law_ops.append(functools.partial(
            K.rt_stage, self.X3, rows, st.first, np.ascontiguousarray(st.div), inputs, p))
        k = 0
        for term in st.terms:
            alg, vel, _ = law.RIGID_BODY_TERMS[term]
            args = p[k : k + (2 if vel else 1)]
            k += len(args)
            op = self._call(alg, self.blk[term], args)
            rates = cols.index(term) > cols.index("u_applied")
            (self.rate_ops if rates else self.law_ops).append(op)

    def _call(self, alg: str, out: np.ndarray, args: np.ndarray):
        """The Pinocchio call filling ``out`` from the stage's inputs ``args``."""
        if alg == "minv":
            rhs = args[0]

            def minv() -> None:  # M^-1 rhs; exactly 0 without computing M while rhs = 0
                if rhs.any():
                    self.K.rt_minv(self.mass_now(), rhs, self.S, out)
                else:
                    out[:] = 0.0

            return minv
        fn, (a, b) = (self.aba if alg == "aba" else self.rnea), args

        def rigid() -> None:
            out[:] = fn(self.q, a, b)

        return rigid

    def mass_now(self) -> np.ndarray:
        """M(q) at the held q, computed once per step."""
        if self._M is None:
            self._M = self.mass(self.q)
        return self._M

    def _reference(self, ref: Reference) -> None:
        n = self.n
        self.reference = ref
        self.sinusoid = type(ref) is SinusoidReference
        if self.sinusoid:  # q_d = offset + A cos(ω t + φ), q̇_d = (-A ω) sin(ω t + φ)
            self.omega, self.phase, self.offset = ref.omega, ref.phase, ref.offset
            self.amp = ref.amplitude * np.ones(n)
            self.neg_amp_omega = -ref.amplitude * ref.omega * np.ones(n)

    def sample(self, t: float) -> None:
        """q_d(t), q̇_d(t) into X (the same arithmetic as SinusoidReference.sample)."""
        if self.sinusoid:
            self.K.rt_sinusoid(self.X3, t, self.omega, self.phase, self.offset, self.amp,
                               self.neg_amp_omega, self.iqd, self.ivd)  # fmt: skip
        else:
            s = self.reference.sample(t)
            self.q_d[:] = s.q
            self.v_d[:] = s.v

    def law(self, t: float) -> None:
        """The law at t with w, q, qm in X: the reference, then the stages (u into its block;
        the applied torque is the controller's to set)."""
        self.sample(t)
        for op in self.law_ops:
            op()

    def euler(self, h: float) -> None:
        """w += h ẇ, with ẇ at X (the stages must be those of X); semi-implicit: the z2
        increment through (M + h F)^-1 M (:class:`~fjrobots.control.stepper.SampledStep`)."""
        self._M = None
        for op in self.rate_ops:
            op()
        if self.F_implicit is None:
            self.K.rt_euler(self.X3, self.C["E"], h, self.dw)
            return
        M = self.mass(self.q) if self._M is None else self._M
        self.K.rt_semi_implicit(self.X3, self.C["E"], h, self.dw, M, self.F_implicit, self.S,
                                self.b)  # fmt: skip


def program_maps(prog: FastProgram, *, exact_observer: bool = False) -> list[np.ndarray]:
    """The compiled (block-diagonal, :func:`~fjrobots.control.kernels.block_diagonal`) maps
    of ``prog``: each stage's rows and inputs, then the state's rates E (the observer's rows
    zero for an ``exact_observer``)."""
    from fjrobots.control.kernels import block_diagonal

    n = prog.layout.n
    maps = [block_diagonal(m, n) for st in prog.stages for m in (st.rows, st.inputs)]
    E = prog.E.copy()
    if exact_observer:
        E[: 4 * n] = 0.0
    return [*maps, block_diagonal(E, n)]


def _mass_matrix_call(robot: FlexibleJointRobot):
    """M(q) of the nominal model: Pinocchio's crba on its own data when it is a Pinocchio
    model without mimic joints (its upper triangle is all the kernels read), else the
    backend's."""
    from fjrobots.model.rigid_body import PinocchioModel

    if isinstance(robot.rigid, PinocchioModel) and not robot.rigid.has_mimic:
        import pinocchio as pin

        model = robot.rigid.model
        return functools.partial(pin.crba, model, model.createData())
    return robot.create_dynamics().mass_matrix


def _rigid_body_calls(robot: FlexibleJointRobot):
    """(aba, rnea) of the nominal model: Pinocchio's own functions when it is a Pinocchio
    model its ABA takes (no wrapper in the hot loop), else the backend's."""
    from fjrobots.model.rigid_body import PinocchioModel

    if isinstance(robot.rigid, PinocchioModel) and not robot.rigid.has_mimic:
        import pinocchio as pin

        model = robot.rigid.model
        data = model.createData()
        return functools.partial(pin.aba, model, data), functools.partial(pin.rnea, model, data)
    dyn = robot.create_dynamics()
    return dyn.forward_dynamics, dyn.inverse_dynamics
