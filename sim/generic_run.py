"""A kinematic run of any :class:`~controller.robot.Robot` under the :class:`~controller.generic.GenericController`:
the joints integrate the commanded acceleration exactly (a double integrator), the tip follows a path given as a
function of time, the obstacles move by theirs. The planar arm's full loop (MuJoCo physics, logs, video) is
``armsim.sim.run``; this is the generic path's first loop, kept small until it joins that one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armsim.controller.generic import GenericController


@dataclass
class GenericLog:
    """Per step (N,): t [s]; q, dq (N, n); tip, tip_des (N, m) along the tip axes [m]; min_distance (N,) [m] over
    every pair (inf without obstacles); status (N,) the solver's status."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tip: np.ndarray
    tip_des: np.ndarray
    min_distance: np.ndarray
    status: list


def run_kinematic(controller: GenericController, path, obstacles, duration: float, q0=None) -> GenericLog:
    """Run ``duration`` [s] in steps of ``controller.params.dt``.

    Args:
        path: ``path(t) -> (r, dr, ddr)`` along the robot's tip axes.
        obstacles: ``obstacles(t) -> (centres, vel, acc)``, each (K, 3).
        q0: start pose (default the controller's ``q_home``), at rest.
    """
    robot, dt = controller.robot, controller.params.dt
    steps = int(round(duration / dt)) + 1
    q = np.array(controller.q_home if q0 is None else q0, dtype=float)
    dq = np.zeros(robot.n)
    m = len(robot.tip_axes)
    log = GenericLog(t=np.arange(steps) * dt, q=np.zeros((steps, robot.n)), dq=np.zeros((steps, robot.n)),
                     tip=np.zeros((steps, m)), tip_des=np.zeros((steps, m)), min_distance=np.full(steps, np.inf),
                     status=[])
    controller.reset()
    axes = list(robot.tip_axes)
    for k in range(steps):
        t = k * dt
        r, dr, ddr = path(t)
        centres, vel, acc = obstacles(t)
        ddq, result, _, pairs = controller.step(q, dq, r, dr, ddr, centres, vel, acc)
        log.q[k], log.dq[k] = q, dq
        log.tip[k] = robot.state(q, dq).tip()[axes]
        log.tip_des[k] = r
        if pairs is not None:
            log.min_distance[k] = float(pairs.distance.min())
        log.status.append(result.status)
        q = q + dq * dt + 0.5 * ddq * dt * dt
        dq = dq + ddq * dt
    return log
