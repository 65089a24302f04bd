"""The predictive controller on any MJCF arm: the plan's kinematics from MuJoCo (distances and their gradients at
the knots equal to ``mj_geomDistance`` and its finite differences), and the controller on the seven-joint arm in
physics keeping its clearance and its joints' ranges while it plans."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest

from armsim.controller import Params
from armsim.controller.predictive import Linearizer, Plan
from armsim.sim.model import prepare_arm
from armsim.sim.mujoco_distance import MujocoGeomDistance
from armsim.sim.mujoco_plan import MujocoLinearizer
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import CLEARANCE, DEFAULT_ARM, simulate

SHAPES = [("sphere", (0.05, 0.0, 0.0)), ("box", (0.04, 0.12, 0.03)), ("capsule", (0.03, 0.1, 0.0))]


def test_the_plan_s_distances_and_gradients_are_mujoco_s():
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], [(kind, size, (1.0, 1.0, 1.0), (0.9, 0.1, 0.3, 0.2))
                                                        for kind, size in SHAPES])
    model = arm.model
    robot = MujocoRobot(model, DEFAULT_ARM[1])
    names = [f"obstacle{k}" for k in range(len(SHAPES))]
    query = MujocoGeomDistance(robot, names)
    tip = robot.state(arm.home, np.zeros(robot.n)).tip()
    rng = np.random.default_rng(3)
    N = 4
    qbar = arm.home[None] + rng.normal(0.0, 0.15, (N, robot.n))
    centres = tip[None, None] + rng.uniform(-0.2, 0.2, (N, len(SHAPES), 3))
    lin = MujocoLinearizer(robot, query).linearize(qbar, centres, 0.4)
    assert lin.knot.size >= 10  # enough pairs near for the check to mean something
    # An independent MjData: the same poses, MuJoCo's own distance and its central differences in q.
    data = mujoco.MjData(model)
    geoms = [model.geom(name).id for name in names]

    def distance(q, k, link, o):
        data.qpos[:] = model.qpos0
        data.qpos[robot.qpos] = q
        for j, g in enumerate(geoms):
            body = model.body_mocapid[model.geom_bodyid[g]]
            data.mocap_pos[body] = centres[k, j]
            data.mocap_quat[body] = query.orientation[j]
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, int(robot.link_geoms[link]), geoms[o], 10.0, None)

    # The refuge search's least distances, one compiled call: MuJoCo's least pair distance over each motion.
    linearizer = MujocoLinearizer(robot, query)
    motions = qbar[None].repeat(3, axis=0) + rng.normal(0.0, 0.1, (3, N, robot.n))
    least = linearizer.least_distances(motions, centres, far=0.4)
    for c in range(3):
        each = [distance(motions[c, k], k, link, o) for k in range(N) for link in range(len(robot.link_geoms))
                for o in range(len(SHAPES))]
        assert least[c] == pytest.approx(min(min(each), 0.4), abs=1e-12)
    assert least.min() < 0.4  # some motion comes near: the check means something
    # With a floor, the values at or above it are exact and the rest below it; with a rising floor the argmax and
    # its value are exact (the refuge search's uses). The obstacles come in from 1 m away over 30 times, so a motion
    # left early has not yet come as near as it will.
    T = 30
    come = np.linspace(1.0, 0.0, T)[:, None, None]
    coming = centres[-1][None] + come * np.array([0.0, 0.0, 1.0])
    many = arm.home[None, None] + rng.normal(0.0, 0.3, (40, 1, robot.n)) * np.ones((1, T, 1))
    exact = linearizer.least_distances(many, coming, far=2.0)
    floor = float(np.median(exact))
    cut = linearizer.least_distances(many, coming, far=2.0, floor=floor)
    above = exact >= floor
    assert 0 < above.sum() < 40
    np.testing.assert_array_equal(cut[above], exact[above])
    assert np.all(cut[~above] < floor)
    rising = linearizer.least_distances(many, coming, far=2.0, rising=True)
    assert np.argmax(rising) == np.argmax(exact) and rising.max() == exact.max()
    assert np.all(rising >= exact) and np.any(rising > exact)  # some motions were left early

    h = 1e-6
    for row in range(lin.knot.size):
        k, link, o = int(lin.knot[row]), int(lin.link[row]), int(lin.obstacle[row])
        assert lin.distance[row] == pytest.approx(distance(qbar[k], k, link, o), abs=1e-12)
        direction = rng.normal(size=robot.n)
        direction /= np.linalg.norm(direction)
        ahead, behind = (distance(qbar[k] + sign * h * direction, k, link, o) for sign in (1.0, -1.0))
        slope = (ahead - behind) / (2 * h)
        assert lin.gradient[row] @ direction == pytest.approx(slope, rel=1e-3, abs=1e-6), (row, link, o)
    # The tip and its Jacobian at each knot: MuJoCo's forward kinematics and their finite differences.
    for k in range(N):
        state = robot.state(qbar[k], np.zeros(robot.n))
        np.testing.assert_allclose(lin.tip[k], state.tip(), atol=1e-12)
        e = np.eye(robot.n)[2]
        plus = robot.state(qbar[k] + h * e, np.zeros(robot.n)).tip()
        minus = robot.state(qbar[k] - h * e, np.zeros(robot.n)).tip()
        np.testing.assert_allclose(lin.tip_jacobian[k][:, 2], (plus - minus) / (2 * h), atol=1e-6)



def test_the_compiled_track_is_the_base_class_s_to_the_bit():
    """The refuge check's continuation on an MJCF arm (one compiled call, ``MujocoLinearizer.track``) moves
    through the same poses as the base class's Python loop of ``linearize`` and ``_tracking_step``, with
    obstacles near enough that the null-space push acts and steps that the joint speed caps."""
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], [(kind, size, (1.0, 1.0, 1.0), (0.9, 0.1, 0.3, 0.2))
                                                        for kind, size in SHAPES])
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    linearizer = MujocoLinearizer(robot, MujocoGeomDistance(robot, [f"obstacle{k}" for k in range(len(SHAPES))]))
    tip = robot.state(arm.home, np.zeros(robot.n)).tip()
    rng = np.random.default_rng(5)
    T = 40
    targets = tip[None] + np.cumsum(rng.normal(0.0, 0.01, (T, 3)), axis=0)
    centres = tip[None, None] + rng.uniform(-0.15, 0.15, (1, len(SHAPES), 3)) + np.linspace(0.0, 0.1, T)[:, None,
                                                                                                          None]
    limits = robot.limits
    most = np.full(robot.n, 0.02)
    want = 0.15
    compiled = linearizer.track(arm.home, targets, centres, want, limits.lower, limits.upper, most)
    python = Linearizer.track(linearizer, arm.home, targets, centres, want, limits.lower, limits.upper, most)
    np.testing.assert_array_equal(compiled, python)
    pushed = [linearizer.linearize(compiled[k][None], centres[k:k + 1], want).distance.size for k in range(T)]
    assert max(pushed) > 0  # rows within want: the push was in play
    assert np.any(np.isclose(np.abs(np.diff(compiled, axis=0)).max(axis=1), 0.02))  # and the cap


def test_the_plan_s_tip_motion_is_mujoco_s_and_its_derivatives():
    """The blend's tip, Jacobian and ``Jdot dq`` from one compiled call: the robot's own (mj_jac and mj_jacDot
    through Python), and ``Jdot dq`` the rate of ``J dq`` along the motion (central differences)."""
    sphere = ("sphere", (0.05, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], [sphere])
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    linearizer = MujocoLinearizer(robot, MujocoGeomDistance(robot, ["obstacle0"]))
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(4):
        q, dq = arm.home + rng.normal(0.0, 0.4, robot.n), rng.normal(0.0, 1.0, robot.n)
        tip, jac, jdot_dq = (a.copy() for a in linearizer.tip_motion(q, dq))
        state = robot.state(q, dq)
        np.testing.assert_allclose(tip, state.tip(), atol=1e-12)
        np.testing.assert_allclose(jac, state.tip_jacobian(), atol=1e-12)
        np.testing.assert_allclose(jdot_dq, state.tip_jdot_dq(), atol=1e-12)
        ahead, behind = (linearizer.tip_motion(q + sign * h * dq, dq)[1] @ dq for sign in (1.0, -1.0))
        np.testing.assert_allclose(jdot_dq, (ahead - behind) / (2 * h), atol=1e-5)
        assert np.linalg.norm(jdot_dq) > 1e-3  # a motion whose Jacobian changes: the check means something


def test_the_compiled_follow_targets_are_the_numpy_ones_to_the_bit():
    """The 1 kHz follower's blended tracking rows and pull (one compiled call on a MuJoCo arm) are the base class's
    numpy arithmetic to the bit, blended or not, inside the plan's horizon and past it."""
    sphere = ("sphere", (0.05, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], [sphere])
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    linearizer = MujocoLinearizer(robot, MujocoGeomDistance(robot, ["obstacle0"]))
    rng = np.random.default_rng(11)
    tau, intervals = 0.05, 6
    for s, w in ((0.0, 0.0), (0.012, 0.3), (0.17, 1.0), (0.4, 0.7), (0.2, 0.0)):
        plan = Plan(0.0, arm.home + rng.normal(0.0, 0.3, robot.n), rng.normal(0.0, 0.5, robot.n),
                    rng.normal(0.0, 2.0, (intervals, robot.n)), tau, np.zeros(intervals), 0.0, True)
        q, dq = arm.home + rng.normal(0.0, 0.3, robot.n), rng.normal(0.0, 0.5, robot.n)
        target = rng.normal(0.0, 0.3, (3, len(robot.tip_axes)))
        fast = [a.copy() for a in linearizer.follow_targets(plan, s, w, 40.0, 12.0, q, dq, target)]
        slow = Linearizer.follow_targets(linearizer, plan, s, w, 40.0, 12.0, q, dq, target)
        for a, b in zip(fast, slow, strict=True):
            assert np.array_equal(a, b), (s, w, np.abs(a - b).max())
        assert w > 0.0 or np.array_equal(fast[0], target)


@pytest.mark.slow
def test_the_predictive_controller_on_the_seven_joint_arm_keeps_clearance_and_ranges_in_physics():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = simulate("crossing-sphere", DEFAULT_ARM[0], DEFAULT_ARM[1], solver="qp", controller="predictive")
    s = run.summary
    assert s["controller"] == "predictive"
    assert s["contact_steps"] == 0
    assert s["min_distance"] >= CLEARANCE - 2e-3, s["min_distance"]
    # (without avoidance the same sphere comes inside d: tests/test_arm_scenarios.py; the plan, seeing it come,
    # moves the arm's redundancy early and keeps about twice d, with the tip on its path)
    assert s["max_tracking_error_after_1s"] <= 5e-3, s["max_tracking_error_after_1s"]
    assert s["joint_limit_violations"] == 0
    assert s["max_servo_error"] < 2e-3, s["max_servo_error"]
    d = s["controller_diagnostics"]
    steps = int(round(s["duration"] / Params().dt)) + 1
    assert d["plans"] == -(-steps // 40) and d["plans_failed"] == 0
