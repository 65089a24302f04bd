"""The seven-joint arm of models/seven_dof_arm: its MJCF has the published kinematics and joint ranges it was written
from, the MuJoCo chain reads it as a 7-joint Robot with correct Jacobians, and its servos hold and follow."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from armsim.sim.mujoco_robot import MujocoRobot

MODEL = Path(__file__).resolve().parent.parent / "models" / "seven_dof_arm" / "scene.xml"

#: The published modified DH parameters (a_(i-1) [m], d_i [m], alpha_(i-1) [rad]) of joints 1..7 and the flange.
DH = ((0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2), (0.0825, 0.0, np.pi / 2),
      (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2), (0.088, 0.0, np.pi / 2), (0.0, 0.107, 0.0))
#: The published joint ranges [rad].
RANGES = ((-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698), (-2.8973, 2.8973),
          (-0.0175, 3.7525), (-2.8973, 2.8973))


def _dh_frames(q):
    """World frames (origin, rotation) of joints 1..7 and the flange, from the DH table alone."""
    T = np.eye(4)
    frames = []
    for i, (a, d, alpha) in enumerate(DH):
        theta = q[i] if i < 7 else 0.0
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        step = np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d],
                         [0, 0, 0, 1]])
        T = T @ step
        frames.append((T[:3, 3].copy(), T[:3, :3].copy()))
    return frames


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODEL))


def _rand_q(rng):
    lo, hi = np.array(RANGES).T
    return rng.uniform(lo, hi)


def test_the_mjcf_has_the_published_kinematics_and_ranges(model, rng):
    data = mujoco.MjData(model)
    names = [f"joint{i}" for i in range(1, 8)]
    for name, (lo, hi) in zip(names, RANGES, strict=True):
        j = model.joint(name)
        assert j.limited and np.allclose(j.range, (lo, hi)), name
    for _ in range(50):
        q = _rand_q(rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames = _dh_frames(q)
        for i in range(7):
            origin, rotation = frames[i]
            body = model.body(f"link{i + 1}").id
            np.testing.assert_allclose(data.xpos[body], origin, atol=1e-7)
            np.testing.assert_allclose(data.xmat[body].reshape(3, 3), rotation, atol=1e-7)
        np.testing.assert_allclose(data.site("ee").xpos, frames[7][0], atol=1e-7)
    home = model.key("home").qpos
    lo, hi = np.array(RANGES).T
    assert np.all(home > lo) and np.all(home < hi)


def test_the_mujoco_chain_reads_seven_joints_with_their_jacobians(model, rng):
    robot = MujocoRobot(model, "ee")
    assert robot.n == 7 and robot.n_links == 7 and robot.tip_axes == (0, 1, 2)
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in robot.joints] == \
        [f"joint{i}" for i in range(1, 8)]
    eps = 1e-6
    for _ in range(10):
        q, dq = _rand_q(rng), rng.uniform(-2, 2, 7)
        state = robot.state(q, dq)
        tip, jac, jdot_dq = state.tip(), state.tip_jacobian(), state.tip_jdot_dq()
        # The Jacobian is the derivative of the tip's position; Jdot dq that of J dq along dq.
        numeric = np.empty((3, 7))
        for j in range(7):
            step = np.zeros(7)
            step[j] = eps
            numeric[:, j] = (robot.state(q + step, dq).tip() - robot.state(q - step, dq).tip()) / (2 * eps)
        np.testing.assert_allclose(jac, numeric, atol=1e-8)
        ahead = robot.state(q + eps * dq, dq).tip_jacobian() @ dq
        behind = robot.state(q - eps * dq, dq).tip_jacobian() @ dq
        np.testing.assert_allclose(jdot_dq, (ahead - behind) / (2 * eps), atol=1e-6)
        assert np.linalg.norm(tip - _dh_frames(q)[7][0]) < 1e-7


def test_the_servos_hold_the_home_pose_and_follow_a_brisk_reference(model):
    """Gravity is compensated (gravcomp); the servos follow a reference at 1 rad/s and the paper's 2 rad/s^2 within
    1.5e-3 rad (one 1 ms step at 1 rad/s is 1e-3 rad of it)."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    home = data.qpos.copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - home).max() < 1e-6
    worst = 0.0
    omega, amplitude = 2.0, 0.5  # from rest: 1 rad/s and 2 rad/s^2 at most
    for k in range(1, 3001):
        t = k * model.opt.timestep
        ref = home + amplitude * (1.0 - np.cos(omega * t))
        data.ctrl[:7] = ref
        data.ctrl[7:] = amplitude * omega * np.sin(omega * t)
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.abs(data.qpos - ref).max()))
    assert worst < 1.5e-3, worst
    assert sum(w.number for w in data.warning) == 0


def test_an_arm_is_prepared_once_per_run_and_once_per_sweep_worker(monkeypatch, tmp_path):
    """A run from a scenario file prepared its arm twice (its check, then its run); a sweep prepared it twice per
    episode. Now the file's run prepares it once, and a sweep's worker once for all its episodes, which add their
    obstacles to a copy."""
    import armsim.sim.model as arm_model
    from armsim.sim import scenario_file
    from armsim.sim.cli import main
    from armsim.sim.stress import any_arm

    calls = []
    original = arm_model.prepare_arm_spec
    counted = lambda *a, **k: calls.append(a) or original(*a, **k)  # noqa: E731
    for module in (arm_model, any_arm, scenario_file):  # every module that calls it
        monkeypatch.setattr(module, "prepare_arm_spec", counted)
    assert main(["run", "crossing-sphere", "--duration", "0.05", "--out", str(tmp_path / "run"), "--quiet"]) == 0
    assert len(calls) == 1
    calls.clear()
    any_arm._arm_once.cache_clear()
    for index in range(3):
        prepared = any_arm._prepare(any_arm.ArmEpisodeTask(0, index, str(MODEL), "ee", "qp", None, 1.0))
        assert prepared.model.nmocap == len(prepared.episode["obstacles"])
    assert len(calls) == 1


def test_obstacles_ghost_on_an_mjcf_arm_registers_no_contact(tmp_path):
    """``--obstacles ghost`` was refused with --ee: the sphere of tip-circle-dynamic now passes through the arm
    without a contact when the obstacle rows are left out, where the solid one hits it; render replays the ghost."""
    import json

    from armsim.sim.cli import main

    counts = {}
    for kind in ("solid", "ghost"):
        out = tmp_path / kind
        assert main(["run", "sweeping-bar", "--out", str(out), "--no-avoidance", "--obstacles", kind,
                     "--duration", "3", "--quiet"]) == 0
        summary = json.loads((out / "summary.json").read_text())
        counts[kind] = summary["contact_steps"]
        assert all(o["solid"] == (kind == "solid") for o in summary["obstacles"])
    assert counts["solid"] > 100 and counts["ghost"] == 0, counts
    assert main(["render", str(tmp_path / "ghost"), "--video", str(tmp_path / "ghost.mp4"), "--fps", "5",
                 "--size", "160x128"]) == 0


def test_a_kinematic_run_on_an_mjcf_arm_counts_its_contacts_and_keeps_its_trajectory(tmp_path):
    """Kinematic mode runs on the MuJoCo scene as the paper arm's does: without the obstacle rows the arm passes
    into the sweeping bar and the contacts are counted (a kinematic MJCF run counted none before), and with them the
    trajectory is run_kinematic's (the plant-free double integrator) to the bit, MuJoCo's distance beside it."""
    import warnings

    from armsim.controller import make_solver
    from armsim.controller.params import Params
    from armsim.sim.generic_run import run_kinematic
    from armsim.sim.mujoco_distance import MujocoGeomDistance
    from armsim.sim.mujoco_plan import arm_controller
    from armsim.sim.portable import DEFAULT_ARM, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hit = simulate("sweeping-bar", DEFAULT_ARM[0], "ee", mode="kinematic", avoidance=False, solver="qp",
                       controller="reactive", duration=3.0)
        kept = simulate("sweeping-bar", DEFAULT_ARM[0], "ee", mode="kinematic", solver="qp", controller="reactive",
                        duration=3.0)
    assert hit.summary["contact_steps"] > 100 and kept.summary["contact_steps"] == 0
    assert kept.summary["max_distance_disagreement"] < 1e-9
    params = Params(**kept.summary["params"])
    controller = arm_controller("reactive", kept.robot, params, make_solver("qp", params), kept.arm.home,
                                MujocoGeomDistance(kept.robot, kept.names), kept.scenario.path)
    plain = run_kinematic(controller, kept.scenario.path, kept.scenario.poses, 3.0, table=kept.scenario.timeline)
    assert np.array_equal(plain.q, kept.arrays["q"]) and np.array_equal(plain.tip, kept.arrays["tip"])


def test_options_that_do_not_apply_to_an_mjcf_arm_are_refused_in_one_line(tmp_path, capsys):
    """They were ignored: bench --model with --no-video or --stress-episodes (an arm's bench has neither figure),
    and render --model on a run that names its arm."""
    from armsim.sim.cli import main

    for extra in (["--no-video"], ["--stress-episodes", "5"]):
        assert main(["bench", "--model", str(MODEL), "--ee", "ee", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and extra[0] in err[0], err
    run = tmp_path / "run"
    assert main(["run", "tip-circle-static", "--duration", "0.05", "--out", str(run), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["render", str(run), "--model", str(MODEL), "--video", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--model" in err[0] and not (tmp_path / "v.mp4").exists()
