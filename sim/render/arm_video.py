"""Video of a run on any arm (the generic path): a three-quarter camera framed on the space the arm and the
obstacles swept, and a translucent shell of the safety distance around each obstacle geom."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from armsim.sim.render.encoding import check_video_request
from armsim.sim.render.gl import make_renderer

SHELL_RGBA = np.array([1.0, 0.55, 0.1, 0.25], dtype=np.float32)


def _frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    frames = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return np.minimum(np.round(np.arange(frames) / fps / dt).astype(int), t.size - 1)


def _shell(scene, model, data, geom: int, clearance: float) -> None:
    """A translucent copy of obstacle geom ``geom`` grown by ``clearance`` [m] on every side."""
    if scene.ngeom >= scene.maxgeom:
        return
    size = model.geom_size[geom].copy()
    kind = int(model.geom_type[geom])
    if kind in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
        size[0] += clearance
    elif kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
        size[:2] += clearance
    else:  # box, ellipsoid: each half size
        size[:3] += clearance
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, size, data.geom_xpos[geom], data.geom_xmat[geom],
                        SHELL_RGBA)
    scene.ngeom += 1


GHOST_RGBA = np.array([0.55, 0.6, 0.7, 0.3], dtype=np.float32)


def _ghost(scene, model, data, q, qpos, option, arm_geoms) -> None:
    """The arm at ``q`` added to ``scene`` as translucent copies of its geoms ``arm_geoms``."""
    data.qpos[qpos] = q
    mujoco.mj_kinematics(model, data)
    first = scene.ngeom
    mujoco.mjv_addGeoms(model, data, option, mujoco.MjvPerturb(), int(mujoco.mjtCatBit.mjCAT_DYNAMIC), scene)
    keep = first
    for i in range(first, scene.ngeom):
        g = scene.geoms[i]
        if g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM) and g.objid in arm_geoms:
            g.rgba[:] = GHOST_RGBA
            if keep != i:
                mujoco.mjv_initGeom(scene.geoms[keep], g.type, g.size, g.pos, g.mat.ravel(), GHOST_RGBA)
            keep += 1
    scene.ngeom = keep


def render_arm_run(model, qpos: np.ndarray, log_t: np.ndarray, log_q: np.ndarray, obstacle_pos: np.ndarray,
                   obstacle_geoms, clearance: float, video_path, fps: float = 30.0, width: int = 640,
                   height: int = 480, obstacle_quat: np.ndarray | None = None, ghost_q: np.ndarray | None = None,
                   arm_geoms=None, camera: dict | None = None) -> dict:
    """Render the run (``log_q`` (N, n) at the joints' ``qpos`` addresses, obstacle centres (N, K, 3) and
    orientations ``obstacle_quat`` (N, K, 4, default the model's) on their mocap bodies) to an MP4 at
    ``video_path``, written under a temporary name and renamed when complete. ``ghost_q`` (N, n), another run of
    the same arm (without avoidance, say), is drawn as a translucent ghost of the geoms ``arm_geoms``. ``camera``:
    ``name``, a camera of the model, or any of the free camera's ``azimuth``, ``elevation`` [deg], ``distance`` [m]
    and ``lookat`` (3,) [m] (default: a three-quarter view framed on what the run sweeps)."""
    import imageio_ffmpeg

    video_path = check_video_request(video_path, fps, width, height, probe_gl=False, overwrite=True)
    data = mujoco.MjData(model)
    mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in obstacle_geoms]
    rows = _frame_rows(log_t, fps)

    def pose(row):
        data.qpos[qpos] = log_q[row]
        for k, body in enumerate(mocap):
            data.mocap_pos[body] = obstacle_pos[row, k]
            if obstacle_quat is not None:
                data.mocap_quat[body] = obstacle_quat[row, k]
        mujoco.mj_kinematics(model, data)

    # Frame the space the arm and the obstacles sweep: every body's position over the run, and the obstacles'.
    points = []
    for row in rows[:: max(1, rows.size // 40)]:
        pose(row)
        points.append(data.xpos[1:].copy())
    points.append(obstacle_pos.reshape(-1, 3))
    points = np.vstack(points)
    low, high = points.min(axis=0), points.max(axis=0)
    view = mujoco.MjvCamera()
    view.type = mujoco.mjtCamera.mjCAMERA_FREE
    view.lookat[:] = 0.5 * (low + high)
    view.distance = 1.6 * float(np.linalg.norm(high - low)) + 0.3
    view.azimuth, view.elevation = 135.0, -25.0
    camera = dict(camera or {})
    if camera.get("name"):
        view = camera["name"]  # a camera of the model
    for key in ("azimuth", "elevation", "distance"):
        if camera.get(key) is not None and not isinstance(view, str):
            setattr(view, key, float(camera[key]))
    if camera.get("lookat") is not None and not isinstance(view, str):
        view.lookat[:] = camera["lookat"]
    renderer = make_renderer(model, width, height)
    ghost = mujoco.MjData(model)
    arm = set(int(g) for g in (arm_geoms if arm_geoms is not None else []))
    option = mujoco.MjvOption()
    option.geomgroup[:] = 1
    video_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = video_path.with_name(video_path.name + ".part.mp4")
    writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                                         fps=fps, codec="libx264", quality=None, macro_block_size=16,
                                         ffmpeg_log_level="error", output_params=["-preset", "ultrafast"])
    writer.send(None)
    try:
        for row in rows:
            pose(row)
            renderer.update_scene(data, camera=view, scene_option=option)
            if ghost_q is not None:
                _ghost(renderer.scene, model, ghost, ghost_q[min(row, ghost_q.shape[0] - 1)], qpos, option, arm)
            for geom in obstacle_geoms:
                _shell(renderer.scene, model, data, int(geom), clearance)
            writer.send(np.ascontiguousarray(renderer.render()))
        writer.close()
        tmp.replace(video_path)
    except BaseException:
        writer.close()
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        renderer.close()
    return {"frames": int(rows.size), "fps": fps, "width": width, "height": height}
