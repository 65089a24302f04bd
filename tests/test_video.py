"""Off-screen video: MP4s that decode, at the asked rate and size, showing the scene move; replay equals the run."""

import os
import subprocess
import sys

import numpy as np
import pytest

from armsim.sim.cli import main

DURATION, FPS, WIDTH, HEIGHT = 4.0, 8.0, 480, 368


def _frames(path) -> np.ndarray:
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        return np.stack([np.asarray(frame) for frame in reader])


@pytest.fixture(scope="module")
def video_run(tmp_path_factory):
    """circle-dynamic (kinematic, 4 s) written with ``--video``, then replayed from its log with ``armsim render``."""
    root = tmp_path_factory.mktemp("video")
    run_dir = root / "run"
    size = f"{WIDTH}x{HEIGHT}"
    assert main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", str(DURATION), "--out",
                 str(run_dir), "--quiet", "--video", str(root / "run.mp4"), "--fps", str(FPS), "--size", size]) == 0
    assert main(["render", str(run_dir), "--video", str(root / "render.mp4"), "--fps", str(FPS), "--size", size,
                 "--quiet"]) == 0
    return root, run_dir


def test_video_decodes_with_the_asked_frame_count_and_size(video_run):
    root, _ = video_run
    frames = _frames(root / "run.mp4")
    assert abs(frames.shape[0] - DURATION * FPS) <= 1
    assert frames.shape[1:] == (HEIGHT, WIDTH, 3)
    assert not list(root.glob("*.part*")), "temporary video left behind"


def test_frames_are_not_blank_or_uniform(video_run):
    frames = _frames(video_run[0] / "run.mp4")
    for frame in frames[[0, len(frames) // 2, -1]]:
        assert frame.std() > 10
        colours = np.unique(frame.reshape(-1, 3) // 8, axis=0)
        assert len(colours) > 50


def test_moving_obstacle_changes_its_pixels_between_first_and_last_frame(video_run):
    from armsim.sim.model import load_scene
    from armsim.sim.output import load_log, load_summary
    from armsim.sim.render import FrameRenderer, obstacles_from_summary

    _, run_dir = video_run
    log, summary = load_log(run_dir), load_summary(run_dir)
    frames = _frames(video_run[0] / "run.mp4").astype(float)
    first, last = frames[0], frames[-1]

    renderer = FrameRenderer(load_scene(obstacles_from_summary(summary, log)), WIDTH, HEIGHT, log["ee_des"])
    radius = summary["obstacles"][0]["radius"]
    start, end = log["obstacle_pos"][0, 0], log["obstacle_pos"][-1, 0]
    assert np.linalg.norm(end - start) > 0.03  # the obstacle moved 4 cm
    (c0, c1, edge) = renderer.project(np.array([start, end, start + [radius, 0.0]]))
    renderer.close()
    r_px = np.linalg.norm(edge - c0)
    assert r_px > 5

    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    pixel = np.stack([u + 0.5, v + 0.5], axis=-1)
    inside0 = np.linalg.norm(pixel - c0, axis=-1) < 0.8 * r_px
    inside1 = np.linalg.norm(pixel - c1, axis=-1) < 0.8 * r_px
    change = np.abs(last - first).sum(axis=-1)
    trailing, leading = inside0 & ~inside1, inside1 & ~inside0
    assert trailing.sum() > 20 and leading.sum() > 20
    # Where the sphere was and where it went, the picture changed; a far corner of the floor did not.
    assert change[trailing].mean() > 30 and change[leading].mean() > 30
    assert change[-40:, -40:].mean() < 3


def test_render_of_the_saved_log_gives_the_frames_of_the_run(video_run):
    root, _ = video_run
    during, replay = _frames(root / "run.mp4"), _frames(root / "render.mp4")
    assert during.shape == replay.shape
    assert np.array_equal(during, replay)


def test_encoded_frames_match_the_composed_pictures(video_run):
    """The YUV conversion and the encoder keep the picture: decoded frames equal the renderer's RGB frames to
    within H.264's loss (a swapped plane, range or row order would be off by tens of levels)."""
    from armsim.sim.model import load_scene
    from armsim.sim.output import load_log, load_summary
    from armsim.sim.render import FrameRenderer, frame_caption, frame_indices, frame_trace, obstacles_from_summary

    root, run_dir = video_run
    log, summary = load_log(run_dir), load_summary(run_dir)
    decoded = _frames(root / "run.mp4").astype(float)
    renderer = FrameRenderer(load_scene(obstacles_from_summary(summary, log)), WIDTH, HEIGHT, log["ee_des"])
    rows = frame_indices(log["t"], FPS)
    for k in (0, len(rows) - 1):
        row = rows[k]
        rgb = renderer.frame(log["q"][row], log["obstacle_pos"][row], frame_trace(log, row), frame_caption(log, row))
        error = np.abs(decoded[k] - rgb)
        assert error.mean() < 1.5 and np.percentile(error, 99) < 25
        # Per channel and per half of the picture: colour and orientation, not only overall level.
        for half in (slice(0, HEIGHT // 2), slice(HEIGHT // 2, HEIGHT)):
            assert np.allclose(decoded[k][half].mean(axis=(0, 1)), rgb[half].mean(axis=(0, 1)), atol=1.5)
    renderer.close()


def test_direct_read_back_is_used_and_equals_the_renderers_picture(video_run):
    """The frames are read from GL as RGBA through MuJoCo's context; that picture is mujoco.Renderer's, bit for bit,
    in poses along the run, with the ghost arm too."""
    from armsim.sim.model import load_scene
    from armsim.sim.output import load_log, load_summary
    from armsim.sim.pixels import rgba_to_rgb
    from armsim.sim.render import FrameRenderer, obstacles_from_summary

    _, run_dir = video_run
    log, summary = load_log(run_dir), load_summary(run_dir)
    renderer = FrameRenderer(load_scene(obstacles_from_summary(summary, log)), WIDTH, HEIGHT, log["ee_des"],
                             link_lengths=summary["link_lengths"])
    assert renderer._read_back is not None, "direct read-back refused under MUJOCO_GL=" + os.environ["MUJOCO_GL"]
    for row in np.linspace(0, log["t"].size - 1, 5).astype(int):
        ghost = log["q"][0] if row % 2 else None
        direct = renderer.picture(log["q"][row], log["obstacle_pos"][row], ghost)
        assert direct.std() > 10
        renderer.draw(log["q"][row], log["obstacle_pos"][row], ghost)
        public = renderer.renderer.render()  # the scene draw() just built, through mujoco.Renderer
        assert np.array_equal(direct, public)
        assert np.array_equal(rgba_to_rgb(renderer.pixels), public)
    renderer.close()


def test_bad_gl_backend_is_one_clear_line_and_no_mp4(tmp_path):
    video = tmp_path / "v.mp4"
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    result = subprocess.run([sys.executable, "-m", "armsim.sim.cli", "run", "circle-dynamic", "--mode", "kinematic",
                             "--duration", "0.2", "--out", str(tmp_path / "run"), "--video", str(video)],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert "MUJOCO_GL" in lines[0] and "egl" in lines[0] and "apt install" in lines[0]
    assert not video.exists() and not list(tmp_path.glob("*.mp4*"))
    assert not (tmp_path / "run").exists()  # refused before any work


def test_osmesa_renders_or_says_what_to_install(tmp_path):
    """MUJOCO_GL=osmesa: where OSMesa is installed the video is written through it; where it is not (this project's
    CI machine), MuJoCo's import fails, and that is one clear line, not a traceback."""
    import ctypes.util

    video = tmp_path / "v.mp4"
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    result = subprocess.run([sys.executable, "-m", "armsim.sim.cli", "run", "circle-dynamic", "--mode", "kinematic",
                             "--duration", "0.2", "--out", str(tmp_path / "run"), "--video", str(video), "--fps", "10",
                             "--quiet"], capture_output=True, text=True, env=env, timeout=300)
    if ctypes.util.find_library("OSMesa"):
        assert result.returncode == 0, result.stderr
        assert _frames(video).shape[0] == 3
    else:
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and "apt install libosmesa6" in result.stderr
        assert not video.exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize(("args", "fragment"), [
    (["--size", "641x480"], "multiples of 16"),
    (["--fps", "0"], "fps"),
])
def test_bad_video_options_are_refused(tmp_path, capsys, args, fragment):
    try:
        code = main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", "0.2", "--out",
                     str(tmp_path / "r"), "--video", str(tmp_path / "v.mp4"), *args])
    except SystemExit as exc:  # argparse refuses a malformed value itself
        code = exc.code
    assert code != 0 and not (tmp_path / "r").exists()
    assert fragment in capsys.readouterr().err


def test_video_path_must_be_an_mp4_in_a_writable_folder(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    for path, fragment in ((tmp_path / "v.avi", ".mp4"), (tmp_path / "file" / "v.mp4", "cannot be written")):
        assert main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", "0.2", "--out",
                     str(tmp_path / "r"), "--video", str(path)]) != 0
        assert fragment in capsys.readouterr().err


@pytest.mark.slow
def test_compare_video_draws_the_run_without_avoidance_as_a_ghost(tmp_path):
    from armsim.controller import PlanarChain
    from armsim.sim.model import load_scene
    from armsim.sim.render import FrameRenderer, obstacles_from_summary, render_log
    from tests.conftest import cached_run

    real = cached_run("circle-dynamic", mode="kinematic")
    shadow = cached_run("circle-dynamic", mode="kinematic", avoidance=False)
    render_log(real.log, real.summary, tmp_path / "real.mp4", fps=1.0, width=WIDTH, height=HEIGHT)
    render_log(real.log, real.summary, tmp_path / "compare.mp4", fps=1.0, width=WIDTH, height=HEIGHT,
               ghost_log=shadow.log)
    alone, both = _frames(tmp_path / "real.mp4").astype(float), _frames(tmp_path / "compare.mp4").astype(float)
    assert alone.shape == both.shape
    # At the last frame the two arms differ most; the ghost's link 2 shows where the real arm is not.
    row = -1
    links = PlanarChain(real.summary["link_lengths"])
    ghost_points = links.state(shadow.log["q"][row], np.zeros(4)).points
    real_points = links.state(real.log["q"][row], np.zeros(4)).points
    middle = 0.5 * (ghost_points[1] + ghost_points[2])
    assert np.min(np.linalg.norm(real_points - middle, axis=1)) > 0.05
    renderer = FrameRenderer(load_scene(obstacles_from_summary(real.summary, real.log)), WIDTH, HEIGHT,
                             real.log["ee_des"])
    (u, v), = renderer.project(middle[None])
    renderer.close()
    u, v = int(u), int(v)
    patch = (slice(v - 2, v + 3), slice(u - 2, u + 3))
    assert np.abs(both[-1][patch] - alone[-1][patch]).sum(axis=-1).mean() > 15
    assert np.array_equal(alone[0][-40:, -40:], both[0][-40:, -40:])


def test_existing_video_is_refused_without_force_and_replaced_with_it(video_run, capsys):
    root, run_dir = video_run
    target = root / "again.mp4"
    target.write_bytes(b"a user's file")
    args = ["render", str(run_dir), "--video", str(target), "--fps", "2", "--size", "160x128", "--quiet"]
    assert main(args) != 0
    assert "already exists" in capsys.readouterr().err and target.read_bytes() == b"a user's file"
    assert main([*args, "--force"]) == 0
    assert _frames(target).shape[1:] == (128, 160, 3)
    (root / "folder.mp4").mkdir()
    assert main(["render", str(run_dir), "--video", str(root / "folder.mp4"), "--force", "--quiet"]) != 0
    assert "is a folder" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ 3D view

def test_the_3d_view_is_framed_on_the_arm_not_on_the_scenery(tmp_path):
    """A scene with a 5 m floor and a far static body (as a third-party arm's scene may have): the camera frames
    what the arm and the obstacles sweep, the same as without the scenery (it was framed on every body)."""
    import mujoco

    from armsim.sim.mujoco_robot import MujocoRobot
    from armsim.sim.render.arm_video import arm_camera
    from tests.test_seven_dof_arm import MODEL

    spec = mujoco.MjSpec.from_file(str(MODEL))
    plain = spec.compile()
    spec.worldbody.add_geom(name="big_floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    far = spec.worldbody.add_body(name="shed", pos=[4.0, -3.0, 0.5])
    far.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5, 0.5, 0.5])
    scenery = spec.compile()
    robot = MujocoRobot(plain, "ee")
    home = np.array(plain.key("home").qpos)[robot.qpos]
    poses = [home, home + 0.3]
    obstacles = [np.array([[0.5, 0.2, 0.4], [0.3, -0.2, 0.6]])]
    a, b = arm_camera(plain, robot.qpos, poses, obstacles), arm_camera(scenery, robot.qpos, poses, obstacles)
    assert np.allclose(a.lookat, b.lookat) and a.distance == b.distance
    assert a.distance < 3.0 and np.linalg.norm(a.lookat) < 1.0


def test_the_3d_video_draws_the_paths_and_the_caption(tmp_path):
    """As the 2D view does: the desired tip path (blue lines), the traced one, and the caption with the time and
    the clearance in a white box top left; the same frames without them have neither."""
    import imageio.v2 as imageio

    from armsim.sim.portable import DEFAULT_ARM, simulate
    from armsim.sim.render.arm_video import render_arm_run

    run = simulate("tip-circle-static", DEFAULT_ARM[0], DEFAULT_ARM[1], solver="qp", controller="reactive",
                   duration=2.0)
    model, log = run.arm.model, run.arrays
    geoms = [model.geom(n).id for n in run.names]
    frames = {}
    for drawn in (True, False):
        video = tmp_path / f"{drawn}.mp4"
        extra = {"tip": log["tip"], "tip_des": log["tip_des"], "clearance_log": log["min_distance"]} if drawn else {}
        render_arm_run(model, run.robot.qpos, log["t"], log["q"], log["obstacle_pos"], geoms, 0.05, video, 5.0,
                       320, 240, obstacle_quat=log["obstacle_quat"], **extra)
        with imageio.get_reader(video) as reader:
            frames[drawn] = np.array([np.asarray(f, dtype=int) for f in reader])
    def blue(frame):  # the desired path's pixels (the traced path is drawn over it as it goes)
        return int(((frame[..., 2] > 140) & (frame[..., 0] < 120) & (frame[..., 2] - frame[..., 1] > 40)).sum())

    first, last, bare = frames[True][0], frames[True][-1], frames[False][0]
    assert blue(first) > 8 and blue(bare) == 0, (blue(first), blue(bare))
    red = (last[..., 0] > 150) & (last[..., 1] < 90) & (last[..., 2] < 90)
    red_bare = (frames[False][-1][..., 0] > 150) & (frames[False][-1][..., 1] < 90) & (frames[False][-1][..., 2] < 90)
    assert red.sum() > red_bare.sum() + 10  # the traced path, beside the red obstacle of both
    box = last[4:20, 4:60]  # the caption's white box, dark glyphs on it
    assert (box.min(axis=-1) > 200).mean() > 0.5 and box.min() < 100
    assert not np.array_equal(frames[True][0], frames[True][-1])


def test_the_3d_video_draws_a_scene_geoms_shell_while_a_link_is_near_it(tmp_path):
    """Between two shelves (shelf-crossing), with the arm held at its start pose 7.5 cm over the lower shelf: a
    shelf gets a translucent blue shell of d while a link is within 2 d of it; the same frames without the scene's
    pairs have none."""
    import imageio.v2 as imageio

    from armsim.sim.portable import scene_pairs
    from armsim.sim.render.arm_video import render_arm_run
    from armsim.sim.scenario_file import load

    arm, robot = load("shelf-crossing").arm_and_robot()
    model = arm.model
    pairs = scene_pairs(robot, 1)
    named = {model.geom(g).name for _, g in pairs}
    assert named == {"floor", "lower_shelf", "upper_shelf"}
    t = np.arange(0.0, 0.4, 0.001)
    q = np.tile(arm.home, (t.size, 1))
    tip = robot.state(arm.home, np.zeros(robot.n)).tip()
    far = np.tile(tip + np.array([0.0, 0.5, 0.1]), (t.size, 1, 1))  # the box beside the shelves, away from the arm
    frames = {}
    for drawn in (True, False):
        video = tmp_path / f"{drawn}.mp4"
        render_arm_run(model, robot.qpos, t, q, far, [model.geom("obstacle0").id], 0.05, video, 5.0, 320, 240,
                       scene_pairs=pairs if drawn else ())
        with imageio.get_reader(video) as reader:
            frames[drawn] = np.asarray(next(iter(reader)), dtype=int)
    blue = lambda f: (f[..., 2] - f[..., 0] > 25).sum()  # noqa: E731 - the shell tints what is behind it blue
    assert blue(frames[True]) > 2000 and blue(frames[False]) < 50, (blue(frames[True]), blue(frames[False]))
