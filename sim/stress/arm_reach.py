"""The reachability bound of any MJCF arm: a proof that an episode's collision was unavoidable.

The planar arm's bound (:func:`~sim.stress.certify.reachability_proof`) in 3D, with MuJoCo's geoms and distances.
The geoms of the bodies that only the arm's first joint moves (``first = 1``), or only its first two (``first =
2``), depend on those joints alone. Each joint is a double integrator within its own limits (angle range, speed,
acceleration: the robot's hard limits, not the controllers' margins), starting at rest at the start pose, so at
time t its angle lies in :func:`~sim.stress.certify.reachable_range` (full acceleration towards each side, then
coasting, clipped to the range). If at some instant every pose in the box of those ranges has one of those geoms
inside an obstacle (``mj_geomDistance < 0``: MuJoCo's contact), no motion within the limits escapes.

Where those sets prove nothing at an instant, the whole chain is tried: every link geom, the box of every joint's
reachable range, split by branch and bound (:func:`_chain_in_contact`, compiled: MuJoCo's own kinematics and
distances) until every part has a geom inside an obstacle, with the same Lipschitz margin per part.

The box is checked on a grid, each grid point with the margin of a Lipschitz bound, so the proof holds for the
whole box, not only its grid points: a point of a geom moves at most ``r_j`` per radian of joint j, with ``r_j``
its distance from joint j's axis, which is at most the distance from the joint's anchor to the geom's centre plus
the geom's bounding radius (for the second joint's geoms and the first joint, via the second joint's anchor; a slide
joint moves every point 1 m per metre). The surface distance changes no faster than the geom's points move, so a
grid point where ``distance + sum_j r_j h_j / 2 < 0`` (``h_j`` the grid step) proves contact over its cell.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from armsim.sim import mjc
from armsim.sim.mujoco_robot import hangs_from
from armsim.sim.stress.certify import reachable_range

#: Time step of the check [s], the grid steps of one and of two joints' box [rad or m], the largest two-joint grid
#: checked, and the random poses tried first at each instant (one that is clear refutes the instant at once).
REACH_DT = 0.01
GRID_1 = 0.002
GRID_2 = 0.01
MAX_POINTS = 20_000
PROBES = 32
#: Parts the whole chain's box may be split into at one instant before the instant is given up, and over all the
#: instants of one proof before the whole chain is given up (a few seconds).
CHAIN_BUDGET = 4000
CHAIN_TOTAL = 200_000


@dataclass(frozen=True)
class ArmReachProof:
    """At ``time`` [s], every pose of the first ``joints`` joints within the limits puts a geom of the bodies they
    alone move inside an obstacle (``geoms`` their names), or for the whole chain one of its pairs in contact (a link
    geom's name for its pairs with the obstacles, "A and B" for a pair of the scene or the arm's own)."""

    time: float
    joints: int
    geoms: tuple[str, ...]

    def text(self) -> str:
        which = "joint 1" if self.joints == 1 else f"joints 1-{self.joints}"
        what = self.geoms[0] if len(self.geoms) == 1 else f"one of {', '.join(self.geoms)}"
        where = ("inside an obstacle" if not any(" and " in g for g in self.geoms)
                 else "in contact (with an obstacle, or the two named together)")
        return f"reachability: at t = {self.time:.2f} s every pose of {which} within the limits puts {what} {where}"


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
        if joints >= 2 and not all(hinge[1:]):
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

    def chain_pairs(self, scene=(), own=()) -> None:
        """The pairs :meth:`covers` checks: each of the checker's geoms with each obstacle, with the static scene
        geoms of ``scene`` ((link geom, scene geom) ids) and with the arm's own geoms of ``own`` ((geom, geom)
        ids); a pair of the scene or the arm's own already in contact at the start pose is left out (it would prove
        nothing about the episode). A pair's lever is its link geom's, or for two of the arm's geoms the sum of
        both (both move)."""
        index = {int(g): i for i, g in enumerate(self.geoms)}
        pairs = [(int(g), o, i, -1) for i, g in enumerate(self.geoms) for o in self.obstacles]
        pairs += [(int(a), int(b), index[int(a)], -1) for a, b in scene if int(a) in index]
        pairs += [(int(a), int(b), index[int(a)], index[int(b)]) for a, b in own
                  if int(a) in index and int(b) in index]
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)  # the start pose
        kept = [p for p in pairs[len(self.geoms) * len(self.obstacles):]
                if mujoco.mj_geomDistance(m, d, p[0], p[1], 10.0, self._fromto) >= 0.0]
        pairs = pairs[:len(self.geoms) * len(self.obstacles)] + kept
        self.pairs = np.array([p[:2] for p in pairs], dtype=np.int32).reshape(-1, 2)
        self.pair_lever = np.array([self.lever[i] + (self.lever[j] if j >= 0 else 0.0) for _, _, i, j in pairs])
        self.pair_lever = self.pair_lever.reshape(len(pairs), self.joints)
        self._stack = np.empty((2, CHAIN_BUDGET + 1, self.joints))  # the split's scratch, reused every instant
        name = functools.partial(mujoco.mj_id2name, m, mujoco.mjtObj.mjOBJ_GEOM)
        self.pair_names = tuple(name(int(a)) if b in self.obstacles else f"{name(int(a))} and {name(int(b))}"
                                for a, b in self.pairs)

    def covers(self, low, high, probes) -> tuple[bool, tuple[str, ...], int]:
        """Whether every pose of the box ``[low, high]`` of the checker's joints puts one of its pairs
        (:meth:`chain_pairs`) in contact, by :func:`_chain_in_contact`; the pairs the parts were proven on (a link
        geom's name for its pairs with the obstacles, both names for a pair of the scene or the arm's own); the
        parts it split."""
        m, d = self.model, self.data
        model, data = mjc.addresses(m, d)
        proven = np.zeros(self.pairs.shape[0], dtype=np.int64)
        stack = self._stack
        index = np.asarray(self.robot.qpos[:self.joints], dtype=np.int64)
        parts = _chain_in_contact(np.asarray(low, dtype=float), np.asarray(high, dtype=float), mjc.FUNCTIONS, model,
                                  data, d.qpos, index, self.pairs, self.pair_lever, self._fromto,
                                  np.ascontiguousarray(probes[:, :self.joints]), CHAIN_BUDGET, proven, stack[0],
                                  stack[1])
        hit = dict.fromkeys(name for name, on in zip(self.pair_names, proven, strict=True) if on)
        return parts > 0, tuple(hit), abs(parts)

    def distances(self, angles) -> np.ndarray:
        """(G,): each geom's smallest surface distance to the obstacles with the first joints at ``angles``."""
        m, d = self.model, self.data
        d.qpos[self.robot.qpos[:self.joints]] = angles
        mujoco.mj_kinematics(m, d)
        return np.array([min(mujoco.mj_geomDistance(m, d, int(g), o, 10.0, self._fromto) for o in self.obstacles)
                         for g in self.geoms])


def arm_reachability_proof(model, robot, home, table, duration: float, obstacle_geoms,
                           until: float | None = None, scene=(), own=()) -> ArmReachProof | None:
    """A proof that every motion of ``robot`` (a :class:`~sim.mujoco_robot.MujocoRobot` of ``model``) from rest at
    ``home`` within its limits collides with the obstacles whose geoms are ``obstacle_geoms``, moving by
    ``table(times) -> (centres (N, K, 3), vel, acc, quats (N, K, 4), spins)``, before ``until`` (default
    ``duration``) [s]; or None (see the module). The whole chain's bound also counts a contact of the pairs
    ``scene`` (link geom, static scene geom) and ``own`` (two of the arm's geoms), by geom id, as a collision."""
    end = duration if until is None else min(until, duration)
    times = np.arange(0.0, end + 1e-9, REACH_DT)
    centres, _, _, quats, _ = table(times)
    limits, home = robot.limits, np.asarray(home, dtype=float)
    checkers = [_Checker(model, robot, home, joints, obstacle_geoms) for joints in (1, 2) if joints <= robot.n]
    checkers = [c for c in checkers if c.geoms.size]
    chain = _Checker(model, robot, home, robot.n, obstacle_geoms) if robot.n > 2 else None
    chain = chain if chain is not None and chain.geoms.size else None
    if chain is not None:
        chain.chain_pairs(scene, own)
    if not checkers and chain is None:
        return None
    rng = np.random.default_rng(0)
    probe = rng.uniform(size=(PROBES, 2))
    chain_probe = rng.uniform(size=(PROBES, robot.n))
    spent = 0  # the whole chain's parts so far
    for k, t in enumerate(times):
        proof = _first_joints_proof(checkers, home, limits, robot.n, float(t), centres[k], quats[k], probe)
        if proof is None and chain is not None and spent < CHAIN_TOTAL:  # its own probes refute an instant first
            chain.place(centres[k], quats[k])
            whole = np.array([reachable_range(home[j], 0.0, float(t), limits.lower[j], limits.upper[j],
                                              limits.velocity[j], limits.acceleration[j]) for j in range(robot.n)])
            proven, geoms, parts = chain.covers(whole[:, 0], whole[:, 1], chain_probe)
            spent += parts
            proof = ArmReachProof(float(t), robot.n, geoms) if proven else None
        if proof is not None:
            return proof
    return None


def _first_joints_proof(checkers, home, limits, n: int, t: float, centres, quats, probe) -> ArmReachProof | None:
    """The proof of the first one or two joints' geoms at ``t`` [s] (obstacles at ``centres``, ``quats``), if
    every pose of their box puts one inside an obstacle (:func:`_covers`), else None."""
    if not checkers:
        return None
    box = [reachable_range(home[j], 0.0, t, limits.lower[j], limits.upper[j], limits.velocity[j],
                           limits.acceleration[j]) for j in range(min(2, n))]
    for checker in checkers:
        checker.place(centres, quats)
    # A quick refutation first: one reachable pose clear of every obstacle, for every set, ends this instant.
    low, high = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    for u in probe[:, :len(box)]:
        angles = low + u * (high - low)
        if all(np.all(c.distances(angles[:c.joints]) >= 0.0) for c in checkers):
            return None
    for checker in checkers:
        if _covers(checker, box[:checker.joints]):
            return ArmReachProof(t, checker.joints, checker.names)
    return None

@njit(cache=True)
def _chain_distances(q, functions, model, data, qpos, index, pairs, fromto, out):  # pragma: no cover - compiled
    """``out[p]``: the surface distance of the geoms ``pairs[p]`` with the checker's joints at ``q`` (MuJoCo's
    kinematics, then ``mj_geomDistance``, a false zero checked)."""
    for j in range(q.size):
        qpos[index[j]] = q[j]
    mjc.call(functions[mjc.KINEMATICS], model, data)
    for p in range(pairs.shape[0]):
        distance = mjc.geom_distance(functions[mjc.GEOM_DISTANCE], model, data, pairs[p, 0], pairs[p, 1], 10.0,
                                     fromto.ctypes.data)
        out[p] = mjc.checked_distance(distance, fromto)


@njit(cache=True)
def _chain_in_contact(lo, hi, functions, model, data, qpos, index, pairs, lever, fromto, probes, budget, proven,
                      stack_lo, stack_hi):  # pragma: no cover - compiled
    """Whether every pose in the box ``[lo, hi]`` of the joints puts one of the geom ``pairs`` (P, 2) in contact:
    the parts it took (``proven[p]`` set for each pair a part was proven on), or minus the parts it split if a pose
    is clear (one of the ``probes``, tried first: 0, or a part's centre) or more than ``budget`` parts would be
    needed. A part is proven when at its centre some pair p has ``distance_p + sum_j lever[p, j] x half-width_j <
    0`` (no point of its geoms moves farther apart or closer within the part); parts are split across the joint
    whose width moves the pairs most."""
    n, G = lo.size, pairs.shape[0]
    q, distance = np.empty(n), np.empty(G)
    for p in range(probes.shape[0]):
        for j in range(n):
            q[j] = lo[j] + probes[p, j] * (hi[j] - lo[j])
        _chain_distances(q, functions, model, data, qpos, index, pairs, fromto, distance)
        if distance.min() >= 0.0:
            return 0
    stack_lo[0], stack_hi[0] = lo, hi
    top, parts = 1, 0
    while top > 0:
        top -= 1
        parts += 1
        if parts > budget:
            return -parts
        part_lo, part_hi = stack_lo[top].copy(), stack_hi[top].copy()
        for j in range(n):
            q[j] = 0.5 * (part_lo[j] + part_hi[j])
        _chain_distances(q, functions, model, data, qpos, index, pairs, fromto, distance)
        if distance.min() >= 0.0:
            return -parts
        done = False
        for g in range(G):
            margin = 0.0
            for j in range(n):
                margin += lever[g, j] * 0.5 * (part_hi[j] - part_lo[j])
            if distance[g] + margin < 0.0:
                proven[g] = 1
                done = True
                break
        if done:
            continue
        split, widest = 0, -1.0
        for j in range(n):
            weight = 0.0
            for g in range(G):
                weight = max(weight, lever[g, j] * (part_hi[j] - part_lo[j]))
            if weight > widest:
                split, widest = j, weight
        if top + 2 > budget:
            return -parts
        middle = 0.5 * (part_lo[split] + part_hi[split])
        stack_lo[top], stack_hi[top] = part_lo, part_hi
        stack_hi[top, split] = middle
        stack_lo[top + 1], stack_hi[top + 1] = part_lo, part_hi
        stack_lo[top + 1, split] = middle
        top += 2
    return parts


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
