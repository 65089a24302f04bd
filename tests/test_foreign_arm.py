"""An arm written in another style than ours, prepared for the loop and driven in physics: no armsim names, angles
in degrees, motor actuators, a gripper and a free object besides the arm, a 10 ms timestep, every geom with
contype 0. The portable scenario: a 0.1 m tip circle through the start tip position, past a sphere beside the
arm's middle."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest

from armsim.controller import Params, make_solver
from armsim.controller.errors import InvalidParameterError
from armsim.controller.generic import GenericController
from armsim.sim.generic_run import run_physics
from armsim.sim.model import OBSTACLE_BIT, prepare_arm
from armsim.sim.mujoco_distance import MujocoGeomDistance
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import facing_base, tip_circle

FOREIGN = """<mujoco model="foreign">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="ground" type="plane" size="2 2 0.1" contype="0" conaffinity="0"/>
    <body name="pedestal" pos="0 0 0">
      <geom type="cylinder" size="0.08 0.05" pos="0 0 0.05" contype="0" conaffinity="0"/>
      <body name="shoulder" pos="0 0 0.1">
        <joint name="yaw" axis="0 0 1" range="-170 170"/>
        <geom type="cylinder" size="0.05 0.05" pos="0 0 0.05" contype="0" conaffinity="0" mass="2"/>
        <body name="upper" pos="0 0 0.1">
          <joint name="lift" axis="0 1 0" range="-115 115"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.4" size="0.04" contype="0" conaffinity="0" mass="2"/>
          <body name="fore" pos="0 0 0.4">
            <joint name="bend" axis="0 1 0" range="-150 150"/>
            <geom type="box" size="0.03 0.03 0.17" pos="0 0 0.17" contype="0" conaffinity="0" mass="1.2"/>
            <body name="wrist_a" pos="0 0 0.34">
              <joint name="twist" axis="0 0 1" range="-170 170"/>
              <geom type="cylinder" size="0.035 0.04" contype="0" conaffinity="0" mass="0.5"/>
              <body name="wrist_b" pos="0 0 0.08">
                <joint name="tilt" axis="0 1 0" range="-115 115"/>
                <geom type="ellipsoid" size="0.03 0.03 0.05" contype="0" conaffinity="0" mass="0.4"/>
                <body name="flange" pos="0 0 0.08">
                  <joint name="spin" axis="0 0 1" range="-170 170"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.03" contype="0" conaffinity="0" mass="0.3"/>
                  <site name="tool_center" pos="0 0 0.12"/>
                  <body name="finger_l" pos="0 0.02 0.06">
                    <joint name="grip_l" type="slide" axis="0 1 0" range="0 0.04"/>
                    <geom type="box" size="0.01 0.005 0.03" contype="0" conaffinity="0" mass="0.05"/>
                  </body>
                  <body name="finger_r" pos="0 -0.02 0.06">
                    <joint name="grip_r" type="slide" axis="0 -1 0" range="0 0.04"/>
                    <geom type="box" size="0.01 0.005 0.03" contype="0" conaffinity="0" mass="0.05"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="cube" pos="0.5 0.3 0.05">
      <freejoint name="cube_free"/>
      <geom type="box" size="0.03 0.03 0.03" contype="0" conaffinity="0" mass="0.1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="yaw" gear="50"/>
    <motor joint="lift" gear="50"/>
    <motor joint="bend" gear="50"/>
    <motor joint="twist" gear="10"/>
    <motor joint="tilt" gear="10"/>
    <motor joint="spin" gear="10"/>
    <motor joint="grip_l" gear="5"/>
    <motor joint="grip_r" gear="5"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.3 0.6 1.2 0 1.0 0 0.01 0.01 0.5 0.3 0.05 1 0 0 0"/>
  </keyframe>
</mujoco>
"""

RADIUS, PERIOD = 0.1, 8.0


@pytest.fixture
def model_file(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(FOREIGN)
    return path


def _circle(start, base):
    """A circle of RADIUS through ``start`` in the vertical plane facing the base, one turn per PERIOD."""
    _, across = facing_base(start, base)
    return tip_circle(start, across, [0.0, 0.0, 1.0], RADIUS, PERIOD)[0], across


def test_preparing_a_foreign_arm_says_what_it_changed(model_file):
    arm = prepare_arm(model_file, "tool_center")
    assert arm.joints == ["yaw", "lift", "bend", "twist", "tilt", "spin"]
    assert any("grip_l, grip_r, cube_free" in note for note in arm.notes)
    assert any("servos added on the arm's 6 joints (replacing 6" in note for note in arm.notes)
    assert any("implicitfast" in note for note in arm.notes)
    assert any("timestep 0.01 s does not divide" in note for note in arm.notes)
    model = arm.model
    assert model.opt.timestep == 0.001 and model.nq == 6 and model.nu == 12
    np.testing.assert_allclose(arm.home, [0.3, 0.6, 1.2, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(np.degrees(model.jnt_range[model.joint("bend").id]), [-150, 150])
    # The fingers and the cube stay where the model put them; the cube is now fixed.
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xpos[model.body("cube").id], [0.5, 0.3, 0.05])
    # The servos' gains scale with the joints' inertia: the shoulder's far above the wrist's.
    kp = model.actuator_gainprm[model.actuator_biasprm[:, 1] < 0, 0]
    assert kp[1] > 100 * kp[5]
    # ... and they hold the home pose under gravity, stable.
    data = mujoco.MjData(model)
    data.qpos[:] = arm.home
    servo = model.actuator_biasprm[:, 1] < 0
    data.ctrl[servo], data.ctrl[~servo] = arm.home, 0.0
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - arm.home).max() < 2e-3 and sum(w.number for w in data.warning) == 0


def test_a_bad_end_effector_or_start_is_one_clear_error(model_file, tmp_path):
    with pytest.raises(InvalidParameterError, match="no site or body"):
        prepare_arm(model_file, "gripper_tip")
    outside = tmp_path / "outside.xml"
    outside.write_text(FOREIGN.replace('qpos="0.3 0.6 1.2', 'qpos="0.3 2.6 1.2'))
    with pytest.raises(InvalidParameterError, match="outside the range of joint.s. lift"):
        prepare_arm(outside, "tool_center")


def test_links_register_contacts_with_obstacles_only(model_file):
    arm = prepare_arm(model_file, "tool_center")
    probe = MujocoRobot(arm.model, "tool_center")
    data = mujoco.MjData(arm.model)
    data.qpos[probe.qpos] = arm.home
    mujoco.mj_forward(arm.model, data)
    inside = data.geom_xpos[probe.link_geoms[2]].copy()  # the forearm box's centre
    touching = prepare_arm(model_file, "tool_center", [("sphere", (0.05, 0, 0), inside, (1, 0, 0, 0))])
    data = mujoco.MjData(touching.model)
    data.qpos[MujocoRobot(touching.model, "tool_center").qpos] = touching.home
    mujoco.mj_forward(touching.model, data)
    obstacle = touching.model.geom("obstacle0").id
    pairs = {(c.geom1, c.geom2) for c in data.contact[:data.ncon]}
    assert pairs and all(obstacle in pair for pair in pairs)
    assert touching.model.geom_conaffinity[obstacle] == 0 and touching.model.geom_contype[obstacle] == OBSTACLE_BIT


@pytest.mark.slow
def test_the_portable_circle_runs_on_a_foreign_arm_in_physics(model_file):
    """0 contacts, the surface clearance d = 5 cm held within 2 mm, the tip within 5 mm after 1 s, no joint past
    its range, the servos close."""
    probe = prepare_arm(model_file, "tool_center")
    robot0 = MujocoRobot(probe.model, "tool_center")
    state = robot0.state(probe.home, np.zeros(6))
    base = np.array([0.0, 0.0, 0.1])
    path, across = _circle(state.tip(), base)
    data = mujoco.MjData(probe.model)
    data.qpos[robot0.qpos] = probe.home
    mujoco.mj_kinematics(probe.model, data)
    middle = data.xpos[probe.model.body("fore").id]  # the elbow, the arm's middle
    d = 0.05
    sphere = middle - across * (0.04 + 0.05 + d + 0.03)  # beside the upper arm's capsule, 3 cm outside d
    arm = prepare_arm(model_file, "tool_center", [("sphere", (0.05, 0, 0), sphere, (1, 0, 0, 0))])
    robot = MujocoRobot(arm.model, "tool_center")
    params = Params(safety_distance=d)
    controller = GenericController(robot, params, make_solver("qp", params), arm.home,
                                   MujocoGeomDistance(robot, ["obstacle0"]))
    still = (sphere[None], np.zeros((1, 3)), np.zeros((1, 3)))
    log = run_physics(controller, arm.model, path, lambda t: still, duration=PERIOD)
    assert log.contacts.sum() == 0
    assert log.min_distance[0] > d and log.min_distance.min() >= d - 2e-3, log.min_distance.min()
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    assert error[log.t >= 1.0].max() < 5e-3, error[log.t >= 1.0].max()
    assert np.all(log.q >= robot.limits.lower) and np.all(log.q <= robot.limits.upper)
    assert log.servo_error.max() < 2e-3, log.servo_error.max()


#: The forearm as a mesh: a hexagonal prism tapering from 4 to 2.8 cm (MuJoCo collides a mesh as its hull).
_FOREARM_BOX = '<geom type="box" size="0.03 0.03 0.17" pos="0 0 0.17" contype="0" conaffinity="0" mass="1.2"/>'


def _mesh_forearm_model(tmp_path):
    corners = np.arange(6) * np.pi / 3
    ring = [(r * np.cos(a), r * np.sin(a), z) for r, z in ((0.04, 0.0), (0.028, 0.34)) for a in corners]
    vertices = " ".join(f"{x:.5f} {y:.5f} {z:.5f}" for x, y, z in ring)
    assert _FOREARM_BOX in FOREIGN
    xml = FOREIGN.replace(_FOREARM_BOX, '<geom type="mesh" mesh="forearm" contype="0" conaffinity="0" mass="1.2"/>')
    xml = xml.replace("<worldbody>", f'<asset><mesh name="forearm" vertex="{vertices}"/></asset><worldbody>', 1)
    path = tmp_path / "mesh_arm.xml"
    path.write_text(xml)
    return path


def test_a_mesh_link_keeps_its_distance_and_its_compiled_qp_is_the_numpy_one(tmp_path):
    """The foreign-style arm with its forearm a mesh geom, and a sphere driven at it across the tip circle (in
    physics, DAQP, MuJoCo's surface distances): the mesh link is the one the sphere comes nearest, the clearance
    d = 5 cm is held within 2 mm with the rows acting, no contact, MuJoCo's distance is the controller's. Along the
    run, the compiled step builds the numpy path's QP and pairs within 1e-9."""
    from armsim.sim.mujoco_step import CompiledArmController

    path_file = _mesh_forearm_model(tmp_path)
    probe = prepare_arm(path_file, "tool_center")
    robot0 = MujocoRobot(probe.model, "tool_center")
    path, across = _circle(robot0.state(probe.home, np.zeros(6)).tip(), np.array([0.0, 0.0, 0.1]))
    data = mujoco.MjData(probe.model)
    data.qpos[robot0.qpos] = probe.home
    mujoco.mj_kinematics(probe.model, data)
    fore = probe.model.body("fore").id
    middle = data.xpos[fore] + data.xmat[fore].reshape(3, 3) @ np.array([0.0, 0.0, 0.17])
    d, speed = 0.05, 0.04
    start = middle + across * (0.05 + d + 0.05)  # about 2 cm outside d, coming in at 4 cm/s for 4 s
    arm = prepare_arm(path_file, "tool_center", [("sphere", (0.05, 0, 0), start, (1, 0, 0, 0))])
    robot = MujocoRobot(arm.model, "tool_center")
    mesh_link = [int(arm.model.geom_type[g]) for g in robot.link_geoms].index(int(mujoco.mjtGeom.mjGEOM_MESH))
    params = Params(safety_distance=d)
    query = MujocoGeomDistance(robot, ["obstacle0"])
    controller = CompiledArmController(robot, params, make_solver("qp", params), arm.home, query)
    velocity = -across * speed

    def sphere(t):
        return (start + velocity * t)[None], velocity[None], np.zeros((1, 3))

    log = run_physics(controller, arm.model, path, sphere, duration=4.0)
    assert log.contacts.sum() == 0
    closest = int(np.argmin(log.min_distance))
    assert d - 2e-3 <= log.min_distance[closest] < d + 2e-3, log.min_distance[closest]  # held, and the rows acted
    assert int(log.nearest_link[closest]) == mesh_link
    assert np.max(np.abs(log.mj_distance - log.min_distance)) < 1e-9
    assert np.all(log.q >= robot.limits.lower) and np.all(log.q <= robot.limits.upper)
    twin = MujocoRobot(arm.model, "tool_center")
    slow = GenericController(twin, params, make_solver("qp", params), arm.home, MujocoGeomDistance(twin, ["obstacle0"]))
    fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, MujocoGeomDistance(robot,
                                                                                                       ["obstacle0"]))
    worst, slid = 0.0, 0
    for k in range(0, log.t.size, 200):
        r, dr, ddr = path(log.t[k])
        centres, vel, acc = sphere(log.t[k])
        _, _, qp_slow, pairs_slow = slow.step(log.q[k], log.dq[k], r, dr, ddr, centres, vel, acc)
        _, _, qp_fast, pairs_fast = fast.step(log.q[k], log.dq[k], r, dr, ddr, centres, vel, acc)
        compared = [(getattr(qp_fast, f), getattr(qp_slow, f)) for f in ("H", "c", "A", "b", "G", "h", "lo", "hi")]
        compared += [(getattr(pairs_fast, f), getattr(pairs_slow, f)) for f in ("distance", "rate", "drift", "sliding")]
        for a, b in compared:
            finite = np.isfinite(b)
            worst = max(worst, float(np.max(np.abs(a - b)[finite] / np.maximum(1.0, np.abs(b[finite])), initial=0.0)))
        slid += abs(pairs_slow.sliding[mesh_link]) > 1e-3
    assert worst < 1e-9 and slid >= 3, (worst, slid)


@pytest.mark.slow
def test_the_generic_network_keeps_within_5_mm_where_the_paper_s_lags_daqp(model_file):
    """crossing-sphere: while the sphere's rows bind, the paper's network builds its multipliers over about 0.2 s
    and leaves the path by more than DAQP does (10.48 against 2.94 mm when measured). The network an MJCF arm gets
    by default (``GENERIC_NETWORK``: tracking multipliers at the obstacle ones' rate, a box of 75, obstacle rows'
    residual taken 16 times over) keeps within 5 mm (4.84 mm measured), with the clearance held and no contact.
    The paper's arm keeps the paper's network: on its default sweep the faster one collided more
    (docs/lab_notes/any_arm_archive.md)."""
    from armsim.controller import NeuralDynamicsSolver
    from armsim.sim.portable import CLEARANCE, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        generic = simulate("crossing-sphere", model_file, "tool_center", "rnn").summary
        paper = simulate("crossing-sphere", model_file, "tool_center", "rnn",
                         solver_object=NeuralDynamicsSolver()).summary
    assert generic["max_tracking_error_after_1s"] <= 5e-3 < paper["max_tracking_error_after_1s"], (generic, paper)
    for s in (generic, paper):
        assert s["contact_steps"] == 0 and s["joint_limit_violations"] == 0
        assert CLEARANCE - 2e-3 <= s["min_distance"] < CLEARANCE + 5e-3, s["min_distance"]  # the rows acted
    assert generic["params"]["rnn_tracking_rate"] == 8.0 and generic["params"]["rnn_obstacle_step"] == 16.0


@pytest.mark.slow
def test_armsim_run_tip_circle_dynamic_on_a_foreign_arm(model_file, tmp_path, capsys):
    """``armsim run tip-circle-dynamic --model ARM.xml --ee NAME --out DIR`` on the foreign-style arm: the run
    folder has the log and the summary, with 0 contacts, the clearance held within 2 mm and no joint past its
    range (8 s: the sphere, crossing at 0.05 m/s, reaches the circle's centre)."""
    import json

    from armsim.sim.cli import main

    out = tmp_path / "run"
    code = main(["run", "tip-circle-dynamic", "--model", str(model_file), "--ee", "tool_center", "--out", str(out),
                 "--solver", "qp", "--duration", "8", "--quiet"])
    assert code == 0
    printed = capsys.readouterr()
    assert "0 contact steps" in printed.out and "model: servos added" in printed.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["contact_steps"] == 0 and summary["joint_limit_violations"] == 0
    assert summary["min_distance"] >= summary["safety_distance"] - 2e-3
    assert summary["min_distance"] < summary["safety_distance"] + 5e-3  # the sphere came: the barrier acted
    log = np.load(out / "log.npz")
    assert log["q"].shape == (8001, 6) and log["contacts"].sum() == 0


def test_armsim_run_with_ee_refuses_what_it_cannot_do(model_file, tmp_path):
    from armsim.sim.cli import main

    base = ["run", "tip-circle-static", "--ee", "tool_center", "--out", str(tmp_path / "x")]
    assert main(base) == 2  # no --model
    assert main(["run", "circle-static", "--model", str(model_file), "--ee", "tool_center",
                 "--out", str(tmp_path / "y")]) == 2
    assert main([*base, "--model", str(model_file), "--controller", "nosuch"]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_armsim_run_with_ee_writes_a_3d_video(model_file, tmp_path):
    """A second of tip-circle-dynamic on the foreign-style arm with --video: one frame per 1/30 s, the arm and
    the sphere with its safety shell in view (the frame is not blank); `armsim render` of the folder gives the
    same frames."""
    import imageio.v2 as imageio

    from armsim.sim.cli import main

    out, video = tmp_path / "run", tmp_path / "run" / "video.mp4"
    assert main(["run", "tip-circle-dynamic", "--model", str(model_file), "--ee", "tool_center", "--out", str(out),
                 "--solver", "qp", "--duration", "1", "--video", str(video), "--size", "160x128", "--quiet"]) == 0
    with imageio.get_reader(video) as reader:
        frames = [frame for frame in reader]
    assert len(frames) == 31 and frames[0].shape == (128, 160, 3)
    assert frames[15].std() > 10  # not a blank frame
    assert not list(out.glob("*.part.mp4"))
    # `armsim render` replays the run folder into the same frames.
    replay = tmp_path / "replay.mp4"
    assert main(["render", str(out), "--video", str(replay), "--size", "160x128"]) == 0
    with imageio.get_reader(replay) as reader:
        again = [frame for frame in reader]
    assert len(again) == 31 and all(np.array_equal(a, b) for a, b in zip(frames, again, strict=True))


def test_armsim_run_with_ee_takes_the_papers_controller_and_objective(model_file, tmp_path):
    import json

    from armsim.sim.cli import main

    out = tmp_path / "run"
    assert main(["run", "tip-circle-static", "--model", str(model_file), "--ee", "tool_center", "--out", str(out),
                 "--mode", "kinematic", "--duration", "0.5", "--controller", "paper", "--objective", "man",
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "paper" and summary["objective"] == "man" and summary["mode"] == "kinematic"
    assert summary["joint_limit_violations"] == 0 and summary["min_distance"] >= summary["safety_distance"]


def test_random_3d_episodes_are_drawn_again_the_same_for_the_same_seed():
    from armsim.sim.stress.any_arm import KINDS, draw_episode

    tip, base = np.array([0.6, 0.2, 0.3]), np.array([0.0, 0.0, 0.1])
    a, b, c = draw_episode(3, 7, tip, base), draw_episode(3, 7, tip, base), draw_episode(3, 8, tip, base)
    assert [o["kind"] for o in a["obstacles"]] == [o["kind"] for o in b["obstacles"]]
    for x, y in zip(a["obstacles"], b["obstacles"], strict=True):
        np.testing.assert_array_equal(x["start"], y["start"])
        np.testing.assert_array_equal(x["spin"], y["spin"])
    assert a["radius"] != c["radius"]
    kinds = {o["kind"] for i in range(40) for o in draw_episode(0, i, tip, base)["obstacles"]}
    assert kinds == set(KINDS)


def test_arm_episodes_draw_lines_circles_and_smooth_paths():
    """With every motion kind, the obstacles move on lines, circles and smooth paths, each at the drawn speed at
    most, a circle through its target point a quarter turn after the start and a smooth path through it; shapes,
    sizes and speeds are the line-only draws', and lines alone are the earlier versions' episodes."""
    from armsim.sim.stress.any_arm import ARM_MOTIONS, draw_episode

    tip, base = np.array([0.6, 0.2, 0.3]), np.array([0.0, 0.0, 0.1])
    seen = set()
    times = np.linspace(0.0, 30.0, 3001)
    for i in range(30):
        lines, mixed = draw_episode(1, i, tip, base), draw_episode(1, i, tip, base, ARM_MOTIONS)
        assert all(o["motion"] == "line" and "law" not in o for o in lines["obstacles"])
        for old, new in zip(lines["obstacles"], mixed["obstacles"], strict=True):
            assert new["kind"] == old["kind"] and new["size"] == old["size"]
            np.testing.assert_array_equal(new["velocity"], old["velocity"])
            seen.add(new["motion"])
            if new["motion"] == "line":
                continue
            pos, vel, _ = new["law"].trajectory(times)
            speed = np.linalg.norm(old["velocity"])
            assert np.linalg.norm(vel, axis=1).max() <= speed * (1 + 1e-4)  # (its top speed sampled at 2000 points)
            target = old["start"] + 0.35 * old["velocity"] / speed  # the point the line passes
            assert np.linalg.norm(pos - target, axis=1).min() < 1e-3
            if new["motion"] == "circle":
                quarter = np.pi / 2 / abs(new["law"].angular_speed)
                np.testing.assert_allclose(new["law"].trajectory([quarter])[0][0], target, atol=1e-9)
    assert seen == set(ARM_MOTIONS)


@pytest.mark.slow
def test_armsim_stress_on_a_foreign_arm(model_file, tmp_path, capsys):
    """Two random 3D episodes (seed 0) of 2 s on the foreign-style arm, each also without avoidance (--baseline):
    a row each in episodes.csv, a summary of both, no joint past its range with avoidance, the lowest-clearance
    episode's video (--videos 1) of one frame per 1/30 s."""
    import csv
    import json

    import imageio.v2 as imageio

    from armsim.sim.cli import main

    out = tmp_path / "sweep"
    assert main(["stress", "--model", str(model_file), "--ee", "tool_center", "--episodes", "2", "--seed", "0",
                 "--workers", "2", "--duration", "2", "--out", str(out), "--solver", "qp", "--quiet", "--baseline",
                 "--videos", "1", "--obstacles", "2", "3", "--speed", "0.05", "0.08"]) == 0
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    # --obstacles and --speed are honoured (they were ignored on MJCF arms) and recorded for --resume.
    assert all(2 <= int(r["n_obstacles"]) <= 3 for r in rows)
    assert all(0.05 <= float(v) <= 0.08 for r in rows for v in r["speeds"].split(";"))
    manifest = json.loads((out / "stress.json").read_text())
    assert manifest["obstacles"] == [2, 3] and manifest["speed"] == [0.05, 0.08]
    assert sorted((int(r["episode"]), r["avoidance"]) for r in rows) == [(0, "false"), (0, "true"), (1, "false"),
                                                                         (1, "true")]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["episodes_past_a_joint_limit"] == 0
    assert summary["episodes_past_a_joint_limit_before_contact"] == 0
    for r in rows:  # the pre_contact_* columns stop at the first contact (no distances without avoidance)
        before, least = float(r["pre_contact_min_clearance"]), float(r["min_clearance"])
        if r["avoidance"] == "true":
            assert before == least if r["collision"] == "false" else before > least, (before, least, r["collision"])
        assert int(r["pre_contact_limit_violations"]) <= int(r["joint_limit_violations"])
    with_rows = [r for r in rows if r["avoidance"] == "true"]
    assert summary["collisions"] == sum(r["collision"] == "true" for r in with_rows)
    assert summary["without_avoidance"]["collisions"] == sum(r["collision"] == "true" for r in rows
                                                             if r["avoidance"] == "false")
    worst = min(with_rows, key=lambda r: float(r["min_clearance"]))
    (video,) = summary["videos"]
    assert video["episode"] == int(worst["episode"]) and video["min_clearance"] == float(worst["min_clearance"])
    with imageio.get_reader(out / video["video"]) as reader:
        assert sum(1 for _ in reader) == 61
    assert "collisions" in capsys.readouterr().out
    # --mode kinematic was refused on MJCF arms: the same episodes on the ideal double integrator, MuJoCo still
    # measuring the geometry (contacts counted) on the same scene.
    other = tmp_path / "other"
    assert main(["stress", "--model", str(model_file), "--ee", "tool_center", "--episodes", "2", "--seed", "0",
                 "--mode", "kinematic", "--duration", "2", "--out", str(other), "--solver", "qp", "--quiet",
                 "--baseline", "--videos", "0", "--obstacles", "2", "3", "--speed", "0.05", "0.08"]) == 0
    kinematic = list(csv.DictReader(open(other / "episodes.csv")))
    assert json.loads((other / "stress.json").read_text())["mode"] == "kinematic"
    assert json.loads((other / "summary.json").read_text())["mode"] == "kinematic"
    assert sorted((r["episode"], r["avoidance"], r["kinds"]) for r in kinematic) == sorted(
        (r["episode"], r["avoidance"], r["kinds"]) for r in rows)  # the same episodes
    assert all(float(r["max_servo_error"]) == 0.0 for r in kinematic)  # no servo: the state is the command's


def test_armsim_compare_on_a_foreign_arm_draws_a_ghost_and_a_figure(model_file, tmp_path, capsys):
    """``armsim compare crossing-sphere --model ARM.xml --ee NAME --video FILE``: both runs are told, the video has
    one frame per 1/30 s with the run without avoidance drawn over the arm as a translucent ghost (its frames are
    not those of the run alone), and the pair's figure is written beside the video."""
    import imageio.v2 as imageio

    from armsim.sim.cli import main

    video = tmp_path / "compare.mp4"
    common = ["--model", str(model_file), "--ee", "tool_center", "--solver", "qp", "--duration", "1",
              "--size", "160x128", "--quiet"]
    assert main(["compare", "crossing-sphere", *common, "--video", str(video)]) == 0
    printed = capsys.readouterr().out
    assert "with avoidance:" in printed and "without avoidance:" in printed
    assert (tmp_path / "compare.png").stat().st_size > 10_000
    alone = tmp_path / "run" / "alone.mp4"
    assert main(["run", "crossing-sphere", *common, "--out", str(tmp_path / "run"), "--video", str(alone)]) == 0
    with imageio.get_reader(video) as a, imageio.get_reader(alone) as b:
        ghosted, plain = [f for f in a], [f for f in b]
    assert len(ghosted) == len(plain) == 31
    # The ghost is drawn: in the first second the two runs coincide, so it tints the arm's own pixels.
    tinted = np.abs(ghosted[10].astype(int) - plain[10].astype(int)).max(axis=2) > 5
    assert tinted.sum() > 100, tinted.sum()


def test_portable_scenarios_default_to_the_seven_joint_arm_and_bench_takes_an_arm(tmp_path, capsys, model_file):
    import json

    from armsim.sim.cli import main

    out = tmp_path / "run"
    assert main(["run", "elbow-sphere", "--out", str(out), "--mode", "kinematic", "--duration", "0.3",
                 "--solver", "qp", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model"].endswith("seven_dof_arm/scene.xml") and summary["ee"] == "ee"
    assert len(summary["joints"]) == 7 and (out / "figure.png").exists()
    assert main(["run", "elbow-sphere", "--model", str(model_file), "--out", str(tmp_path / "x")]) == 2  # no --ee
    capsys.readouterr()
    assert main(["bench", "--model", str(model_file), "--ee", "tool_center", "--modes", "kinematic",
                 "--duration", "0.2"]) == 0
    printed = capsys.readouterr().out
    assert "mixed-obstacles" in printed and printed.count("x real time") == 2
    assert main(["bench", "--ee", "tool_center"]) == 2


def test_an_arm_sweep_resumes_where_it_stopped(model_file, tmp_path, capsys):
    """An arm sweep whose last row was lost (a killed sweep) and that is asked for one episode more: --resume runs
    exactly the two missing episodes, keeps the finished one as it was, and refuses other options."""
    import csv
    import json

    from armsim.sim.cli import main

    out = tmp_path / "sweep"
    common = ["stress", "--model", str(model_file), "--ee", "tool_center", "--seed", "1", "--workers", "1",
              "--duration", "0.5", "--out", str(out), "--videos", "0", "--quiet"]
    assert main([*common, "--episodes", "2"]) == 0
    lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:2]) + lines[2][:20])  # episode 1 lost, a line cut short
    kept = next(csv.DictReader(open(out / "episodes.csv")))
    assert main([*common, "--episodes", "3", "--resume"]) == 0
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert sorted(int(r["episode"]) for r in rows) == [0, 1, 2] and rows[0] == kept
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_run_now"] == 2 and summary["episodes"] == 3
    # a sweep of the version before the pre_contact_*, motions, task and scene columns resumes too; its rows leave
    # them empty
    with open(out / "episodes.csv", newline="") as handle:
        reader = csv.DictReader(handle)
        old = [name for name in reader.fieldnames if not name.startswith("pre_contact_")
               and name not in ("motions", "on_path_fraction", "rms_tracking_error", "scene_contact_steps",
                                "min_scene_clearance", "self_contact_steps", "min_self_clearance")]
        old_rows = [{k: r[k] for k in old} for r in reader]
    with open(out / "episodes.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=old, lineterminator="\n")
        writer.writeheader()
        writer.writerows(old_rows)
    assert main([*common, "--episodes", "4", "--resume"]) == 0
    rows = {int(r["episode"]): r for r in csv.DictReader(open(out / "episodes.csv"))}
    assert sorted(rows) == [0, 1, 2, 3] and rows[0]["pre_contact_limit_violations"] == ""
    assert rows[3]["pre_contact_limit_violations"] == "0" and float(rows[3]["pre_contact_min_clearance"]) > 0
    assert rows[0]["on_path_fraction"] == "" and 0.0 <= float(rows[3]["on_path_fraction"]) <= 1.0
    assert float(rows[3]["rms_tracking_error"]) > 0.0
    task = json.loads((out / "summary.json").read_text())["task"]
    assert task["collision_free_episodes"] == sum(r["collision"] == "false" and r["on_path_fraction"] != ""
                                                  for r in rows.values())
    capsys.readouterr()
    assert main([*common, "--episodes", "3", "--resume", "--solver", "qp"]) == 2
    assert "was run with other solver" in capsys.readouterr().err
    assert main([*common, "--episodes", "3", "--resume", "--motions", "line"]) == 2
    assert "was run with other motions" in capsys.readouterr().err


@pytest.mark.slow
def test_an_arm_sweep_on_ray_gives_the_local_sweep_s_rows(model_file, tmp_path):
    """`--backend ray` (a local Ray) runs the same episodes as the process pool: every column but the wall time
    equal, episode by episode."""
    import csv

    from armsim.sim.cli import main

    common = ["stress", "--model", str(model_file), "--ee", "tool_center", "--seed", "2", "--workers", "2",
              "--duration", "0.3", "--episodes", "2", "--videos", "0", "--quiet"]
    assert main([*common, "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    rows = {}
    for name in ("local", "ray"):
        with open(tmp_path / name / "episodes.csv") as handle:
            rows[name] = sorted(({k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(handle)),
                                key=lambda r: int(r["episode"]))
    assert len(rows["local"]) == 2 and rows["local"] == rows["ray"]


def test_the_predictive_controller_runs_on_a_foreign_arm_and_its_sweep(model_file, tmp_path):
    """``--controller predictive`` on the foreign-style arm: a run of tip-circle-dynamic and a one-episode sweep,
    each planning every 40 steps (every plan solved), no contact, no joint past its range; the sweep's manifest
    and summary name the controller."""
    import csv
    import json

    from armsim.sim.cli import main

    out = tmp_path / "run"
    assert main(["run", "tip-circle-dynamic", "--model", str(model_file), "--ee", "tool_center", "--out", str(out),
                 "--duration", "1", "--solver", "qp", "--controller", "predictive", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "predictive"
    assert summary["contact_steps"] == 0 and summary["joint_limit_violations"] == 0
    assert summary["controller_diagnostics"]["plans"] == 26 and summary["controller_diagnostics"]["plans_failed"] == 0
    assert summary["min_distance"] >= summary["safety_distance"] - 2e-3
    sweep = tmp_path / "sweep"
    assert main(["stress", "--model", str(model_file), "--ee", "tool_center", "--episodes", "1", "--duration", "1",
                 "--workers", "1", "--out", str(sweep), "--solver", "qp", "--controller", "predictive",
                 "--quiet", "--videos", "0"]) == 0
    assert json.loads((sweep / "stress.json").read_text())["controller"] == "predictive"
    assert json.loads((sweep / "summary.json").read_text())["controller"] == "predictive"
    (row,) = list(csv.DictReader(open(sweep / "episodes.csv")))
    assert int(row["joint_limit_violations"]) == 0


def test_an_arm_sweep_certifies_its_episodes(model_file, tmp_path):
    """``--certify`` on the foreign-style arm: every episode with avoidance gets a class in episodes.csv and the
    summary; the offline planner (predictive, the true future, the exact QP) certifies an episode by a physics run
    with zero contacts and every joint in its range, whose log it keeps; a rerun reuses the certificates."""
    import csv
    import json

    from armsim.sim.cli import main
    from armsim.sim.stress.any_arm import ArmEpisodeTask, certify_arm_episode

    out = tmp_path / "sweep"
    args = ["stress", "--model", str(model_file), "--ee", "tool_center", "--episodes", "2", "--duration", "1",
            "--workers", "2", "--out", str(out), "--solver", "qp", "--quiet", "--videos", "0", "--certify"]
    assert main(args) == 0
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert len(rows) == 2 and all(r["certificate"] in ("avoidable", "undetermined") for r in rows)
    for r in rows:
        if r["collision"] == "false" and int(r["joint_limit_violations"]) == 0:
            assert r["certificate"] == "avoidable" and r["certificate_detail"].startswith("own run")
    c = json.loads((out / "summary.json").read_text())["certification"]
    assert c["avoidable_episodes"] == sum(r["certificate"] == "avoidable" for r in rows)
    assert c["collision_episodes"]["unavoidable"] == 0
    assert c["episodes_not_proven_unavoidable"] == 2 and c["collisions_with_a_witness_or_undetermined"] == sum(
        r["collision"] == "true" for r in rows)
    assert (out / json.loads((out / "summary.json").read_text())["certification_figure"]).stat().st_size > 5_000
    stored = json.loads((out / "certificates.json").read_text())["certificates"]
    assert set(stored) == {r["episode"] for r in rows if r["collision"] == "true"}  # the planner's, kept
    assert main([*args, "--resume"]) == 0  # nothing to run or certify again: the same classes
    assert [r["certificate"] for r in csv.DictReader(open(out / "episodes.csv"))] == [r["certificate"] for r in rows]
    # The planner itself, on episode 0: a witness with zero contacts and the joints in range, kept on disk.
    task = ArmEpisodeTask(0, 0, str(model_file), "tool_center", "qp", None, 1.0)
    result = certify_arm_episode(task, str(tmp_path / "witness"))
    assert result["certificate"] == "avoidable", result
    log = np.load(tmp_path / "witness" / "log.npz")
    assert log["contacts"].sum() == 0 and log["q"].shape == (1001, 6)
    record = json.loads((tmp_path / "witness" / "certificate.json").read_text())
    assert record["row"]["joint_limit_violations"] == 0 and record["settings"]["tracking_weight"] == 10.0
    # `armsim render` replays the certificate: the episode laid out again, the witness's joints.
    video = tmp_path / "witness.mp4"
    assert main(["render", str(tmp_path / "witness"), "--video", str(video), "--quiet"]) == 0
    import imageio.v2 as imageio

    with imageio.get_reader(video) as reader:
        frames = [frame for frame in reader]
    assert len(frames) == 31 and frames[15].std() > 10  # 1 s at 30 fps, both ends; not a blank frame


def test_arm_episodes_draw_their_obstacle_count_and_speed_from_the_ranges_given():
    """The defaults draw the episodes of the versions before the ranges were options (1 to 3 obstacles at 0.02 to
    0.1 m/s); other ranges are honoured over many episodes, their ends reached."""
    from armsim.sim.stress.any_arm import ARM_OBSTACLES, ARM_SPEED, draw_episode

    tip, base = np.array([0.5, 0.0, 0.5]), np.zeros(3)

    def drawn(index, **ranges):
        obstacles = draw_episode(7, index, tip, base, ("line", "circle"), **ranges)["obstacles"]
        return len(obstacles), [float(np.linalg.norm(o["velocity"])) for o in obstacles]

    for index in range(40):
        assert drawn(index) == drawn(index, count=ARM_OBSTACLES, speed=ARM_SPEED)
    counts, speeds = zip(*(drawn(index, count=(3, 5), speed=(0.1, 0.3)) for index in range(60)), strict=True)
    assert set(counts) == {3, 4, 5}
    assert all(0.1 <= v <= 0.3 for group in speeds for v in group)
    flat = [v for group in speeds for v in group]
    assert min(flat) < 0.12 and max(flat) > 0.28
    default_counts = {drawn(index)[0] for index in range(60)}
    assert default_counts == {1, 2, 3}


def test_an_arm_sweep_refuses_empty_ranges_in_one_line(model_file, tmp_path, capsys):
    from armsim.sim.cli import main

    for option in (["--obstacles", "3", "1"], ["--speed", "0.2", "0.1"], ["--obstacles", "0", "2"]):
        out = tmp_path / "sweep"
        assert main(["stress", "--model", str(model_file), "--ee", "tool_center", "--episodes", "1", "--out",
                     str(out), "--quiet", *option]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and option[0].lstrip("-") in err[0], err
        assert not out.exists()


def _foreign_scene(folder) -> str:
    """The foreign arm (a gripper, its forearm a mesh) in a scene of its own: a table under the tool, a shelf over
    the forearm and the ground, all world geoms whose contype meets the links'."""
    corners = " ".join(f"{x} {y} {z}" for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (0.0, 0.34))
    text = FOREIGN.replace(_FOREARM_BOX, '<geom type="mesh" mesh="forearm" contype="0" conaffinity="0" mass="1.2"/>')
    text = text.replace("<worldbody>", f"""<asset>
    <mesh name="forearm" vertex="{corners}"/>
  </asset>
  <worldbody>
    <geom name="table" type="box" size="0.2 0.25 0.02" pos="0.7 0.2 0.06" contype="{OBSTACLE_BIT}" conaffinity="0"/>
    <geom name="shelf" type="box" size="0.2 0.3 0.01" pos="0.45 0.14 0.66" contype="{OBSTACLE_BIT}"
          conaffinity="0"/>""", 1)
    text = text.replace('<geom name="ground" type="plane" size="2 2 0.1" contype="0" conaffinity="0"/>',
                        f'<geom name="ground" type="plane" size="2 2 0.1" contype="{OBSTACLE_BIT}" conaffinity="0"/>')
    path = folder / "scene.xml"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
def test_a_foreign_arm_in_its_own_scene_keeps_every_clearance(tmp_path):
    """The foreign arm with mesh and gripper links, in a scene the test writes (a table, a shelf, the ground), on
    the portable crossing-sphere (the sphere crossing under the shelf, over the forearm) and elbow-sphere, with
    reactive, predictive and refuge on both solvers in physics: the table, shelf and ground are scene geoms; no
    contact of any kind, every clearance at least d - 2 mm, no step past a joint limit; and on elbow-sphere, which
    leaves the path free, the tip within 5 mm of it after 1 s."""
    from armsim.sim.portable import CLEARANCE, simulate

    scene = _foreign_scene(tmp_path)
    model = mujoco.MjModel.from_xml_path(scene)
    assert int(model.geom_type[model.geom("shelf").id]) == mujoco.mjtGeom.mjGEOM_BOX
    assert any(int(t) == mujoco.mjtGeom.mjGEOM_MESH for t in model.geom_type)
    for name in ("crossing-sphere", "elbow-sphere"):
        for controller in ("reactive", "predictive", "refuge"):
            for solver in ("qp", "rnn"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    s = simulate(name, scene, "tool_center", solver=solver, controller=controller).summary
                what = (name, controller, solver)
                assert set(s["scene_geoms"]) == {"table", "shelf", "ground"}, what
                assert s["contact_steps"] == 0 and s["scene_contact_steps"] == 0, (what, s)
                assert min(s["min_distance"], s["min_scene_distance"]) >= CLEARANCE - 2e-3, (what, s)
                assert s["joint_limit_violations"] == 0, (what, s)
                if name == "elbow-sphere":
                    assert s["max_tracking_error_after_1s"] <= 5e-3, (what, s["max_tracking_error_after_1s"])


def test_a_mesh_links_scene_pairs_rates_are_the_distances_own(tmp_path):
    """The foreign arm's mesh forearm (and its other links) against the table and shelf boxes of its own scene: at
    random states, each scene pair within 0.25 m has D' and D'' (at zero acceleration) equal to central
    differences of mj_geomDistance along a motion at constant joint velocity."""
    from armsim.controller.surface_kernel import PAIR_DISTANCE, PAIR_DRIFT, PAIR_RATE
    from armsim.sim.mujoco_distance import arm_query
    from armsim.sim.mujoco_step import CompiledArmController

    arm = prepare_arm(_foreign_scene(tmp_path), "tool_center",
                      [("sphere", (0.03, 0.0, 0.0), (1.5, 1.5, 1.5), (1, 0, 0, 0))])
    model, robot = arm.model, MujocoRobot(arm.model, "tool_center")
    query = arm_query(robot, 1)
    params = Params(safety_distance=0.05)
    fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, query)
    mesh = {int(g) for g in robot.link_geoms if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_MESH}
    data, rng, h = mujoco.MjData(model), np.random.default_rng(3), 1e-5
    checked = {"mesh": 0, "other": 0}
    for _ in range(12):
        q = np.clip(arm.home + rng.normal(0.0, 0.25, robot.n), robot.limits.lower + 0.05, robot.limits.upper - 0.05)
        dq = rng.normal(0.0, 0.4, robot.n)
        fast.step(q, dq, np.zeros(3), np.zeros(3), np.zeros(3), np.array([[1.5, 1.5, 1.5]]), np.zeros((1, 3)),
                  np.zeros((1, 3)))
        out = fast.pair_out
        for p in range(query.obstacle_pairs, query.obstacle_pairs + query.scene_pairs):
            ga, gb = int(query._pairs[p, 0]), int(query._pairs[p, 1])
            if not 0.0 < out[p, PAIR_DISTANCE] < 0.25:
                continue

            def distance(t, a=ga, b=gb, q=q, dq=dq):
                data.qpos[:] = model.qpos0
                data.qpos[robot.qpos] = q + t * dq
                mujoco.mj_kinematics(model, data)
                return mujoco.mj_geomDistance(model, data, a, b, 1.0, None)

            now = distance(0.0)
            assert out[p, PAIR_DISTANCE] == pytest.approx(now, abs=1e-9)
            assert out[p, PAIR_RATE] == pytest.approx((distance(h) - distance(-h)) / (2 * h), abs=1e-6)
            second = (distance(h) - 2 * now + distance(-h)) / h ** 2
            assert out[p, PAIR_DRIFT] == pytest.approx(second, abs=2e-3 * max(1.0, abs(second))), (p, second)
            checked["mesh" if ga in mesh else "other"] += 1
    assert checked["mesh"] >= 5 and checked["other"] >= 10, checked
