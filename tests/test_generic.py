"""The generic QP builder (any Robot, any DistanceQuery) builds the compiled planar kernel's QP, with the paper's
arm given either analytically or by its MJCF through MuJoCo's Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from armsim.controller import PAPER_LINK_LENGTHS, Params, PlanarChain, build_qp
from armsim.controller.distance import SegmentPointDistance
from armsim.controller.errors import InvalidParameterError
from armsim.controller.generic import build_generic_qp
from armsim.controller.problem import ObstacleState, PathSample
from armsim.controller.robot import PlanarRobot
from armsim.sim.builtin import get_scenario
from armsim.sim.model import load_scene
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.scenarios import obstacle_states
from tests.conftest import cached_run
from tests.test_terms import UNEQUAL_PAIRS

FIELDS = ("H", "c", "A", "b", "G", "h", "lo", "hi")


@pytest.fixture(scope="module")
def mujoco_arm():
    scene = load_scene()
    return MujocoRobot(scene.model, "ee", tip_axes=(0, 1)), scene.plane_z


def _lift(xy, z):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.hstack([xy, np.full((xy.shape[0], 1), z)])


def test_mujoco_kinematics_are_the_planar_chains(mujoco_arm, rng):
    robot, z = mujoco_arm
    planar = PlanarRobot(PlanarChain(PAPER_LINK_LENGTHS), z)
    assert robot.n == 4 and robot.n_links == 4
    for _ in range(20):
        q, dq = rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
        a, b = robot.state(q, dq), planar.state(q, dq)
        np.testing.assert_allclose(a.tip(), b.tip(), atol=1e-12)
        np.testing.assert_allclose(a.segments(), b.segments(), atol=1e-12)
        for link in range(4):
            point = a.segments()[link, 0] + rng.uniform(0, 1) * (a.segments()[link, 1] - a.segments()[link, 0])
            np.testing.assert_allclose(a.point_jacobian(link, point), b.point_jacobian(link, point), atol=1e-12)
            np.testing.assert_allclose(a.point_jdot_dq(link, point), b.point_jdot_dq(link, point), atol=1e-12)
            np.testing.assert_allclose(a.angular_velocity(link), b.angular_velocity(link), atol=1e-12)
        np.testing.assert_allclose(a.tip_jacobian(), b.tip_jacobian(), atol=1e-12)
        np.testing.assert_allclose(a.tip_jdot_dq(), b.tip_jdot_dq(), atol=1e-12)


@pytest.mark.parametrize("changes", [{}, *UNEQUAL_PAIRS], ids=["paper", "unequal", "unequal-paper-forms"])
def test_generic_builder_builds_the_compiled_qp_along_circle_dynamic(mujoco_arm, changes):
    """Every 250th step of the paper's moving-obstacle run: H, c, A, b, G, h and the bounds agree within 1e-9, from
    the analytic chain and from MuJoCo."""
    from armsim.controller.robot import JointLimits

    model_arm, z = mujoco_arm
    params = Params().replace(**changes)
    limits = JointLimits.symmetric(4, params)  # the loop's limits (the model's ranges are the default's +-2 rad)
    robot = MujocoRobot(model_arm.model, "ee", tip_axes=(0, 1), velocity=params.dq_limit,
                        acceleration=params.ddq_limit)
    np.testing.assert_array_equal(robot.limits.upper, 2.0)
    robot.limits = limits
    chain = PlanarChain(PAPER_LINK_LENGTHS)
    planar = PlanarRobot(chain, z, limits)
    scenario = get_scenario("circle-dynamic")
    log = cached_run("circle-dynamic", mode="kinematic").log
    query = SegmentPointDistance()
    home = np.asarray(scenario.q0, dtype=float)
    steps = range(0, log["t"].size, 250)
    for k in steps:
        t, q, dq = float(log["t"][k]), log["q"][k], log["dq"][k]
        r, dr, ddr = (x[0] for x in scenario.path.trajectory([t]))
        obstacles = obstacle_states(scenario.obstacles, t)
        compiled, _, crossed = build_qp(chain.state(q, dq), home, PathSample(r, dr, ddr), obstacles, params)
        for arm in (planar, robot):
            generic, pairs, generic_crossed = build_generic_qp(
                arm, arm.state(q, dq), home, r, dr, ddr, _lift(obstacles.pos, z), _lift(obstacles.vel, 0.0),
                _lift(obstacles.acc, 0.0), params, query)
            assert generic_crossed == crossed
            for field in FIELDS:
                np.testing.assert_allclose(getattr(generic, field), getattr(compiled, field), rtol=0, atol=1e-9,
                                           err_msg=f"{field} at t = {t} s with {type(arm).__name__}")
    assert len(steps) >= 50


def test_mujoco_robot_refuses_a_missing_end_effector(mujoco_arm):
    robot, _ = mujoco_arm
    with pytest.raises(InvalidParameterError, match="no site or body"):
        MujocoRobot(robot.model, "gripper")


def test_generic_builder_without_obstacles_or_avoidance(mujoco_arm):
    robot, z = mujoco_arm
    state = robot.state(np.array([1.5, -1.0, -0.8, 0.0]), np.zeros(4))
    tip = state.tip()[:2]
    qp, pairs, _ = build_generic_qp(robot, state, state.q, tip, np.zeros(2), np.zeros(2), np.zeros((0, 3)),
                                    np.zeros((0, 3)), np.zeros((0, 3)), Params(), SegmentPointDistance())
    assert qp.G.shape == (0, 4) and pairs is None
    np.testing.assert_allclose(qp.b, 0.0, atol=1e-12)  # at rest on the path: no correction asked
    _ = ObstacleState  # (the generic builder takes plain arrays)


def test_joint_limits_come_from_the_model_per_joint_and_hold_asymmetric_ranges():
    import mujoco

    from armsim.controller.robot import JointLimits
    from armsim.controller.terms.joint_bounds import joint_acceleration_bounds
    from tests.test_seven_dof_arm import MODEL, RANGES

    robot = MujocoRobot(mujoco.MjModel.from_xml_path(str(MODEL)), "ee", velocity=[2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(robot.limits.lower, [r[0] for r in RANGES])
    np.testing.assert_array_equal(robot.limits.upper, [r[1] for r in RANGES])
    np.testing.assert_array_equal(robot.limits.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(robot.limits.acceleration, 2.0)
    # Joint 4 (range -3.07 .. -0.07) driven at full speed towards each end: its bounds brake it before the end.
    params = Params()
    for direction in (1.0, -1.0):
        q, dq = np.array(robot.model.key("home").qpos), np.zeros(7)
        for _ in range(4000):
            lo, hi, _ = joint_acceleration_bounds(q, dq, robot.limits, params)
            ddq = np.where(direction > 0, hi, lo)
            q = q + dq * params.dt + 0.5 * ddq * params.dt ** 2
            dq = dq + ddq * params.dt
            assert np.all(q >= robot.limits.lower + params.vartheta - 1e-9)
            assert np.all(q <= robot.limits.upper - params.vartheta + 1e-9)
            assert np.all(np.abs(dq) <= robot.limits.velocity + 1e-9)
        assert abs(q[3] - (robot.limits.upper[3] if direction > 0 else robot.limits.lower[3])) < params.vartheta + 0.01
    with pytest.raises(InvalidParameterError, match="lower < upper"):
        JointLimits([0.0, 1.0], [1.0, 0.5], [1.0, 1.0], [1.0, 1.0])
    with pytest.raises(InvalidParameterError, match="velocity"):
        JointLimits([0.0], [1.0], [0.0], [1.0])


def test_the_qp_is_its_terms_stacked_and_a_users_term_joins_them():
    """The generic QP is DEFAULT_TERMS stacked by one QPStack: the builder's QP equals the stack of the four terms
    (each field exactly). A user's own term joins them: a joint's acceleration capped by two inequality rows after
    the barrier rows, and a posture objective added to the bi-criteria one. Solved exactly (DAQP) along a motion
    past an obstacle, the capped joint never accelerates more than the cap (without it, it reaches 2 rad/s^2 there),
    and the rows of the default terms are all still there."""
    from armsim.controller import make_solver
    from armsim.controller.generic import DEFAULT_TERMS, GenericController, QPStack, StepContext, stack_qp

    class CapJoint:
        def __init__(self, joint, cap):
            self.joint, self.cap = joint, cap

        def add_to(self, stack: QPStack, ctx: StepContext) -> None:
            row = np.zeros((2, stack.n))
            row[0, self.joint], row[1, self.joint] = 1.0, -1.0
            stack.inequality(row, np.array([self.cap, self.cap]))
            stack.objective(0.1 * np.eye(stack.n), np.zeros(stack.n))

    robot = PlanarRobot(PlanarChain(PAPER_LINK_LENGTHS))
    params = Params()
    scenario = get_scenario("circle-dynamic")
    q, dq = np.array(scenario.q0), np.zeros(4)
    query = SegmentPointDistance()
    centres = np.array([[-0.1, 0.3, 0.0]])
    state = robot.state(q, dq)
    sample = scenario.path.sample(0.0)
    args = (robot, state, q, sample.r, sample.dr, sample.ddr, centres, np.zeros((1, 3)), np.zeros((1, 3)), params,
            query)
    built, pairs, _ = build_generic_qp(*args)
    ctx = StepContext(*args[:3], *args[3:10], query)
    stacked = stack_qp(ctx, DEFAULT_TERMS)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(built, name), getattr(stacked, name), err_msg=name)
    cap = CapJoint(1, 0.3)
    extended, _, _ = build_generic_qp(*args, terms=(*DEFAULT_TERMS, cap))
    assert extended.G.shape == (built.G.shape[0] + 2, 4)
    np.testing.assert_array_equal(extended.G[:-2], built.G)
    np.testing.assert_allclose(extended.H, built.H + 0.1 * np.eye(4))
    controller = GenericController(robot, params, make_solver("qp", params), q, query,
                                   terms=(*DEFAULT_TERMS, cap))
    dt = params.dt
    for k in range(1500):
        sample = scenario.path.sample(k * dt)
        ddq, result, qp, pairs = controller.step(q, dq, sample.r, sample.dr, sample.ddr, centres + [0.01 * k * dt,
                                                 0.0, 0.0], np.array([[0.01, 0.0, 0.0]]), np.zeros((1, 3)))
        assert abs(ddq[1]) <= 0.3 + 1e-6, (k, ddq)
        assert qp.G.shape[0] == pairs.distance.size + 2
        q, dq = q + dq * dt + 0.5 * ddq * dt * dt, dq + ddq * dt
