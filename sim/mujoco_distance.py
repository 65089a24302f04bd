"""MuJoCo's geom-pair distance as a :class:`~controller.distance.DistanceQuery`: for every link geom of a
:class:`~sim.mujoco_robot.MujocoRobot` and every obstacle geom (on a mocap body), ``mj_geomDistance`` gives the
distance surface to surface and the nearest points; :func:`~controller.surfaces.distance_rates` gives its first and
second derivatives with the nearest points sliding over both surfaces (here its compiled twin,
:func:`~controller.surface_kernel.pair_rates`, in one compiled loop over the pairs). The safety distance ``d`` is then a
clearance between surfaces.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from armsim.controller.distance import DistanceQuery, Pairs
from armsim.controller.errors import InvalidParameterError
from armsim.controller.hull import hull_planes
from armsim.controller.surface_kernel import (
    PAIR_COLUMNS,
    PAIR_DISTANCE,
    PAIR_DRIFT,
    PAIR_LINK,
    PAIR_NORMAL,
    PAIR_OBSTACLE,
    PAIR_POINT_A,
    PAIR_POINT_B,
    PAIR_RATE,
    PAIR_SLIDING,
    PAIR_TOUCHING,
    SCRATCH_SIZE,
    _point_motion,
    pair_rates,
)
from armsim.controller.surfaces import KINDS, Primitive
from armsim.controller.terms.obstacle import broadphase_reach
from armsim.sim import mjc
from armsim.sim.mujoco_robot import MujocoRobot, MujocoRobotState

#: MuJoCo's geom types by this project's primitive names.
KIND = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
        int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mujoco.mjtGeom.mjGEOM_BOX): "box",
        int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid", int(mujoco.mjtGeom.mjGEOM_MESH): "mesh"}
#: Index into :data:`~controller.surfaces.KINDS` of each MuJoCo geom type (-1: not supported). A plane (a scene's
#: floor) is a flat face: the hull of one plane, :data:`PLANE_FACE` (its local z the normal), as a mesh's face is.
KIND_INDEX = np.full(int(mujoco.mjtGeom.mjNGEOMTYPES), -1, dtype=np.int64)
for _type, _kind in KIND.items():
    KIND_INDEX[_type] = KINDS.index(_kind)
PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
KIND_INDEX[PLANE] = KINDS.index("mesh")
PLANE_FACE = np.array([[0.0, 0.0, 1.0, 0.0]])
#: The geom types a scene geom may have to be a barrier (a height field or an SDF is not).
SCENE_TYPES = (*KIND, PLANE)


def mesh_planes(model, geom: int) -> np.ndarray:
    """The face planes (P, 4) of the convex hull MuJoCo collides mesh geom ``geom`` as, in the geom's frame (its
    vertices' frame): :func:`~controller.hull.hull_planes` of the hull MuJoCo computed (``mesh_graph``), or of
    the mesh's own faces where it keeps no hull."""
    mesh = int(model.geom_dataid[geom])
    start = int(model.mesh_vertadr[mesh])
    vertices = model.mesh_vert[start:start + int(model.mesh_vertnum[mesh])]
    adr = int(model.mesh_graphadr[mesh])
    if adr >= 0:  # numvert, numface, vert_edgeadr, vert_globalid, edge_localid (numvert + 3 numface), faces
        nv, nf = int(model.mesh_graph[adr]), int(model.mesh_graph[adr + 1])
        first = adr + 2 + 3 * nv + 3 * nf
        faces = model.mesh_graph[first:first + 3 * nf]
    else:
        first = int(model.mesh_faceadr[mesh])
        faces = model.mesh_face[first:first + int(model.mesh_facenum[mesh])]
    return hull_planes(vertices, faces)


def _kind(model, geom: int) -> str:
    """The primitive name of ``geom``'s type; a type the distance code does not have is refused."""
    kind = KIND.get(int(model.geom_type[geom]))
    if kind is None:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
        raise InvalidParameterError(f"geom {name!r}: only sphere, capsule, cylinder, box, ellipsoid and mesh geoms "
                                    "are supported as links or obstacles")
    return kind


def _primitive(model, data, geom: int) -> Primitive:
    plane = int(model.geom_type[geom]) == PLANE
    kind = "mesh" if plane else _kind(model, geom)
    return Primitive(kind, tuple(model.geom_size[geom]), data.geom_xpos[geom].copy(),
                     data.geom_xmat[geom].reshape(3, 3).copy(),
                     planes=PLANE_FACE if plane else (mesh_planes(model, geom) if kind == "mesh" else None))


class _ContactRules:
    """MuJoCo's rules for whether two geoms of ``model`` may collide, but for the bodies' welds and parents: their
    contype and conaffinity meet either way or a ``<pair>`` names them, and no ``<exclude>`` names their bodies."""

    def __init__(self, model):
        self.model = model
        self.excluded = {int(x) for x in model.exclude_signature}
        self.explicit = {frozenset((int(a), int(c))) for a, c in zip(model.pair_geom1, model.pair_geom2, strict=True)}

    def allow(self, ga: int, gb: int) -> bool:
        m = self.model
        meet = (m.geom_contype[ga] & m.geom_conaffinity[gb]) or (m.geom_contype[gb] & m.geom_conaffinity[ga])
        if not meet and frozenset((ga, gb)) not in self.explicit:
            return False
        ba, bb = int(m.geom_bodyid[ga]), int(m.geom_bodyid[gb])
        return (ba << 16) + bb not in self.excluded and (bb << 16) + ba not in self.excluded


def scene_geoms(robot: MujocoRobot, obstacle_geoms=()) -> tuple[list[tuple[int, int]], list[str]]:
    """The pairs ``(link, geom)`` of the arm's link geoms (by their index in ``robot.link_geoms``) and the scene's
    static geoms that MuJoCo lets collide, by its own rules: a geom of the world body or of a body welded to it
    (a free body's joint is removed when the arm is prepared: it is held where the model puts it), or of a mocap
    body the scenario does not move, not one of ``obstacle_geoms`` nor of the bodies the arm hangs from (its mount:
    the arm's own body), whose
    contype and conaffinity meet the link geom's either way (or that a ``<pair>`` names with it), unless an
    ``<exclude>`` names their two bodies. Also the names of the static geoms left out for their type (a height
    field or an SDF has no distance rates here)."""
    model = robot.model
    first = int(model.jnt_bodyid[robot.joints[0]])
    mount, b = set(), int(model.body_parentid[first])
    while b > 0:
        mount.add(b)
        b = int(model.body_parentid[b])
    rules = _ContactRules(model)
    obstacles = {int(g) for g in obstacle_geoms}
    pairs, skipped = [], []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        # static: welded to the world, or a mocap body that is not an obstacle's (nothing moves it in a run)
        static = int(model.body_weldid[body]) == 0 or int(model.body_mocapid[body]) >= 0
        if g in obstacles or body in mount or not static:
            continue
        for link, lg in enumerate(robot.link_geoms):
            if not rules.allow(int(lg), g):
                continue
            if int(model.geom_type[g]) not in SCENE_TYPES:
                skipped.append(_name(model, g))
                break
            pairs.append((link, g))
    return pairs, sorted(set(skipped))


class MujocoGeomDistance(DistanceQuery):
    """Every link geom of ``robot`` against every geom of ``obstacles`` (names of geoms on mocap bodies).

    The obstacles' centres passed to :meth:`pairs` are their mocap bodies' positions; their orientations and spin
    (angular velocity, (K, 3) [rad/s], default none) are :attr:`orientation` and :attr:`spin`, which a loop with
    spinning obstacles updates. Pairs farther apart than ``detection`` [m] get the material points' second
    derivative, without the sliding term (their rows cannot bind: the barrier's ``k1 k2 (D - d)`` dwarfs it).
    With ``broadphase`` (the default), :meth:`pairs` given the step's bounds leaves out each pair that
    :func:`left_out` proves redundant this step (their distance then the bounding spheres' lower bound).
    """

    def __init__(self, robot: MujocoRobot, obstacles, spin=None, detection: float = 0.3, scene=(),
                 self_collision=(), broadphase: bool = True):
        self.detection = float(detection)
        self.broadphase = bool(broadphase)
        self._reach = geom_reach(robot.model)
        model = robot.model
        self.robot = robot
        self.geoms = []
        for name in obstacles:
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if g < 0:
                raise InvalidParameterError(f"no obstacle geom named {name!r}")
            if model.body_mocapid[model.geom_bodyid[g]] < 0:
                raise InvalidParameterError(f"obstacle geom {name!r} is not on a mocap body")
            _kind(model, g)
            self.geoms.append(g)
        for g in robot.link_geoms:
            _kind(model, int(g))
        self.mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in self.geoms]
        self.orientation = np.array([model.body_quat[model.geom_bodyid[g]] for g in self.geoms]).reshape(-1, 4)
        self.spin = np.zeros((len(self.geoms), 3)) if spin is None else np.asarray(spin, dtype=float).reshape(-1, 3)
        # The scene's static geoms (:func:`scene_geoms`), each an obstacle after the K moving ones, at rest.
        self.scene = [(int(link), int(g)) for link, g in scene]
        self.scene_left_out: list[str] = []
        self.scene_geoms = list(dict.fromkeys(g for _, g in self.scene))
        # The arm's own pairs (:func:`self_pairs`): link a against link b, both moving; in the pair index, link b is
        # "obstacle" first_self + b.
        self.self_collision = [(int(a), int(b)) for a, b in self_collision]
        K, links = len(self.geoms), robot.link_geoms
        self.first_self = K + len(self.scene_geoms)
        self._pairs = np.array([(int(g_link), g, link, k) for link, g_link in enumerate(links)
                                for k, g in enumerate(self.geoms)]
                               + [(int(links[link]), g, link, K + self.scene_geoms.index(g)) for link, g in self.scene]
                               + [(int(links[a]), int(links[b]), a, self.first_self + b)
                                  for a, b in self.self_collision], dtype=np.int64).reshape(-1, 4)
        #: The pairs with the moving obstacles come first (link-major), then the scene's, then the arm's own.
        self.obstacle_pairs = robot.n_links * K
        self.scene_pairs = len(self.scene)
        self._planes, self._plane_range = geom_planes(model, [*map(int, robot.link_geoms), *self.geoms,
                                                              *self.scene_geoms])

    def pair_count(self, robot, n_obstacles: int) -> int:
        return self._pairs.shape[0]

    def pairs(self, state: MujocoRobotState, centres, vel, acc, bounds=None) -> Pairs:
        robot = self.robot
        m, d = robot.model, robot.data
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        K, L = len(self.geoms), robot.n_links
        if centres.shape[0] != K:
            raise InvalidParameterError(f"{centres.shape[0]} obstacle centres for {K} obstacle geoms")
        for k, body in enumerate(self.mocap):
            d.mocap_pos[body] = centres[k]
            d.mocap_quat[body] = self.orientation[k]
        mujoco.mj_kinematics(m, d)  # the obstacles' poses (the arm's are unchanged)
        n, S = robot.n, len(self.scene_geoms)
        # (origin, velocity, acceleration, omega, alpha) of links, obstacles, and the scene's geoms (at rest)
        motions = np.zeros((L + K + S, 5, 3))
        motions[L + K:, 0] = d.geom_xpos[self.scene_geoms] if S else 0.0
        jo, jw = np.zeros((L, 3, n)), np.zeros((L, 3, n))
        for link in range(L):
            origin, jo[link], jw[link], a_o, alpha, w = state.link_frame(link)
            motions[link] = origin, jo[link] @ state.dq, a_o, w, alpha
        motions[L:L + K, 0], motions[L:L + K, 1], motions[L:L + K, 2] = centres, vel, acc
        motions[L:L + K, 3] = self.spin
        P = self._pairs.shape[0]
        out, rows = np.zeros((P, PAIR_COLUMNS)), np.zeros((P, n))
        if bounds is not None and self.broadphase:
            lo, hi, params = bounds
            reach, lo, hi = broadphase_reach(params), np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        else:
            reach, lo, hi = np.zeros(0), np.zeros(n), np.zeros(n)
        _pair_rows(mjc.FUNCTIONS[mjc.GEOM_DISTANCE], *mjc.addresses(m, d), self._pairs, m.geom_type, m.geom_size,
                   d.geom_xpos, d.geom_xmat, self._reach, self._planes, self._plane_range, motions, jo, jw,
                   self.detection, self.first_self, reach, np.asarray(state.dq, dtype=float), lo, hi, out, rows)
        if np.any(out[:, PAIR_TOUCHING]):
            bad = self._pairs[int(np.argmax(out[:, PAIR_TOUCHING]))]
            raise InvalidParameterError(f"link geom {_name(m, int(bad[0]))!r} touches obstacle geom "
                                        f"{_name(m, int(bad[1]))!r}: no distance rates")
        return pairs_of(out, rows, self._pairs[:, PAIR_LINK].copy(), self._pairs[:, PAIR_OBSTACLE].copy())


def self_pairs(robot: MujocoRobot) -> list[tuple[int, int]]:
    """The pairs ``(a, b)`` (indices into ``robot.link_geoms``, a < b) of the arm's own geoms that MuJoCo lets
    collide, by its rules: on bodies not welded together, with contype and conaffinity that meet either way (or a
    ``<pair>`` naming them), no ``<exclude>`` of the two bodies, and not a parent and its child (unless the model
    turns that filter off, or the parent is welded to the world)."""
    model = robot.model
    rules = _ContactRules(model)
    filter_parent = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    weld, parent = model.body_weldid, model.body_parentid
    pairs = []
    links = [int(g) for g in robot.link_geoms]
    for a, ga in enumerate(links):
        for b in range(a + 1, len(links)):
            gb = links[b]
            wa, wb = int(weld[model.geom_bodyid[ga]]), int(weld[model.geom_bodyid[gb]])
            if wa == wb or not rules.allow(ga, gb):
                continue
            if filter_parent and wa and wb and (wa == int(weld[parent[wb]]) or wb == int(weld[parent[wa]])):
                continue
            if int(model.geom_type[ga]) not in SCENE_TYPES or int(model.geom_type[gb]) not in SCENE_TYPES:
                continue
            pairs.append((a, b))
    return pairs


def arm_query(robot: MujocoRobot, n_obstacles: int, scene: bool = True, self_collision: bool = True,
              drop=()) -> MujocoGeomDistance:
    """The distance query of a run of ``robot`` with obstacles ``obstacle0 ...``: every link geom against each
    obstacle geom; with ``scene``, against the scene's static geoms MuJoCo lets collide with it
    (:func:`scene_geoms`); with ``self_collision``, the arm's own geom pairs MuJoCo lets collide
    (:func:`self_pairs`); but the pairs of geom names ``drop`` (:func:`~sim.model.with_pairs`), each of which must
    be one of those."""
    names = [f"obstacle{k}" for k in range(n_obstacles)]
    model = robot.model
    geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in names]
    pairs, left_out = scene_geoms(robot, geoms) if scene else ([], [])
    own = self_pairs(robot) if self_collision else []
    if drop:
        links = [int(g) for g in robot.link_geoms]
        dropped = {frozenset(map(str, pair)) for pair in drop}
        named = {frozenset((_name(model, links[link]), _name(model, g))): (link, g) for link, g in pairs}
        named_own = {frozenset((_name(model, links[a]), _name(model, links[b]))): (a, b) for a, b in own}
        missing = [sorted(pair) for pair in dropped if pair not in named and pair not in named_own]
        if missing:
            raise InvalidParameterError(f"drop_pairs: {missing[0]} is not a pair the barriers have (a link geom "
                                        "and a static scene geom, or two of the arm's geoms, that MuJoCo collides)")
        pairs = [p for key, p in named.items() if key not in dropped]
        own = [p for key, p in named_own.items() if key not in dropped]
    query = MujocoGeomDistance(robot, names, scene=pairs, self_collision=own)
    query.scene_left_out = left_out  # static geoms MuJoCo collides with that are no barrier (a run says so)
    return query


def pairs_of(out: np.ndarray, rows: np.ndarray, link: np.ndarray, obstacle: np.ndarray) -> Pairs:
    """The :class:`~controller.distance.Pairs` of pair rows ``out`` (P, ``PAIR_COLUMNS``) and their ``n^T J``
    ``rows`` (P, n), copied (the buffers are reused next step)."""
    return Pairs(link=link, obstacle=obstacle, distance=out[:, PAIR_DISTANCE].copy(),
                 point=out[:, PAIR_POINT_A:PAIR_POINT_A + 3].copy(), normal=out[:, PAIR_NORMAL:PAIR_NORMAL + 3].copy(),
                 rate=out[:, PAIR_RATE].copy(), drift=out[:, PAIR_DRIFT].copy(), sliding=out[:, PAIR_SLIDING].copy(),
                 row=rows.copy())


def geom_planes(model, geoms) -> tuple[np.ndarray, np.ndarray]:
    """The hull planes of the mesh geoms among ``geoms``, stacked (P, 4), and each model geom's ``(start, count)``
    rows in them (ngeom, 2); count 0 for every other geom."""
    planes, ranges, start = [], np.zeros((model.ngeom, 2), dtype=np.int64), 0
    for g in dict.fromkeys(geoms):
        kind = int(model.geom_type[g])
        if kind in (int(mujoco.mjtGeom.mjGEOM_MESH), PLANE):
            planes.append(mesh_planes(model, g) if kind != PLANE else PLANE_FACE)
            ranges[g] = start, planes[-1].shape[0]
            start += planes[-1].shape[0]
    return (np.concatenate(planes) if planes else np.zeros((0, 4))), ranges


def _name(model, geom: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"#{geom}"


#: A row whose range over the acceleration box is below this [m/s^2] cannot bind by more than it: the braking row of
#: a geom that the joints barely move (a capsule on its joint's axis, where only rounding errors move it) is taken
#: as redundant.
BRAKING_NEGLIGIBLE = 1e-12

#: MuJoCo's capsule geom type, for the compiled kernels.
CAPSULE_TYPE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)

#: ``reach``'s entries (:func:`~controller.terms.obstacle.broadphase_reach`).
REACH_K1, REACH_K2, REACH_SAFETY, REACH_BRAKING_GAIN, REACH_BRAKEABLE = 0, 1, 2, 3, 4


@njit(cache=True, inline="always")
def _norm3(x0, x1, x2):  # pragma: no cover - compiled
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


@njit(cache=True, inline="always")
def _point_bounds(motion, rho):  # pragma: no cover - compiled
    """The most speed and acceleration (at ``ddq = 0``) of any point within ``rho`` of the origin of a body that moves
    by ``motion`` (origin, velocity, acceleration, angular velocity, angular acceleration)."""
    w = _norm3(motion[3, 0], motion[3, 1], motion[3, 2])
    speed = _norm3(motion[1, 0], motion[1, 1], motion[1, 2]) + w * rho
    accel = _norm3(motion[2, 0], motion[2, 1], motion[2, 2]) + (_norm3(motion[4, 0], motion[4, 1], motion[4, 2])
                                                              + w * w) * rho
    return speed, accel


#: The entries of :func:`link_bounds`' row for a link geom: its centre's acceleration at ``ddq = 0`` (3), how far
#: its core points' acceleration may differ from it; then per joint ``|J_g,i|``, how far its core points' entry may
#: differ from it, and ``J_g,i`` (3) (``BOUND_JOINTS`` on).
BOUND_ACCEL, BOUND_ACCEL_SLACK, BOUND_JOINTS = 0, 3, 4
BOUND_PER_JOINT = 5


@njit(cache=True, inline="always")
def _cross_norm(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return _norm3(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


@njit(cache=True)
def link_bounds(centre, reach_a, axis, motion, jo, jw, out):  # pragma: no cover - compiled
    """Into ``out`` (``BOUND_JOINTS + BOUND_PER_JOINT n``,): what :func:`left_out` needs of a link's geom (centre
    ``centre``, ``reach_a`` from :func:`geom_reach`) on the body moving by ``motion`` (origin, velocity,
    acceleration at ``ddq = 0``, angular velocity and acceleration) with origin Jacobians ``jo``, ``jw`` (3, n),
    whatever the pair. ``axis``: a capsule's unit axis (its core points then lie on it, within the half-length of
    the centre: ``|Jw_i x (p - c)| <= half |Jw_i x axis|``), or zeros (anywhere within the core's reach)."""
    r0, r1, r2 = centre[0] - motion[0, 0], centre[1] - motion[0, 1], centre[2] - motion[0, 2]
    _, _, _, out[BOUND_ACCEL], out[BOUND_ACCEL + 1], out[BOUND_ACCEL + 2] = _point_motion(motion, centre[0],
                                                                                          centre[1], centre[2])
    w0, w1, w2 = motion[3, 0], motion[3, 1], motion[3, 2]
    e0, e1, e2 = motion[4, 0], motion[4, 1], motion[4, 2]
    x0, x1, x2 = axis[0], axis[1], axis[2]
    along_axis = x0 != 0.0 or x1 != 0.0 or x2 != 0.0
    core = reach_a[1]
    if along_axis:  # a - c = s axis: alpha x (s axis) + w x (w x (s axis))
        out[BOUND_ACCEL_SLACK] = core * (_cross_norm(e0, e1, e2, x0, x1, x2)
                                         + _norm3(w0, w1, w2) * _cross_norm(w0, w1, w2, x0, x1, x2))
    else:
        out[BOUND_ACCEL_SLACK] = (_norm3(e0, e1, e2) + w0 * w0 + w1 * w1 + w2 * w2) * core
    for i in range(jo.shape[1]):
        g0 = jo[0, i] + jw[1, i] * r2 - jw[2, i] * r1  # J_g,i = Jo_i + Jw_i x r: the centre's velocity per joint i
        g1 = jo[1, i] + jw[2, i] * r0 - jw[0, i] * r2
        g2 = jo[2, i] + jw[0, i] * r1 - jw[1, i] * r0
        at = BOUND_JOINTS + BOUND_PER_JOINT * i
        out[at] = _norm3(g0, g1, g2)
        out[at + 1] = core * (_cross_norm(jw[0, i], jw[1, i], jw[2, i], x0, x1, x2) if along_axis
                              else _norm3(jw[0, i], jw[1, i], jw[2, i]))
        out[at + 2], out[at + 3], out[at + 4] = g0, g1, g2


@njit(cache=True, inline="always")
def left_out(centre_a, reach_a, bounds_a, centre_b, reach_b, motion_b, dq, reach, lo, hi,
             detection):  # pragma: no cover - compiled
    """The broadphase's test for one pair of a link's geom a (``bounds_a`` from :func:`link_bounds`) and an
    obstacle's or the scene's geom b (not moved by the joints; ``motion_b`` its body's motion): ``centre_*`` the
    geoms' centres, ``reach_*`` (2,) their bounding sphere's radius and their core's reach from the centre
    (:func:`geom_reach`); ``dq`` the joint rates. Returns the bounding spheres' lower bound on the distance [m] if
    the pair's rows are redundant for every acceleration in ``lo <= ddq <= hi``, else 0 (not left out; a plane,
    radius 0, never is).

    Where the spheres are ``L`` apart and ``D >= D_lb = L - r_a - r_b >= detection``, the pair's drift has no
    sliding term. The pair's points are its geoms' core points, within ``c_a``, ``c_b`` of the centres, so its
    normal ``n`` is within ``tilt = 2 sin(asin((c_a + c_b) / L) / 2)`` of the centres' direction ``n0``, and each
    joint's entry ``u_i = n^T J_p,i`` of the row lies within ``|n0^T J_g,i| -+ (tilt |J_g,i| + c_a |Jw_i|)`` (``J_g``
    a's centre's Jacobian; for a capsule, whose core is its axis, ``c_a |Jw_i x axis|``): call the bounds ``lo_u_i
    <= |u_i| <= up_i``. Then ``|D'| <= V = sum_i up_i |dq_i| + V_b`` (``V_b`` b's points' speed bound), ``D''(0) >=
    n0^T a_g - tilt |a_g| - s_a - Acc_b =: -Acc`` (``a_g`` a's centre's acceleration at ``ddq = 0``, ``s_a`` how far
    a core point's may differ from it, ``Acc_b`` b's points' acceleration bound), the box moves the row by at most
    ``M = sum_i up_i max(|lo_i|, |hi_i|)`` over a range of at most ``W = sum_i up_i (hi_i - lo_i)``, and it allows
    a deceleration along ``n`` of at least ``A_lb = -Acc + sum_i lo_u_i min(-lo_i, hi_i)`` (a joint whose box
    excludes 0 counting ``-up_i min(|lo_i|, |hi_i|)``). The barrier's row ``-n^T J ddq <= (k1 +
    k2) D' + k1 k2 (D - d) + D''(0)`` holds over the box if ``k1 k2 (D_lb - d) >= (k1 + k2) V + Acc + M``; where the
    rows brake early (:func:`~controller.terms.obstacle.brake_early`), its braking row holds too if ``A_lb > 0`` and
    ``gamma A_lb (D_lb - d) >= V (W + gamma V / 2)``, or if ``W`` is below :data:`BRAKING_NEGLIGIBLE` (the braking
    row lies between the box's least and most of the row, so it can then bind by no more than that).
    ``tests/test_broadphase.py`` checks both rows against the computed ones."""
    radius_a, radius_b = reach_a[0], reach_b[0]
    if radius_a <= 0.0 or radius_b <= 0.0:
        return 0.0
    s0, s1, s2 = centre_a[0] - centre_b[0], centre_a[1] - centre_b[1], centre_a[2] - centre_b[2]
    apart = _norm3(s0, s1, s2)
    bound = apart - radius_a - radius_b
    safety = reach[REACH_SAFETY]
    if bound < detection or bound <= safety:
        return 0.0
    k1, k2, gain = reach[REACH_K1], reach[REACH_K2], reach[REACH_BRAKING_GAIN]
    gap = bound - safety
    rho_b = _norm3(centre_b[0] - motion_b[0, 0], centre_b[1] - motion_b[0, 1], centre_b[2] - motion_b[0, 2]) + radius_b
    speed, accel_b = _point_bounds(motion_b, rho_b)
    sine = min(1.0, (reach_a[1] + reach_b[1]) / apart)
    tilt = np.sqrt(max(0.0, 2.0 - 2.0 * np.sqrt(1.0 - sine * sine)))  # |n - n0|
    n0, n1, n2 = s0 / apart, s1 / apart, s2 / apart
    # D''(0) >= n^T a_a - |a_b| >= n0^T a_g - tilt |a_g| - slack - Acc_b (a_g: a's centre's acceleration)
    a0, a1, a2 = bounds_a[BOUND_ACCEL], bounds_a[BOUND_ACCEL + 1], bounds_a[BOUND_ACCEL + 2]
    drift = n0 * a0 + n1 * a1 + n2 * a2 - tilt * _norm3(a0, a1, a2) - bounds_a[BOUND_ACCEL_SLACK] - accel_b
    most, width, decel = 0.0, 0.0, drift
    for i in range(lo.size):
        at = BOUND_JOINTS + BOUND_PER_JOINT * i
        along = abs(n0 * bounds_a[at + 2] + n1 * bounds_a[at + 3] + n2 * bounds_a[at + 4])
        slack = tilt * bounds_a[at] + bounds_a[at + 1]
        up = along + slack
        speed += up * abs(dq[i])
        most += up * max(abs(lo[i]), abs(hi[i]))
        width += up * (hi[i] - lo[i])
        if lo[i] <= 0.0 <= hi[i]:
            if along > slack:
                decel += (along - slack) * min(-lo[i], hi[i])
        else:
            decel -= up * min(abs(lo[i]), abs(hi[i]))
    if k1 * k2 * gap + drift < (k1 + k2) * speed + most:
        return 0.0
    if reach[REACH_BRAKEABLE] > 0.5 and speed > 0.0 and width > BRAKING_NEGLIGIBLE:
        if decel <= 0.0 or gain * decel * gap < speed * (width + 0.5 * gain * speed):
            return 0.0
    return bound


def geom_reach(model) -> np.ndarray:
    """(ngeom, 2) each geom's bounding sphere radius [m] (``geom_rbound``; 0 for a plane) and its core's reach from
    its centre [m], the core being where :func:`~controller.surface_kernel.pair_rates` takes the pair's points: a
    sphere's centre (0), a capsule's axis (its half-length), the surface for the other kinds (the radius)."""
    out = np.zeros((model.ngeom, 2))
    out[:, 0] = model.geom_rbound
    out[:, 1] = model.geom_rbound
    sphere, capsule = model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE, model.geom_type == CAPSULE_TYPE
    out[sphere, 1] = 0.0
    out[capsule, 1] = model.geom_size[capsule, 1]
    return out


@njit(cache=True)
def _pair_rows(function, model, data, pairs, geom_type, geom_size, geom_xpos, geom_xmat, geom_reach, planes,
               plane_range, motions, jo, jw, detection, first_self, reach, dq, lo, hi, out,
               rows):  # pragma: no cover - compiled
    """Every pair ``(link geom, obstacle geom, link, obstacle)`` of ``pairs``: ``mj_geomDistance``, then
    :func:`~controller.surface_kernel.pair_rates` into ``out`` (P, ``PAIR_COLUMNS``: its named columns), and
    ``n^T J`` of the link's nearest point into ``rows`` (P, n). ``planes``, ``plane_range``: the mesh geoms' hull
    planes (:func:`geom_planes`). A pair whose obstacle is ``first_self + b`` or more is the arm's own: link b is its
    other side, moving too, and its row is ``n^T (J_a - J_b)`` at the two nearest points.

    The broadphase: with ``reach`` (:func:`~controller.terms.obstacle.broadphase_reach`; empty: none), the joint
    rates ``dq`` and the step's acceleration bounds ``lo, hi``, a pair whose rows :func:`left_out` proves redundant
    over the whole box is left out: no ``mj_geomDistance``, no rates; its row is zero, its distance the bounding
    spheres' lower bound, so that the barrier's right side is positive and nothing brakes."""
    fromto, scratch = np.zeros(6), np.zeros(SCRATCH_SIZE)
    L = jo.shape[0]
    bounds, bounds_of, axis = np.zeros(BOUND_JOINTS + BOUND_PER_JOINT * rows.shape[1]), -1, np.zeros(3)
    for p in range(pairs.shape[0]):
        ga, gb, link, k = pairs[p, 0], pairs[p, 1], pairs[p, 2], pairs[p, 3]
        other = k - first_self  # link b of the arm's own pair, else < 0
        motion_b = motions[other] if other >= 0 else motions[L + k]
        if reach.size and other < 0:
            if ga != bounds_of:  # the link geom's own bounds, once for all its pairs in a row
                if geom_type[ga] == CAPSULE_TYPE:
                    for a in range(3):
                        axis[a] = geom_xmat[ga, 3 * a + 2]  # the geom's z axis in the world
                else:
                    axis[:] = 0.0
                link_bounds(geom_xpos[ga], geom_reach[ga], axis, motions[link], jo[link], jw[link], bounds)
                bounds_of = ga
            bound = left_out(geom_xpos[ga], geom_reach[ga], bounds, geom_xpos[gb], geom_reach[gb], motion_b, dq,
                             reach, lo, hi, detection)
            if bound > 0.0:
                for i in range(out.shape[1]):
                    out[p, i] = 0.0
                out[p, PAIR_DISTANCE] = bound
                for i in range(rows.shape[1]):
                    rows[p, i] = 0.0
                continue
        distance = mjc.geom_distance(function, model, data, np.int32(ga), np.int32(gb), 10.0, fromto.ctypes.data)
        pair_rates(KIND_INDEX[geom_type[ga]], geom_size[ga], geom_xpos[ga], geom_xmat[ga].reshape(3, 3),
                   KIND_INDEX[geom_type[gb]], geom_size[gb], geom_xpos[gb], geom_xmat[gb].reshape(3, 3),
                   fromto[:3], fromto[3:], motions[link], motion_b, distance < detection,
                   out[p], scratch, planes[plane_range[ga, 0]:plane_range[ga, 0] + plane_range[ga, 1]],
                   planes[plane_range[gb, 0]:plane_range[gb, 0] + plane_range[gb, 1]], distance < 0.0)
        n0, n1, n2 = out[p, PAIR_NORMAL], out[p, PAIR_NORMAL + 1], out[p, PAIR_NORMAL + 2]
        # n^T (J_o - [r]x J_w) = n^T J_o + (r x n)^T J_w, r from the body's origin to the nearest point
        r0 = out[p, PAIR_POINT_A] - motions[link, 0, 0]
        r1 = out[p, PAIR_POINT_A + 1] - motions[link, 0, 1]
        r2 = out[p, PAIR_POINT_A + 2] - motions[link, 0, 2]
        c0, c1, c2 = r1 * n2 - r2 * n1, r2 * n0 - r0 * n2, r0 * n1 - r1 * n0
        for i in range(rows.shape[1]):
            rows[p, i] = (n0 * jo[link, 0, i] + n1 * jo[link, 1, i] + n2 * jo[link, 2, i]
                          + c0 * jw[link, 0, i] + c1 * jw[link, 1, i] + c2 * jw[link, 2, i])
        if other >= 0:  # minus the other link's n^T J at its nearest point
            r0 = out[p, PAIR_POINT_B] - motions[other, 0, 0]
            r1 = out[p, PAIR_POINT_B + 1] - motions[other, 0, 1]
            r2 = out[p, PAIR_POINT_B + 2] - motions[other, 0, 2]
            c0, c1, c2 = r1 * n2 - r2 * n1, r2 * n0 - r0 * n2, r0 * n1 - r1 * n0
            for i in range(rows.shape[1]):
                rows[p, i] -= (n0 * jo[other, 0, i] + n1 * jo[other, 1, i] + n2 * jo[other, 2, i]
                               + c0 * jw[other, 0, i] + c1 * jw[other, 1, i] + c2 * jw[other, 2, i])
