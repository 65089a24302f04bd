"""The reachability bound of any MJCF arm: a proof that an episode's collision was unavoidable.

The planar arm's bound (:func:`~sim.stress.certify.reachability_proof`) in 3D, with MuJoCo's geoms and distances.
The geoms of the bodies that only the arm's first joint moves (``first = 1``), or only its first two (``first =
2``), depend on those joints alone. Each joint is a double integrator within its own limits (angle range, speed,
acceleration: the robot's hard limits, not the controllers' margins), starting at rest at the start pose, so at
time t its angle lies in :func:`~sim.stress.certify.reachable_range` (full acceleration towards each side, then
coasting, clipped to the range). If at some instant every pose in the box of those ranges has one of those geoms
inside an obstacle (``mj_geomDistance < 0``: MuJoCo's contact), no motion within the limits escapes.

The box is checked on a grid, each grid point with the margin of a Lipschitz bound, so the proof holds for the
whole box, not only its grid points: a point of a geom moves at most ``r_j`` per radian of joint j, with ``r_j``
its distance from joint j's axis, which is at most the distance from the joint's anchor to the geom's centre plus
the geom's bounding radius (for the second joint's geoms and the first joint, via the second joint's anchor; a slide
joint moves every point 1 m per metre). The surface distance changes no faster than the geom's points move, so a
grid point where ``distance + sum_j r_j h_j / 2 < 0`` (``h_j`` the grid step) proves contact over its cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from armsim.sim.mujoco_robot import hangs_from
from armsim.sim.stress.certify import reachable_range

#: Time step of the check [s], the grid steps of one and of two joints' box [rad or m], the largest two-joint grid
#: checked, and the random poses tried first at each instant (one that is clear refutes the instant at once).
REACH_DT = 0.01
GRID_1 = 0.002
GRID_2 = 0.01
MAX_POINTS = 20_000
PROBES = 32


@dataclass(frozen=True)
class ArmReachProof:
    """At ``time`` [s], every pose of the first ``joints`` joints within the limits puts a geom of the bodies they
    alone move inside an obstacle."""

    time: float
    joints: int
    geoms: tuple[str, ...]

    def text(self) -> str:
        which = "joint 1" if self.joints == 1 else f"joints 1-{self.joints}"
        return (f"reachability: at t = {self.time:.2f} s every pose of {which} within the limits puts "
                f"{', '.join(self.geoms)} inside an obstacle")


class _Checker:
    """The distances of the geoms the first ``joints`` joints alone move, to the obstacles, at given angles of those
    joints (the arm's other joints at the start pose; they do not move these geoms)."""

    def __init__(self, model, robot, home, joints: int, obstacle_geoms):
        self.model, self.robot, self.joints = model, robot, joints
        self.data = mujoco.MjData(model)
        self.data.qpos[:] = model.qpos0
        self.data.qpos[robot.qpos] = home
        self.obstacles = [int(g) for g in obstacle_geoms]
        self.mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in self.obstacles]
        bodies = [int(model.jnt_bodyid[j]) for j in robot.joints]
        moved_by = [[hangs_from(model, int(model.geom_bodyid[g]), b) for b in bodies] for g in robot.link_geoms]
        # Geoms that the first `joints` joints move and no later one does: their pose depends on those joints only.
        # (A geom that joint 0 does not move sits on the base: it is not an arm link.)
        self.geoms = np.array([g for g, moved in zip(robot.link_geoms, moved_by, strict=True)
                               if moved[0] and not any(moved[joints:])], dtype=int)
        hinge = [model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in robot.joints[:joints]]
        if joints == 2 and not hinge[1]:
            self.geoms = np.zeros(0, dtype=int)  # a slide after the first joint: the levers below do not hold
        self.names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"#{g}" for g in self.geoms)
        self.lever = self._levers(moved_by, hinge)
        self._fromto = np.zeros(6)

    def _levers(self, moved_by, hinge) -> np.ndarray:
        """(G, joints): each geom's bound on its points' speed per unit of each joint (see the module)."""
        m, d, robot = self.model, self.data, self.robot
        mujoco.mj_kinematics(m, d)
        anchors = [d.xanchor[j].copy() for j in robot.joints[:self.joints]]
        index = {int(g): i for i, g in enumerate(robot.link_geoms)}
        lever = np.zeros((self.geoms.size, self.joints))
        for i, g in enumerate(self.geoms):
            centre, radius = d.geom_xpos[g], float(m.geom_rbound[g])
            moved = moved_by[index[int(g)]]
            last = max(j for j in range(self.joints) if moved[j])  # the last of these joints that moves it
            for j in range(self.joints):
                if not moved[j]:
                    continue
                if not hinge[j]:
                    lever[i, j] = 1.0
                    continue
                # |p - a_j| <= |a_j - a_(j+1)| + ... + |a_last - c| + r: each term is unchanged by joints j..last.
                lever[i, j] = (float(np.linalg.norm(centre - anchors[last])) + radius
                               + sum(float(np.linalg.norm(anchors[a + 1] - anchors[a])) for a in range(j, last)))
        return lever

    def place(self, centres, quats) -> None:
        for k, body in enumerate(self.mocap):
            self.data.mocap_pos[body] = centres[k]
            self.data.mocap_quat[body] = quats[k]

    def distances(self, angles) -> np.ndarray:
        """(G,): each geom's smallest surface distance to the obstacles with the first joints at ``angles``."""
        m, d = self.model, self.data
        d.qpos[self.robot.qpos[:self.joints]] = angles
        mujoco.mj_kinematics(m, d)
        return np.array([min(mujoco.mj_geomDistance(m, d, int(g), o, 10.0, self._fromto) for o in self.obstacles)
                         for g in self.geoms])


def arm_reachability_proof(model, robot, home, table, duration: float, obstacle_geoms,
                           until: float | None = None) -> ArmReachProof | None:
    """A proof that every motion of ``robot`` (a :class:`~sim.mujoco_robot.MujocoRobot` of ``model``) from rest at
    ``home`` within its limits collides with the obstacles whose geoms are ``obstacle_geoms``, moving by
    ``table(times) -> (centres (N, K, 3), vel, acc, quats (N, K, 4), spins)``, before ``until`` (default
    ``duration``) [s]; or None (see the module)."""
    end = duration if until is None else min(until, duration)
    times = np.arange(0.0, end + 1e-9, REACH_DT)
    centres, _, _, quats, _ = table(times)
    limits, home = robot.limits, np.asarray(home, dtype=float)
    checkers = [_Checker(model, robot, home, joints, obstacle_geoms) for joints in (1, 2) if joints <= robot.n]
    checkers = [c for c in checkers if c.geoms.size]
    if not checkers:
        return None
    rng = np.random.default_rng(0)
    probe = rng.uniform(size=(PROBES, 2))
    for k, t in enumerate(times):
        box = [reachable_range(home[j], 0.0, float(t), limits.lower[j], limits.upper[j], limits.velocity[j],
                               limits.acceleration[j]) for j in range(min(2, robot.n))]
        for checker in checkers:
            checker.place(centres[k], quats[k])
        # A quick refutation first: one reachable pose clear of every obstacle, for every set, ends this instant.
        low, high = np.array([b[0] for b in box]), np.array([b[1] for b in box])
        clear = False
        for u in probe[:, :len(box)]:
            angles = low + u * (high - low)
            if all(np.all(c.distances(angles[:c.joints]) >= 0.0) for c in checkers):
                clear = True
                break
        if clear:
            continue
        for checker in checkers:
            proof = _covers(checker, box[:checker.joints])
            if proof:
                return ArmReachProof(float(t), checker.joints, checker.names)
    return None


def _covers(checker: _Checker, box) -> bool:
    """Whether every pose in ``box`` (one (low, high) per joint) puts one of the checker's geoms inside an
    obstacle, by the grid and its Lipschitz margin."""
    step = GRID_1 if checker.joints == 1 else GRID_2
    grids = [np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step)) + 1)) for lo, hi in box]
    if math.prod(g.size for g in grids) > MAX_POINTS:
        return False
    h = np.array([g[1] - g[0] for g in grids])
    margin = checker.lever @ (h / 2)  # (G,)
    for angles in np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, len(grids)):
        if not np.any(checker.distances(angles) + margin < 0.0):
            return False
    return True
