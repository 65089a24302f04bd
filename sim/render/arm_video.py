"""Video of a run on any arm in 3D: a three-quarter camera framed on the space the arm and the obstacles swept (not on
the model's extent: a scene's wide floor or far scenery does not shrink the arm), a translucent shell of the safety
distance around each obstacle geom, and what the 2D view of the paper's arm draws too: the desired tip path, the
traced one, and a caption with the time and the current clearance."""

from __future__ import annotations

import mujoco
import numpy as np

from armsim.sim.mujoco_robot import hangs_from
from armsim.sim.render.encoding import check_video_request, write_video
from armsim.sim.render.frames import frame_indices
from armsim.sim.render.gl import make_renderer
from armsim.sim.render.overlay import _Caption, _polyline

SHELL_RGBA = np.array([1.0, 0.55, 0.1, 0.25], dtype=np.float32)
#: A scene geom's shell (drawn while a link is within twice the safety distance of it).
SCENE_SHELL_RGBA = np.array([0.2, 0.5, 1.0, 0.22], dtype=np.float32)
#: Scene geoms without a shell: a plane (it has no size to grow) and a mesh.
NO_SHELL = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_MESH))


def _shell(scene, model, data, geom: int, clearance: float, rgba=SHELL_RGBA) -> None:
    """A translucent copy of geom ``geom`` grown by ``clearance`` [m] on every side."""
    if scene.ngeom >= scene.maxgeom or int(model.geom_type[geom]) in NO_SHELL:
        return
    size = model.geom_size[geom].copy()
    kind = int(model.geom_type[geom])
    if kind in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
        size[0] += clearance
    elif kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
        size[:2] += clearance
    else:  # box, ellipsoid: each half size
        size[:3] += clearance
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, size, data.geom_xpos[geom], data.geom_xmat[geom], rgba)
    scene.ngeom += 1


GHOST_RGBA = np.array([0.55, 0.6, 0.7, 0.3], dtype=np.float32)
#: The desired tip path and the traced one (the 2D view's colours), and their width [px].
DESIRED_RGBA = np.array([0.15, 0.35, 0.9, 1.0], dtype=np.float32)
TRACE_RGBA = np.array([0.9, 0.2, 0.15, 1.0], dtype=np.float32)
PATH_WIDTH = 2.0


def _path(scene, points: np.ndarray, rgba: np.ndarray) -> None:
    """The polyline ``points`` (P, 3) [m] into ``scene`` as lines (as many as it has room for)."""
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, int(mujoco.mjtGeom.mjGEOM_LINE), np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, int(mujoco.mjtGeom.mjGEOM_LINE), PATH_WIDTH, a, b)
        scene.ngeom += 1


def _caption_into(frame: np.ndarray, caption: _Caption, text: str) -> None:
    """``text`` in a white box in the top-left corner of the RGB ``frame`` (H, W, 3), in place."""
    top, left, gray = caption.box(text, frame.shape[0], frame.shape[1])
    frame[top:top + gray.shape[0], left:left + gray.shape[1]] = gray[..., None]


def frame_on(points: np.ndarray) -> tuple[np.ndarray, float]:
    """``(lookat, distance)`` of a free camera (45 degrees of view) that frames ``points`` (P, 3) [m]."""
    low, high = points.min(axis=0), points.max(axis=0)
    return 0.5 * (low + high), 1.6 * float(np.linalg.norm(high - low)) + 0.3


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


def arm_camera(model, qpos, poses, extra_points=()) -> mujoco.MjvCamera:
    """A three-quarter free camera framed on the space a run sweeps: the bodies the arm's joints (at ``qpos``
    addresses) move, and the base they hang from, at each of ``poses``; and ``extra_points`` (arrays (P, 3) [m]:
    the obstacles' paths, the tip's). The scenery is left out: a scene's wide floor or far bodies do not shrink
    the arm in the frame."""
    addresses = {int(a) for a in np.atleast_1d(qpos)}
    moved = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if int(model.jnt_qposadr[j]) in addresses]
    first = min(moved, default=0)  # the arm's base-most moving body (bodies are numbered parents first)
    bodies = [b for b in range(1, model.nbody) if first and hangs_from(model, b, first)]
    if first and model.body_parentid[first] > 0:
        bodies.append(int(model.body_parentid[first]))  # the base it stands on
    data = mujoco.MjData(model)
    points = list(extra_points)
    for q in poses:
        data.qpos[qpos] = q
        mujoco.mj_kinematics(model, data)
        points.append(data.xpos[bodies or list(range(1, model.nbody))].copy())
    view = mujoco.MjvCamera()
    view.type = mujoco.mjtCamera.mjCAMERA_FREE
    lookat, view.distance = frame_on(np.vstack(points))
    view.lookat[:] = lookat
    view.azimuth, view.elevation = 135.0, -25.0
    return view


def render_arm_run(model, qpos: np.ndarray, log_t: np.ndarray, log_q: np.ndarray, obstacle_pos: np.ndarray,
                   obstacle_geoms, clearance: float, video_path, fps: float = 30.0, width: int = 640,
                   height: int = 480, obstacle_quat: np.ndarray | None = None, ghost_q: np.ndarray | None = None,
                   arm_geoms=None, camera: dict | None = None, tip: np.ndarray | None = None,
                   tip_des: np.ndarray | None = None, clearance_log: np.ndarray | None = None,
                   progress: bool = False, scene_pairs=()) -> dict:
    """Render the run (``log_q`` (N, n) at the joints' ``qpos`` addresses, obstacle centres (N, K, 3) and
    orientations ``obstacle_quat`` (N, K, 4, default the model's) on their mocap bodies) to an MP4 at
    ``video_path``, written under a temporary name and renamed when complete. ``ghost_q`` (N, n), another run of
    the same arm (without avoidance, say), is drawn as a translucent ghost of the geoms ``arm_geoms``. ``camera``:
    ``name``, a camera of the model, or any of the free camera's ``azimuth``, ``elevation`` [deg], ``distance`` [m]
    and ``lookat`` (3,) [m] (default: a three-quarter view framed on what the run sweeps: the bodies the arm's
    joints move, and the obstacles' paths). ``tip``, ``tip_des`` (N, 3): the traced and the desired tip path,
    drawn as lines (the traced one up to each frame's time); ``clearance_log`` (N,): the clearance [m] the caption
    shows beside the time (``inf``: none, as without obstacle rows). ``scene_pairs``: the (link geom, scene geom)
    pairs that are barriers; a scene geom gets its shell of ``clearance`` while a link of its pairs is within twice
    that of it (a plane or a mesh none). Written by
    :func:`~sim.render.encoding.write_video`, as the 2D view's videos (``progress``: its progress bar)."""
    video_path = check_video_request(video_path, fps, width, height, probe_gl=False, overwrite=True)
    data = mujoco.MjData(model)
    mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in obstacle_geoms]
    rows = frame_indices(log_t, fps)

    def pose(row):
        data.qpos[qpos] = log_q[row]
        for k, body in enumerate(mocap):
            data.mocap_pos[body] = obstacle_pos[row, k]
            if obstacle_quat is not None:
                data.mocap_quat[body] = obstacle_quat[row, k]
        mujoco.mj_kinematics(model, data)

    view = arm_camera(model, qpos, [log_q[row] for row in rows[:: max(1, rows.size // 40)]],
                      [obstacle_pos.reshape(-1, 3)] + [p for p in (tip, tip_des) if p is not None and p.shape[-1] == 3])
    camera = dict(camera or {})
    if camera.get("name"):
        view = camera["name"]  # a camera of the model
    for key in ("azimuth", "elevation", "distance"):
        if camera.get(key) is not None and not isinstance(view, str):
            setattr(view, key, float(camera[key]))
    if camera.get("lookat") is not None and not isinstance(view, str):
        view.lookat[:] = camera["lookat"]
    renderer = make_renderer(model, width, height)
    caption = _Caption(max(12, height // 30))
    paths = tip is not None and tip_des is not None and tip.shape[-1] == 3
    if paths:
        desired = _polyline(tip_des, 200)
        step = max(1, int(round(0.01 / max(float(log_t[1] - log_t[0]), 1e-9)))) if log_t.size > 1 else 1
    ghost = mujoco.MjData(model)
    arm = set(int(g) for g in (arm_geoms if arm_geoms is not None else []))
    option = mujoco.MjvOption()
    option.geomgroup[:] = 1
    near_links: dict[int, list[int]] = {}  # scene geom -> the link geoms it is a barrier for
    for link, geom in scene_pairs:
        near_links.setdefault(int(geom), []).append(int(link))
    def frames():
        for row in rows:
            pose(row)
            renderer.update_scene(data, camera=view, scene_option=option)
            if ghost_q is not None:
                _ghost(renderer.scene, model, ghost, ghost_q[min(row, ghost_q.shape[0] - 1)], qpos, option, arm)
            for geom in obstacle_geoms:
                _shell(renderer.scene, model, data, int(geom), clearance)
            for geom, links in near_links.items():
                if any(mujoco.mj_geomDistance(model, data, link, geom, 2 * clearance, None) < 2 * clearance
                       for link in links):
                    _shell(renderer.scene, model, data, geom, clearance, SCENE_SHELL_RGBA)
            if paths:
                _path(renderer.scene, desired, DESIRED_RGBA)
                _path(renderer.scene, _polyline(tip[: row + 1: step], 300), TRACE_RGBA)
            frame = np.array(renderer.render())
            if clearance_log is not None:
                value = float(clearance_log[row])
                _caption_into(frame, caption, f"t = {log_t[row]:5.2f} s   clearance = " + (
                    f"{value * 1000:6.1f} mm" if np.isfinite(value) else "n/a"))
            yield np.ascontiguousarray(frame)

    try:
        return write_video(video_path, frames(), rows.size, width, height, fps, pixels="rgb24", progress=progress)
    finally:
        renderer.close()
