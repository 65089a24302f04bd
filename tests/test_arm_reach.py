"""The reachability bound of an MJCF arm (sim/stress/arm_reach.py): a constructed unavoidable episode is proven
unavoidable, avoidable ones are not, and the Lipschitz levers the proof rests on bound how fast MuJoCo's distances
change with the joints (the first one, the first two, the whole chain)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armsim.sim.model import prepare_arm
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import DEFAULT_ARM
from armsim.sim.stress.arm_reach import _Checker, arm_reachability_proof, reachable_range


def _arm(radius=0.1):
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], [("sphere", (radius, 0.0, 0.0), (0.6, 0.0, 0.25),
                                                        (1.0, 0.0, 0.0, 0.0))])
    return arm, MujocoRobot(arm.model, DEFAULT_ARM[1]), arm.model.geom("obstacle0").id


def _line(start, velocity):
    start, velocity = np.asarray(start, dtype=float), np.asarray(velocity, dtype=float)

    def table(times):
        N = times.size
        return (start + times[:, None, None] * velocity, np.broadcast_to(velocity, (N, 1, 3)), np.zeros((N, 1, 3)),
                np.tile([1.0, 0.0, 0.0, 0.0], (N, 1, 1)), np.zeros((N, 1, 3)))

    return table


def test_a_sphere_driven_into_the_shoulder_pillar_is_unavoidable():
    """A 0.1 m sphere at 1 m/s straight into the first link (a capsule of radius 0.06 m on joint 1's axis, centre
    line at x = y = 0): its surface meets the capsule's when the centre is 0.16 m from the axis, at t = 0.44 s.
    No pose of joint 1 escapes, so the proof holds from the first checked instant after that."""
    arm, robot, geom = _arm()
    proof = arm_reachability_proof(arm.model, robot, arm.home, _line([(0.6, 0.0, 0.25)], [(-1.0, 0.0, 0.0)]), 1.5,
                                   [geom])
    assert proof is not None
    assert proof.joints == 1 and proof.geoms == ("link1",)
    assert 0.44 <= proof.time <= 0.46
    assert "unavoidable" not in proof.text() and "every pose of joint 1" in proof.text()


def test_avoidable_encounters_are_not_proven():
    """The same sphere passing 0.5 m beside the pillar, or over the shoulder 27 mm above the first link's top (z
    = 0.393 m), where it meets only the second link, which joint 2 can turn away: no proof. (At a centre height of
    0.45 m it would hit the first link's top, which no joint moves out of the way: that one is proven.)"""
    arm, robot, geom = _arm()
    proof = arm_reachability_proof(arm.model, robot, arm.home, _line([(0.6, 0.0, 0.45)], [(-1.0, 0.0, 0.0)]), 1.5,
                                   [geom])
    assert proof is not None and proof.geoms == ("link1",)
    for start in ((0.6, 0.5, 0.25), (0.6, 0.0, 0.52)):
        assert arm_reachability_proof(arm.model, robot, arm.home, _line([start], [(-1.0, 0.0, 0.0)]), 1.5,
                                      [geom]) is None


def test_the_whole_chain_bound_proves_a_sphere_thrown_at_the_hand_and_every_reachable_pose_touches():
    """A 0.1 m sphere at 1 m/s into the hand (centre height 0.6 m), which only the last joints move: the first
    joints' bound cannot see it, the whole chain's does (link 6 or 7, all seven joints, by 0.2 s, when each joint
    can have turned 0.04 rad at most). The proof is tried hard: 5,000 random poses of the box of reachable angles at
    its instant, and its corners, each put a geom inside the sphere (MuJoCo's distance through the bindings, not
    the proof's kernel). The same sphere at 0.2 m/s from farther away, which the arm has 2 s to dodge, is not
    proven."""
    arm, robot, geom = _arm()
    table = _line([(0.6, 0.0, 0.6)], [(-1.0, 0.0, 0.0)])
    proof = arm_reachability_proof(arm.model, robot, arm.home, table, 1.5, [geom])
    assert proof is not None and proof.joints == robot.n and set(proof.geoms) <= {"link5", "link6", "link7"}, proof
    assert proof.time <= 0.25 and "joints 1-7" in proof.text()
    limits = robot.limits
    box = np.array([reachable_range(arm.home[j], 0.0, proof.time, limits.lower[j], limits.upper[j],
                                    limits.velocity[j], limits.acceleration[j]) for j in range(robot.n)])
    checker = _Checker(arm.model, robot, arm.home, robot.n, [geom])
    centres, _, _, quats, _ = table(np.array([proof.time]))
    checker.place(centres[0], quats[0])
    rng = np.random.default_rng(8)
    corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(robot.n, -1).T
    for q in np.vstack([rng.uniform(box[:, 0], box[:, 1], (5000, robot.n)), corners]):
        assert checker.distances(q).min() < 0.0, q
    late = _line([(1.0, 0.0, 0.6)], [(-0.2, 0.0, 0.0)])
    assert arm_reachability_proof(arm.model, robot, arm.home, late, 4.0, [geom]) is None


def test_levers_bound_the_distance_change():
    """For each set (joint 1's geoms; joints 1-2's; the whole chain's), over random pairs of angles within the
    joints' ranges and a sphere placed at random near the shoulder, each geom's distance changes by at most sum_j
    lever_j |dq_j|: the Lipschitz bound the grid's margin and the chain's split use."""
    arm, robot, geom = _arm(radius=0.08)
    rng = np.random.default_rng(2)
    lo, hi = robot.limits.lower, robot.limits.upper
    worst = 0.0
    for joints in (1, 2, robot.n):
        checker = _Checker(arm.model, robot, arm.home, joints, [geom])
        assert checker.geoms.size == joints  # link1; link1 and link2; every link
        for _ in range(150):
            centre = np.array([0.0, 0.0, 0.35]) + rng.uniform(-0.35, 0.35, 3)
            checker.place([centre], [(1.0, 0.0, 0.0, 0.0)])
            a = rng.uniform(lo[:joints], hi[:joints])
            b = np.clip(a + rng.normal(0.0, 0.2, joints), lo[:joints], hi[:joints])
            change = np.abs(checker.distances(a) - checker.distances(b))
            bound = checker.lever @ np.abs(a - b)
            assert np.all(change <= bound + 1e-9)
            worst = max(worst, float(np.max(change / np.maximum(bound, 1e-12))))
    assert worst > 0.2  # the bound is not vacuous: some changes come close to it


def test_the_whole_chain_counts_the_scene_and_the_arm_itself_and_their_levers_bound_the_distance_change():
    """Over a table (``--table``), the whole chain's pairs are each link with the obstacle, the link-scene pairs
    the runs count (the table and the floor), and pairs of the arm's own geoms; a pair of these already in contact
    at the start pose is left out. For random pairs of poses, each pair's distance (MuJoCo's, through the bindings)
    changes by at most its lever times the joints' change: a link-scene pair's lever is its link's, an own pair's
    the sum of both links' (both move)."""
    from armsim.sim.model import prepare_arm_spec, with_obstacles
    from armsim.sim.mujoco_distance import arm_query
    from armsim.sim.stress.any_arm import add_table

    arm = with_obstacles(add_table(prepare_arm_spec(*DEFAULT_ARM), DEFAULT_ARM[1]),
                         [("sphere", (0.08, 0.0, 0.0), (0.6, 0.0, 0.25), (1.0, 0.0, 0.0, 0.0))])
    model, robot = arm.model, MujocoRobot(arm.model, DEFAULT_ARM[1])
    links = [int(g) for g in robot.link_geoms]
    query = arm_query(robot, 1)
    scene = [(links[link], g) for link, g in query.scene]
    own = [(links[a], links[b]) for a in range(len(links)) for b in range(a + 2, len(links))]
    checker = _Checker(model, robot, arm.home, robot.n, [model.geom("obstacle0").id])
    checker.chain_pairs(scene, own)
    names = set(checker.pair_names)
    assert {"link7 and table", "link7 and floor", "link1 and link7"} <= names and "link7" in names
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    fromto = np.zeros(6)

    def distances(q):
        data.qpos[robot.qpos] = q
        mujoco.mj_kinematics(model, data)
        return np.array([mujoco.mj_geomDistance(model, data, int(a), int(b), 10.0, fromto) for a, b in checker.pairs])

    start = distances(arm.home)
    obstacle_pairs = len(links)
    assert np.all(start[obstacle_pairs:] >= 0.0)
    kept = {(int(a), int(b)) for a, b in checker.pairs}
    dropped = [p for p in scene + own if p not in kept]
    data.qpos[robot.qpos] = arm.home
    mujoco.mj_kinematics(model, data)
    assert all(mujoco.mj_geomDistance(model, data, a, b, 10.0, fromto) < 0.0 for a, b in dropped)
    rng, worst = np.random.default_rng(9), 0.0
    lo, hi = robot.limits.lower, robot.limits.upper
    for _ in range(150):
        a = rng.uniform(lo, hi)
        b = np.clip(a + rng.normal(0.0, 0.2, robot.n), lo, hi)
        change, bound = np.abs(distances(a) - distances(b)), checker.pair_lever @ np.abs(a - b)
        assert np.all(change[obstacle_pairs:] <= bound[obstacle_pairs:] + 1e-9)
        worst = max(worst, float(np.max(change[obstacle_pairs:] / np.maximum(bound[obstacle_pairs:], 1e-12))))
    assert worst > 0.2


def test_reachable_range_is_an_outer_bound():
    """Bang-bang motions within the limits (random switch times) never leave the range the proof uses."""
    rng = np.random.default_rng(4)
    dt, lower, upper, vmax, amax = 1e-3, -2.9, 1.5, 2.0, 2.0
    for _ in range(50):
        q, v, switch = 0.3, 0.0, rng.uniform(0.0, 1.5)
        sign = rng.choice([-1.0, 1.0])
        for k in range(1, 1500):
            a = sign * amax if k * dt < switch else -sign * amax
            if abs(v + a * dt) > vmax:  # at the speed limit: only as much acceleration as reaches it
                a = (np.sign(a) * vmax - v) / dt
            q, v = q + v * dt + 0.5 * a * dt * dt, v + a * dt  # exact for a constant acceleration
            if not lower <= q <= upper:
                break
            low, high = reachable_range(0.3, 0.0, k * dt, lower, upper, vmax, amax)
            assert low - 1e-9 <= q <= high + 1e-9
    assert mujoco  # the module's distances are MuJoCo's


def test_an_arm_episode_s_timed_route_keeps_clear_and_its_physics_replay_has_no_contact():
    """The any-arm certifier's last witness: legs and waits searched in time against the obstacles' true paths (3
    obstacles at 0.2 to 0.3 m/s on the seven-joint arm). The route starts at the start pose and keeps the
    planner's clearance plus the route's margin at every checked time, by MuJoCo's own distance computed here again;
    the planner drawn to it in physics has 0 contacts, keeps every joint in its range and ends at its last pose."""
    import dataclasses
    import warnings

    from armsim.sim.stress.any_arm import ArmEpisodeTask, _episode, _prepare, _timed_route

    task = ArmEpisodeTask(0, 3, str(DEFAULT_ARM[0]), DEFAULT_ARM[1], "qp", None, 4.0, count=(3, 3),
                          speed=(0.2, 0.3), motions=("line", "circle", "waypoints"))
    prepared = _prepare(task)
    route = _timed_route(prepared, task.duration)
    assert route is not None and route.end == pytest.approx(task.duration)
    _assert_keeps_clear(prepared, route, task.duration)
    changes = {"route": tuple(map(tuple, route.points.tolist())), "route_durations": tuple(route.durations.tolist()),
               "band_weight": 0.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        row, run = _episode(dataclasses.replace(task, controller="predictive"), planner=changes)
    assert row["contact_steps"] == 0 and row["joint_limit_violations"] == 0
    assert np.abs(run["log"].q[-1] - route.points[-1]).max() < 0.01


def test_an_arm_episode_s_route_witness_is_tried_before_the_timed_one_and_kept_with_its_replay(monkeypatch, tmp_path):
    """The any-arm certifier tries the paper arm's route witness too: with the planner's settings taken away, an
    episode over a table (episode 143 of seed 0, 3 to 5 obstacles at 0.1 to 0.3 m/s) is certified by a route to a
    pose held to the end, whose physics replay has 0 contacts of any kind (the table counts) and keeps every joint
    in its range; the route keeps the planner's clearance and the route's margin from the obstacles' true paths at
    every checked time; the run folder is kept."""
    import armsim.sim.stress.any_arm as any_arm
    from armsim.sim.stress.certify import PLANNER_CLEARANCE
    from armsim.sim.stress.routes import ROUTE_MARGIN

    manifest = {"model": str(DEFAULT_ARM[0]), "ee": DEFAULT_ARM[1], "seed": 0, "duration": 15.0, "scenario": "",
                "motions": ["line", "circle", "waypoints"], "obstacles": [3, 5], "speed": [0.1, 0.3], "table": True}
    task = any_arm.certify_task(manifest, 143)
    prepared = any_arm._prepare(task)
    route, least = any_arm._route(prepared, task.duration)
    assert route is not None and least >= PLANNER_CLEARANCE + ROUTE_MARGIN
    _assert_keeps_clear(prepared, route, task.duration)
    monkeypatch.setattr(any_arm, "PLANNER_SETTINGS", ())
    row = any_arm.certify_arm_episode(task, str(tmp_path / "witness"))
    assert row["certificate"] == "avoidable", row
    assert row["certificate_detail"].startswith("route witness (through") and " 0 contact steps" in row[
        "certificate_detail"]
    assert (tmp_path / "witness" / "log.npz").is_file() and (tmp_path / "witness" / "certificate.json").is_file()


def _assert_keeps_clear(prepared, route, duration: float) -> None:
    """``route`` starts at the episode's start pose and keeps the planner's clearance plus the route's margin from
    every obstacle at every checked time, by MuJoCo's own distance computed here again."""
    from armsim.sim.stress.certify import PLANNER_CLEARANCE
    from armsim.sim.stress.routes import ROUTE_MARGIN, ROUTE_STEP

    np.testing.assert_array_equal(route.points[0], prepared.home)
    grid = np.arange(0.0, duration + 1e-9, ROUTE_STEP)
    centres, _, _, quats, _ = prepared.table(grid)
    model, robot = prepared.model, prepared.robot
    data = mujoco.MjData(model)
    geoms = [model.geom(f"obstacle{k}").id for k in range(centres.shape[1])]
    mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in geoms]
    for k, pose in enumerate(route.poses(grid)):
        data.qpos[:] = model.qpos0
        data.qpos[robot.qpos] = pose
        data.mocap_pos[mocap], data.mocap_quat[mocap] = centres[k], quats[0]
        mujoco.mj_kinematics(model, data)
        least = min(mujoco.mj_geomDistance(model, data, int(a), b, 10.0, None) for a in robot.link_geoms for b in geoms)
        assert least >= PLANNER_CLEARANCE + ROUTE_MARGIN - 1e-9, (k, least)
