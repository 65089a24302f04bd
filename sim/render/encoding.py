"""Video requests and encoding: the checks a run makes before any work (path, rate, H.264's sizes, a writable
folder, working GL), and ffmpeg's pipe fed from a background thread. The command line imports this module to
check ``--video`` before a run; nothing here imports the frame code or ffmpeg until a video is written."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from armsim.sim.render.gl import RenderError, check_gl_environment, gl_max_size, make_renderer

#: ffmpeg's H.264 settings: the fastest preset, constant quality. Frames go in as YUV 4:2:0 (converted by
#: sim.pixels), the pixel format every player reads, and come out in it unconverted.
ENCODER_OPTIONS = ["-preset", "ultrafast", "-crf", "23"]


#: The highest video frame rate [frames/s]: the log has one row per 1 ms control step, so a faster video would only
#: repeat rows (and a long run at 100,000 fps is millions of identical frames).
MAX_FPS = 1000.0
#: H.264's largest frame (level 6.2, the highest): 139,264 macroblocks of 16x16 px (8192x4320 is 138,240), and no
#: side longer than sqrt(8 x 139,264) = 1,055 macroblocks (16,880 px).
H264_MAX_MACROBLOCKS = 139_264
H264_MAX_SIDE = 1_055 * 16


def check_video_size(width: int, height: int) -> None:
    """Refuse a frame size H.264 cannot carry (before any GL is asked)."""
    if width < 16 or height < 16:
        raise RenderError(f"video size {width}x{height}: at least 16x16")
    if width % 16 or height % 16:
        raise RenderError(f"video size {width}x{height}: width and height must be multiples of 16 (H.264)")
    blocks = (width // 16) * (height // 16)
    if width > H264_MAX_SIDE or height > H264_MAX_SIDE or blocks > H264_MAX_MACROBLOCKS:
        raise RenderError(f"video size {width}x{height} ({blocks:,} macroblocks): H.264 carries at most "
                          f"{H264_MAX_MACROBLOCKS:,} macroblocks of 16x16 px a frame (e.g. 8192x4320), no side over "
                          f"{H264_MAX_SIDE} px")


def check_writable_folder(folder: Path, what: str) -> None:
    """Check that files can be written in ``folder``, creating it the way a run would, and leave nothing behind:
    the folders this check created are removed again."""
    folder = Path(folder)
    created = []
    try:
        for parent in reversed([folder, *folder.parents]):
            if not parent.exists():
                parent.mkdir()
                created.append(parent)
        probe = folder / f".armsim-write-check-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RenderError(f"{what}: folder {str(folder)!r} cannot be written ({exc.strerror or exc})") from None
    finally:
        for path in reversed(created):
            try:
                path.rmdir()
            except OSError:
                pass


def check_video_request(video_path, fps: float, width: int, height: int, probe_gl: bool = True,
                        overwrite: bool = False) -> Path:
    """Refuse a bad video request before any work: path (an existing file only with ``overwrite``; its folder
    writable), rate, size (H.264's limits, and with ``probe_gl`` this GL's), and (``probe_gl``) that off-screen GL
    works here."""
    if not (0 < fps <= MAX_FPS):
        raise RenderError(f"video fps={fps!r}: must be > 0 and at most {MAX_FPS:g} (the log has one row per 1 ms "
                          "control step; a faster video would only repeat rows)")
    check_video_size(width, height)
    video_path = Path(video_path)
    if video_path.suffix.lower() != ".mp4":
        raise RenderError(f"--video {str(video_path)!r} must end in .mp4")
    if video_path.is_dir():
        raise RenderError(f"--video {str(video_path)!r} is a folder; give the MP4's file name")
    if video_path.exists() and not overwrite:
        raise RenderError(f"--video {str(video_path)!r} already exists; pass --force to overwrite it")
    check_writable_folder(video_path.absolute().parent, f"--video {str(video_path)!r}")
    check_gl_environment()
    if probe_gl:
        import mujoco

        probe = make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16)
        try:
            limit = gl_max_size(probe)
        finally:
            probe.close()
        if limit is not None and max(width, height) > limit:
            raise RenderError(f"video size {width}x{height}: this GL ({os.environ.get('MUJOCO_GL')}) renders "
                              f"off-screen buffers of at most {limit}x{limit} px")
    return video_path


class _Background:
    """Calls ``function(item)`` for each item in a worker thread, in order, while the caller goes on (the pipe to
    ffmpeg releases the GIL). The first error is raised in the caller, at the next call or on leaving."""

    def __init__(self, function, depth: int = 2):
        import queue
        import threading

        self._function, self._error = function, None
        self._queue = queue.Queue(maxsize=depth)
        self._thread = threading.Thread(target=self._work, name="video-writer", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._function(item)
                except BaseException as error:  # noqa: BLE001 - handed to the caller
                    self._error = error

    def __call__(self, item) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(item)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._error is not None and exc[0] is None:
            raise self._error


class _Encoder:
    """ffmpeg, through imageio-ffmpeg's binary and pipe, encoding frames to H.264 in an MP4: planar YUV 4:2:0
    (``pixels="yuv420p"``) or packed RGB (``"rgb24"``)."""

    def __init__(self, path: Path, width: int, height: int, fps: float, pixels: str = "yuv420p"):
        import imageio_ffmpeg

        self._frames = imageio_ffmpeg.write_frames(
            str(path), (width, height), pix_fmt_in=pixels, pix_fmt_out="yuv420p", fps=fps, codec="libx264",
            quality=None, macro_block_size=16, ffmpeg_log_level="error", output_params=ENCODER_OPTIONS)
        self._frames.send(None)  # starts ffmpeg

    def __call__(self, frame: np.ndarray) -> None:
        self._frames.send(frame)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._frames.close()  # ffmpeg finishes the file and exits




def write_video(video_path, frames, count: int, width: int, height: int, fps: float, pixels: str = "yuv420p",
                progress: bool = False) -> dict:
    """The one writer of every video: the ``count`` frames that ``frames`` yields (rendered while ffmpeg encodes
    the one before on the other core) to an MP4 at ``video_path``, under a temporary name renamed when complete
    (replacing a file already there; the command line refuses that without ``--force``): a failure leaves no
    partial MP4. ``progress``: a progress bar over the frames.

    Returns:
        ``{"frames", "fps", "width", "height", "render_seconds", "ms_per_frame"}``.
    """
    import time

    video_path = Path(video_path)
    video_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = video_path.with_name(video_path.name + ".part.mp4")
    start = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=count, unit="frame", desc=f"video {video_path.name}", leave=False)
    try:
        with _Encoder(tmp, width, height, fps, pixels) as encoder, _Background(encoder) as append:
            for frame in frames:
                append(frame)
                if bar is not None:
                    bar.update(1)
        tmp.replace(video_path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start
    return {"frames": int(count), "fps": fps, "width": width, "height": height, "render_seconds": seconds,
            "ms_per_frame": 1000 * seconds / max(count, 1)}
