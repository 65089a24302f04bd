"""A run's log to an MP4: frames rendered at video rate (:mod:`.frames`), encoded by ffmpeg on the other core
(:mod:`.encoding`). ``armsim run --video`` and ``armsim render`` both come here, so both give the same frames."""

from __future__ import annotations

from armsim.sim.model import DEFAULT_SCENE, load_scene
from armsim.sim.render.encoding import check_video_request, write_video
from armsim.sim.render.frames import FrameRenderer, frame_indices, obstacles_from_summary
from armsim.sim.render.overlay import frame_caption, frame_trace


def render_log(log: dict, summary: dict, video_path, fps: float = 30.0, width: int = 640, height: int = 480,
               ghost_log: dict | None = None, scene_path=None, progress: bool = False) -> dict:
    """Render a run's log to an MP4 at ``video_path``; with ``ghost_log``, that run's arm as a translucent ghost.

    Written by :func:`~sim.render.encoding.write_video` (atomically; its figures returned).
    """

    # GL is not probed here: the renderer below fails with the same clear error.
    video_path = check_video_request(video_path, fps, width, height, probe_gl=False, overwrite=True)
    params = summary.get("params", {})
    scene = load_scene(obstacles_from_summary(summary, log), scene_path or DEFAULT_SCENE,
                       params.get("safety_distance", 0.1))
    camera = summary.get("scenario_file", {}).get("content", {}).get("camera", {}).get("name", "top")
    renderer = FrameRenderer(scene, width, height, log["ee_des"], link_lengths=summary.get("link_lengths"),
                             camera=camera)
    rows = frame_indices(log["t"], fps)

    def frames():
        for row in rows:
            ghost_q = ghost_log["q"][min(row, ghost_log["q"].shape[0] - 1)] if ghost_log is not None else None
            yield renderer.frame_yuv420(log["q"][row], log["obstacle_pos"][row], frame_trace(log, row),
                                        frame_caption(log, row), ghost_q=ghost_q)

    try:
        return write_video(video_path, frames(), rows.size, width, height, fps, progress=progress)
    finally:
        renderer.close()
