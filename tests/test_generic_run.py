"""The generic controller drives the seven-joint arm (kinematic mode): a tip circle in a tilted plane past a
static sphere near the elbow, tracked while the distance, the joint ranges and the speed limits hold."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armsim.controller import Params, make_solver
from armsim.controller.errors import InvalidParameterError
from armsim.controller.generic import GenericController
from armsim.sim.generic_run import quaternion, run_kinematic
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import tip_circle
from tests.test_seven_dof_arm import MODEL

RADIUS, PERIOD, TILT = 0.1, 8.0, np.radians(30.0)


def _circle(start):
    """A circle of RADIUS through ``start``, in a plane tilted TILT about x, one turn per PERIOD."""
    return tip_circle(start, [1.0, 0.0, 0.0], [0.0, np.cos(TILT), np.sin(TILT)], RADIUS, PERIOD)[0]


@pytest.fixture(scope="module")
def arm():
    model = mujoco.MjModel.from_xml_path(str(MODEL))
    robot = MujocoRobot(model, "ee", velocity=[2.175] * 4 + [2.61] * 3)
    return robot, np.array(model.key("home").qpos)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["qp", "rnn"])
def test_seven_joint_arm_tracks_a_tilted_circle_past_a_sphere_near_the_elbow(arm, solver):
    """The sphere sits 0.21 m from the elbow, behind and beside it: tracking alone would take a link within
    0.2 m = d of it; with avoidance the distance closes to d and holds there, while the tip stays on the path."""
    robot, home = arm
    state = robot.state(home, np.zeros(7))
    elbow = state.segments()[3, 0]  # joint 4's centre
    sphere = elbow + np.array([-0.15, 0.15, 0.0])
    params = Params(safety_distance=0.2)  # centre line to centre: link radius 0.055 + sphere 0.05 touch at 0.105
    still = (sphere[None], np.zeros((1, 3)), np.zeros((1, 3)))
    runs = {}
    for avoidance in (False, True):
        p = params.replace(avoidance=avoidance)
        controller = GenericController(robot, p, make_solver(solver, p), home)
        runs[avoidance] = run_kinematic(controller, _circle(state.tip()), lambda t: still, duration=PERIOD)
    free, log = runs[False], runs[True]
    d = params.safety_distance
    assert log.min_distance[0] > d
    assert _distance(robot, free, sphere).min() < d - 0.01  # the path alone would break d
    assert log.min_distance.min() >= d - 2e-3
    assert log.min_distance.min() < d + 1e-3  # the barrier shaped the motion
    settled = log.t >= 1.0
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    assert error[settled].max() < 5e-3, error[settled].max()
    lo, hi = robot.limits.lower, robot.limits.upper
    assert np.all(log.q >= lo) and np.all(log.q <= hi)
    assert np.all(np.abs(log.dq) <= robot.limits.velocity + 1e-6)


def _distance(robot, log, sphere):
    """The centre-line distance of every logged pose to ``sphere`` (a run without avoidance logs none)."""
    from armsim.controller.distance import SegmentPointDistance

    query = SegmentPointDistance()
    return np.array([query.pairs(robot.state(q, np.zeros(robot.n)), sphere[None], None, None).distance.min()
                     for q in log.q[::50]])


def test_a_start_outside_the_ranges_is_one_clear_error(arm):
    robot, home = arm
    bad = home.copy()
    bad[3] = 0.0  # joint 4's range is -3.07 .. -0.07
    with pytest.raises(InvalidParameterError, match=r"outside the joint ranges at joint\(s\) \[4\]"):
        GenericController(robot, Params(), make_solver("qp", Params()), bad)


@pytest.mark.slow
def test_seven_joint_arm_in_physics_keeps_the_distance_with_mujoco_agreeing(arm):
    """The same circle past the same sphere, now in MuJoCo physics: 0 contacts, the distance held, the tip on the
    path, the servos close, and MuJoCo's surface distance plus both radii equal to the controller's centre-line
    distance."""
    from armsim.sim.generic_run import run_physics, spheres_scene

    robot0, home = arm
    state = robot0.state(home, np.zeros(7))
    sphere = state.segments()[3, 0] + np.array([-0.15, 0.15, 0.0])
    model = spheres_scene(MODEL, sphere[None], radius=0.05)
    robot = MujocoRobot(model, "ee", velocity=[2.175] * 4 + [2.61] * 3)
    params = Params(safety_distance=0.2)
    controller = GenericController(robot, params, make_solver("qp", params), home)
    still = (sphere[None], np.zeros((1, 3)), np.zeros((1, 3)))
    log = run_physics(controller, model, _circle(state.tip()), lambda t: still, duration=PERIOD)
    d = params.safety_distance
    assert log.contacts.sum() == 0
    assert log.min_distance.min() >= d - 2e-3 and log.min_distance.min() < d + 1e-3
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    assert error[log.t >= 1.0].max() < 5e-3, error[log.t >= 1.0].max()
    assert log.servo_error.max() < 2e-3, log.servo_error.max()
    assert np.all(log.q >= robot.limits.lower) and np.all(log.q <= robot.limits.upper)
    # Capsule to sphere: surface distance + link radius + sphere radius is the centre-line distance (both exact,
    # so they agree to rounding), for the pair the controller found nearest, at every step within 0.3 m.
    near = log.mj_distance < 0.3
    radii = model.geom_size[robot.link_geoms[log.nearest_link[near]], 0] + 0.05
    assert near.sum() > 1000 and len(set(log.nearest_link[near])) >= 1
    np.testing.assert_allclose(log.mj_distance[near] + radii, log.min_distance[near], atol=1e-9)


@pytest.mark.slow
def test_seven_joint_arm_keeps_a_surface_clearance_from_a_box_bar_in_physics(arm):
    """A box bar (0.3 x 0.04 x 0.04 m half sizes) lies across the space beside the elbow; distances are MuJoCo's
    geom-pair distances, surface to surface, with their sliding second derivatives: the arm keeps 5 cm of
    clearance (within 2 mm) where tracking alone would come within 3 cm, with 0 contacts."""
    from armsim.sim.generic_run import obstacles_scene, run_physics
    from armsim.sim.mujoco_distance import MujocoGeomDistance

    robot0, home = arm
    state = robot0.state(home, np.zeros(7))
    centre = state.segments()[3, 0] + np.array([-0.15, 0.16, 0.0])
    bar = ("box", (0.3, 0.04, 0.04), centre, (1.0, 0.0, 0.0, 0.0))
    model = obstacles_scene(MODEL, [bar])
    d = 0.05
    still = (centre[None], np.zeros((1, 3)), np.zeros((1, 3)))
    robot = MujocoRobot(model, "ee", velocity=[2.175] * 4 + [2.61] * 3)
    # Tracking alone (kinematic: no contact is asked of it, only where it would take the arm).
    blind = Params(safety_distance=d, avoidance=False)
    free = run_kinematic(GenericController(robot, blind, make_solver("qp", blind), home), _circle(state.tip()),
                         lambda t: still, duration=PERIOD)
    params = Params(safety_distance=d)
    controller = GenericController(robot, params, make_solver("qp", params), home,
                                   MujocoGeomDistance(robot, ["obstacle0"]))
    log = run_physics(controller, model, _circle(state.tip()), lambda t: still, duration=PERIOD)
    assert log.mj_distance[0] > d
    assert np.min(_surface_distances(model, free)) < d - 0.02  # tracking alone comes within 3 cm
    assert log.contacts.sum() == 0
    assert log.min_distance.min() >= d - 2e-3, log.min_distance.min()
    assert log.min_distance.min() < d + 1e-3
    np.testing.assert_allclose(log.mj_distance, log.min_distance, atol=1e-9)  # the same query, from the loop
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    assert error[log.t >= 1.0].max() < 5e-3, error[log.t >= 1.0].max()
    assert np.all(log.q >= robot.limits.lower) and np.all(log.q <= robot.limits.upper)


def _surface_distances(model, log):
    """MuJoCo's smallest link-obstacle distance at every 50th logged pose."""
    data = mujoco.MjData(model)
    robot = MujocoRobot(model, "ee")
    out, fromto = [], np.zeros(6)
    for q in log.q[::50]:
        data.qpos[robot.qpos] = q
        mujoco.mj_kinematics(model, data)
        out.append(min(mujoco.mj_geomDistance(model, data, int(g), model.geom("obstacle0").id, 10.0, fromto)
                       for g in robot.link_geoms))
    return np.array(out)


@pytest.mark.slow
def test_seven_joint_arm_keeps_clear_of_a_spinning_capsule_in_physics(arm):
    """A capsule (radius 0.03 m, half length 0.2 m) turns at 0.5 rad/s (its ends at 0.1 m/s) about a vertical axis
    through its centre beside the forearm, sweeping towards the arm and away twice a turn: 0 contacts, 5 cm of
    clearance kept within 2 mm. (At 1.5 rad/s from 6 cm away the clearance falls to 6 mm: not kept.)"""
    from armsim.sim.generic_run import obstacles_scene, run_physics
    from armsim.sim.mujoco_distance import MujocoGeomDistance

    robot0, home = arm
    state = robot0.state(home, np.zeros(7))
    centre = state.segments()[3, 0] + np.array([-0.15, 0.2, 0.0])
    axis = np.array([0.0, 0.0, 1.0]) * 0.5  # [rad/s]
    start = np.array([1.0, 0.0, 0.0]) * (np.pi / 2)  # lying along the world's y, towards the arm
    model = obstacles_scene(MODEL, [("capsule", (0.03, 0.2, 0.0), centre, quaternion(start))])
    robot = MujocoRobot(model, "ee", velocity=[2.175] * 4 + [2.61] * 3)
    d = 0.05
    params = Params(safety_distance=d)
    controller = GenericController(robot, params, make_solver("qp", params), home,
                                   MujocoGeomDistance(robot, ["obstacle0"]))
    base = quaternion(start)

    def spinning(t):
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, quaternion(axis * t), base)
        return centre[None], np.zeros((1, 3)), np.zeros((1, 3)), q[None], axis[None]

    log = run_physics(controller, model, _circle(state.tip()), spinning, duration=PERIOD)
    assert log.contacts.sum() == 0
    assert log.min_distance.min() >= d - 2e-3, log.min_distance.min()
    assert log.min_distance.min() < d + 5e-3  # the capsule came close: the barrier acted
    np.testing.assert_allclose(log.mj_distance, log.min_distance, atol=1e-9)
    assert np.all(log.q >= robot.limits.lower) and np.all(log.q <= robot.limits.upper)


# ------------------------------------------------------------------------------------- the servo reference

def test_a_contact_that_holds_an_mjcf_arm_back_does_not_wind_its_reference_up():
    """The crossing sphere hits the seven-joint arm when the obstacle rows are left out. The contact holds the arm
    back; the reference is kept within 0.02 rad of the measurement (anti-windup, as on the paper's arm), where it
    ran 0.034 rad ahead before, and up to 3.8 rad on tip-circle-dynamic; and it never leaves the joints' ranges."""
    import warnings

    from armsim.sim.portable import DEFAULT_ARM, simulate
    from armsim.sim.servo import REFERENCE_WINDOW

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = simulate("crossing-sphere", DEFAULT_ARM[0], DEFAULT_ARM[1], solver="qp", avoidance=False,
                       controller="reactive")
    log, limits = run.arrays, run.robot.limits
    assert log["contacts"].sum() > 100 and log["reference_clamped"].sum() > 10
    # The window holds the reference at the start of each step; one step's integration may add to it.
    assert REFERENCE_WINDOW[0] < log["servo_error"].max() < REFERENCE_WINDOW[0] + 2e-3, log["servo_error"].max()
    assert np.all(log["q_ref"] >= limits.lower) and np.all(log["q_ref"] <= limits.upper)
    assert not log["reference_clamped"][log["contacts"].cumsum() == 0].any()  # free motion: the window never acts


def test_the_servo_reference_is_clipped_to_each_joints_limits_in_every_sub_step():
    from armsim.sim.servo import advance_reference

    lower, upper, velocity = np.array([-1.0, -0.5]), np.array([1.0, 0.3]), np.array([2.0, 0.4])
    q_ref, dq_ref = np.array([0.9995, 0.2999]), np.array([1.9, 0.39])
    plan = np.zeros((4, 2, 2))
    clamped = advance_reference(q_ref, dq_ref, q_ref.copy(), dq_ref.copy(), np.array([50.0, 50.0]), 0.02, 0.5,
                                2.5e-4, 1e-3, plan, lower, upper, velocity)
    assert clamped == 0  # the measurement is the reference: the window does not act
    assert np.all(plan[:, 0] <= upper) and np.all(plan[:, 1] <= velocity) and np.all(q_ref <= upper)
    assert plan[-1, 0, 0] == upper[0] and dq_ref[1] == velocity[1]
    # Held back by 0.1 rad, the reference restarts 0.02 rad from the measurement.
    q_ref, dq_ref = np.array([0.5, 0.0]), np.zeros(2)
    assert advance_reference(q_ref, dq_ref, np.array([0.4, 0.0]), np.zeros(2), np.zeros(2), 0.02, 0.5, 1e-3, 1e-3,
                             plan[:1], lower, upper, velocity) == 1
    np.testing.assert_allclose(q_ref, [0.42, 0.0])


def test_an_mjcf_arm_without_joint_sensors_is_refused_in_one_line(arm):
    from armsim.sim.generic_run import run_physics
    from armsim.sim.mujoco_distance import MujocoGeomDistance

    robot, home = arm  # the bare model: its servos, no sensors (prepare_arm and obstacles_scene add them)
    params = Params(safety_distance=0.05)
    controller = GenericController(robot, params, make_solver("qp", params), home, MujocoGeomDistance(robot, []))
    with pytest.raises(InvalidParameterError, match="position and one velocity sensor"):
        run_physics(controller, robot.model, _circle(robot.state(home, np.zeros(7)).tip()),
                    lambda t: (np.zeros((0, 3)),) * 3, duration=0.01)
