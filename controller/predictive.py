"""The predictive controller: a plan over a horizon of about a second, re-solved every few control steps and
followed by the one-step QP at 1 kHz.

One step of the paper's QP cannot see a trap coming: it holds a link at ``D = d`` while tracking drives the joints
into their limits, and then no motion is left. The plan looks ahead. Every ``replan_steps`` control steps it solves
one QP over ``N`` intervals of piecewise-constant joint accelerations (a real-time iteration of sequential QP: the
kinematics are linearised about the previous plan, shifted):

- the joints' angle and velocity limits at every knot, their acceleration limits on every interval;
- every link at least ``d`` plus a margin from every obstacle at every knot, with the obstacles' positions
  predicted by a :class:`Predictor` (by default extrapolated from their position, velocity and acceleration now,
  never their future path); the margin is a share of how far the obstacle is predicted to move;
- the distance rows are soft (DAQP's soft constraints, each with its own violation, weighed far above the rest),
  so that a plan always exists; the joint rows are hard; a plan that cannot keep them is compared with two escape
  plans that care little for the path, and the one that keeps the distances best is followed;
- the cost: the tip on the path (weighted), joints kept out of a band near their limits while a moving obstacle is
  near, the pose drawn to ``q_home`` (repetitive motion), small accelerations, and a small joint velocity at the
  horizon's end.

Tracking is a cost in the plan, not a constraint: when the distances over the horizon need it, the plan gives up
the path, and the 1 kHz loop follows the plan's tip (blended in over ``blend_time``) until the plan's tip is back
on the path. In between, the path is tracked exactly, as by the reactive controller, and the plan sets the arm's
redundant motion: the 1 kHz QP minimises ``|ddq - ddq_plan|^2`` with ``ddq_plan`` the plan's acceleration plus a
PD term towards the plan's joint trajectory. Its joint bounds and obstacle rows are the reactive controller's, so
every guarantee of that controller holds here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from armsim.controller.controller import Controller
from armsim.controller.errors import InvalidParameterError
from armsim.controller.geometry import _nearest_points
from armsim.controller.kinematics import PlanarChain, _forward, point_jacobian_into
from armsim.controller.params import Params, check_numbers
from armsim.controller.routes import Route, RouteSearch, search_route
from armsim.controller.solvers.base import Solver
from armsim.controller.terms.bicriteria import bicriteria_objective
from armsim.controller.workspace import INFINITE_BOUND, build_step

#: The refuge search's check step along the predicted course [s], the time from which a pose to wait at must keep
#: clear [s] (at most half the course), and how many of the clearest poses are tried through each via.
REFUGE_STEP = 0.1
REFUGE_SETTLE = 2.0
REFUGE_FAR = 8
#: What the refuge's check holds the plan against the course with, past the plan's end: its last pose held, or
#: the path tracked on from it (:meth:`Linearizer.track`).
REFUGE_CHECKS = ("held", "tracking")


@dataclass(frozen=True)
class HorizonSettings:
    """The plan's parameters.

    Attributes:
        horizon: how far the plan looks ahead [s].
        intervals: number of intervals of constant joint acceleration over the horizon.
        replan_steps: control steps between two plans.
        margin: clearance planned over ``d`` at every knot [m] (besides the prediction's own margin).
        spread: an extrapolated obstacle may be off by this share of the distance it is predicted to move: each
            knot's clearance grows by it (a static obstacle's prediction has no margin; an exact predictor none).
        detection: distance rows only where a link is closer than ``d + detection`` to an obstacle [m].
        band: joints beyond ``|q| > band`` are pushed back towards it [rad].
        tracking_weight: weight of the tip's distance from the path, per knot [1/m^2].
        cornered_tracking_weight: the tracking weight while the band's term is on (a joint near its limit and a
            moving obstacle near) [1/m^2], if lower: a cornered arm trades the path for a way out. With the full
            weight, a slow obstacle herded the arm into its limits in 12 of 1000 one-obstacle episodes (seeds 0 to
            4) with DAQP; see docs/lab_notes/safety_archive.md.
        band_weight: weight of a joint's excursion past ``band`` [1/rad^2].
        posture_weight: weight of ``q - q_home`` [1/rad^2].
        acceleration_weight: weight of the accelerations [s^4/rad^2].
        proximal_weight: weight of the change of the accelerations from the plan linearised about [s^4/rad^2]:
            a trust region, without which successive linearisations can alternate between two plans, each
            keeping the linearised distances and breaking the true ones.
        terminal_weight: weight of the joint velocity at the horizon's end [s^2/rad^2].
        softness, distance_scale: the distance rows are DAQP's soft constraints, each row scaled by
            ``distance_scale`` [1/m], so that a violation ``v`` [m] of one costs ``(distance_scale v)^2 / (2 softness)``
            (a millimetre as much as 3 cm of tracking error). Each row has its own violation: one shared slack
            let a single impossible row far ahead loosen every other row by as much, and a heavy slack weight
            made DAQP's Hessian so ill-conditioned that it cycled for thousands of iterations.
        follow_stiffness: stiffness of the 1 kHz loop's pull towards the plan's joint trajectory [1/s^2]
            (critically damped).
        give_up: the 1 kHz loop follows the plan's tip once the plan leaves the path by more than this within the
            next ``give_up_window`` [m].
        give_up_window: see ``give_up`` [s].
        blend_time: time to blend between the path and the plan's tip [s].
        first_iterations: linearisation passes of the first plan.
        iterations: linearisation passes of every later plan.
        escape: when a plan cannot keep its distances (its slack above ``escape_slack`` [m]), solve two escape
            plans with the tracking weight cut to ``escape_tracking_weight`` [1/m^2] (``escape_iterations``
            linearisation passes each), one from the plan's own accelerations, one from none and without the
            proximal term, and follow whichever of the three keeps the distances best. A sequential QP is local:
            the way out may lie in another basin than the plan that tracks. On the default sweep (seed 0, 200
            episodes, network) the escapes took the collisions from 62 to 47; see docs/lab_notes/safety_archive.md.
        escape_hold: after an escape is followed, the plans of the next ``escape_hold`` [s] keep the escape's
            tracking weight: an escape followed for one plan and dropped at the next (whose tracking pulls the arm
            back towards the obstacles) was often no escape at all.
        buffer, buffer_weight: a link closer than ``d + buffer`` [m] to a moving obstacle at a knot costs the
            square of its shortfall times ``buffer_weight`` [1/m^2] (the tracking weight's units: a centimetre of
            room as much as a centimetre of the path), so that the arm does not ride the safety boundary while a
            moving obstacle herds it, but keeps room to move away. A static obstacle does not close in, and costs
            nothing.
        route, route_durations, route_weight: a joint-space route for the plan to follow from the run's start
            (:class:`~controller.routes.Route`: the poses ``route`` [rad] joined by legs of ``route_durations``
            [s]), each knot's angles drawn to the route's with ``route_weight`` [1/rad^2], tracking weighed as in
            an escape; the distance rows stay. Empty: none. The certifier's route witness sets it
            (:mod:`~sim.stress.routes`): a controller does not know the obstacles' future to find one.
        refuge: a global way out, where the plan and its escapes are local. At every plan while an obstacle moves,
            the plan (then the path tracked on from its last pose: ``refuge_check``) is checked against the
            obstacles' course predicted ``refuge_horizon`` [s] ahead from their present state
            (:func:`refuge_course`). If it comes within ``d``, joint space is searched
            (:func:`~controller.routes.search_route`: ``refuge_ends`` random poses to wait at, besides where braking
            now would stop and the refuge followed, ``refuge_vias`` to pass through) for a route from the pose now
            that keeps ``refuge_margin`` [m] more than the plan continued does; if none does, a wider search joins
            every one of ``refuge_ends`` new poses straight, and its route must also keep ``d``
            (:func:`refuge_searches`). If one does, and the plan drawn to it
            keeps the distances over the horizon no worse than the tracking plan,
            the plans follow it (as they follow ``route``) until ``refuge_hold`` [s] after it arrives, unless their
            slack rises above ``refuge_slack`` [m]; then the search runs again (the refuge one of its poses), until
            the tracking plan keeps ``d + refuge_margin`` from the course. After a search that finds none, the next
            ``refuge_pause`` [s] search none (0: every plan may search; 0.2 s took the bench's five-obstacle
            median from 3.8x to above 5x real time, though some such episodes stay below,
            docs/lab_notes/safety_log.md). Off by default (on in ``--controller refuge``).
        refuge_check: what the refuge's check continues the plan with past its end (:data:`REFUGE_CHECKS`):
            ``tracking`` (the default), the path tracked on from its last pose (:meth:`Linearizer.track`: the tip
            on the path, the redundancy keeping the nearest link ``d + buffer`` away); ``held``, its last pose held
            still. A tracking arm moves on, so ``held`` also fires where none is needed (on the paper's
            circle-dynamic it takes the arm off the path by 1.5 to 1.6 m, for good); see
            docs/lab_notes/safety_archive.md.
    """

    horizon: float = 2.0
    intervals: int = 10
    replan_steps: int = 40
    margin: float = 0.0
    spread: float = 0.3
    detection: float = 0.3
    band: float = 1.2
    tracking_weight: float = 1e4
    cornered_tracking_weight: float = 300.0
    band_weight: float = 1000.0
    posture_weight: float = 0.1
    acceleration_weight: float = 1e-2
    proximal_weight: float = 0.1
    terminal_weight: float = 0.1
    softness: float = 1e-6
    distance_scale: float = 30.0
    follow_stiffness: float = 100.0
    give_up: float = 0.004
    give_up_window: float = 0.3
    blend_time: float = 0.1
    first_iterations: int = 3
    iterations: int = 1
    escape: bool = True
    escape_slack: float = 0.01
    escape_tracking_weight: float = 10.0
    escape_iterations: int = 2
    escape_hold: float = 1.0
    buffer: float = 0.05
    buffer_weight: float = 1e4
    route: tuple[tuple[float, ...], ...] = ()
    route_durations: tuple[float, ...] = ()
    route_weight: float = 1e3
    refuge: bool = False
    refuge_slack: float = 0.01
    refuge_horizon: float = 8.0
    refuge_margin: float = 0.04
    refuge_hold: float = 1.0
    refuge_ends: int = 512
    refuge_vias: int = 64
    refuge_pause: float = 0.2
    refuge_check: str = "tracking"

    def __post_init__(self) -> None:
        check_numbers(self, "horizon setting", positive=("horizon", "blend_time", "softness", "refuge_horizon"),
                      non_negative=("margin", "spread", "detection", "band", "tracking_weight",
                                    "cornered_tracking_weight", "band_weight", "posture_weight",
                                    "acceleration_weight", "proximal_weight", "terminal_weight",
                                    "distance_scale", "follow_stiffness", "give_up", "give_up_window",
                                    "escape_slack", "escape_tracking_weight", "escape_hold", "buffer",
                                    "buffer_weight", "route_weight", "refuge_slack", "refuge_margin", "refuge_hold",
                                    "refuge_pause"),
                      counts=("intervals", "replan_steps", "first_iterations", "iterations", "escape_iterations",
                              "refuge_ends", "refuge_vias"))
        if self.refuge_check not in REFUGE_CHECKS:
            raise InvalidParameterError(f"horizon setting refuge_check: one of {', '.join(REFUGE_CHECKS)}, got "
                                        f"{self.refuge_check!r}")
        if self.route and (len(self.route_durations) != len(self.route) - 1
                           or not all(isinstance(t, (int, float)) and math.isfinite(t) and t > 0
                                      for t in self.route_durations)
                           or len({len(pose) for pose in self.route}) != 1
                           or not all(isinstance(a, (int, float)) and math.isfinite(a)
                                      for pose in self.route for a in pose)):
            raise InvalidParameterError(f"horizon setting route: {len(self.route)} poses of finite angles, all of "
                                        f"one length, and {len(self.route) - 1} leg durations > 0 needed, got "
                                        f"route_durations={self.route_durations!r}")


class Predictor:
    """Predicts the obstacles' centres over the horizon from what the controller knows now.

    The default extrapolates each centre with its velocity and acceleration now:
    ``B(t + s) = B + s dB + s^2 ddB / 2``. A subclass may know more (the certifier's planner knows the true future).
    """

    #: Whether this predictor knows the obstacles' future (then the plan keeps no margin for its error).
    exact: bool = False

    def predict(self, t: float, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                ahead: np.ndarray) -> np.ndarray:
        """(N, K, 2) centres [m] at times ``t + ahead`` (N,) [s], from centres (K, 2) [m], velocities [m/s] and
        accelerations [m/s^2] at ``t``."""
        s = ahead[:, None, None]
        return pos[None] + s * vel[None] + 0.5 * s * s * acc[None]


class ConstantTurn(Predictor):
    """Extrapolates each centre along the curve its velocity and acceleration now describe: the tangential
    acceleration changes its speed (until it stops), the normal one turns its heading at a constant rate, in the
    plane of the two (in 2D or 3D).

    This is exact for an obstacle moving on a line or on a circle at constant speed, where the quadratic
    extrapolation of :class:`Predictor` leaves the circle within a fraction of a turn (at 0.2 m/s on a circle of
    0.1 m radius, 0.8 m off after 2 s). To second order in the time ahead the two agree; like it, this knows
    nothing but the present state.
    """

    def predict(self, t: float, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                ahead: np.ndarray) -> np.ndarray:
        dim = np.asarray(pos).shape[-1] if np.asarray(pos).ndim > 1 else 2
        pos, vel, acc = (np.asarray(a, dtype=float).reshape(-1, dim) for a in (pos, vel, acc))
        out = super().predict(t, pos, vel, acc, ahead)
        s = np.asarray(ahead, dtype=float)
        for k in range(pos.shape[0]):
            v0 = float(np.linalg.norm(vel[k]))
            if v0 < 1e-9:  # at rest: only the acceleration moves it
                continue
            tangent = vel[k] / v0
            a_t = float(acc[k] @ tangent)
            across_acc = acc[k] - a_t * tangent
            a_n = float(np.linalg.norm(across_acc))
            if dim == 2:  # the turn's sign, about the plane's normal
                normal = np.array([-tangent[1], tangent[0]])
                omega = float(acc[k] @ normal) / v0
            else:
                normal = across_acc / a_n if a_n > 1e-12 else np.zeros(dim)
                omega = a_n / v0
            span = np.minimum(s, -v0 / a_t) if a_t < 0 else s  # it stops where its speed would reach 0
            along, across = _turn_integral(v0, a_t, omega, span)
            out[:, k] = pos[k] + along[:, None] * tangent + across[:, None] * normal
        return out


def refuge_course(predictor: Predictor) -> Predictor:
    """What the refuge search predicts the obstacles' course with, seconds ahead: an exact predictor's future, else
    :class:`ConstantTurn` (the quadratic extrapolation runs off a circle within a fraction of a turn)."""
    return predictor if predictor.exact else ConstantTurn()


def _turn_integral(v0: float, a_t: float, omega: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The displacement ``int_0^s (v0 + a_t u) exp(i omega u) du`` [m], along and across the initial heading."""
    if abs(omega) * float(np.max(s, initial=0.0)) < 1e-6:  # straight to well below a micrometre
        return v0 * s + 0.5 * a_t * s * s, omega * (0.5 * v0 * s * s + a_t * s ** 3 / 3.0)
    e = np.exp(1j * omega * s)
    integral = v0 * (e - 1) / (1j * omega) + a_t * (s * e / (1j * omega) + (e - 1) / omega ** 2)
    return integral.real, integral.imag


@dataclass
class Plan:
    """One plan: from ``start`` [s] at the measured ``q, dq``, accelerations ``acc`` (N, n) on intervals of ``tau``.

    Attributes:
        tip_error: (N,) the plan's tip distance from the path at each knot [m] (linearised).
        slack: the plan's slack [m]: 0 when every distance over the horizon keeps its clearance.
        constrained: a distance row shapes the plan (then leaving the path is for safety, and the 1 kHz loop
            follows; otherwise the plan's tip error is only its coarser view of the path).
        ok: the QP was solved.
    """

    start: float
    q: np.ndarray
    dq: np.ndarray
    acc: np.ndarray
    tau: float
    tip_error: np.ndarray
    slack: float
    ok: bool
    constrained: bool = False

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan's joint angles, velocities and accelerations at ``t`` [s] (exact for its piecewise-constant
        accelerations; past its horizon it holds the last velocity)."""
        return _plan_state(self.q, self.dq, self.acc, self.tau, t - self.start)

    def angles(self, times: np.ndarray) -> np.ndarray:
        """(T, n) the plan's joint angles at ``times`` (T,) [s], as :meth:`state` gives them, in one compiled call."""
        out = np.empty((np.size(times), self.q.size))
        _plan_angles(self.q, self.dq, self.acc, self.tau, np.asarray(times, dtype=float) - self.start, out)
        return out


@njit(cache=True)
def _plan_state(q, dq, acc, tau, s):  # pragma: no cover - compiled
    q = q.copy()
    dq = dq.copy()
    n_int = acc.shape[0]
    for i in range(n_int):
        step = min(s, tau)
        if step <= 0.0:
            return q, dq, acc[i].copy()
        q += dq * step + 0.5 * acc[i] * step * step
        dq += acc[i] * step
        s -= step
        if s <= 0.0 and step < tau:
            return q, dq, acc[i].copy()
    q += dq * max(s, 0.0)
    return q, dq, np.zeros_like(q)


@njit(cache=True)
def _plan_angles(q, dq, acc, tau, s, out):  # pragma: no cover - compiled
    for i in range(s.size):
        out[i] = _plan_state(q, dq, acc, tau, s[i])[0]


@njit(cache=True)
def _follow_into(q, dq, acc, tau, s, lengths, w, r, dr, ddr, q_now, dq_now, kp, kd, out):  # pragma: no cover
    """The 1 kHz loop's view of the plan at ``s`` [s] after its start, into ``out`` (4, max(n, 2)): rows 0-2 the
    tracking rows' tip position, velocity and acceleration (the path's ``r, dr, ddr`` blended by ``w`` towards the
    plan's tip), row 3 the objective's target ``a_p + kp (q_p - q) + kd (dq_p - dq)``."""
    n = q.size
    q_p, dq_p, a_p = _plan_state(q, dq, acc, tau, s)
    for i in range(n):
        out[3, i] = a_p[i] + kp * (q_p[i] - q_now[i]) + kd * (dq_p[i] - dq_now[i])
    if w <= 0.0:
        for a in range(2):
            out[0, a], out[1, a], out[2, a] = r[a], dr[a], ddr[a]
        return
    _, _, points, _, centripetal = _forward(q_p, dq_p, lengths)
    jac = np.empty((2, n))
    point_jacobian_into(points, n - 1, 1.0, jac)
    for a in range(2):
        v = 0.0
        ja = 0.0
        jd = 0.0
        for j in range(n):
            v += jac[a, j] * dq_p[j]
            ja += jac[a, j] * a_p[j]
            jd += centripetal[j, a]
        out[0, a] = (1 - w) * r[a] + w * points[n, a]
        out[1, a] = (1 - w) * dr[a] + w * v
        out[2, a] = (1 - w) * ddr[a] + w * (ja + jd)


@njit(cache=True)
def _linearize(qbar, lengths, centres, ee, jac_ee, dist, grad):  # pragma: no cover - compiled
    """At each knot's joint angles ``qbar`` (N, n): the tip (N, 2), its Jacobian (N, 2, n), every link's distance to
    every predicted centre ``centres`` (N, K, 2), and its gradient in q (N, L, K, n), ``n^T J_A`` at the nearest
    point (the nearest point's motion along the link does not change D to first order)."""
    N, n = qbar.shape
    K = centres.shape[1]
    jac = np.empty((2, n))
    zero = np.zeros(n)
    for k in range(N):
        _, _, points, _, _ = _forward(qbar[k], zero, lengths)
        ee[k, 0], ee[k, 1] = points[n, 0], points[n, 1]
        point_jacobian_into(points, n - 1, 1.0, jac_ee[k])
        lam, _, distance, normal = _nearest_points(points, centres[k])
        for link in range(n):
            for o in range(K):
                dist[k, link, o] = distance[link, o]
                point_jacobian_into(points, link, lam[link, o], jac)
                for j in range(n):
                    grad[k, link, o, j] = normal[link, o, 0] * jac[0, j] + normal[link, o, 1] * jac[1, j]


@njit(cache=True, inline="always")
def _nearer(x, y, sx, sy, seg_sq, centres, best):  # pragma: no cover - compiled
    """The least of ``best`` and the centre-line distances [m] of the link from ``(x, y)`` along ``(sx, sy)``
    (``seg_sq`` its length squared) to the centres (K, 2)."""
    for k in range(centres.shape[0]):
        u = ((centres[k, 0] - x) * sx + (centres[k, 1] - y) * sy) / seg_sq
        u = min(max(u, 0.0), 1.0)
        ox, oy = x + u * sx - centres[k, 0], y + u * sy - centres[k, 1]
        dist = np.sqrt(ox * ox + oy * oy)
        if dist < best:
            best = dist
    return best


@njit(cache=True)
def _least_distances(poses, lengths, centres, far, out):  # pragma: no cover - compiled
    """``out[c]``: the least centre-line distance [m] (at most ``far``) of the planar chain's links, at the angles
    ``poses[c, t]`` (C, T, n), from the centres ``centres[t]`` (T, K, 2), over all ``t``."""
    C, T, n = poses.shape
    for c in range(C):
        best = far
        for t in range(T):
            phi, x, y = 0.0, 0.0, 0.0
            for i in range(n):
                phi += poses[c, t, i]
                sx, sy = lengths[i] * np.cos(phi), lengths[i] * np.sin(phi)
                best = _nearer(x, y, sx, sy, sx * sx + sy * sy, centres[t], best)
                x += sx
                y += sy
        out[c] = best


@njit(cache=True)
def _least_distances_held(poses, lengths, centres, far, out):  # pragma: no cover - compiled
    """As :func:`_least_distances` for poses (C, n) each held at every ``t``: each pose's links are placed once."""
    C, n = poses.shape
    T = centres.shape[0]
    base = np.empty((n, 2))
    seg = np.empty((n, 3))
    for c in range(C):
        phi, x, y = 0.0, 0.0, 0.0
        for i in range(n):
            phi += poses[c, i]
            sx, sy = lengths[i] * np.cos(phi), lengths[i] * np.sin(phi)
            base[i, 0], base[i, 1] = x, y
            seg[i, 0], seg[i, 1], seg[i, 2] = sx, sy, sx * sx + sy * sy
            x += sx
            y += sy
        best = far
        for t in range(T):
            for i in range(n):
                best = _nearer(base[i, 0], base[i, 1], seg[i, 0], seg[i, 1], seg[i, 2], centres[t], best)
        out[c] = best


@njit(cache=True)
def _tracking_step(q, error, jac, distance, gradient, want, lower, upper, most):  # pragma: no cover - compiled
    """The next pose of a tracking arm at ``q`` (n,): the tip's ``error`` (m,) [m] taken out through the damped
    least-squares inverse of its Jacobian ``jac`` (m, n); then, if the nearest of the rows ``distance`` (R,) [m]
    (gradients ``gradient`` (R, n)) is short of ``want``, its shortfall made up in the Jacobian's null space.
    The step is scaled to change no angle by more than ``most`` (n,), and the angles clipped to their limits."""
    m, n = jac.shape
    gram = jac @ jac.T + 1e-6 * np.eye(m)
    chol = _cholesky(gram)
    step = jac.T @ _cholesky_solve(chol, error)
    if distance.shape[0]:
        r = int(np.argmin(distance))
        short = want - distance[r]
        if short > 0.0:
            g = gradient[r]
            free = g - jac.T @ _cholesky_solve(chol, jac @ g)  # g's part in the null space
            size = free @ free
            if size > 1e-12:
                step = step + free * (short / size)
    scale = 1.0
    for j in range(n):
        if abs(step[j]) * scale > most[j]:
            scale = most[j] / abs(step[j])
    out = np.empty(n)
    for j in range(n):
        out[j] = min(max(q[j] + scale * step[j], lower[j]), upper[j])
    return out


@njit(cache=True)
def _cholesky(a):  # pragma: no cover - compiled
    """The lower Cholesky factor of the small symmetric positive definite ``a`` (no LAPACK needed)."""
    m = a.shape[0]
    low = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            total = a[i, j]
            for k in range(j):
                total -= low[i, k] * low[j, k]
            low[i, j] = math.sqrt(max(total, 1e-300)) if i == j else total / low[j, j]
    return low


@njit(cache=True)
def _cholesky_solve(low, b):  # pragma: no cover - compiled
    """``x`` with ``low low^T x = b``."""
    m = low.shape[0]
    y = np.empty(m)
    for i in range(m):
        total = b[i]
        for k in range(i):
            total -= low[i, k] * y[k]
        y[i] = total / low[i, i]
    x = np.empty(m)
    for i in range(m - 1, -1, -1):
        total = y[i]
        for k in range(i + 1, m):
            total -= low[k, i] * x[k]
        x[i] = total / low[i, i]
    return x


@njit(cache=True)
def _track(q, targets, lengths, centres, want, lower, upper, most, out):  # pragma: no cover - compiled
    """:meth:`Linearizer.track` for the planar chain: ``out`` (T, n)."""
    n = q.shape[0]
    K = centres.shape[1]
    zero = np.zeros(n)
    jac_ee = np.empty((2, n))
    jac = np.empty((2, n))
    distance = np.empty(n * K)
    gradient = np.empty((n * K, n))
    error = np.empty(2)
    for k in range(targets.shape[0]):
        _, _, points, _, _ = _forward(q, zero, lengths)
        point_jacobian_into(points, n - 1, 1.0, jac_ee)
        error[0], error[1] = targets[k, 0] - points[n, 0], targets[k, 1] - points[n, 1]
        lam, _, dist, normal = _nearest_points(points, centres[k])
        for link in range(n):
            for o in range(K):
                row = link * K + o
                distance[row] = dist[link, o]
                point_jacobian_into(points, link, lam[link, o], jac)
                for j in range(n):
                    gradient[row, j] = normal[link, o, 0] * jac[0, j] + normal[link, o, 1] * jac[1, j]
        q = _tracking_step(q, error, jac_ee, distance, gradient, want, lower, upper, most)
        out[k] = q


@dataclass
class Linearization:
    """The plan's kinematics about the knots' joint angles ``qbar`` (N, n), from :meth:`Linearizer.linearize`.

    Attributes:
        tip: (N, m) the tip along the tracked axes [m]. tip_jacobian: (N, m, n) its Jacobian [m/rad].
        knot, link, obstacle: (R,) the knot, link and obstacle of each distance row (only pairs closer than the
            ``within`` asked for). distance: (R,) their distances [m]. gradient: (R, n) each distance's gradient
            in ``q``, ``n^T J`` at the nearest point [m/rad].
    """

    tip: np.ndarray
    tip_jacobian: np.ndarray
    knot: np.ndarray
    link: np.ndarray
    obstacle: np.ndarray
    distance: np.ndarray
    gradient: np.ndarray


class Linearizer:
    """The arm's kinematics for the plan: what :class:`HorizonPlanner` needs of a robot. The paper's arm has the
    compiled :class:`PlanarLinearizer`; any MJCF arm has ``armsim.sim.mujoco_plan.MujocoLinearizer`` (MuJoCo's
    kinematics and geom distances: ``controller/`` imports no MuJoCo)."""

    n: int

    def linearize(self, qbar: np.ndarray, centres: np.ndarray, within: float) -> Linearization:
        """The kinematics at each knot's angles ``qbar`` (N, n), with the obstacles' centres ``centres`` (N, K, dim)
        predicted at the knots; distance rows for the pairs closer than ``within`` [m]."""
        raise NotImplementedError

    def pair_columns(self, n_obstacles: int) -> int:
        """How many obstacle columns this arm's distance rows index (:attr:`Linearization.obstacle`): the
        ``n_obstacles`` moving ones, then any the arm adds of its own (a MuJoCo arm's scene geoms and own links,
        which the plan treats as static: no prediction margin, not moving)."""
        return n_obstacles

    def tip_motion(self, q: np.ndarray, dq: np.ndarray):
        """``(tip (m,), J (m, n), Jdot dq (m,))`` of the arm at ``(q, dq)`` along its tip axes, or None where this
        linearizer has no kinematics of its own for it (the caller then asks its robot)."""
        return None

    def follow_targets(self, plan: Plan, s: float, w: float, kp: float, kd: float, q, dq, target):
        """The 1 kHz step's view of ``plan`` at ``s`` [s] after its start, from the measured ``(q, dq)``:
        ``(tracking, pull)``, the tracking rows' ``r, dr, ddr`` (3, m) blended by ``w`` from the path's ``target``
        towards the plan's tip (``target`` itself where ``w`` is 0), and the plan's acceleration plus the pull
        ``kp (q_p - q) + kd (dq_p - dq)`` towards its trajectory (n,). Needs :meth:`tip_motion`."""
        q_p, dq_p, a_p = _plan_state(plan.q, plan.dq, plan.acc, plan.tau, s)
        if w > 0.0:
            tip, jac, jdot_dq = self.tip_motion(q_p, dq_p)
            target = np.array(((1 - w) * np.asarray(target[0], dtype=float) + w * tip,
                               (1 - w) * np.asarray(target[1], dtype=float) + w * (jac @ dq_p),
                               (1 - w) * np.asarray(target[2], dtype=float) + w * (jac @ a_p + jdot_dq)), dtype=float)
        return target, a_p + kp * (q_p - q) + kd * (dq_p - dq)

    def least_distances(self, poses: np.ndarray, centres: np.ndarray, far: float = 1.0, floor: float = -np.inf,
                        rising: bool = False) -> np.ndarray:
        """(C,) each motion's least link distance [m] (at most ``far``) from the obstacles: ``poses`` (C, T, n) at
        the check times, ``centres`` (T, K, dim) the obstacles then. A value below ``floor`` [m] need only be below
        it (a motion nearer than the floor may be dropped early); with ``rising`` the floor rises to each motion's
        distance in turn, so that only the clearest motion (and any as clear) is exact: enough for an argmax. This
        one batches :meth:`linearize`, every value exact."""
        C, T, n = poses.shape
        out = np.full(C, far)
        for first in range(0, C, _BATCH):
            chunk = poses[first:first + _BATCH]
            c = chunk.shape[0]
            lin = self.linearize(np.ascontiguousarray(chunk.reshape(c * T, n)),
                                 np.ascontiguousarray(np.tile(centres, (c, 1, 1))), far)
            np.minimum.at(out, first + lin.knot // T, lin.distance)
        return out

    def least_distances_held(self, poses: np.ndarray, centres: np.ndarray, far: float = 1.0,
                             keep: int = 0) -> np.ndarray:
        """(C,) as :meth:`least_distances`, each of ``poses`` (C, n) held at every check time. With ``keep`` > 0,
        only the ``keep`` largest values need be exact (enough to rank the clearest): any other need only be below
        the ``keep``-th largest. This one makes every value exact."""
        poses = np.asarray(poses, dtype=float)
        return self.least_distances(np.repeat(poses[:, None, :], centres.shape[0], axis=1), centres, far)

    def track(self, q: np.ndarray, targets: np.ndarray, centres: np.ndarray, want: float, lower: np.ndarray,
              upper: np.ndarray, most: np.ndarray) -> np.ndarray:
        """(T, n) the poses a tracking arm moves through from ``q`` (n,), one step (:func:`_tracking_step`) per
        target: the tip to ``targets`` (T, m), the redundancy pushing the nearest link towards ``want`` [m] from
        the obstacles ``centres`` (T, K, dim); each step changes each angle by at most ``most`` (n,) [rad] and
        keeps it in ``[lower, upper]``. This one linearises each pose with :meth:`linearize`."""
        out = np.empty((targets.shape[0], q.shape[0]))
        for k in range(targets.shape[0]):
            lin = self.linearize(q[None], np.ascontiguousarray(centres[k:k + 1]), want)
            q = _tracking_step(q, targets[k] - lin.tip[0], lin.tip_jacobian[0], lin.distance, lin.gradient, want,
                               lower, upper, most)
            out[k] = q
        return out


#: Poses checked in one call of :meth:`Linearizer.linearize` by :meth:`Linearizer.least_distances` (bounds the
#: arrays' memory).
_BATCH = 64


class PlanarLinearizer(Linearizer):
    """The paper's planar chain against point obstacles (the centre-line distance), compiled."""

    def __init__(self, chain: PlanarChain):
        self.chain, self.n = chain, chain.n

    def linearize(self, qbar, centres, within) -> Linearization:
        N, n = qbar.shape
        K = centres.shape[1]
        ee, jac = np.empty((N, 2)), np.empty((N, 2, n))
        dist, grad = np.empty((N, n, K)), np.empty((N, n, K, n))
        _linearize(qbar, self.chain.link_lengths, np.ascontiguousarray(centres), ee, jac, dist, grad)
        k_idx, link_idx, o_idx = np.nonzero(dist < within)
        return Linearization(ee, jac, k_idx, link_idx, o_idx, dist[k_idx, link_idx, o_idx],
                             grad[k_idx, link_idx, o_idx])

    def least_distances(self, poses, centres, far=1.0, floor=-np.inf, rising=False):  # every value exact
        out = np.empty(poses.shape[0])
        _least_distances(np.ascontiguousarray(poses, dtype=float), self.chain.link_lengths,
                         np.ascontiguousarray(centres, dtype=float), float(far), out)
        return out

    def least_distances_held(self, poses, centres, far=1.0, keep=0):  # every value exact
        out = np.empty(poses.shape[0])
        _least_distances_held(np.ascontiguousarray(poses, dtype=float), self.chain.link_lengths,
                              np.ascontiguousarray(centres, dtype=float), float(far), out)
        return out

    def track(self, q, targets, centres, want, lower, upper, most):
        out = np.empty((targets.shape[0], self.n))
        _track(np.asarray(q, dtype=float), np.ascontiguousarray(targets, dtype=float), self.chain.link_lengths,
               np.ascontiguousarray(centres, dtype=float), float(want), lower, upper, most, out)
        return out


@dataclass(frozen=True)
class PlanLimits:
    """Each joint's limits as the plan keeps them, (n,) arrays: angles ``lower <= q <= upper`` [rad] (infinite
    for an unlimited joint), speeds ``|dq| <= velocity``, accelerations ``|ddq| <= acceleration``; and the band
    edges ``band_lower, band_upper`` beyond which a joint is pushed back while a moving obstacle is near."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    band_lower: np.ndarray
    band_upper: np.ndarray

    @classmethod
    def of(cls, lower, upper, velocity, acceleration, params: Params, settings: HorizonSettings) -> PlanLimits:
        """From the hard limits: the angles halfway into the 1 kHz loop's margin ``vartheta`` (a coarse knot never
        makes them infeasible), the band ``q_limit - band`` inside each limit (``|q| > band`` on the paper's arm;
        the middle of a joint's range where that is narrower)."""
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        room = params.q_limit - settings.band
        band_lower, band_upper = lower + room, upper - room
        middle = np.where(np.isfinite(lower + upper), 0.5 * (lower + upper), 0.0)
        narrow = band_lower > band_upper
        band_lower, band_upper = np.where(narrow, middle, band_lower), np.where(narrow, middle, band_upper)
        return cls(lower + 0.5 * params.vartheta, upper - 0.5 * params.vartheta,
                   np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float), band_lower, band_upper)

    @classmethod
    def symmetric(cls, n: int, params: Params, settings: HorizonSettings) -> PlanLimits:
        """The paper's limits, the same for every joint."""
        return cls.of(np.full(n, -params.q_limit), np.full(n, params.q_limit), np.full(n, params.dq_limit),
                      np.full(n, params.ddq_limit), params, settings)


def refuge_searches(settings: HorizonSettings, safety_distance: float) -> tuple[tuple[RouteSearch, float], ...]:
    """The refuge's searches, made in turn until one finds a route, each with the least distance [m] its route must
    keep besides the refuge's own need: the clearest ``refuge_ends // 16`` waiting poses joined straight and the
    ``REFUGE_FAR`` clearest through ``refuge_vias`` vias; then, if none keeps clear, every one of ``refuge_ends``
    new poses joined straight, its route taken only if it keeps ``safety_distance`` (a slow obstacle can hide the
    clear poses on its near side behind the many clearer ones on its far side, which every straight route crosses
    it to reach; a route of that wide choice that keeps less than ``d`` led into later traps)."""
    s = settings
    return ((RouteSearch(ends=s.refuge_ends, keep=max(1, s.refuge_ends // 16), far=REFUGE_FAR, vias=s.refuge_vias),
             0.0),
            # keep: every random pose and the (at most) two of HorizonPlanner._refuge_ends
            (RouteSearch(ends=s.refuge_ends, keep=s.refuge_ends + 2, far=0, vias=0), safety_distance))


class HorizonPlanner:
    """Builds and solves the plan's QP (see the module's description) with DAQP.

    Args:
        chain: the arm. params: the controller's limits and safety distance. settings: the plan's parameters.
        path: the desired tip path. q_home: (n,) the pose repetitive motion returns to [rad].
    """

    def __init__(self, chain: PlanarChain | Linearizer, params: Params, settings: HorizonSettings, path, q_home,
                 limits: PlanLimits | None = None):
        import daqp

        self._daqp = daqp
        self.kinematics = PlanarLinearizer(chain) if isinstance(chain, PlanarChain) else chain
        self.params, self.settings, self.path = params, settings, path
        self.q_home = np.asarray(q_home, dtype=float)
        n, N = self.kinematics.n, settings.intervals
        self.limits = limits or PlanLimits.symmetric(n, params, settings)
        self.n, self.N = n, N
        self.tau = settings.horizon / N
        self.ahead = self.tau * np.arange(1, N + 1)
        knot, interval = np.meshgrid(np.arange(1, N + 1), np.arange(N), indexing="ij")
        # q_k = q + t_k dq + sum_{j<k} tau^2 (k - j - 1/2) a_j; dq_k = dq + sum_{j<k} tau a_j
        s_bar = np.where(interval < knot, self.tau ** 2 * (knot - interval - 0.5), 0.0)
        v_bar = np.where(interval < knot, self.tau, 0.0)
        self._s_bar = s_bar  # (N knots, N intervals)
        self.S = np.kron(s_bar, np.eye(n))  # (N n, N n)
        self.V = np.kron(v_bar, np.eye(n))
        self.nv = N * n  # the accelerations
        self._joint_rows = np.ascontiguousarray(np.vstack([self.S, self.V]))
        # The cost's parts that no linearisation changes: posture, accelerations, terminal velocity.
        self._eye = np.eye(self.nv)
        self._V_end = self.V[-n:]
        self._H_fixed = (settings.posture_weight * (self.S.T @ self.S) + settings.acceleration_weight * self._eye
                         + settings.terminal_weight * (self._V_end.T @ self._V_end))
        lim = self.limits
        self._band_upper, self._band_lower = np.tile(lim.band_upper, N), np.tile(lim.band_lower, N)
        self._box = np.tile(lim.acceleration, N)
        self._angle_upper, self._angle_lower = np.tile(lim.upper, N), np.tile(lim.lower, N)
        self._speed = np.tile(lim.velocity, N)
        self.reset()
        self.route = None
        self._S_inverse = np.linalg.inv(self.S)  # the accelerations that give the knots' angles (to follow a route)
        if settings.route:
            points = np.asarray(settings.route, dtype=float)
            if points.shape[1] != n:
                raise InvalidParameterError(f"horizon setting route: poses of {points.shape[1]} joints for an arm "
                                            f"of {n}")
            self.route = Route(0.0, points, np.asarray(settings.route_durations, dtype=float))

    def reset(self) -> None:
        self.previous: Plan | None = None
        self.escapes = self.refuges = self.wide_refuges = 0
        self._hold_until = -np.inf
        self.refuge_route: Route | None = None  # the refuge the plans follow (see HorizonSettings.refuge)
        self._refuge_until = self._search_after = -np.inf
        self._rng = np.random.default_rng(0)  # the refuge search's draws: a run is repeatable
        self._wide_rng = np.random.default_rng(1)  # the wide search's own: one that finds nothing changes no draw

    def _guess(self, t: float) -> np.ndarray:
        """(N, n) accelerations to linearise about: the previous plan's, shifted to ``t`` (zero past it)."""
        guess = np.zeros((self.N, self.n))
        prev = self.previous
        if prev is None or not prev.ok:
            return guess
        for i in range(self.N):
            index = int((t - prev.start + (i + 0.5) * self.tau) // prev.tau)
            if 0 <= index < prev.acc.shape[0]:
                guess[i] = prev.acc[index]
        return guess

    def plan(self, t: float, q: np.ndarray, dq: np.ndarray, centres: np.ndarray, exact: bool,
             now: np.ndarray | None = None, course=None) -> Plan:
        """The plan from the measured ``q, dq`` at ``t`` [s], with the obstacles' centres (N, K, 2) predicted at
        the knots ``t + ahead``; ``now`` (K, 2) their centres at ``t`` (for the prediction's margin; needed unless
        ``exact``); ``course(ahead) -> (T, K, dim)`` their centres predicted at ``t + ahead`` for the refuge search
        (none: no refuge)."""
        travel = np.zeros(centres.shape[:2]) if now is None else np.linalg.norm(centres - now[None], axis=-1)  # (N, K)
        spread = np.zeros_like(travel) if exact else self.settings.spread * travel
        moving = travel.max(axis=0) > 1e-3 if travel.size else np.zeros(centres.shape[1], dtype=bool)  # (K,)
        extra = self.kinematics.pair_columns(centres.shape[1]) - centres.shape[1]
        if extra:  # the arm's scene and own pairs: static, exact
            spread, moving = np.pad(spread, ((0, 0), (0, extra))), np.concatenate([moving, np.zeros(extra, bool)])
        iterations = self.settings.first_iterations if self.previous is None else self.settings.iterations
        guess = self._guess(t)
        fixed = self._fixed(t, q, dq, centres, spread, moving)
        if self.route is not None:
            plan = self._follow(fixed, self.route)
            if plan is not None:
                self.previous = plan
                return plan
        if self.refuge_route is not None and t < self._refuge_until:
            plan = self._follow(fixed, self.refuge_route)
            if plan is not None and plan.slack <= self.settings.refuge_slack:  # on the way: the refuge still keeps
                self.previous = plan
                return plan
        plan = None
        cap = self.settings.escape_tracking_weight if t < self._hold_until else None
        for _ in range(iterations):
            plan = self._solve(fixed, guess, tracking_cap=cap)
            if plan.ok:
                guess = plan.acc
        if self.settings.escape and plan is not None and plan.ok and plan.slack > self.settings.escape_slack:
            plan = self._escape(fixed, guess, plan)
        if (self.settings.refuge and course is not None and self.params.avoidance and plan is not None and plan.ok
                and fixed.moving.any()):
            plan = self._refuge(fixed, course, plan)
        self.previous = plan
        return plan

    def _refuge(self, fx: _Fixed, course, plan: Plan) -> Plan:
        """``plan``, or the plan that follows a refuge (see ``HorizonSettings.refuge``) if the course closes on
        ``plan`` (held at its end) and a refuge is found that keeps clear of it."""
        s, lim = self.settings, self.limits
        ahead = np.arange(0.0, s.refuge_horizon + 1e-9, REFUGE_STEP)
        centres = np.asarray(course(ahead), dtype=float)  # (T, K, dim)
        inside = np.minimum(ahead, s.horizon)
        stay = plan.angles(fx.t + inside)  # the plan, then its last pose held
        beyond = ahead > s.horizon
        if s.refuge_check == "tracking" and beyond.any():  # the plan, then the path tracked on from its end
            stay[beyond] = self.kinematics.track(stay[-1], self.path.trajectory(fx.t + ahead[beyond])[0],
                                                 centres[beyond], self.params.safety_distance + s.buffer,
                                                 lim.lower, lim.upper, lim.velocity * REFUGE_STEP)
        held = float(self.kinematics.least_distances(stay[None], centres)[0])
        back = self.params.safety_distance + (s.refuge_margin if self.refuge_route is not None else 0.0)
        if held >= back:
            self.refuge_route = None  # the plan keeps clear of the course (by a margin, once in a refuge): back to it
            return plan
        if fx.t < self._search_after:
            return plan
        clearance = max(held + s.refuge_margin, 0.0)
        extra_ends = self._refuge_ends(fx)
        for attempt, (search, floor) in enumerate(refuge_searches(s, self.params.safety_distance)):
            need = max(clearance, floor)
            points, durations, least = search_route(self.kinematics, lim.lower, lim.upper, lim.velocity,
                                                    lim.acceleration, fx.q, fx.t + ahead, centres,
                                                    min(REFUGE_SETTLE, s.refuge_horizon / 2), need,
                                                    self._wide_rng if attempt else self._rng, search, extra_ends)
            if least >= need:
                break
        if least < need:
            self.refuge_route = None
            self._search_after = fx.t + s.refuge_pause
            return plan
        route = Route(fx.t, points, durations)
        follow = self._follow(fx, route)
        if follow is None or follow.slack > plan.slack + 1e-3:
            self.refuge_route = None
            if attempt:  # as if the first search's none were the last word: the wide one changes nothing here
                self._search_after = fx.t + s.refuge_pause
            return plan
        self.refuges += self.refuge_route is None
        self.wide_refuges += attempt > 0
        self.refuge_route, self._refuge_until = route, route.end + s.refuge_hold
        return follow

    def _refuge_ends(self, fx: _Fixed) -> np.ndarray:
        """Poses the refuge search tries besides its random ones: where the arm would stop braking now, and the
        refuge it follows."""
        lim = self.limits
        stop = fx.q + fx.dq * np.abs(fx.dq) / (2.0 * lim.acceleration)
        ends = [np.clip(stop, lim.lower, lim.upper)]
        if self.refuge_route is not None:
            ends.append(self.refuge_route.points[-1])
        return np.array(ends)

    def _escape(self, fixed: _Fixed, guess, plan: Plan) -> Plan:
        """The plan that keeps the distances best, of ``plan`` and two escapes: plans with the tracking weight cut to
        ``escape_tracking_weight``, one linearised about ``guess``, one about no acceleration at all and without the
        proximal term (so that it may find a way out in another direction than the plans before)."""
        s, first = self.settings, plan
        for start, proximal in ((guess, None), (np.zeros_like(guess), 0.0)):
            alt = None
            for _ in range(s.escape_iterations):
                alt = self._solve(fixed, start, tracking_cap=s.escape_tracking_weight, proximal=proximal)
                if alt.ok:
                    start = alt.acc
            if alt is not None and alt.ok and alt.slack < plan.slack - 1e-3:
                plan = alt
        if plan is not first:  # followed: the plans of the next escape_hold seconds keep its tracking weight
            self.escapes += 1
            self._hold_until = fixed.t + s.escape_hold
        return plan

    def _follow(self, fx: _Fixed, route: Route) -> Plan | None:
        """The plan drawn to ``route`` (``route`` of :class:`HorizonSettings`, or a refuge): linearised about it,
        each knot weighed towards its pose, tracking as in an escape. None if the QP fails."""
        s, N, n = self.settings, self.N, self.n
        targets = route.poses(fx.t + self.ahead)  # (N, n)
        start = np.clip(self._S_inverse @ (targets - fx.free).ravel(), -self._box, self._box).reshape(N, n)
        plan = None
        for _ in range(s.escape_iterations):
            plan = self._solve(fx, start, tracking_cap=s.escape_tracking_weight, targets=targets)
            if not plan.ok:
                return None
            start = plan.acc
        plan.constrained = True  # it leaves the path on purpose: the 1 kHz loop follows its tip
        return plan

    def _fixed(self, t, q, dq, centres, spread, moving) -> _Fixed:
        """What every QP of one plan shares (its linearisations differ only in the point they are taken about)."""
        N = self.N
        free = q[None, :] + self.ahead[:, None] * dq[None, :]  # (N, n) with no acceleration
        # The box, then the angles and velocities at the knots (hard: braking at the acceleration limit keeps them,
        # from any state the 1 kHz bounds allow; see PlanLimits for the angles).
        dq_knots = np.tile(dq, N)
        upper = np.concatenate([self._box, self._angle_upper - free.ravel(), self._speed - dq_knots])
        lower = np.concatenate([-self._box, self._angle_lower - free.ravel(), -self._speed - dq_knots])
        upper, lower = np.minimum(upper, INFINITE_BOUND), np.maximum(lower, -INFINITE_BOUND)
        return _Fixed(t=t, q=q, dq=dq, centres=np.ascontiguousarray(centres, dtype=float), spread=spread, moving=moving,
                      free=free, r_des=self.path.trajectory(t + self.ahead)[0], upper=upper, lower=lower,
                      posture=self.S.T @ (free - self.q_home[None, :]).ravel(), terminal=self._V_end.T @ dq)

    def _solve(self, fx: _Fixed, guess, tracking_cap=None, proximal=None, targets=None) -> Plan:
        s, p, lim = self.settings, self.params, self.limits
        n, N, nv = self.n, self.N, self.nv
        t, q, dq, free = fx.t, fx.q, fx.dq, fx.free
        qbar = free + (self.S @ guess.ravel()).reshape(N, n)
        within = p.safety_distance + s.detection if p.avoidance else -np.inf
        lin = self.kinematics.linearize(qbar, fx.centres, within)
        m = lin.tip.shape[1]

        # The cost, 1/2 x^T H x + f^T x: a sum of weighted residuals |M x + m|^2 / 2 over the accelerations x.
        # A knot's angles are S x = sum_j s_bar[k, j] x_j (x_j the interval's n accelerations), so a row J of the
        # knot's Jacobian gives J S = [s_bar[k, j] J]_j: products only, no sums (S is a Kronecker product; the
        # + 0.0 turns -0.0 into 0.0, as the sums over its zeros did).
        tip = ((lin.tip_jacobian[:, :, None, :] * self._s_bar[:, None, :, None]) + 0.0).reshape(m * N, N * n)
        tip_offset = (lin.tip - fx.r_des - np.einsum("kan,kn->ka", lin.tip_jacobian, qbar - free)).ravel()
        # Joints are pushed out of the band near their limits only while a moving obstacle is near: it is so that
        # the arm keeps a way out, which a static obstacle does not close; and a path may well need a joint there.
        flat = qbar.ravel()
        high, low = flat > self._band_upper, flat < self._band_lower
        beyond = (high | low) & bool(fx.moving[lin.obstacle].any())
        tracking = min(s.tracking_weight, s.cornered_tracking_weight) if beyond.any() else s.tracking_weight
        if tracking_cap is not None:
            tracking = min(tracking, tracking_cap)
        proximal = s.proximal_weight if proximal is None else proximal
        H = tracking * (tip.T @ tip) + self._H_fixed + proximal * self._eye
        f = (tracking * (tip.T @ tip_offset) + s.posture_weight * fx.posture - proximal * guess.ravel()
             + s.terminal_weight * fx.terminal)
        if beyond.any():
            band = self.S[beyond]
            edge = np.where(high, self._band_upper, self._band_lower)[beyond]
            H += s.band_weight * (band.T @ band)
            f += s.band_weight * (band.T @ (free.ravel()[beyond] - edge))

        if targets is not None:  # each knot's angles drawn to a route's
            H = H + s.route_weight * (self.S.T @ self.S)
            f = f + s.route_weight * (self.S.T @ (free - targets).ravel())

        # The constraints: the fixed rows, then the distances, DAQP's soft constraints.
        A, bupper, blower = self._joint_rows, fx.upper, fx.lower
        joint_rows = 2 * N * n
        if lin.knot.size:
            k_idx, g = lin.knot, lin.gradient  # (R,), (R, n)
            G = ((g[:, None, :] * self._s_bar[k_idx][:, :, None]) + 0.0).reshape(k_idx.size, N * n)
            bound = (p.safety_distance + s.margin + fx.spread[k_idx, lin.obstacle] - lin.distance
                     + np.einsum("rn,rn->r", g, (qbar - free)[k_idx]))
            if s.buffer_weight > 0.0:
                # Room to manoeuvre: |D - (d + buffer)|^2 weighed as the tip's distance from the path, D linearised,
                # on the rows short of d + buffer about the guess (a one-sided cost, linearised where it bites).
                short = ((lin.distance - fx.spread[k_idx, lin.obstacle] < p.safety_distance + s.margin + s.buffer)
                         & fx.moving[lin.obstacle])
                if short.any():
                    Gs, want = G[short], bound[short] + s.buffer
                    H = H + s.buffer_weight * (Gs.T @ Gs)
                    f = f - s.buffer_weight * (Gs.T @ want)
            A = np.vstack([A, s.distance_scale * G])
            blower = np.concatenate([blower, s.distance_scale * bound])
            bupper = np.concatenate([bupper, np.full(G.shape[0], INFINITE_BOUND)])
        sense = np.zeros(bupper.size, dtype=np.intc)
        sense[nv + joint_rows:] = 8  # soft
        x, _, flag, _ = self._daqp.solve(H, f, A, bupper, blower, sense, rho_soft=s.softness)
        if flag <= 0 or not np.all(np.isfinite(x)):
            acc = np.clip(guess, -lim.acceleration, lim.acceleration)
            return Plan(t, q.copy(), dq.copy(), acc, self.tau, np.full(N, np.inf), float("inf"), False)
        acc = x.reshape(N, n)
        tip_error = np.linalg.norm((tip @ x + tip_offset).reshape(N, m), axis=1)
        slack, active = 0.0, False
        if A.shape[0] > joint_rows:
            gap = (blower[nv + joint_rows:] - A[joint_rows:] @ x) / s.distance_scale  # > 0: violated [m]
            slack, active = max(0.0, float(gap.max())), bool(gap.max() > -1e-5)
        return Plan(t, q.copy(), dq.copy(), acc, self.tau, tip_error, slack, True, active)


@dataclass
class _Fixed:
    """The parts of a plan's QPs that do not depend on the linearisation (see :meth:`HorizonPlanner._fixed`)."""

    t: float
    q: np.ndarray
    dq: np.ndarray
    centres: np.ndarray  # (N, K, dim) predicted obstacle centres
    spread: np.ndarray  # (N, K) the prediction's margin [m]
    moving: np.ndarray  # (K,) which obstacles move
    free: np.ndarray  # (N, n) the knots' angles with no acceleration
    r_des: np.ndarray  # (N, 2) the path at the knots
    upper: np.ndarray  # bounds of the box and of the joint rows
    lower: np.ndarray
    posture: np.ndarray  # S^T (free - q_home): the posture term's linear part
    terminal: np.ndarray  # V_end^T dq: the terminal velocity term's linear part



class PredictiveController:
    """The one-step QP at 1 kHz following a plan over a horizon (see the module's description), on any arm.

    What differs between arms is the arm's own (:mod:`controller.arm`): its ``follower``, which builds and solves
    the 1 kHz step following the plan (:class:`PlanarFollower`, :class:`ArmFollower`), and the plan's ``kinematics``
    (a :class:`Linearizer`) and ``limits``. The plan made when due, the blend of the tracking rows towards the plan's
    tip, and what is counted of the plans are this class's, the same on every arm.

    Args:
        follower: the arm's 1 kHz step. params: the controller's parameters. q_home: the pose repetitive motion
            returns to. path: the desired tip path, ``trajectory(times) -> (r, dr, ddr)`` (the plan looks ahead
            along it). kinematics, limits: the plan's (:class:`HorizonPlanner`). settings: the plan's parameters.
            predictor: how the obstacles' centres are predicted (default: extrapolated from their state now).
    """

    def __init__(self, follower, params: Params, q_home, path, kinematics: Linearizer,
                 limits: PlanLimits | None = None, settings: HorizonSettings | None = None,
                 predictor: Predictor | None = None):
        import dataclasses

        self.follower, self.params, self.path = follower, params, path
        self.q_home = np.asarray(q_home, dtype=float)
        self.settings = settings or HorizonSettings()
        if params.w2 == 0:  # minimum acceleration norm alone: the plan has no repetitive-motion term either
            self.settings = dataclasses.replace(self.settings, posture_weight=0.0)
        self.predictor = predictor or Predictor()
        self._course = refuge_course(self.predictor)
        self.planner = HorizonPlanner(kinematics, params, self.settings, path, q_home,
                                      limits and PlanLimits.of(*limits, params, self.settings))
        stiffness = self.settings.follow_stiffness
        self._gains = (stiffness, 2.0 * math.sqrt(stiffness))
        self.reset()

    # What the loops and the runs read of a controller, the arm's follower's.
    robot = property(lambda self: self.follower.robot)
    query = property(lambda self: self.follower.query)
    solver = property(lambda self: self.follower.solver)
    state = property(lambda self: self.follower.state)
    bounds_crossed = property(lambda self: self.follower.bounds_crossed)

    def reset(self) -> None:
        self.follower.reset()
        self.planner.reset()
        self.steps, self.blend, self._blend_rate = 0, 0.0, 0.0  # blend 0: the loop tracks the path; 1: the plan's tip
        self.plan: Plan | None = None
        self.plans = self.plans_failed = self.plans_slack = self.gave_up_steps = 0

    def loop_buffers(self, n_obstacles: int):
        """The follower's (:meth:`~controller.controller.Controller.loop_buffers`)."""
        return self.follower.loop_buffers(n_obstacles)

    def step_into(self, q, dq, target, motion, orientation) -> None:
        """The loops' step (as the one-step controllers'): the plan when due, then the follower's step towards it,
        the command in :meth:`loop_buffers`'. ``target`` (3, m): the path's r, dr, ddr; ``motion``: the
        obstacles' centres, velocities and accelerations (and on a MuJoCo arm their spins), ``orientation`` their
        quaternions or None."""
        follower = self.follower
        follower.observe(motion, orientation)  # the plan reads the obstacles' orientations
        t = self.steps * self.params.dt
        plan = self._plan_and_blend(t, q, dq, motion[0], motion[1], motion[2])
        follower.follow(plan, t - plan.start, self.blend, self._gains, q, dq, target, motion, orientation)
        self.steps += 1

    def _plan_and_blend(self, t: float, q, dq, pos, vel, acc) -> Plan:
        """The plan from ``(q, dq)`` at ``t`` [s] when one is due (every ``replan_steps``), the obstacles' centres
        ``pos`` (K, dim) predicted from them and their velocities and accelerations; the blend moved by one step.
        Returns the plan followed now."""
        s = self.settings
        if self.steps % s.replan_steps == 0:
            dim = pos.shape[-1] if pos.ndim > 1 else 3
            now, vel, acc = (np.asarray(a, dtype=float).reshape(-1, dim) for a in (pos, vel, acc))
            course = self._course
            self.plan = self.planner.plan(t, q, dq, self.predictor.predict(t, now, vel, acc, self.planner.ahead),
                                          self.predictor.exact, now,
                                          lambda ahead: course.predict(t, now, vel, acc, ahead))
            self.plans += 1
            self.plans_failed += not self.plan.ok
            self.plans_slack += self.plan.ok and self.plan.slack > 1e-4
            self._blend_rate = blend_rate(self.plan, s, self.params.dt)
        self.blend = min(1.0, max(0.0, self.blend + self._blend_rate))
        self.gave_up_steps += self.blend > 0.0
        return self.plan

    def diagnostics(self) -> dict:
        """Counts for the run's summary: plans made, failed, needing slack; steps following the plan's tip; plans
        replaced by an escape; refuges followed, and routes of the refuge's wide search followed."""
        return {"plans": self.plans, "plans_failed": self.plans_failed, "plans_needing_slack": self.plans_slack,
                "tracking_given_up_steps": self.gave_up_steps, "plan_escapes": self.planner.escapes,
                "plan_refuges": self.planner.refuges, "plan_wide_refuges": self.planner.wide_refuges}


def blend_rate(plan: Plan, settings: HorizonSettings, dt: float) -> float:
    """Which way the tracking rows blend until the next plan, per control step: towards the plan's tip while the
    plan leaves the path for safety, back to the path once the plan is on it again, else where they are."""
    window = max(1, int(round(settings.give_up_window / plan.tau)))
    rate = dt / settings.blend_time
    if plan.ok and plan.constrained and float(plan.tip_error[:window].max()) > settings.give_up:
        return rate
    if plan.ok and float(plan.tip_error.max()) < 0.5 * settings.give_up:
        return -rate
    return 0.0


class PlanarFollower(Controller):
    """The planar arm's 1 kHz step following a plan: one compiled call for the plan's state, the tracking rows'
    target blended towards its tip and the pull towards it (:func:`_follow_into`; in Python these small array
    operations cost the loop about 150 us a step), then the reactive QP built into the workspace
    (:func:`~controller.workspace.build_step`) with the objective ``|ddq - target|^2`` and solved in place. The
    one-step :class:`~controller.controller.Controller` but for its step (its checks, parameters, workspace)."""

    def __init__(self, chain: PlanarChain, params: Params, solver: Solver, q_home):
        super().__init__(chain, params, solver, q_home)
        # rows: the tracking rows' r, dr, ddr (first 2 columns), then the 1 kHz objective's target acceleration
        self._follow = np.zeros((4, max(chain.n, 2)))

    def observe(self, motion, orientation) -> None:
        pass

    def follow(self, plan: Plan, s: float, w: float, gains, q, dq, target, motion, orientation) -> None:
        """The step at ``s`` [s] into ``plan``, the tracking rows blended by ``w`` towards its tip."""
        follow, ws, n = self._follow, self.ws, self.chain.n
        _follow_into(plan.q, plan.dq, plan.acc, plan.tau, s, self.chain.link_lengths, w, target[0], target[1],
                     target[2], q, dq, *gains, follow)
        self.bounds_crossed = build_step(ws, q, dq, self.chain.link_lengths, self.q_home, follow[0, :2],
                                         follow[1, :2], follow[2, :2], motion[0], motion[1], motion[2], self._pvec)
        np.multiply(follow[3, :n], -ws.H[0, 0], out=ws.c)
        self.solver.solve_into(ws)


class FollowPlanTerm:
    """The 1 kHz objective of the predictive controller on any arm: ``h |ddq - target|^2 / 2``, with ``h`` the
    bi-criteria Hessian's diagonal and ``target`` the plan's acceleration plus the pull towards its trajectory (set
    by the follower before each step). It takes :class:`~controller.generic.BicriteriaTerm`'s place."""

    def __init__(self):
        self.target = None

    def add_to(self, stack, ctx) -> None:

        H, _ = bicriteria_objective(ctx.state.q, ctx.q_home, ctx.params)
        stack.objective(H, -H[0, 0] * self.target)


class ArmFollower:
    """The 1 kHz step following a plan on any :class:`~controller.robot.Robot`: the one-step controller ``inner``
    (the generic QP with a :class:`FollowPlanTerm` ``follow`` in the bi-criteria term's place: numpy, or a MuJoCo
    arm's compiled one) given the tracking rows blended towards the plan's tip and the term's target, which the
    plan's ``kinematics`` (:meth:`Linearizer.follow_targets`) gives."""

    def __init__(self, inner, follow: FollowPlanTerm, kinematics: Linearizer):
        self.inner, self.term, self._targets = inner, follow, kinematics.follow_targets

    robot = property(lambda self: self.inner.robot)
    query = property(lambda self: self.inner.query)
    solver = property(lambda self: self.inner.solver)
    state = property(lambda self: self.inner.state)
    bounds_crossed = property(lambda self: getattr(self.inner, "bounds_crossed", False))

    def reset(self) -> None:
        self.inner.reset()

    def loop_buffers(self, n_obstacles: int):
        return self.inner.loop_buffers(n_obstacles)

    def observe(self, motion, orientation) -> None:
        """The query holds this step's orientations and spins, since the plan reads them."""
        query = self.query
        query.orientation, query.spin = orientation, motion[3]

    def follow(self, plan: Plan, s: float, w: float, gains, q, dq, target, motion, orientation) -> None:
        target, self.term.target = self._targets(plan, s, w, gains[0], gains[1], q, dq, target)
        self.inner.step_into(q, dq, target, motion, orientation)


class SampledPath:
    """A path given as ``path(t) -> (r, dr, ddr)`` (the generic loop's), with the plan's ``trajectory(times)``."""

    def __init__(self, path):
        self.path = path

    def trajectory(self, times):
        samples = [self.path(float(t)) for t in np.atleast_1d(times)]
        return tuple(np.array([sample[i] for sample in samples]) for i in range(3))


#: Controllers that plan over a horizon (they need the path, and may take a predictor).
PREDICTIVE_CONTROLLERS = ("predictive", "refuge")


def controller_settings(name: str, settings: HorizonSettings | None) -> HorizonSettings:
    """The horizon settings of predictive controller ``name``: ``settings`` (default ``HorizonSettings()``), with
    the refuge search on for ``refuge``."""
    import dataclasses

    settings = settings or HorizonSettings()
    return dataclasses.replace(settings, refuge=True) if name == "refuge" else settings
