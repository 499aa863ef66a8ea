"""Task-space references: a path of one frame of the robot, turned into q_d(t) by inverse
kinematics.

A :class:`CartesianReference` is a joint reference (it has ``n`` and ``sample(t)``, like
:class:`~fjrobots.reference.joint.SplineReference`) built from a path of a frame (the tool, by
default the robot's last body frame):

1. **The task path** starts at the frame's pose at the start configuration ``q0`` (t = 0; by
   default the home pose, bent where the frame is singular there) and
   goes through the waypoints at their times. Each segment (a straight line, or an arc for
   :func:`circle`) is traversed with the minimum-jerk time scaling
   s(τ) = 10τ³ - 15τ⁴ + 6τ⁵, so the frame is at rest (zero velocity *and* acceleration) at
   every waypoint: the path is C² in time, with no corner the DSC's filters would have to
   round. The orientation goes from one waypoint's to the next along the geodesic
   R = R_a Exp(s Log(R_aᵀ R_b)) with the same s; by default it holds the start orientation.
2. **Inverse kinematics** (pink: a ``FrameTask`` solved as a QP with the joint-position
   limits ``ConfigurationLimit`` and the velocity limits ``VelocityLimit``, daqp) follows that
   path on a fine time grid (``dt``, default 10 ms, with every waypoint time on the grid),
   starting from ``q0``: each grid point starts from the previous solution, so the joint path
   is the continuous one from the start pose, never a jump to another IK branch. At each
   point the IK is iterated until the frame is within ``tolerance`` (1e-9 m / rad by default)
   of the task; the final residual is checked against the task through Pinocchio's forward
   kinematics, not taken from the solver.
3. **q_d(t)** is the quintic interpolating spline (scipy ``make_interp_spline``, k = 5)
   through the IK samples, with q̇_d = q̈_d = 0 at both ends: C⁴ in time, so q̇_d and q̈_d are
   continuous and exact derivatives of q_d. It is held at q0 before t = 0 and at the last
   sample after the end (continuous, since both ends are at rest).

A path the robot cannot follow is refused with one line naming the waypoint
(:class:`~fjrobots.exceptions.InvalidParameterError`): a waypoint out of reach (the IK
residual stays above the tolerance), a path that would take a joint through its limit, or a
segment too fast for a joint's velocity limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fjrobots._validation import ArrayLike, positive_scalar
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import ReferenceSample, home_pose

__all__ = ["CartesianReference", "circle", "line", "square", "task_space_series"]

#: Default IK grid step [s].
IK_DT = 0.01
#: Default task residual accepted at every IK sample [m] and [rad].
IK_TOLERANCE = 1e-9
#: Largest residual (m, rad) the path may keep (or ``tolerance`` if larger): above it the
#: waypoint is unreachable.
REACH_TOLERANCE = 1e-6
_MAX_ITER = 50

#: Most waypoints of a path, and most steps of its IK grid (its last time / dt: 10^6 steps
#: of 10 ms are about 3 hours), counted before any is solved.
MAX_WAYPOINTS = 10_000
MAX_GRID_POINTS = 1_000_000


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


@dataclass(frozen=True)
class _Segment:
    """One piece of the task path over [t0, t1], traversed with the minimum-jerk scaling.

    ``kind`` "line": p = pa + s (pb - pa); "arc": p = centre + radius (cos θ u + sin θ w),
    θ = theta0 + s * sweep. The orientation goes from Ra to Rb along the geodesic."""

    t0: float
    t1: float
    label: str
    kind: str
    pa: np.ndarray
    pb: np.ndarray
    Ra: np.ndarray
    Rb: np.ndarray
    arc: tuple | None = None  # (centre, u, w, radius, theta0, sweep)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import pinocchio as pin

        s = _min_jerk((np.asarray(t, float) - self.t0) / (self.t1 - self.t0))
        if self.kind == "line":
            p = self.pa + np.multiply.outer(s, self.pb - self.pa)
        else:
            c, u, w, r, th0, sweep = self.arc
            th = th0 + s * sweep
            p = c + r * (np.multiply.outer(np.cos(th), u) + np.multiply.outer(np.sin(th), w))
        rel = pin.log3(self.Ra.T @ self.Rb)
        R = np.array([self.Ra @ pin.exp3(si * rel) for si in np.atleast_1d(s)])
        return p, R


def _rotation(value, k: int) -> np.ndarray:
    """A rotation from roll-pitch-yaw (3,) [rad] or a 3x3 matrix."""
    import pinocchio as pin

    a = np.asarray(value, dtype=float)
    if a.shape == (3,):
        return pin.rpy.rpyToMatrix(a)
    if a.shape == (3, 3) and np.allclose(a.T @ a, np.eye(3), atol=1e-9) and np.linalg.det(a) > 0:
        return a
    raise InvalidParameterError(
        f"orientation of waypoint {k} must be roll, pitch, yaw [rad] or a rotation matrix; "
        f"got {a.tolist()}."
    )


def _pinocchio_model(robot):
    """The ``pin.Model`` of a FlexibleJointRobot or PinocchioModel."""
    rigid = getattr(robot, "rigid", robot)
    model = getattr(rigid, "model", None)
    if model is None or not hasattr(model, "frames"):
        raise InvalidParameterError(
            f"a Cartesian reference needs a Pinocchio model of the robot (its kinematics); "
            f"{type(rigid).__name__} has none. Load the robot from a URDF (load_robot)."
        )
    return rigid, model


def _default_frame(model) -> str:
    """The robot's last body frame (the tool, if the URDF names one last)."""
    import pinocchio as pin

    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    return bodies[-1]


class CartesianReference:
    """A joint reference q_d(t) that moves one frame of the robot along a task path.

    The path starts at the frame's pose at ``q0`` at t = 0 and reaches ``waypoints[k]`` at
    ``times[k]``; see the module docstring for how it is made smooth and followed.

    Args:
        robot: A :class:`~fjrobots.model.plant.FlexibleJointRobot` or
            :class:`~fjrobots.model.rigid_body.PinocchioModel` (its Pinocchio kinematics).
        waypoints: Frame positions [m], (K, 3), in the world frame, or offsets from the start
            position if ``relative``.
        times: When each waypoint is reached [s], (K,), strictly increasing, > 0 (a first
            waypoint at t = 0 must be the start position and is then dropped).
        frame: Name of the frame to move; default the last body frame of the model.
        orientations: Per waypoint, roll-pitch-yaw [rad] (3,) or a rotation matrix (3, 3),
            world frame; default: hold the start orientation.
        position_only: Leave the orientation free (for robots with fewer than 6 joints).
        relative: ``waypoints`` are offsets from the start position [m].
        q0: Start configuration [rad], (n,); default the home pose (limit midpoints), or,
            where the frame is singular there, a bent pose (:meth:`_start`).
        dt: IK grid step [s]. tolerance: task residual per IK sample [m, rad].

    Raises:
        InvalidParameterError: malformed input, an unknown frame, or a path the robot cannot
            follow (one line naming the waypoint).
    """

    def __setattr__(self, name, value) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"a CartesianReference is immutable; cannot set {name!r}.")
        object.__setattr__(self, name, value)

    def __init__(
        self,
        robot,
        *,
        waypoints: ArrayLike,
        times: ArrayLike,
        frame: str | None = None,
        orientations: Sequence | None = None,
        position_only: bool = False,
        relative: bool = False,
        q0: ArrayLike | None = None,
        dt: float = IK_DT,
        tolerance: float = IK_TOLERANCE,
    ) -> None:
        P = np.array(waypoints, dtype=float)
        t = np.array(times, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or t.shape != (P.shape[0],) or P.shape[0] < 1:
            raise InvalidParameterError(
                f"a Cartesian path needs K >= 1 waypoints [x, y, z] (K, 3) and K times; got "
                f"waypoints {P.shape} and times {t.shape}."
            )
        span = float(np.max(t, initial=0.0)) / positive_scalar(dt, "dt")
        if P.shape[0] > MAX_WAYPOINTS or (np.isfinite(span) and span > MAX_GRID_POINTS):
            raise InvalidParameterError(
                f"a Cartesian path of {P.shape[0]:,} waypoints over {span:.3g} steps of dt; the "
                f"IK solves at most {MAX_WAYPOINTS:,} waypoints and {MAX_GRID_POINTS:,} steps "
                "(split the path, or lengthen dt).")  # fmt: skip
        rots = None
        if orientations is not None:
            if position_only:
                raise InvalidParameterError("orientations do not apply with position_only=True.")
            if len(orientations) != P.shape[0]:
                raise InvalidParameterError(
                    f"{len(orientations)} orientations for {P.shape[0]} waypoints; give one "
                    "per waypoint."
                )
            rots = [_rotation(o, k + 1) for k, o in enumerate(orientations)]
        self._setup(robot, frame, q0, position_only, dt, tolerance)
        p0, R0 = self._start_pose()
        if relative:
            P = P + p0
        segs = self._line_segments(P, t, rots, p0, R0)
        self._finish(segs)

    # -- construction -------------------------------------------------------------------

    def _setup(self, robot, frame, q0, position_only, dt, tolerance) -> None:
        import pinocchio as pin

        rigid, model = _pinocchio_model(robot)
        self._model = pin.Model(model)
        self._data = self._model.createData()
        self.frame = _default_frame(model) if frame is None else str(frame)
        if not self._model.existFrame(self.frame):
            names = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            raise InvalidParameterError(
                f"frame {self.frame!r} is not in the robot; its body frames are: "
                f"{', '.join(names)}."
            )
        self._fid = self._model.getFrameId(self.frame)
        n = self._model.nv
        self.position_only = bool(position_only)
        q0 = self._start(home_pose(rigid)) if q0 is None else np.array(q0, dtype=float).reshape(-1)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise InvalidParameterError(f"q0 must be {n} finite joint positions [rad].")
        lo, hi = self._model.lowerPositionLimit, self._model.upperPositionLimit
        out = np.flatnonzero((q0 < lo) | (q0 > hi))
        if out.size:
            i = int(out[0])
            raise InvalidParameterError(
                f"q0 puts joint {self._model.names[i + 1]!r} at {q0[i]:g}, outside its limits "
                f"[{lo[i]:g}, {hi[i]:g}]."
            )
        self.q0 = q0
        self.dt = positive_scalar(dt, "dt")
        self.tolerance = positive_scalar(tolerance, "tolerance")

    def _fk(self, q: np.ndarray):
        import pinocchio as pin

        pin.framesForwardKinematics(self._model, self._data, q)
        M = self._data.oMf[self._fid]
        return M.translation.copy(), M.rotation.copy()

    def _start_pose(self):
        return self._fk(self.q0)

    def _conditioning(self, q: np.ndarray, rank: int | None = None) -> float:
        """sigma_rank / sigma_1 of the frame's Jacobian at ``q`` (its position rows with
        ``position_only``); ``rank`` None: the Jacobian's rank at ``q`` instead (as a
        float)."""
        import pinocchio as pin

        J = pin.computeFrameJacobian(self._model, self._data, q, self._fid,
                                     pin.LOCAL_WORLD_ALIGNED)[:3 if self.position_only else 6]
        s = np.linalg.svd(J, compute_uv=False)
        if rank is None:
            return float(np.sum(s > 1e-9 * s[0]))
        return float(s[rank - 1] / s[0])

    def _start(self, home: np.ndarray) -> np.ndarray:
        """The default start pose: the home pose (limit midpoints), unless the frame is near a
        singularity there (sigma_r < 1e-3 sigma_1 of its Jacobian, r its rank at a random
        pose: a stretched-out or straight-up arm, where a path's first step needs an
        unbounded joint speed); then the best-conditioned of the home pose bent by
        ±min(a, a quarter of the range) on each joint (the first 8), a = 0.5, 1, 1.5 rad."""
        import itertools

        lo, hi = self._model.lowerPositionLimit, self._model.upperPositionLimit
        generic = np.random.default_rng(0).uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
        rank = int(self._conditioning(generic))
        if self._conditioning(home, rank) > 1e-3:
            return home
        k = min(home.size, 8)
        bends = [np.array(signs) * np.minimum(a, 0.25 * (hi - lo))[:k] for a in (0.5, 1.0, 1.5)
                 for signs in itertools.product((-1.0, 1.0), repeat=k)]  # fmt: skip
        poses = [np.concatenate([home[:k] + b, home[k:]]) for b in bends]
        return max(poses, key=lambda q: self._conditioning(q, rank))

    def _line_segments(self, P, t, rots, p0, R0) -> list[_Segment]:
        if not np.all(np.isfinite(P)) or not np.all(np.isfinite(t)):
            raise InvalidParameterError("waypoints and times must be finite numbers.")
        if rots is None:
            rots = [R0] * P.shape[0]
        if t[0] == 0.0:  # a first waypoint at t = 0 is the start itself
            gap = float(np.linalg.norm(P[0] - p0))
            if gap > REACH_TOLERANCE:
                raise InvalidParameterError(
                    f"waypoint 1 at t = 0 s is {gap * 1e3:.4g} mm from the frame's start "
                    f"position {np.round(p0, 4).tolist()}; the path starts there at t = 0, so "
                    "give waypoint 1 a later time (or start the robot there with q0)."
                )
            P, t, rots, first = P[1:], t[1:], rots[1:], 2
        else:
            first = 1
        if t.size == 0:
            raise InvalidParameterError("the path needs a waypoint after t = 0.")
        if not t[0] > 0:
            raise InvalidParameterError(f"waypoint times must be > 0; got {t[0]:g} s.")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = int(bad[0]) + first
            raise InvalidParameterError(
                f"waypoint times must increase strictly; waypoint {k + 1} (t = "
                f"{t[k - first + 1]:g} s) does not come after waypoint {k} (t = "
                f"{t[k - first]:g} s)."
            )
        segs, pa, Ra, ta = [], p0, R0, 0.0
        for k in range(t.size):
            label = f"waypoint {k + first} {(np.round(P[k], 4) + 0.0).tolist()} (t = {t[k]:g} s)"
            segs.append(_Segment(ta, float(t[k]), label, "line", pa, P[k], Ra, rots[k]))
            pa, Ra, ta = P[k], rots[k], float(t[k])
        return segs

    def _finish(self, segs: list[_Segment]) -> None:
        from scipy.interpolate import make_interp_spline

        self._segments = tuple(segs)
        grid, owner = self._grid()
        q = self._solve(grid, owner)
        zero = np.zeros(q.shape[1])
        bc = ([(1, zero), (2, zero)], [(1, zero), (2, zero)])
        self._spline = make_interp_spline(grid, q, k=5, bc_type=bc, axis=0)
        self._pieces = _Pieces(self._spline)
        self._t_end = float(grid[-1])
        self._grid_t, self._grid_q = grid, q
        self._check_limits(grid, owner)
        self.q0.setflags(write=False)
        self._frozen = True

    def _grid(self):
        """IK sample times: every segment split into steps <= dt, waypoint times included;
        ``owner[i]`` is the segment sample i belongs to."""
        ts, owner = [np.array([0.0])], [np.array([0])]
        for k, sg in enumerate(self._segments):
            m = max(2, int(np.ceil((sg.t1 - sg.t0) / self.dt)))
            ts.append(np.linspace(sg.t0, sg.t1, m + 1)[1:])
            owner.append(np.full(m, k))
        return np.concatenate(ts), np.concatenate(owner)

    def task_pose(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The desired frame position [m] (N, 3) and rotation (N, 3, 3) at times t [s]
        (held at the start before 0 and at the last waypoint after the end)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p, R = np.empty((t.size, 3)), np.empty((t.size, 3, 3))
        tc = np.clip(t, 0.0, self._segments[-1].t1)
        ends = np.array([sg.t1 for sg in self._segments])
        k = np.minimum(np.searchsorted(ends, tc, side="left"), len(ends) - 1)
        for j in np.unique(k):
            m = k == j
            p[m], R[m] = self._segments[j].at(tc[m])
        return p, R

    def _residual(self, q, p, R) -> tuple[float, float]:
        import pinocchio as pin

        pf, Rf = self._fk(q)
        ang = 0.0 if self.position_only else float(np.linalg.norm(pin.log3(R.T @ Rf)))
        return float(np.linalg.norm(pf - p)), ang

    def _solve(self, grid: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """pink differential IK along the task path, warm-started sample to sample."""
        import pink
        import pinocchio as pin
        from pink.exceptions import NoSolutionFound
        from pink.limits import ConfigurationLimit, VelocityLimit

        model = self._model
        P, R = self.task_pose(grid)
        task = pink.FrameTask(self.frame, position_cost=1.0,
                              orientation_cost=0.0 if self.position_only else 1.0)  # fmt: skip
        limits = [ConfigurationLimit(model, config_limit_gain=0.5), VelocityLimit(model)]
        conf = pink.Configuration(model, model.createData(), self.q0)
        out = np.empty((grid.size, model.nv))
        out[0] = self.q0
        for i in range(1, grid.size):
            h = grid[i] - grid[i - 1]
            task.set_target(pin.SE3(R[i], P[i]))
            e_p, e_r = self._residual(conf.q, P[i], R[i])
            for _ in range(_MAX_ITER):
                try:
                    v = pink.solve_ik(conf, [task], h, solver="daqp", damping=1e-12,
                                      limits=limits, safety_break=False)  # fmt: skip
                except NoSolutionFound:  # the limits leave no feasible step: stuck
                    break
                conf.update(conf.integrate(v, h))
                e_p, e_r = self._residual(conf.q, P[i], R[i])
                if e_p <= self.tolerance and e_r <= self.tolerance:
                    break
            if max(e_p, e_r) > max(REACH_TOLERANCE, self.tolerance):
                self._refuse(owner[i], grid[i], conf.q, e_p, e_r)
            out[i] = conf.q
        return out

    def _joints_at_limit(self, q: np.ndarray, margin: float = 1e-3) -> list[str]:
        lo, hi = self._model.lowerPositionLimit, self._model.upperPositionLimit
        near = (q - lo <= margin * (hi - lo)) | (hi - q <= margin * (hi - lo))
        return [self._model.names[int(i) + 1] for i in np.flatnonzero(near)]

    def _refuse(self, k: int, t: float, q, e_p: float, e_r: float) -> None:
        sg = self._segments[k]
        at_limit = self._joints_at_limit(q)
        miss = f"{e_p * 1e3:.3g} mm" + ("" if self.position_only else f", {e_r:.3g} rad")
        if at_limit:
            raise InvalidParameterError(
                f"the path to {sg.label} goes through the limit of joint(s) "
                f"{', '.join(at_limit)} at t = {t:.4g} s (frame {self.frame!r} {miss} off the "
                "path); move the waypoint, or start from another q0."
            )
        raise InvalidParameterError(
            f"{sg.label} is out of reach of frame {self.frame!r}: the IK ends {miss} from the "
            f"path at t = {t:.4g} s (the start pose q0 = {np.round(self.q0, 3).tolist()}); move "
            "the waypoint closer, start from another q0 (q0=..., a scenario's [reference] q0)"
            + (", or set position_only." if not self.position_only else ".")
        )

    def _check_limits(self, grid, owner) -> None:
        """q_d and q̇_d inside the position and velocity limits, between the samples too."""
        fine = np.concatenate([grid, (grid[1:] + grid[:-1]) / 2])
        own = np.concatenate([owner, owner[1:]])
        s = self.sample(fine)
        m = self._model
        lo, hi, vmax = m.lowerPositionLimit, m.upperPositionLimit, m.velocityLimit
        bad_q = (s.q < lo - 1e-9) | (s.q > hi + 1e-9)
        has_v = np.isfinite(vmax) & (vmax > 0)
        bad_v = has_v & (np.abs(s.v) > np.where(has_v, vmax, np.inf))
        for bad, what in ((bad_q, "position"), (bad_v, "velocity")):
            if bad.any():
                i, j = np.argwhere(bad)[np.argmin(fine[np.argwhere(bad)[:, 0]])]
                sg = self._segments[own[i]]
                val = s.q[i, j] if what == "position" else s.v[i, j]
                lim = f"[{lo[j]:g}, {hi[j]:g}]" if what == "position" else f"±{vmax[j]:g}"
                fix = ("move the waypoint" if what == "position"
                       else "give the waypoint a later time")  # fmt: skip
                raise InvalidParameterError(
                    f"the path to {sg.label} takes joint {m.names[int(j) + 1]!r} to {what} "
                    f"{val:.4g} at t = {fine[i]:.4g} s, outside its limits {lim}; {fix}."
                )

    # -- the Reference protocol ---------------------------------------------------------

    @property
    def n(self) -> int:
        return self._model.nv

    @property
    def t_end(self) -> float:
        """Time of the last waypoint [s]; q_d is held after it."""
        return self._t_end

    @property
    def segments(self) -> tuple[str, ...]:
        """What each piece of the path goes to, in order."""
        return tuple(sg.label for sg in self._segments)

    @property
    def ik_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The IK grid times [s] (M,) and joint solutions [rad] (M, n) q_d interpolates."""
        return self._grid_t.copy(), self._grid_q.copy()

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        if isinstance(t, (float, int)) or np.ndim(t) == 0:  # the integrator's call: one time
            t = float(t)
            end = self._t_end
            return self._pieces.at(min(max(t, 0.0), end), 0.0 <= t <= end)
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self._t_end)
        inside = ((t >= 0.0) & (t <= self._t_end))[..., None]
        sp = self._spline
        return ReferenceSample(
            q=sp(tc),
            v=np.where(inside, sp(tc, 1), 0.0),
            a=np.where(inside, sp(tc, 2), 0.0),
        )

    # -- task-space view of a run -------------------------------------------------------

    def frame_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame position [m] (N, 3) and rotation (N, 3, 3) for configurations q (N, n)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        p, R = np.empty((q.shape[0], 3)), np.empty((q.shape[0], 3, 3))
        for i, qi in enumerate(q):
            p[i], R[i] = self._fk(qi)
        return p, R

    def task_series(self, t: np.ndarray, q: np.ndarray) -> dict:
        """The frame's position p [m] (N, 3) at q (N, n), the desired p_d (N, 3), and the
        orientation error angle |Log(R_dᵀ R)| [rad] (N,) (zero with position_only)."""
        import pinocchio as pin

        p, R = self.frame_pose(q)
        p_d, R_d = self.task_pose(t)
        if self.position_only:
            ang = np.zeros(p.shape[0])
        else:
            ang = np.array([np.linalg.norm(pin.log3(a.T @ b)) for a, b in zip(R_d, R)])
        return {"frame": self.frame, "p": p, "p_d": p_d, "angle_error": ang}


class _Pieces:
    """The quintic spline as polynomial pieces, evaluated at one time with a bisection and one
    (3, 6) @ (6, n) product: q, q̇, q̈ in a few µs (the spline's own call costs ~70 µs, most of
    a run's time when the integrator samples it at every evaluation). Piece i is the Taylor
    expansion of the spline at its left knot x_i, exact for a quintic: c_m = q^(m)(x_i) / m!."""

    def __init__(self, spline) -> None:
        from math import factorial

        knots = np.unique(spline.t[spline.k : -spline.k])  # breakpoints, first to last
        x = knots[:-1]
        c = np.stack([spline(x, nu=m) / factorial(m) for m in range(spline.k + 1)], axis=1)
        self.x = x.tolist()
        self.c = np.ascontiguousarray(c)  # (M, 6, n): the powers 0..5 of t - x_i

    def at(self, t: float, inside: bool) -> ReferenceSample:
        from bisect import bisect_right

        i = min(max(bisect_right(self.x, t) - 1, 0), len(self.x) - 1)
        h = t - self.x[i]
        h2, h3 = h * h, h * h * h
        P = np.array([[1.0, h, h2, h3, h3 * h, h3 * h2],
                      [0.0, 1.0, 2 * h, 3 * h2, 4 * h3, 5 * h3 * h],
                      [0.0, 0.0, 2.0, 6 * h, 12 * h2, 20 * h3]])  # fmt: skip
        if not inside:
            P[1:] = 0.0
        q, v, a = P @ self.c[i]
        return ReferenceSample(q=q, v=v, a=a)


def task_space_series(reference, t: np.ndarray, q: np.ndarray) -> dict:
    """:meth:`CartesianReference.task_series` of a Cartesian reference; ``{}`` otherwise."""
    fn = getattr(reference, "task_series", None)
    return fn(np.asarray(t, float), np.asarray(q, float)) if callable(fn) else {}


# ----------------------------------------------------------------------------------------
# Helpers: line, circle, square
# ----------------------------------------------------------------------------------------


def line(robot, *, to: ArrayLike, duration: float, relative: bool = True, **kw
         ) -> CartesianReference:  # fmt: skip
    """A straight line of the frame from its start position to ``to`` [m] (an offset if
    ``relative``, default) in ``duration`` [s], at rest at both ends. Other keywords as
    :class:`CartesianReference` (frame, q0, position_only...)."""
    duration = positive_scalar(duration, "duration")
    return CartesianReference(robot, waypoints=[to], times=[duration], relative=relative, **kw)


def square(robot, *, side: float, duration: float, plane: str = "xy", **kw
           ) -> CartesianReference:  # fmt: skip
    """A square of ``side`` [m] traced once in ``duration`` [s] by waypoints: from the start
    position along the first axis of ``plane`` ("xy", "yz", "xz", or a sign-prefixed pair such
    as "x-y"), then the second, back, and home; a quarter of the time per side, at rest at the
    corners."""
    side = positive_scalar(side, "side")
    duration = positive_scalar(duration, "duration")
    a, b = _plane_axes(plane)
    corners = [side * a, side * (a + b), side * b, 0 * a]
    times = duration * np.arange(1, 5) / 4
    return CartesianReference(robot, waypoints=corners, times=times, relative=True, **kw)


def _plane_axes(plane: str) -> tuple[np.ndarray, np.ndarray]:
    axes, sign, out = {"x": 0, "y": 1, "z": 2}, 1.0, []
    for ch in str(plane):
        if ch in "+-":
            sign = -1.0 if ch == "-" else 1.0
        elif ch in axes:
            e = np.zeros(3)
            e[axes[ch]] = sign
            out.append(e)
            sign = 1.0
        else:
            out = []
            break
    if len(out) != 2 or abs(out[0] @ out[1]) > 0:
        raise InvalidParameterError(
            f"plane {plane!r} must name two different axes, e.g. 'xy', 'yz', 'x-z'."
        )
    return out[0], out[1]


def circle(robot, *, radius: float, duration: float, plane: str = "xy", turns: float = 1.0,
           frame: str | None = None, q0: ArrayLike | None = None, position_only: bool = False,
           dt: float = IK_DT, tolerance: float = IK_TOLERANCE) -> CartesianReference:  # fmt: skip
    """A circle of ``radius`` [m] through the frame's start position, in ``plane`` (the
    centre is ``radius`` along the plane's first axis), ``turns`` times in ``duration`` [s]
    with the minimum-jerk scaling of the angle (at rest at both ends); orientation held."""
    radius = positive_scalar(radius, "radius")
    duration = positive_scalar(duration, "duration")
    turns = positive_scalar(turns, "turns")
    u, w = _plane_axes(plane)
    ref = CartesianReference.__new__(CartesianReference)
    ref._setup(robot, frame, q0, position_only, dt, tolerance)
    p0, R0 = ref._start_pose()
    centre = p0 + radius * u
    arc = (centre, u, w, radius, np.pi, -2 * np.pi * turns)
    label = f"the circle of radius {radius:g} m about {np.round(centre, 4).tolist()}"
    ref._finish([_Segment(0.0, duration, label, "arc", p0, p0, R0, R0, arc)])
    return ref
