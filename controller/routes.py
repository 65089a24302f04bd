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
