"""Joint-space routes: straight, smoothly timed moves through a few poses, then the last pose held.

A route is what the certifier's route witness (:mod:`~sim.stress.routes`) finds and the plan follows
(``HorizonSettings.route``). Each leg moves every joint on the profile ``3u^2 - 2u^3`` (``u`` the leg's share of
its time): it starts and ends at rest, its speed peaks at 1.5 times the mean and its acceleration at 6 times the
change over the time squared, so :func:`move_time` times a leg within given joint speed and acceleration limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Route:
    """Legs from ``points[0]`` at ``start`` [s] through ``points`` (P, n) [rad], leg i taking ``durations[i]`` [s],
    then the last point held."""

    start: float
    points: np.ndarray
    durations: np.ndarray

    @property
    def end(self) -> float:
        """When it reaches its last point [s]."""
        return self.start + float(np.sum(self.durations))

    def poses(self, times) -> np.ndarray:
        """(T, n) the route's joint angles at ``times`` (T,) [s]."""
        return route_poses(self.points[None], self.durations[None], np.asarray(times, dtype=float) - self.start)[0]


def route_poses(points: np.ndarray, durations: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(R, T, n) the joint angles at ``times`` (T,) [s] from their start of routes through ``points`` (R, P, n),
    leg i of route r taking ``durations[r, i]`` [s] (R, P - 1)."""
    points, durations = np.asarray(points, dtype=float), np.asarray(durations, dtype=float)
    times = np.asarray(times, dtype=float)
    out = np.repeat(points[:, :1, :], times.size, axis=1)
    begin = np.zeros(points.shape[0])
    for leg in range(points.shape[1] - 1):
        u = np.clip((times[None, :] - begin[:, None]) / durations[:, leg, None], 0.0, 1.0)  # (R, T)
        out = out + (u * u * (3.0 - 2.0 * u))[:, :, None] * (points[:, leg + 1] - points[:, leg])[:, None, :]
        begin = begin + durations[:, leg]
    return out


def move_time(change: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """(C,) the least time [s] of a leg of ``change`` (C, n) [rad] on the profile of :func:`route_poses` with
    every joint within ``velocity`` [rad/s] and ``acceleration`` [rad/s^2] (n,): the slowest joint sets it."""
    change = np.abs(np.asarray(change, dtype=float))
    by_speed = 1.5 * change / np.asarray(velocity, dtype=float)[None, :]
    by_acceleration = np.sqrt(6.0 * change / np.asarray(acceleration, dtype=float)[None, :])
    return np.maximum(by_speed, by_acceleration).max(axis=1)


@dataclass(frozen=True)
class RouteSearch:
    """How many poses :func:`search_route` tries.

    Attributes:
        ends: random poses within the limits tried as places to wait, ranked by their clearance when held.
        keep: the clearest ends joined straight to the start.
        far: the clearest ends joined through each via.
        vias: random poses to pass through on the way (those whose leg from the start keeps clear).
        pace: share of the joint speed and acceleration limits every leg is timed at.
    """

    ends: int = 2000
    keep: int = 64
    far: int = 16
    vias: int = 256
    pace: float = 0.8


def search_route(kinematics, lower, upper, velocity, acceleration, q0, times, centres, settle: float,
                 clearance: float, rng: np.random.Generator, search: RouteSearch = RouteSearch(),
                 extra_ends=None) -> tuple[np.ndarray, np.ndarray, float]:
    """A global search in joint space for a route from ``q0`` (at rest, at ``times[0]``) that stays clear of the
    obstacles' course ``centres`` (T, K, dim) at ``times`` (T,) [s], the arm's distances from
    ``kinematics.least_distances`` (a :class:`~controller.predictive.Linearizer`):

    1. ``search.ends`` random poses within ``lower, upper`` [rad], ranked by how far they stay from every obstacle
       when held from ``times[0] + settle`` [s] on;
    2. each of the ``search.keep`` clearest joined to ``q0`` straight, and each of the ``search.far`` clearest
       through each of ``search.vias`` random poses whose leg from ``q0`` keeps ``clearance`` [m], every leg timed
       within ``search.pace`` of ``velocity`` and ``acceleration``;
    3. the route whose least distance over ``times`` is largest.

    ``extra_ends`` (E, n) are poses to wait at tried besides the random ones (a controller's pose now, its refuge).

    Returns:
        (points (P, n), durations (P - 1,), least distance [m]) of the best route found, whether or not it keeps
        ``clearance``.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    q0, times = np.asarray(q0, dtype=float), np.asarray(times, dtype=float)
    n = q0.size
    grid = times - times[0]
    settled = grid >= settle
    ends = rng.uniform(lower, upper, (search.ends, n))
    if extra_ends is not None:
        ends = np.concatenate([np.asarray(extra_ends, dtype=float).reshape(-1, n), ends])
    held = kinematics.least_distances_held(ends, centres[settled], keep=max(search.keep, search.far))  # ranked
    order = np.argsort(-held)
    keep, far = ends[order[:search.keep]], ends[order[:search.far]]
    speed, push = search.pace * np.asarray(velocity, dtype=float), search.pace * np.asarray(acceleration, dtype=float)

    def timed(points: np.ndarray) -> np.ndarray:
        legs = np.diff(points, axis=1)
        return np.maximum(move_time(legs.reshape(-1, n), speed, push), 1e-3).reshape(legs.shape[:2])

    vias = rng.uniform(lower, upper, (search.vias, n))
    first = np.stack([np.repeat(q0[None], search.vias, axis=0), vias], axis=1)
    first_time = timed(first)
    on_way = grid[None, :] <= first_time[:, :1]  # (V, T): the leg to the via, while it moves
    leg = route_poses(first, first_time, grid)
    leg_clear = np.array([kinematics.least_distances(leg[v:v + 1, on_way[v]], centres[on_way[v]],
                                                     floor=clearance)[0] for v in range(search.vias)])
    vias = vias[leg_clear >= clearance]
    points = np.concatenate([
        np.stack([np.repeat(q0[None], keep.shape[0], axis=0), keep, keep], axis=1),
        np.stack([np.repeat(q0[None], vias.shape[0] * far.shape[0], axis=0), np.repeat(vias, far.shape[0], axis=0),
                  np.tile(far, (vias.shape[0], 1))], axis=1)])
    durations = timed(points)
    clear = kinematics.least_distances(route_poses(points, durations, grid), centres, rising=True)
    best = int(np.argmax(clear))
    return points[best], durations[best], float(clear[best])
