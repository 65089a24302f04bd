"""The distance between two moving primitives and its derivatives (controller/surfaces.py), against MuJoCo: along
random rigid motions (translation, spin, both accelerating), the predicted first and second derivatives equal
finite differences of ``mj_geomDistance`` in time; the compiled twin of the rates agrees with them."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armsim.controller.errors import InvalidParameterError
from armsim.controller.surfaces import Primitive, distance_rates, rigid_motion
from armsim.sim.mujoco_distance import _primitive

SIZES = {"sphere": (0.05, 0.0, 0.0), "capsule": (0.04, 0.12, 0.0), "box": (0.06, 0.1, 0.04),
         "cylinder": (0.05, 0.08, 0.0), "ellipsoid": (0.05, 0.09, 0.07)}
#: An irregular convex polyhedron's vertices [m] (a mesh geom, which MuJoCo collides as its convex hull; the last
#: vertex is inside it).
MESH_VERTICES = ((0.06, 0.0, 0.0), (-0.05, 0.01, 0.0), (0.0, 0.07, 0.01), (0.01, -0.06, 0.0), (0.0, 0.0, 0.05),
                 (0.01, 0.01, -0.08), (0.04, 0.04, 0.03), (-0.03, -0.03, 0.03), (0.03, -0.04, -0.04), (0.0, 0.0, 0.0))
#: The pairs the any-arm issue names, the link capsule against the two MuJoCo solves by its convex solver, and
#: meshes (MuJoCo's convex solver too) against a sphere, a capsule and a box.
PAIRS = [("capsule", "sphere"), ("capsule", "box"), ("capsule", "capsule"), ("box", "sphere"),
         ("cylinder", "capsule"), ("capsule", "cylinder"), ("capsule", "ellipsoid"), ("mesh", "sphere"),
         ("mesh", "capsule"), ("capsule", "mesh"), ("mesh", "box")]


def _expm(w):
    th = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-14:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def _model(kind_a, kind_b):
    def geom(name, kind):
        if kind == "mesh":
            return f'<body name="{name}" mocap="true"><geom name="{name}" type="mesh" mesh="hull"/></body>'
        size = " ".join(str(v) for v in SIZES[kind])
        return f'<body name="{name}" mocap="true"><geom name="{name}" type="{kind}" size="{size}"/></body>'

    vertices = " ".join(f"{x} {y} {z}" for x, y, z in MESH_VERTICES)
    m = mujoco.MjModel.from_xml_string(f'<mujoco><asset><mesh name="hull" vertex="{vertices}"/></asset><worldbody>'
                                       f"{geom('a', kind_a)}{geom('b', kind_b)}</worldbody></mujoco>")
    m.opt.ccd_tolerance, m.opt.ccd_iterations = 1e-12, 500  # the convex solver's pairs, to rounding
    return m


def _trial(model, data, kinds, rng):
    """(mj distance, predicted rates, finite-difference D', D'') of one random configuration and motion, or None
    where a feature switch falls within the difference's window (D is not twice differentiable there)."""
    bodies = []
    for i in range(2):
        p0 = rng.uniform(-0.05, 0.05, 3)
        if i == 1:
            direction = rng.normal(size=3)
            p0 = p0 + direction / np.linalg.norm(direction) * rng.uniform(0.2, 0.3)
        bodies.append((p0, _expm(rng.normal(size=3)), rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3),
                       rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)))
    fromto, quat = np.zeros(6), np.zeros(4)

    def distance(t):
        for i, (p0, R0, v, a, w, alpha) in enumerate(bodies):
            data.mocap_pos[i] = p0 + v * t + 0.5 * a * t * t
            mujoco.mju_mat2Quat(quat, (_expm(w * t + 0.5 * alpha * t * t) @ R0).ravel())
            data.mocap_quat[i] = quat
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, 0, 1, 10.0, fromto)

    d0 = distance(0.0)
    if d0 <= 1e-3:
        return None
    ends = fromto.copy()
    prims = [_primitive(model, data, i) for i in range(2)]  # at t = 0; a mesh's geom frame is not its body's
    motions = [rigid_motion(p0, v, a, w, alpha) for p0, _, v, a, w, alpha in bodies]
    rates = distance_rates(prims[0], prims[1], ends[:3], ends[3:], motions[0], motions[1])
    _assert_compiled_agrees(prims, [np.array([p0, v, a, w, alpha]) for p0, _, v, a, w, alpha in bodies], ends,
                            rates)

    def second(h):
        return (distance(h) - 2 * d0 + distance(-h)) / h ** 2

    def first(h):
        return (distance(h) - distance(-h)) / (2 * h)

    h = 2e-3  # Richardson's extrapolation of central differences: error O(h^4)
    coarse, fine = (4 * second(h / 2) - second(h)) / 3, (4 * second(h / 4) - second(h / 2)) / 3
    if abs(coarse - fine) > 1e-4 * max(abs(fine), 1e-2):
        return None
    return d0, rates, (4 * first(h / 2) - first(h)) / 3, fine


@pytest.mark.parametrize("kinds", PAIRS, ids=[f"{a}-{b}" for a, b in PAIRS])
def test_predicted_second_derivative_equals_mujocos_finite_difference(kinds):
    model = _model(*kinds)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(sum(map(ord, "".join(kinds))))
    checked, slid = 0, 0
    for _ in range(40):
        trial = _trial(model, data, kinds, rng)
        if trial is None:
            continue
        d0, rates, rate, curvature = trial
        assert abs(rates.distance - d0) < 1e-9  # |fromto| and the returned distance, to the solver's rounding
        assert abs(rates.rate - rate) <= 1e-6 * max(1.0, abs(rate)), (rates.rate, rate)
        assert abs(rates.drift - curvature) <= 1e-3 * max(abs(curvature), 1e-2), (rates.drift, curvature)
        checked += 1
        slid += abs(rates.sliding) > 1e-3
    assert checked >= 30, checked
    assert slid >= 10, slid  # the nearest points slid in most trials: the correction was tested, not idle


def _assert_compiled_agrees(prims, motions, ends, rates):
    """The compiled twin (controller/surface_kernel.py) gives the same distance, rates and points, with and
    without the sliding correction."""
    from armsim.controller.surface_kernel import NO_PLANES, pair_rates, pair_scratch
    from armsim.controller.surfaces import KINDS

    for sliding in (True, False):
        out = np.zeros(14)
        a, b = prims
        pair_rates(KINDS.index(a.kind), np.array(a.size, dtype=float), a.position, a.rotation, KINDS.index(b.kind),
                   np.array(b.size, dtype=float), b.position, b.rotation, ends[:3].copy(), ends[3:].copy(),
                   motions[0], motions[1], sliding, out, pair_scratch(),
                   NO_PLANES if a.planes is None else a.planes, NO_PLANES if b.planes is None else b.planes)
        ref = rates if sliding else distance_rates(a, b, ends[:3], ends[3:], rigid_motion(*motions[0]),
                                                   rigid_motion(*motions[1]), sliding=False)
        np.testing.assert_allclose(out[:4], [ref.distance, ref.rate, ref.drift, ref.sliding], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out[4:13], np.concatenate([ref.normal, ref.point_a, ref.point_b]), atol=1e-12)
        assert out[13] == 0.0


def test_a_material_point_pair_alone_misses_the_sliding():
    """Without the sliding correction the second derivative is wrong by far more than the tolerance: the test
    above can fail."""
    model = _model("capsule", "box")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        trial = _trial(model, data, ("capsule", "box"), rng)
        if trial is not None:
            _, rates, _, curvature = trial
            worst = max(worst, abs(rates.drift + rates.sliding - curvature) / max(abs(curvature), 1e-2))
    assert worst > 1e-2


def test_touching_primitives_and_unknown_kinds_are_refused():
    eye = np.eye(3)
    with pytest.raises(InvalidParameterError, match="kind"):
        Primitive("torus", (0.1,), np.zeros(3), eye)
    a = Primitive("sphere", (0.1, 0, 0), np.zeros(3), eye)
    still = rigid_motion(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidParameterError, match="touch"):
        distance_rates(a, a, np.zeros(3), np.zeros(3), still, still)


def test_mujocos_geom_pair_query_equals_the_python_rates_on_the_seven_joint_arm():
    """``MujocoGeomDistance`` (one compiled loop over the pairs) against ``distance_rates`` pair by pair, with the
    links' motion from ``MujocoRobotState`` and the rows from its point Jacobians: random arm states, a moving
    sphere, a spinning box and a spinning capsule."""
    from armsim.sim.generic_run import obstacles_scene, quaternion
    from armsim.sim.mujoco_distance import MujocoGeomDistance
    from armsim.sim.mujoco_robot import MujocoRobot
    from tests.test_seven_dof_arm import MODEL

    shapes = [("sphere", (0.05, 0.0, 0.0)), ("box", (0.1, 0.04, 0.03)), ("capsule", (0.03, 0.15, 0.0))]
    rng = np.random.default_rng(11)
    model = obstacles_scene(MODEL, [(kind, size, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)) for kind, size in shapes])
    robot = MujocoRobot(model, "ee")
    home = np.array(model.key("home").qpos)
    query = MujocoGeomDistance(robot, [f"obstacle{k}" for k in range(3)])
    near = 0
    for _ in range(10):
        q = np.clip(home + rng.uniform(-0.3, 0.3, 7), robot.limits.lower + 0.01, robot.limits.upper - 0.01)
        state = robot.state(q, rng.uniform(-1.0, 1.0, 7))
        tip = state.tip()
        centres = tip + rng.uniform(-0.3, 0.3, (3, 3))
        vel, acc = rng.uniform(-0.2, 0.2, (3, 3)), rng.uniform(-0.5, 0.5, (3, 3))
        query.orientation = np.array([quaternion(rng.normal(size=3)) for _ in range(3)])
        query.spin = rng.uniform(-1.0, 1.0, (3, 3))
        try:
            pairs = query.pairs(state, centres, vel, acc)
        except InvalidParameterError:  # an obstacle drawn into a link
            continue
        m, d = robot.model, robot.data
        for row in range(pairs.distance.size):
            link, k = int(pairs.link[row]), int(pairs.obstacle[row])
            ga, gb = int(robot.link_geoms[link]), query.geoms[k]
            fromto = np.zeros(6)
            overlap = mujoco.mj_geomDistance(m, d, ga, gb, 10.0, fromto) < 0.0
            origin = d.xpos[robot.link_bodies[link]]
            jacobian = state.point_jacobian(link, origin)
            motion_a = rigid_motion(origin, jacobian @ state.dq, state.point_jdot_dq(link, origin),
                                    state.angular_velocity(link), _alpha(state, link))
            ref = distance_rates(_primitive(m, d, ga), _primitive(m, d, gb), fromto[:3], fromto[3:], motion_a,
                                 rigid_motion(centres[k], vel[k], acc[k], query.spin[k]),
                                 sliding=pairs.distance[row] < query.detection, overlap=overlap)
            got = [pairs.distance[row], pairs.rate[row], pairs.drift[row], pairs.sliding[row]]
            np.testing.assert_allclose(got, [ref.distance, ref.rate, ref.drift, ref.sliding], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(pairs.row[row], ref.normal @ state.point_jacobian(link, ref.point_a),
                                       atol=1e-12)
            near += pairs.distance[row] < query.detection
    assert near >= 50, near  # most pairs took the sliding correction


def _alpha(state, link):
    """The link's angular acceleration at ``ddq = 0`` (``Jdot_w dq``), from MuJoCo."""
    r = state.robot
    jacr = np.zeros((3, r.model.nv))
    body = int(r.link_bodies[link])
    mujoco.mj_jacDot(r.model, r.data, None, jacr, r.data.xpos[body], body)
    return jacr[:, r.dofs] @ state.dq


# ------------------------------------------------------------------------------------------- hull planes

def _planes_one_by_one(vertices, faces) -> np.ndarray:
    """The definition of the hull's planes, a triangle at a time: each triangle's outward plane, kept unless a kept
    plane before it has the same normal and offset (within 1e-9)."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    centre, planes = v.mean(axis=0), []
    for i, j, k in np.asarray(faces, dtype=int).reshape(-1, 3):
        n = np.cross(v[j] - v[i], v[k] - v[i])
        if np.linalg.norm(n) < 1e-12:
            continue
        n = n / np.linalg.norm(n)
        n = -n if n @ (centre - v[i]) > 0.0 else n
        plane = np.append(n, n @ v[i])
        if not any(abs(p[:3] @ n - 1.0) < 1e-9 and abs(p[3] - plane[3]) < 1e-9 for p in planes):
            planes.append(plane)
    return np.array(planes).reshape(-1, 4)


def _mesh_model(vertices) -> mujoco.MjModel:
    text = " ".join(f"{x:.17g}" for x in np.asarray(vertices).ravel())
    return mujoco.MjModel.from_xml_string(f'<mujoco><asset><mesh name="m" vertex="{text}"/></asset><worldbody>'
                                          '<geom name="g" type="mesh" mesh="m"/></worldbody></mujoco>')


@pytest.mark.parametrize("points", [300, 1000])
def test_hull_planes_of_a_many_faced_mesh_are_the_one_by_one_planes(points):
    """MuJoCo's hull of random points on a sphere (thousands of faces, all distinct planes), and a box whose faces
    are split into many coplanar triangles: the compiled merge keeps the same planes in the same order."""
    from armsim.sim.mujoco_distance import mesh_planes

    rng = np.random.default_rng(points)
    sphere = rng.normal(size=(points, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    model = _mesh_model(0.05 * sphere)
    planes = mesh_planes(model, 0)
    mesh = int(model.geom_dataid[0])
    adr, nv = int(model.mesh_graphadr[mesh]), int(model.mesh_graph[int(model.mesh_graphadr[mesh])])
    nf = int(model.mesh_graph[adr + 1])
    faces = model.mesh_graph[adr + 2 + 3 * nv + 3 * nf:adr + 2 + 3 * nv + 6 * nf]
    vertices = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    reference = _planes_one_by_one(vertices, faces)
    assert planes.shape == reference.shape and planes.shape[0] > points  # a sphere's hull: about 2 V faces
    np.testing.assert_allclose(planes, reference, rtol=0, atol=1e-14)


def test_hull_planes_merge_coplanar_triangles_and_skip_degenerate_ones():
    from armsim.controller.hull import hull_planes

    grid = np.linspace(-1.0, 1.0, 5)
    vertices, faces = [], []
    for axis in range(3):  # each face of the cube [-1, 1]^3 as a 4 x 4 grid of 32 triangles
        for side in (-1.0, 1.0):
            first = len(vertices)
            for u in grid:
                for w in grid:
                    p = np.insert(np.array([u, w]), axis, side)
                    vertices.append(p)
            for a in range(4):
                for b in range(4):
                    i = first + 5 * a + b
                    faces += [(i, i + 1, i + 6), (i, i + 6, i + 5)]
    faces.append((0, 0, 1))  # degenerate
    planes = hull_planes(np.array(vertices), np.array(faces))
    np.testing.assert_allclose(planes, _planes_one_by_one(vertices, faces), atol=1e-15)
    assert planes.shape == (6, 4)
    np.testing.assert_allclose(np.abs(planes[:, :3]).sum(axis=1), 1.0)
    np.testing.assert_allclose(planes[:, 3], 1.0)  # every face 1 m from the centre, normals outward
