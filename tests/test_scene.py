"""The scene's static geoms (a floor, a table) are barriers too, by MuJoCo's own contact rules: which pairs count,
their distance rates against finite differences, the compiled and numpy steps agreeing on them, and a sphere that
comes down on the hand of an arm over a table, kept from the arm without driving it into the table."""

from __future__ import annotations

import itertools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from armsim.controller import Params, make_solver
from armsim.controller.generic import GenericController
from armsim.controller.surface_kernel import PAIR_DISTANCE, PAIR_DRIFT, PAIR_RATE
from armsim.sim import portable
from armsim.sim.model import OBSTACLE_BIT, prepare_arm
from armsim.sim.mujoco_distance import arm_query, scene_geoms, self_pairs
from armsim.sim.mujoco_plan import MujocoLinearizer
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.mujoco_step import CompiledArmController
from armsim.sim.scenario_file import builtin_path, load
from tests.test_seven_dof_arm import MODEL

ARM_XML = MODEL.parent / "seven_dof_arm.xml"


def _scene_file(folder, table_bits=OBSTACLE_BIT, extra="") -> str:
    """The seven-joint arm over a table top (a box about 13 cm under the hand) on a floor plane; the table's and
    the floor's contype ``table_bits`` (the arm's links meet bit :data:`OBSTACLE_BIT`)."""
    path = folder / "scene.xml"
    path.write_text(f"""<mujoco>
  <include file="{ARM_XML}"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.05" contype="{table_bits}" conaffinity="0"/>
    <geom name="table" type="box" size="0.25 0.4 0.02" pos="0.45 0 0.40" contype="{table_bits}" conaffinity="0"/>
    <geom name="lamp" type="sphere" size="0.05" pos="-0.6 0.6 1.0" contype="0" conaffinity="0"/>
  </worldbody>
  {extra}
</mujoco>""")
    return str(path)


def _circle_file(scene: str, description: str, duration: float, speed: float, arm: str = "") -> str:
    """The head of a scenario file on the seven-joint arm of ``scene``: its ``arm`` table (``arm``: more keys of
    it), and its tip on a 3 cm circle about the start tip at ``speed`` [rad/s]; the caller adds the rest."""
    return f"""description = "{description}"
duration = {duration}
[arm]
model = "{scene}"
ee = "ee"
{arm}
[path]
kind = "circle"
frame = "start-tip"
centre = [0.0, 0.0, 0.0]
radius = 0.03
angular_speed = {speed}"""


def _differences(model, data, robot, q, dq, ga, gb, h=1e-4):
    """D' and D'' of ``mj_geomDistance`` of geoms ``ga``, ``gb`` along ``q + t dq``, by central differences."""
    def distance(t):
        data.qpos[:] = model.qpos0
        data.qpos[robot.qpos] = q + t * dq
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, ga, gb, 1.0, None)

    return (distance(h) - distance(-h)) / (2 * h), (distance(h) - 2 * distance(0.0) + distance(-h)) / h ** 2


def test_the_scene_geoms_that_count_follow_mujocos_contact_rules(tmp_path):
    """The floor and the table meet the links' conaffinity, so every link geom gets a pair with each; a geom with
    no collision bits (the lamp) gets none, nor do the mocap obstacles or the arm's own mount; bits that do not
    meet give none, unless a <pair> names the two geoms; an <exclude> of a link body and the world drops its pairs."""
    model = mujoco.MjModel.from_xml_path(_scene_file(tmp_path))
    robot = MujocoRobot(model, "ee")
    pairs, skipped = scene_geoms(robot)
    names = {model.geom(g).name for _, g in pairs}
    assert names == {"floor", "table"} and not skipped
    assert len(pairs) == 2 * robot.n_links
    off = mujoco.MjModel.from_xml_path(_scene_file(tmp_path, table_bits=1))
    assert scene_geoms(MujocoRobot(off, "ee"))[0] == []
    paired = mujoco.MjModel.from_xml_path(_scene_file(
        tmp_path, table_bits=1, extra='<contact><pair geom1="table" geom2="link7"/></contact>'))
    robot = MujocoRobot(paired, "ee")
    assert [(paired.geom(int(robot.link_geoms[link])).name, paired.geom(g).name)
            for link, g in scene_geoms(robot)[0]] == [("link7", "table")]
    excluded = mujoco.MjModel.from_xml_path(_scene_file(
        tmp_path, extra='<contact><exclude body1="world" body2="link7"/></contact>'))
    robot = MujocoRobot(excluded, "ee")
    kept = scene_geoms(robot)[0]
    assert len(kept) == 2 * (robot.n_links - sum(excluded.body(b).name == "link7" for b in robot.link_bodies))
    # a free body is held where the model puts it (its joint removed) and a mocap body the scenario does not move
    # stays where it is: both static scene geoms; the scenario's own obstacles are not
    path = _scene_file(tmp_path, table_bits=1, extra=f"""<worldbody>
    <body name="cube" pos="0.5 0.3 0.5"><freejoint name="cube_free"/><geom name="cube" type="box"
      size="0.03 0.03 0.03" contype="{OBSTACLE_BIT}" conaffinity="0"/></body>
    <body name="hook" mocap="true" pos="0.3 -0.3 0.8"><geom name="hook" type="sphere" size="0.04"
      contype="{OBSTACLE_BIT}" conaffinity="0"/></body>
  </worldbody>""")
    assert mujoco.MjModel.from_xml_path(path).nmocap == 1
    arm = prepare_arm(path, "ee", [("sphere", (0.05, 0.0, 0.0), (1.0, 1.0, 1.0), (1, 0, 0, 0))])
    robot = MujocoRobot(arm.model, "ee")
    assert {arm.model.geom(g).name for g in arm_query(robot, 1).scene_geoms} == {"cube", "hook"}
    assert any("cube_free" in note and "held" in note for note in arm.notes)


def test_scene_pairs_rates_are_the_distances_own_and_both_steps_agree(tmp_path):
    """For the floor plane and the table box: each scene pair's D' and D'' (at zero acceleration) match central
    differences of mj_geomDistance along a motion at constant joint velocity, and the compiled step builds the
    numpy step's QP, scene rows included, within 1e-9."""
    arm = prepare_arm(_scene_file(tmp_path), "ee", [("sphere", (0.05, 0.0, 0.0), (0.3, 0.3, 0.9), (1, 0, 0, 0))])
    robot, twin = MujocoRobot(arm.model, "ee"), MujocoRobot(arm.model, "ee")
    fast_query, slow_query = arm_query(robot, 1), arm_query(twin, 1)
    assert len(fast_query.scene_geoms) == 2 and fast_query.pair_count(robot, 1) == 3 * robot.n_links
    params = Params(safety_distance=0.05)
    fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, fast_query)
    slow = GenericController(twin, params, make_solver("qp", params), arm.home, slow_query)
    rng = np.random.default_rng(5)
    centre, still = np.array([[0.3, 0.3, 0.9]]), np.zeros((1, 3))
    checked = 0
    model, data = arm.model, mujoco.MjData(arm.model)
    for _ in range(6):
        q = np.clip(arm.home + rng.normal(0.0, 0.2, robot.n), robot.limits.lower + 0.05, robot.limits.upper - 0.05)
        dq = rng.normal(0.0, 0.4, robot.n)
        _, _, qp_slow, pairs_slow = slow.step(q, dq, np.zeros(3), np.zeros(3), np.zeros(3), centre, still, still)
        _, _, qp_fast, pairs_fast = fast.step(q, dq, np.zeros(3), np.zeros(3), np.zeros(3), centre, still, still)
        for name in ("H", "c", "A", "b", "G", "h", "lo", "hi"):
            a, b = getattr(qp_fast, name), getattr(qp_slow, name)
            assert a.shape == b.shape
            assert np.allclose(a, b, rtol=1e-9, atol=1e-9), name
        out = fast.pair_out
        for p in range(robot.n_links, out.shape[0]):  # the scene's pairs, after the sphere's
            link_geom, geom = int(fast_query._pairs[p, 0]), int(fast_query._pairs[p, 1])
            if out[p, PAIR_DISTANCE] > 0.3:
                continue
            rate, second = _differences(model, data, robot, q, dq, link_geom, geom)
            assert out[p, PAIR_RATE] == pytest.approx(rate, abs=1e-6)
            assert out[p, PAIR_DRIFT] == pytest.approx(second, abs=2e-3 * max(1.0, abs(second)))
            checked += 1
        assert np.array_equal(pairs_fast.obstacle, pairs_slow.obstacle)
    assert checked >= 10


@pytest.mark.slow
def test_a_sphere_coming_down_on_the_hand_over_a_table_hits_neither(tmp_path):
    """The seven-joint arm over a table, its tip on a small circle, a sphere coming down on the hand at 0.1 m/s
    (d = 5 cm, physics, both solvers). With the scene's geoms as barriers, for the reactive, predictive and refuge
    controllers alike (the plans see the scene too): no contact with the sphere or the scene, and the links keep
    more than 3 cm from the table. Without them (reactive, the obstacles' rows alone) the escape from the sphere
    takes a link into the table, or the sphere hits."""
    scene = _scene_file(tmp_path)
    text = _circle_file(scene, "over a table", 6.0, 0.7853981633974483) + """
axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
[[obstacles]]
shape = "sphere"
size = [0.05]
motion = { kind = "line", start = [0.32, 0.02, 0.85], velocity = [0.0, 0.0, -0.1] }
[controller]
name = "reactive"
[controller.params]
safety_distance = 0.05
"""
    (tmp_path / "table.toml").write_text(text)

    def run(solver, scene_barriers, controller="reactive"):
        original = portable.arm_query
        portable.arm_query = lambda robot, k, **kw: original(robot, k, scene=scene_barriers, **kw)
        try:
            f = load(str(tmp_path / "table.toml"), {"controller": {"solver": solver, "name": controller}})
            arm, robot, scenario, options, params = f.arm_run()
            result = portable.run_arm(arm, robot, scenario, options, params, scene)
        finally:
            portable.arm_query = original
        model, data = arm.model, mujoco.MjData(arm.model)
        table, least = model.geom("table").id, np.inf
        for q in result.arrays["q"][::10]:
            data.qpos[:] = model.qpos0
            data.qpos[robot.qpos] = q
            mujoco.mj_kinematics(model, data)
            least = min(least, min(mujoco.mj_geomDistance(model, data, int(g), table, 1.0, None)
                                   for g in robot.link_geoms))
        return result.summary, least

    for solver, controller in itertools.product(("qp", "rnn"), ("reactive", "predictive", "refuge")):
        summary, table = run(solver, True, controller)
        assert summary["scene_geoms"] == ["floor", "table"]
        assert summary["contact_steps"] == 0 and summary["scene_contact_steps"] == 0, summary
        assert table > 0.03 and summary["min_scene_distance"] > 0.03, (table, summary["min_scene_distance"])
        assert summary["joint_limit_violations"] == 0
    for solver in ("qp", "rnn"):
        blind, table = run(solver, False)
        assert blind["contact_steps"] > 0 or table < 0.0, (blind["contact_steps"], table)


def _self_colliding_arm(folder) -> str:
    """The seven-joint arm with link geoms that collide with each other too (contype 32, the obstacles' bit they
    meet), and the two pairs that overlap at its joints excluded, as a model of one's own arm would have them."""
    text = ARM_XML.read_text().replace('contype="0" conaffinity="32" group="3"',
                                       'contype="32" conaffinity="32" group="3"')
    close = text.rindex("</mujoco>")
    text = (text[:close] + '  <contact>\n    <exclude body1="link1" body2="link3"/>\n'
            '    <exclude body1="link5" body2="link7"/>\n  </contact>\n' + text[close:])
    (folder / "arm.xml").write_text(text)
    (folder / "scene.xml").write_text(MODEL.read_text().replace("seven_dof_arm.xml", str(folder / "arm.xml")))
    return str(folder / "scene.xml")


def test_the_arms_own_pairs_follow_mujocos_contact_rules(tmp_path):
    """Of the 21 pairs of the seven link capsules: the 6 of a parent and its child are filtered, as MuJoCo does,
    and so are the 2 an <exclude> names: 13 pairs. With the parent filter off in the model, the parent-child pairs
    count too. The seven-joint arm as it ships (contype 0) has none."""
    scene = _self_colliding_arm(tmp_path)
    robot = MujocoRobot(mujoco.MjModel.from_xml_path(scene), "ee")
    names = {(robot.model.geom(int(robot.link_geoms[a])).name, robot.model.geom(int(robot.link_geoms[b])).name)
             for a, b in self_pairs(robot)}
    assert len(names) == 13 and ("link1", "link2") not in names and ("link5", "link7") not in names
    assert ("link1", "link4") in names
    unfiltered = mujoco.MjModel.from_xml_path(scene)
    unfiltered.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    assert len(self_pairs(MujocoRobot(unfiltered, "ee"))) == 19
    assert self_pairs(MujocoRobot(mujoco.MjModel.from_xml_path(str(MODEL)), "ee")) == []


def test_the_arms_own_pairs_rows_take_both_links_motion(tmp_path):
    """For every pair of the arm's own geoms within 0.3 m, at random states: its row is n^T (J_a - J_b) (the rate
    it gives, D' = row . dq, equals the pair's own rate), D' and D'' (at zero acceleration) match central
    differences of mj_geomDistance along a motion at constant joint velocity, and the compiled step builds the
    numpy step's QP within 1e-9."""
    arm = prepare_arm(_self_colliding_arm(tmp_path), "ee",
                      [("sphere", (0.05, 0.0, 0.0), (0.3, 0.3, 0.9), (1, 0, 0, 0))])
    robot, twin = MujocoRobot(arm.model, "ee"), MujocoRobot(arm.model, "ee")
    fast_query, slow_query = arm_query(robot, 1), arm_query(twin, 1)
    assert len(fast_query.self_collision) == 13
    params = Params(safety_distance=0.05)
    fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, fast_query)
    slow = GenericController(twin, params, make_solver("qp", params), arm.home, slow_query)
    rng = np.random.default_rng(11)
    centre, still = np.array([[0.3, 0.3, 0.9]]), np.zeros((1, 3))
    model, data = arm.model, mujoco.MjData(arm.model)
    first = robot.n_links + fast_query.scene_pairs
    checked = 0
    for _ in range(6):
        q = np.clip(arm.home + rng.normal(0.0, 0.25, robot.n), robot.limits.lower + 0.05,
                    robot.limits.upper - 0.05)
        dq = rng.normal(0.0, 0.4, robot.n)
        _, _, qp_slow, pairs_slow = slow.step(q, dq, np.zeros(3), np.zeros(3), np.zeros(3), centre, still, still)
        _, _, qp_fast, pairs_fast = fast.step(q, dq, np.zeros(3), np.zeros(3), np.zeros(3), centre, still, still)
        for name in ("H", "c", "A", "b", "G", "h", "lo", "hi"):
            assert np.allclose(getattr(qp_fast, name), getattr(qp_slow, name), rtol=1e-9, atol=1e-9), name
        out = fast.pair_out
        for p in range(first, out.shape[0]):
            ga, gb = int(fast_query._pairs[p, 0]), int(fast_query._pairs[p, 1])
            if not 0.0 < out[p, PAIR_DISTANCE] < 0.3:
                continue
            rate, second = _differences(model, data, robot, q, dq, ga, gb)
            assert pairs_fast.row[p] @ dq == pytest.approx(out[p, PAIR_RATE], abs=1e-9)
            assert out[p, PAIR_RATE] == pytest.approx(rate, abs=1e-6)
            assert out[p, PAIR_DRIFT] == pytest.approx(second, abs=2e-3 * max(1.0, abs(second)))
            checked += 1
    assert checked >= 30


@pytest.mark.slow
def test_drawing_the_tip_in_towards_the_base_keeps_the_arm_off_itself(tmp_path):
    """The tip drawn 0.22 m in towards the base and 0.32 m down over 3 s (d = 5 cm, physics, both solvers): with
    the arm's own pairs as barriers (reactive, predictive and refuge: the plans see them too), no link touches
    another and every pair keeps d - 2 mm; without them (reactive) the links come within 1 cm of each other or
    into each other."""
    scene = _self_colliding_arm(tmp_path)
    (tmp_path / "fold.toml").write_text(f"""description = "folding in"
duration = 5.0
[arm]
model = "{scene}"
ee = "ee"
[path]
kind = "waypoints"
frame = "start-tip"
points = [[0.0, 0.0, 0.0], [-0.22, 0.0, -0.32], [-0.22, 0.0, -0.32]]
times = [0.0, 3.0, 5.0]
[controller]
name = "reactive"
[controller.params]
safety_distance = 0.05
""")

    def run(solver, own, controller="reactive"):
        original = portable.arm_query
        portable.arm_query = lambda robot, k, **kw: original(robot, k, self_collision=own, **kw)
        try:
            arm, robot, scenario, options, params = load(str(tmp_path / "fold.toml"), {"controller": {
                "solver": solver, "name": controller}}).arm_run()
            result = portable.run_arm(arm, robot, scenario, options, params, scene)
        finally:
            portable.arm_query = original
        model, data, least = arm.model, mujoco.MjData(arm.model), np.inf
        pairs = [(int(robot.link_geoms[a]), int(robot.link_geoms[b])) for a, b in self_pairs(robot)]
        for q in result.arrays["q"][::10]:
            data.qpos[:] = model.qpos0
            data.qpos[robot.qpos] = q
            mujoco.mj_kinematics(model, data)
            least = min(least, min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a, b in pairs))
        return result.summary, least

    for solver, controller in itertools.product(("qp", "rnn"), ("reactive", "predictive", "refuge")):
        summary, least = run(solver, True, controller)
        assert summary["self_pairs"] == 13 and summary["self_contact_steps"] == 0
        assert least >= 0.05 - 2e-3 and summary["min_self_distance"] >= 0.05 - 2e-3, (least, summary)
        assert summary["joint_limit_violations"] == 0
    for solver in ("qp", "rnn"):
        _, blind = run(solver, False)
        assert blind < 0.01, blind


def _blind(linearizer):
    """``linearizer`` without the scene's and the arm's own pairs (as the plans were before they had them)."""
    linearizer._extra, linearizer.columns = np.zeros((0, 5), dtype=np.int64), linearizer._K
    linearizer._fields = linearizer._plan_fields()
    return linearizer


def test_the_plans_see_the_scene_and_the_arm_itself(tmp_path):
    """The plans' kinematics (MujocoLinearizer) over a table, with the arm's own pairs: each scene and own pair
    nearer than asked is a row whose distance is mj_geomDistance's and whose gradient matches its central
    differences (both links' motion for an own pair); the least distances of poses moving or held count every
    pair, as MuJoCo measures them one by one."""
    text = Path(_self_colliding_arm(tmp_path)).read_text()
    (tmp_path / "both.xml").write_text(text.replace("<worldbody>", """<worldbody>
    <geom name="table" type="box" size="0.25 0.4 0.02" pos="0.45 0 0.40" contype="32" conaffinity="0"/>""", 1))
    arm = prepare_arm(str(tmp_path / "both.xml"), "ee", [("sphere", (0.05, 0.0, 0.0), (0.3, -0.4, 1.2), (1, 0, 0, 0))])
    robot = MujocoRobot(arm.model, "ee")
    query = arm_query(robot, 1)
    # links 2 to 7 against the table and the floor (link 1, a capsule turning about its own axis, is excluded from
    # the world in scene.xml: its distance to any static geom never changes)
    assert query.scene_pairs == 6 + 6 and len(query.self_collision) == 13
    lin = MujocoLinearizer(robot, query)
    K, L = 1, robot.n_links
    assert lin.pair_columns(K) == query.first_self + L
    model, data = arm.model, mujoco.MjData(arm.model)
    rng = np.random.default_rng(4)
    qbar = np.clip(arm.home + rng.normal(0.0, 0.5, (6, robot.n)), robot.limits.lower, robot.limits.upper)
    centres = np.tile([[[0.3, -0.4, 1.2]]], (6, 1, 1))
    rows = lin.linearize(qbar, centres, 0.35)

    def distance(q, a, b):
        data.qpos[:] = model.qpos0
        data.qpos[robot.qpos] = q
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, a, b, 1.0, None)

    scene_rows = own_rows = 0
    for r in np.nonzero(rows.obstacle >= K)[0]:
        k, link, column = int(rows.knot[r]), int(rows.link[r]), int(rows.obstacle[r])
        a = int(robot.link_geoms[link])
        b = (query.scene_geoms[column - K] if column < query.first_self
             else int(robot.link_geoms[column - query.first_self]))
        assert rows.distance[r] == pytest.approx(distance(qbar[k], a, b), abs=1e-12)
        h, step = 1e-6, rng.normal(0.0, 1.0, robot.n)
        slope = (distance(qbar[k] + h * step, a, b) - distance(qbar[k] - h * step, a, b)) / (2 * h)
        assert rows.gradient[r] @ step == pytest.approx(slope, abs=1e-5)
        scene_rows += column < query.first_self
        own_rows += column >= query.first_self
    assert scene_rows >= 6 and own_rows >= 20

    pairs = ([(int(g), query.geoms[0]) for g in robot.link_geoms] + [(a, b) for a, b, *_ in query._pairs[L * K:]])
    poses = np.clip(arm.home + rng.normal(0.0, 0.8, (5, 4, robot.n)), robot.limits.lower, robot.limits.upper)
    course = np.tile([[[0.3, -0.4, 1.2]]], (4, 1, 1))
    expected = [min(min(distance(q, int(a), int(b)) for a, b in pairs) for q in motion) for motion in poses]
    np.testing.assert_allclose(lin.least_distances(poses, course), np.minimum(expected, 1.0), atol=1e-12)
    held = [min(distance(q, int(a), int(b)) for a, b in pairs) for q in poses[:, 0]]
    np.testing.assert_allclose(lin.least_distances_held(poses[:, 0], course), np.minimum(held, 1.0), atol=1e-12)
    assert min(expected) < 0.0  # some of these poses go into the table or the arm itself: the check bites


def test_the_refuge_search_keeps_off_the_table(tmp_path):
    """The refuge search over an arm with a table under its hand and a sphere above: the route it finds keeps
    its clearance from the table too (MuJoCo's distance along the route); the same search blind to the scene
    finds its clearest route from the sphere through the table."""
    from armsim.controller.routes import RouteSearch, route_poses, search_route

    arm = prepare_arm(_scene_file(tmp_path), "ee", [("sphere", (0.05, 0.0, 0.0), (0.4, 0.0, 0.95), (1, 0, 0, 0))])
    robot = MujocoRobot(arm.model, "ee")
    model, data = arm.model, mujoco.MjData(arm.model)
    table = model.geom("table").id
    limits = robot.limits
    times = np.arange(0.0, 1.5, 0.05)
    course = np.array([[[0.4, 0.0, 0.95 - 0.1 * t]] for t in times])  # down on the hand

    def route_through_table(linearizer):
        points, durations, least = search_route(linearizer, limits.lower, limits.upper, limits.velocity,
                                                limits.acceleration, arm.home, times, course, 0.5, 0.04,
                                                np.random.default_rng(2), RouteSearch(ends=400, vias=64))
        poses = route_poses(points[None], durations[None], times - times[0])[0]
        deepest = np.inf
        for q in poses:
            data.qpos[:] = model.qpos0
            data.qpos[robot.qpos] = q
            mujoco.mj_kinematics(model, data)
            deepest = min(deepest, min(mujoco.mj_geomDistance(model, data, int(g), table, 1.0, None)
                                       for g in robot.link_geoms))
        return least, deepest

    least, table_distance = route_through_table(MujocoLinearizer(robot, arm_query(robot, 1)))
    # (at most 0.05: link 1 turns 5 cm over the floor)
    assert least >= 0.04 and table_distance >= least - 1e-9, (least, table_distance)
    least, table_distance = route_through_table(_blind(MujocoLinearizer(robot, arm_query(robot, 1))))
    assert table_distance < 0.0, (least, table_distance)


def test_a_stress_table_is_a_scene_geom_every_link_keeps_d_from(tmp_path, capsys):
    """``armsim stress --model ... --table`` puts a table top under the workspace, 0.22 m under the start tip and
    clear of the arm at its start pose, a scene geom of the episodes: the links come nearer it than the floor (the
    squeeze) without a contact of any kind; stress.json records it, the certifier's episodes have it, a resume
    without it is refused, and the paper's arm refuses it in one line."""
    import csv
    import json

    from armsim.sim.cli import main
    from armsim.sim.stress.any_arm import TABLE_DROP, _arm_once

    _, arm, robot = _arm_once(str(MODEL.resolve()), "ee", True)
    model, data = arm.model, mujoco.MjData(arm.model)
    data.qpos[robot.qpos] = arm.home
    mujoco.mj_kinematics(model, data)
    table = model.geom("table").id
    top = data.geom_xpos[table][2] + model.geom_size[table][2]
    tip = robot.state(arm.home, np.zeros(robot.n)).tip()
    assert top == pytest.approx(tip[2] - TABLE_DROP, abs=1e-9)
    assert min(mujoco.mj_geomDistance(model, data, int(g), table, 1.0, None) for g in robot.link_geoms) >= 0.07
    assert {model.geom(g).name for g in arm_query(robot, 0).scene_geoms} == {"floor", "table"}

    out = tmp_path / "sweep"
    common = ["stress", "--model", str(MODEL), "--ee", "ee", "--episodes", "3", "--duration", "3", "--workers", "2",
              "--out", str(out), "--videos", "0", "--quiet", "--obstacles", "2", "3", "--speed", "0.1", "0.2"]
    assert main([*common, "--table"]) == 0
    manifest = json.loads((out / "stress.json").read_text())
    assert manifest["table"] is True
    # The certifier classes each episode in the sweep's own scene: its witnesses and proofs meet the table too.
    from armsim.sim.stress.any_arm import _prepare, certify_task

    task = certify_task(manifest, 1)
    model = _prepare(task).model
    assert task.table and {"table", "floor"} <= {model.geom(g).name for g in range(model.ngeom)}
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert len(rows) == 3
    for row in rows:  # squeezed between an obstacle and the table, a link may come inside d, but touches neither
        assert row["collision"] == "false" and int(row["scene_contact_steps"]) == 0, row
        assert 0.0 < float(row["min_scene_clearance"]) < 0.273, row  # the table, nearer than the floor
    assert main([*common, "--resume"]) == 2
    assert "table" in capsys.readouterr().err
    assert main(["stress", "--episodes", "1", "--out", str(tmp_path / "paper"), "--table", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--table is for MJCF arms" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "paper").exists()


#: The built-in scenarios of the scene and the arm's own body, and the scene geoms (or own pairs) each must count.
SCENE_BUILT_INS = {"table-press": {"floor", "table"}, "shelf-crossing": {"floor", "lower_shelf", "upper_shelf"},
                   "fold-in": {"floor"}}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENE_BUILT_INS))
def test_the_scene_built_ins_keep_every_clearance_with_every_controller(name):
    """Each built-in of the scene and the arm's own body, with reactive, predictive and refuge and both solvers, in
    physics: no contact of any kind, every clearance (the obstacles, the scene, the arm itself) at least d - 2 mm,
    no step past a joint limit; and reactive tracks its path within 5 mm after 1 s where nothing blocks it (the
    table and the shelves; in fold-in the sphere behind the elbow and the arm's own body block it)."""
    for controller, solver in itertools.product(("reactive", "predictive", "refuge"), ("qp", "rnn")):
        f = load(name, {"controller": {"solver": solver, "name": controller}})
        arm, robot, scenario, options, params = f.arm_run()
        s = portable.run_arm(arm, robot, scenario, options, params, f.content["arm"]["model"]).summary
        d, what = params.safety_distance, (name, controller, solver)
        assert set(s["scene_geoms"]) == SCENE_BUILT_INS[name], what
        assert s["contact_steps"] == 0 and s["scene_contact_steps"] == 0, (what, s)
        assert s["min_distance"] >= d - 2e-3 and s["min_scene_distance"] >= d - 2e-3, (what, s)
        if name == "fold-in":
            assert s["self_pairs"] == 10 and s["self_contact_steps"] == 0, (what, s)
            assert s["min_self_distance"] >= d - 2e-3, (what, s)
        assert s["joint_limit_violations"] == 0, (what, s)
        if controller == "reactive" and name != "fold-in":
            assert s["max_tracking_error_after_1s"] <= 5e-3, (what, s["max_tracking_error_after_1s"])


def test_pairs_are_added_and_dropped_by_name_in_a_scenario_file(tmp_path, capsys):
    """``arm.add_pairs`` adds a <pair> to the model (the lamp, which has no collision bits, then counts for link 7,
    and MuJoCo collides the two); ``arm.drop_pairs`` takes a pair out of the barriers (link 7 and the table) but
    not out of MuJoCo's contacts; both are named in the run's model changes. A geom that does not exist, a drop
    of a pair the barriers do not have, and either key on the paper's arm are refused in one line."""
    from armsim.sim.cli import main

    base = _circle_file(_scene_file(tmp_path), "pairs by name", 0.2, 0.5, arm="{pairs}") + """
[controller]
name = "reactive"
"""

    def query_of(pairs: str):
        (tmp_path / "pairs.toml").write_text(base.replace("{pairs}", pairs))
        f = load(str(tmp_path / "pairs.toml"))
        arm, robot, *_ = f.arm_run()
        return arm, robot, arm_query(robot, 0, drop=arm.drop_pairs)

    arm, robot, plain = query_of("")
    model = arm.model
    names = {(model.geom(int(robot.link_geoms[link])).name, model.geom(g).name) for link, g in plain.scene}
    assert ("link7", "table") in names and not any(b == "lamp" for _, b in names)
    arm, robot, changed = query_of('add_pairs = [["link7", "lamp"]]\ndrop_pairs = [["table", "link7"]]')
    model = arm.model
    names = {(model.geom(int(robot.link_geoms[link])).name, model.geom(g).name) for link, g in changed.scene}
    assert ("link7", "lamp") in names and ("link7", "table") not in names
    assert len(changed.scene) == len(plain.scene)  # one added, one dropped
    assert any("lamp" in note and "added" in note for note in arm.notes)
    assert any("table" in note and "no barrier row" in note for note in arm.notes)
    lamp, link7 = model.geom("lamp").id, int(robot.link_geoms[-1])
    assert frozenset((lamp, link7)) in {frozenset((int(a), int(b))) for a, b in zip(model.pair_geom1,
                                                                                      model.pair_geom2, strict=True)}
    for pairs, message in (('add_pairs = [["link7", "nothing"]]', "no geom named 'nothing'"),
                           ('drop_pairs = [["link7", "lamp"]]', "is not a pair the barriers have")):
        (tmp_path / "bad.toml").write_text(base.replace("{pairs}", pairs))
        assert main(["run", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "out"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "out").exists()
    paper = load("circle-static").content
    (tmp_path / "paper.toml").write_text(builtin_path("circle-static").read_text().replace(
        'model = "paper"', 'model = "paper"\nadd_pairs = [["a", "b"]]'))
    assert main(["run", str(tmp_path / "paper.toml"), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "arm.add_pairs: only for an MJCF arm" in capsys.readouterr().err
    assert paper["arm"]["model"] == "paper"


def test_a_pair_that_already_overlaps_has_its_signed_distance_and_rates():
    """Obstacles that already overlap a link: a sphere 1 cm into link 4, a turned box 3.5 cm and 5.5 cm into link 6
    (the second deeper than the link capsule's radius, its core crossed into the box). The 1 kHz kernel's distance
    is MuJoCo's, negative (where it used to take the depth for a clearance, so that the barrier did not push the
    link out), its rate is the central difference of mj_geomDistance along a motion at constant joint velocity, and
    while the overlap is shallower than the radius so is its drift (the second difference)."""
    rng = np.random.default_rng(8)
    cases = [("sphere", (0.05, 0.0, 0.0), "link4", 0.095, (1.0, 0.0, 0.0, 0.0), -0.01, True),
             ("box", (0.04, 0.05, 0.03), "link6", 0.07 + 0.01, (0.9, 0.2, 0.3, 0.25), -0.0353, True),
             ("box", (0.04, 0.05, 0.03), "link6", 0.05 + 0.01, (0.9, 0.2, 0.3, 0.25), -0.0546, False)]
    for kind, size, link_name, across, quat, depth, drift in cases:
        probe = prepare_arm(str(MODEL), "ee")
        data = mujoco.MjData(probe.model)
        robot0 = MujocoRobot(probe.model, "ee")
        data.qpos[robot0.qpos] = probe.home
        mujoco.mj_kinematics(probe.model, data)
        centre = data.geom_xpos[probe.model.geom(link_name).id] + np.array([0.0, across, 0.0])  # beside the link
        arm = prepare_arm(str(MODEL), "ee", [(kind, size, tuple(centre), quat)])
        robot, model = MujocoRobot(arm.model, "ee"), arm.model
        query = arm_query(robot, 1)
        params = Params(safety_distance=0.05)
        fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, query)
        dq, still = rng.normal(0.0, 0.3, robot.n), np.zeros((1, 3))
        fast.step(arm.home, dq, np.zeros(3), np.zeros(3), np.zeros(3), centre[None], still, still)
        geom = model.geom(link_name).id
        p = list(map(int, robot.link_geoms)).index(geom)  # one obstacle: pair p is link p's
        twin = mujoco.MjData(model)

        def distance(t, g=geom, o=query.geoms[0], d=twin, r=robot, home=arm.home, m=model, v=dq):
            d.qpos[:] = m.qpos0
            d.qpos[r.qpos] = home + t * v
            mujoco.mj_kinematics(m, d)
            return mujoco.mj_geomDistance(m, d, g, o, 1.0, None)

        h, now = 1e-5, distance(0.0)
        out = fast.pair_out[p]
        assert now == pytest.approx(depth, abs=1e-3) and out[PAIR_DISTANCE] == pytest.approx(now, abs=1e-12), kind
        assert out[PAIR_RATE] == pytest.approx((distance(h) - distance(-h)) / (2 * h), abs=1e-6), (kind, depth)
        if drift:
            second = (distance(h) - 2 * now + distance(-h)) / h ** 2
            assert out[PAIR_DRIFT] == pytest.approx(second, abs=1e-3 * max(1.0, abs(second))), (kind, depth)


def test_a_false_zero_distance_is_replaced_by_its_nearest_points_distance():
    """MuJoCo has given exactly 0.0 for separated convex meshes (upstream issue 3383): the plans' rows and the
    1 kHz rates take the distance of its nearest points then; a true contact (the points together), an overlap
    and any other distance pass as they are. And this MuJoCo gives none: 600 random pairs of separated convex
    meshes (a separating plane proves each gap) all have a positive distance."""
    from armsim.sim.mjc import checked_distance

    apart, together = np.array([0.0, 0.0, 0.0, 0.0, 0.03, 0.04]), np.array([0.1, 0.2, 0.3, 0.1, 0.2, 0.3])
    assert checked_distance(0.0, apart) == pytest.approx(0.05)
    assert checked_distance(0.0, together) == 0.0
    assert checked_distance(-0.01, apart) == -0.01 and checked_distance(0.2, apart) == 0.2
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(150):
        shapes = [rng.normal(size=(12, 3)) * rng.uniform(0.03, 0.12, 3) for _ in range(2)]
        text = " ".join(f'<mesh name="m{i}" vertex="{" ".join(f"{x:.5f}" for x in v.ravel())}"/>'
                        for i, v in enumerate(shapes))
        model = mujoco.MjModel.from_xml_string(f"""<mujoco><asset>{text}</asset><worldbody>
          <geom name="a" type="mesh" mesh="m0"/><body mocap="true"><geom name="b" type="mesh" mesh="m1"/></body>
          </worldbody></mujoco>""")
        data = mujoco.MjData(model)
        for _ in range(4):
            data.mocap_pos[0] = rng.normal(size=3) * 0.3
            turn = rng.normal(size=4)
            data.mocap_quat[0] = turn / np.linalg.norm(turn)
            mujoco.mj_kinematics(model, data)
            ends = [model.mesh_vert[model.mesh_vertadr[i]:model.mesh_vertadr[i] + model.mesh_vertnum[i]]
                    @ data.geom_xmat[i].reshape(3, 3).T + data.geom_xpos[i] for i in range(2)]
            directions = rng.normal(size=(100, 3))
            directions /= np.linalg.norm(directions, axis=1)[:, None]
            gap = max(max((ends[0] @ u).min() - (ends[1] @ u).max(), (ends[1] @ u).min() - (ends[0] @ u).max())
                      for u in directions)
            if gap > 1e-3:  # proven apart by a separating plane
                assert mujoco.mj_geomDistance(model, data, 0, 1, 2.0, None) >= gap - 1e-9
                checked += 1
    assert checked > 200
