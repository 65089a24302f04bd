"""Off-screen rendering of runs to MP4: the arm, obstacles, safety discs, desired and traced tip paths, a caption.

Four parts, each importable alone: :mod:`.gl` (GL set-up), :mod:`.frames` (frames by GL), :mod:`.overlay` (what is
drawn over them), :mod:`.encoding` (video checks and ffmpeg); :mod:`.video` renders a log with them. The names
below load their module on first use, so that ``from armsim.sim.render import check_video_request`` does not
import the frame code.
"""

from __future__ import annotations

import importlib

_HOMES = {
    "GL_BACKENDS": "gl", "RenderError": "gl", "check_gl_environment": "gl", "make_renderer": "gl",
    "gl_max_size": "gl",
    "FrameRenderer": "frames", "frame_indices": "frames", "obstacles_from_summary": "frames",
    "frame_caption": "overlay", "frame_trace": "overlay",
    "ENCODER_OPTIONS": "encoding", "MAX_FPS": "encoding", "H264_MAX_MACROBLOCKS": "encoding",
    "H264_MAX_SIDE": "encoding", "check_video_size": "encoding", "check_writable_folder": "encoding",
    "check_video_request": "encoding",
    "render_log": "video", "render_arm_run": "arm_video",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name in _HOMES:
        return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
