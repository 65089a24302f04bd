"""The MJCF model: compiles and steps cleanly, and MuJoCo agrees with our kinematics and geometry."""

import glob
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from armsim.controller import InvalidParameterError, nearest_points
from armsim.controller.flags import RESULT_FIELDS
from armsim.sim.builtin import get_scenario
from armsim.sim.model import DEFAULT_SCENE, REQUIRED, ModelError, load_scene
from armsim.sim.physics import MujocoPlant, _advance, _sense, centre_line_from_surface, plant_fields
from armsim.sim.scenarios import LinearMotion, Obstacle
from armsim.sim.servo import advance_reference, command_servos, integrate_reference

ROOT = Path(__file__).resolve().parent.parent
# The planar loop's scenes (the seven-joint arm has its own tests: tests/test_seven_dof_arm.py).
SCENES = sorted(glob.glob(str(ROOT / "models" / "four_link_arm" / "scene*.xml")))


def test_there_is_a_scene():
    assert SCENES


@pytest.mark.parametrize("path", SCENES)
def test_every_scene_compiles_and_steps_without_warnings(path, rng):
    scene = load_scene([Obstacle(LinearMotion((0.3, 0.4))), Obstacle(LinearMotion((-0.2, 0.2)), solid=False)], path)
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    for step in range(int(round(1.0 / model.opt.timestep))):
        if step % 50 == 0:
            data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert sum(w.number for w in data.warning) == 0
    assert np.all(np.isfinite(data.qpos)) and np.all(np.abs(data.qpos[model.jnt_qposadr[scene.joints]]) <= 2.0 + 1e-3)


def test_the_servos_have_the_gains_and_ranges_the_models_readme_gives():
    """kp = 10000 N m/rad within +-2.5 rad, kv = 200 N m s/rad within +-3 rad/s, both within +-40 N m (a velocity
    default in the same class as the position one once overwrote kp with 1)."""
    plant = MujocoPlant(get_scenario("circle-static"))
    m = plant.model
    for ids, gain, bias_index, ctrl in ((plant.servos[0], 10000.0, 1, 2.5), (plant.servos[1], 200.0, 2, 3.0)):
        np.testing.assert_array_equal(m.actuator_gainprm[ids, 0], gain)
        np.testing.assert_array_equal(m.actuator_biasprm[ids, bias_index], -gain)
        np.testing.assert_array_equal(m.actuator_ctrlrange[ids], np.tile([-ctrl, ctrl], (len(ids), 1)))
        np.testing.assert_array_equal(m.actuator_forcerange[ids], np.tile([-40.0, 40.0], (len(ids), 1)))


def _random_state(plant, rng):
    q, dq = rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
    plant.data.qpos[plant.qpos] = q
    plant.data.qvel[plant.dofs] = dq
    mujoco.mj_forward(plant.model, plant.data)
    return q, dq


@pytest.fixture
def plant():
    return MujocoPlant(get_scenario("circle-dynamic"), mode="kinematic")


def test_joint_and_tip_positions_match_the_sites(plant, chain, rng):
    for _ in range(20):
        q, dq = _random_state(plant, rng)
        state = chain.state(q, dq)
        sites = plant.data.site_xpos[np.append(plant.scene.joint_sites, plant.scene.ee_site)]
        np.testing.assert_allclose(state.points, sites[:, :2], atol=1e-12)
        assert np.allclose(sites[:, 2], plant.scene.plane_z)


def test_point_jacobian_and_jdot_match_mj_jac_and_mj_jacdot(plant, chain, rng):
    model, data, scene = plant.model, plant.data, plant.scene
    for _ in range(20):
        q, dq = _random_state(plant, rng)
        state = chain.state(q, dq)
        link, lam = int(rng.integers(0, 4)), float(rng.uniform(0, 1))
        point = np.append(state.material_points(np.array([link]), np.array([lam]))[0], scene.plane_z)
        body = model.geom_bodyid[scene.link_geoms[link]]
        jacp, jacp_dot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, point, body)
        mujoco.mj_jacDot(model, data, jacp_dot, None, point, body)
        ours = state.point_jacobian([link], [lam])[0]
        np.testing.assert_allclose(ours, jacp[:2, scene.model.jnt_dofadr[scene.joints]], atol=1e-12)
        assert np.allclose(jacp[2], 0.0)
        # mj_jacDot is dJ/dt of the point fixed in the body: our Jdot_dq at the same material point.
        dofs = scene.model.jnt_dofadr[scene.joints]
        np.testing.assert_allclose(state.point_jdot_dq([link], [lam])[0], jacp_dot[:2, dofs] @ dq, atol=1e-10)


def test_mj_geom_distance_agrees_with_our_nearest_points(rng):
    obstacles = [Obstacle(LinearMotion(tuple(rng.uniform(-0.8, 0.8, 2)))) for _ in range(3)]
    scenario = get_scenario("circle-static").with_changes(obstacles=tuple(obstacles))
    plant = MujocoPlant(scenario, mode="kinematic")
    from armsim.controller import PlanarChain

    chain = PlanarChain(scenario.link_lengths)
    fromto = np.zeros((4, 3, 6))
    surface = np.zeros((4, 3))
    worst = 0.0
    for _ in range(50):
        q, dq = _random_state(plant, rng)
        centres = plant.data.mocap_pos[plant.scene.obstacle_mocap, :2]
        for i, g in enumerate(plant.scene.link_geoms):
            for k, o in enumerate(plant.scene.obstacle_geoms):
                surface[i, k] = mujoco.mj_geomDistance(plant.model, plant.data, int(g), int(o), 10.0, fromto[i, k])
        distance, point = centre_line_from_surface(surface, fromto, plant.scene.link_radius,
                                                   plant.scene.obstacle_radius)
        near = nearest_points(chain.state(q, dq).points, centres)
        worst = max(worst, np.abs(distance - near.distance).max())
        np.testing.assert_allclose(point, near.point, atol=1e-6)
    assert worst <= 1e-6


def test_missing_or_broken_model_is_one_clear_error(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        load_scene([], tmp_path / "nope.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><geom type='sphere'/></worldbody>")
    with pytest.raises(ModelError, match="does not load"):
        load_scene([], broken)


def test_model_lacking_what_the_loop_needs_names_it(tmp_path):
    text = (ROOT / "models" / "four_link_arm" / "four_link_arm.xml").read_text()
    text = text.replace('<jointvel name="joint4_vel" joint="joint4"/>', "")
    text = text.replace('<site name="ee" pos="0.212 0 0" rgba="0.9 0.2 0.2 1" group="2"/>', "")
    (tmp_path / "arm.xml").write_text(text)
    (tmp_path / "scene.xml").write_text('<mujoco><include file="arm.xml"/></mujoco>')
    with pytest.raises(ModelError, match="sensor 'joint4_vel'") as info:
        load_scene([], tmp_path / "scene.xml")
    assert "site 'ee'" in str(info.value)


@pytest.mark.parametrize("radius,fragment", [(0.0, "must be > 0"), (-0.01, "must be > 0"),
                                             (0.08, r"0.025 m \+ obstacle radius 0.08 m")])
def test_bad_obstacle_radius_names_the_numbers(radius, fragment):
    with pytest.raises(InvalidParameterError, match=fragment):
        load_scene([Obstacle(LinearMotion((0.3, 0.3)), radius=radius)], DEFAULT_SCENE)


def test_solid_and_ghost_obstacles(rng):
    scene = load_scene([Obstacle(LinearMotion((0.3, 0.3))), Obstacle(LinearMotion((0.5, 0.1)), solid=False)])
    def solid(scene):
        return (scene.model.geom_contype[scene.obstacle_geoms] != 0).tolist()

    assert solid(scene) == [True, False]
    assert solid(load_scene([Obstacle(LinearMotion((0.3, 0.3)))], obstacle_kind="ghost")) == [False]


def _plant_stepper(plant, steps: int, centres: np.ndarray):
    """The plant loop's compiled calls on ``plant``, with a stand-in workspace whose command a test sets: the
    record (:func:`~sim.physics.plant_fields`), its measured ``q, dq``, the workspace and the log's columns."""
    n = plant.q_ref.size
    ws = SimpleNamespace(x=np.zeros(n), ee=np.zeros(2), result=np.zeros(len(RESULT_FIELDS)))
    motion = np.zeros((steps, 3, *centres.shape[1:]))
    motion[:, 0] = centres
    log = plant.extra_columns(steps, n, centres.shape[1])
    columns = dict(log_q=np.zeros((steps, n)), log_dq=np.zeros((steps, n)), log_tip=np.zeros((steps, 2)),
                   servo_error=np.zeros(steps), log_q_ref=log["q_ref"], log_dq_ref=log["dq_ref"],
                   codes=np.zeros(steps, dtype=np.int64), clamped=np.zeros(steps, dtype=bool),
                   all_surface=plant.raw_surface, all_fromto=plant.raw_fromto)
    fields, q, dq = plant_fields(plant, ws, motion, np.zeros((steps, 0, 4)), columns)
    return fields, q, dq, ws, columns


@pytest.mark.parametrize("mode", ["physics", "kinematic"])
def test_the_plant_loops_compiled_calls_match_the_bindings(rng, mode):
    """The loop calls MuJoCo's C functions from compiled kernels (sim.mjc, sim.physics): each step's measurement,
    MuJoCo's distance of every pair, the servo reference (its window and clipping) and command, and the step itself
    are those of a twin driven through the Python bindings, to the bit; with obstacles driven into the arm
    (contacts) and accelerations that saturate the servos' limits and trip the window."""
    obstacles = [Obstacle(LinearMotion((0.5, 0.2))), Obstacle(LinearMotion((0.2, 0.6)))]
    scenario = get_scenario("circle-static").with_changes(obstacles=tuple(obstacles))
    plant, twin = MujocoPlant(scenario, mode=mode), MujocoPlant(scenario, mode=mode)
    for p in (plant, twin):
        p.reset(scenario.q0, scenario.dq0, scenario.obstacles)
    steps = 300
    start = np.array([[0.5, 0.2], [0.2, 0.6]])
    centres = np.array([start + rng.normal(0.0, 0.05, (2, 2)) + (k / steps) * np.array([[-0.3, 0.1], [0.1, -0.4]])
                        for k in range(steps)])
    fields, q, dq, ws, columns = _plant_stepper(plant, steps, centres)
    sensors = twin.model.sensor_adr[[mujoco.mj_name2id(twin.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
                                     for name in REQUIRED["sensor"]]]
    servos = np.concatenate(plant.servos)  # the actuators found by their kind and joint
    assert sorted(servos.tolist()) == sorted(mujoco.mj_name2id(twin.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
                                             for name in REQUIRED["actuator"])
    q_ref, dq_ref, plan = twin.q_ref.copy(), twin.dq_ref.copy(), np.zeros((1, 2, 4))
    window, limits = twin.reference_window, twin.limits
    fromto, contacts, clamps = np.zeros(6), 0, 0
    _sense(0, fields)
    for k in range(steps):
        twin.data.mocap_pos[twin.scene.obstacle_mocap, :2] = centres[k]
        if mode == "physics":
            mujoco.mj_step1(twin.model, twin.data)
            expected = (twin.data.sensordata[sensors[:4]], twin.data.sensordata[sensors[4:]])
        else:
            mujoco.mj_kinematics(twin.model, twin.data)
            mujoco.mj_collision(twin.model, twin.data)
            expected = (twin.data.qpos[twin.qpos], twin.data.qvel[twin.dofs])
        np.testing.assert_array_equal(q, expected[0])
        np.testing.assert_array_equal(dq, expected[1])
        np.testing.assert_array_equal(plant.data.geom_xpos, twin.data.geom_xpos)
        contacts += plant.contacts()
        ws.x[:] = rng.uniform(-40.0, 40.0, 4)
        surfaces = [mujoco.mj_geomDistance(twin.model, twin.data, int(g), int(o), 10.0, fromto) for g in
                    twin.scene.link_geoms for o in twin.scene.obstacle_geoms]
        _advance(k, fields)
        assert plant.raw_surface[k].tolist() == surfaces
        np.testing.assert_array_equal(plant.raw_fromto[k, -1], fromto)
        if mode == "physics":  # the twin's reference by the Python call, its command, then the second half-step
            np.testing.assert_array_equal(columns["log_q_ref"][k], q_ref)
            np.testing.assert_array_equal(columns["log_dq_ref"][k], dq_ref)
            clamped = advance_reference(q_ref, dq_ref, expected[0], expected[1], ws.x, *window, twin.model.opt.timestep,
                                        twin.dt, plan, *limits)
            assert columns["clamped"][k] == bool(clamped)
            clamps += clamped
            command_servos(plan, 0, twin.data.ctrl, *twin.servos)
            np.testing.assert_array_equal(plant.data.ctrl[servos], twin.data.ctrl[servos])
            mujoco.mj_step2(twin.model, twin.data)
        else:  # the state integrates ddq exactly
            np.testing.assert_array_equal(columns["log_q_ref"][k], expected[0])
            q_next, dq_next = integrate_reference(expected[0], expected[1], ws.x, twin.dt)
            twin.data.qpos[twin.qpos], twin.data.qvel[twin.dofs] = q_next, dq_next
        np.testing.assert_array_equal(plant.data.qpos, twin.data.qpos)
        np.testing.assert_array_equal(plant.data.qvel, twin.data.qvel)
        np.testing.assert_array_equal(columns["servo_error"][k], np.abs(expected[0] - columns["log_q_ref"][k]).max())
    if mode == "physics":
        assert contacts > 0 and clamps > 0  # the test reached contacts and the window
