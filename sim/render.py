"""Off-screen rendering of runs to MP4: the arm, obstacles, safety discs, desired and traced tip paths, a caption.

Frames are rendered from a run's log (the same function serves ``armsim run --video`` and ``armsim render``, so
both give the same frames), at video rate, not every control step.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import armsim.sim
from armsim.controller.errors import ArmSimError
from armsim.sim import DEFAULT_GL
from armsim.sim.pixels import OPAQUE, pack_rgb, rgb_to_rgba, rgba_to_rgb, rgba_to_yuv420, stroke_into

#: Values of MUJOCO_GL this project can render with (MuJoCo refuses any other value at import).
GL_BACKENDS = ("egl", "osmesa", "glx", "glfw")
_INSTALL_HINT = ("off-screen rendering needs Mesa's EGL (Debian: apt install libegl1 libgl1-mesa-dri) with "
                 "MUJOCO_GL=egl, or OSMesa (apt install libosmesa6) with MUJOCO_GL=osmesa")


#: ffmpeg's H.264 settings: the fastest preset, constant quality. Frames go in as YUV 4:2:0 (converted by
#: sim.pixels), the pixel format every player reads, and come out in it unconverted.
ENCODER_OPTIONS = ["-preset", "ultrafast", "-crf", "23"]


class RenderError(ArmSimError):
    """Off-screen rendering is not available, or a video cannot be written."""


def check_gl_environment() -> str:
    """Refuse a ``MUJOCO_GL`` that MuJoCo cannot use (its default, ``egl``, is set by importing ``armsim.sim``),
    in one clear line, before MuJoCo is imported."""
    value = os.environ.setdefault("MUJOCO_GL", DEFAULT_GL).strip().lower()  # set on import of armsim.sim
    if value not in GL_BACKENDS:
        raise RenderError(f"MUJOCO_GL={os.environ['MUJOCO_GL']!r} is not a rendering backend "
                          f"(allowed: {', '.join(GL_BACKENDS)}); {_INSTALL_HINT}")
    try:
        import mujoco  # noqa: F401 - MuJoCo loads the GL backend MUJOCO_GL names at import (OSMesa's, say)
    except Exception as error:  # noqa: BLE001 - a missing GL library surfaces as any error of PyOpenGL's
        detail = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise RenderError(f"MuJoCo cannot load MUJOCO_GL={value} ({detail}); {_INSTALL_HINT}") from None
    if armsim.sim.GL_CHOSEN_TOO_LATE:
        raise RenderError("MuJoCo was imported before armsim.sim with MUJOCO_GL unset, so it chose GLFW, which needs a "
                          "display; import armsim.sim before mujoco, or set MUJOCO_GL=egl")
    return value


def make_renderer(model, width: int, height: int):
    """A ``mujoco.Renderer``; falls back from EGL to OSMesa; one clear error if neither loads."""
    check_gl_environment()
    import mujoco

    # The off-screen buffer exactly the frame's size: GL clears the whole buffer every frame, and under software GL
    # a larger one (the scene asks 1280x960 for interactive use) costs in proportion, about 1 ms at 4x the pixels.
    model.vis.global_.offwidth, model.vis.global_.offheight = width, height
    # Fast settings for software GL (llvmpipe): no multisampling, no shadows, coarser tessellation.
    model.vis.quality.offsamples = 0
    model.vis.quality.shadowsize = 0
    model.vis.quality.numslices = 12
    model.vis.quality.numstacks = 8
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as first:  # noqa: BLE001 - any GL failure becomes the fallback or one clear error
        first_error = str(first).strip().splitlines()[0] if str(first).strip() else type(first).__name__
    try:
        from mujoco import osmesa
        from mujoco.rendering.classic import gl_context

        gl_context.GLContext = osmesa.GLContext
        return mujoco.Renderer(model, height=height, width=width)
    except Exception:  # noqa: BLE001
        raise RenderError(f"cannot render off-screen (MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {first_error}; "
                          f"OSMesa fallback failed too); {_INSTALL_HINT}") from None


def _polyline(points: np.ndarray, max_segments: int) -> np.ndarray:
    """At most ``max_segments + 1`` points of a path, evenly picked (first and last kept)."""
    if len(points) <= max_segments + 1:
        return points
    index = np.unique(np.linspace(0, len(points) - 1, max_segments + 1).round().astype(int))
    return points[index]


class FrameRenderer:
    """Renders frames of one scene.

    Args:
        scene: the compiled scene (obstacles as mocap bodies).
        width, height: frame size [px].
        desired_path: (M, 2) the desired tip path to draw [m].
        link_lengths: link lengths of the arm [m] (for the ghost arm of ``compare``).
    """

    GHOST_RGBA = np.array([0.8, 0.8, 0.85, 0.35], dtype=np.float32)
    DESIRED_RGB = (70, 210, 100)
    TRACE_RGB = (235, 60, 170)
    #: A geom group the frames never show (the floor is moved there, see below).
    HIDDEN_GROUP = 5

    def __init__(self, scene, width: int, height: int, desired_path: np.ndarray, link_lengths=None):
        import mujoco

        self.mujoco = mujoco
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.renderer = make_renderer(self.model, width, height)
        self.camera = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
        if self.camera < 0:
            self.camera = -1
        self.option = mujoco.MjvOption()
        self.option.geomgroup[3] = 1  # collision capsules are the links' visible shape
        # Under software GL (llvmpipe) the floor, a lit plane over every pixel, costs more than the rest of the
        # frame together (about 3 of 5 ms at 640x480): the frames show the arm on the plain dark background.
        floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        if floor >= 0:
            self.model.geom_group[floor] = self.HIDDEN_GROUP
        self.option.geomgroup[self.HIDDEN_GROUP] = 0
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_FOG, mujoco.mjtRndFlag.mjRND_HAZE):
            self.renderer.scene.flags[flag] = 0
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera pose, so that project() works before any frame
        self.link_lengths = None if link_lengths is None else np.asarray(link_lengths, dtype=float)
        self.width, self.height = width, height
        #: The frame being composed: GL's RGBA words, bottom row first (see sim.pixels).
        self.pixels = np.zeros((height, width), dtype=np.uint32)
        self._read_back = self._direct_read_back()
        # The paths are stamped onto each frame as precomputed pixel sets: the desired path once, the traced tip
        # path growing by the segments each new frame adds.
        self.desired = _polyline(np.asarray(desired_path), 400)
        seen = np.zeros((height, width), dtype=np.bool_)
        self._desired_pixels = self._stroke(self.project(self.desired), seen)
        self._trace_seen = np.zeros_like(seen)
        self._trace_pixels = np.empty(height * width, dtype=np.int64)
        self._trace_count = self._trace_points = 0
        self._desired_word, self._trace_word = pack_rgb(self.DESIRED_RGB), pack_rgb(self.TRACE_RGB)
        self._caption = _Caption(max(12, self.height // 30))

    def close(self) -> None:
        self.renderer.close()

    def _add_ghost_arm(self, q: np.ndarray) -> None:
        from armsim.controller import PlanarChain

        mujoco, scn = self.mujoco, self.renderer.scene
        points = PlanarChain(self.link_lengths).state(q, np.zeros_like(q)).points
        z = self.scene.plane_z
        radius = float(self.scene.link_radius.max())
        eye = np.eye(3).ravel()
        for a, b in zip(points[:-1], points[1:], strict=True):
            if scn.ngeom >= scn.maxgeom:
                return
            geom = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), eye, self.GHOST_RGBA)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.array([a[0], a[1], z]),
                                 np.array([b[0], b[1], z]))
            scn.ngeom += 1

    def _direct_read_back(self):
        """Render and read back as RGBA through the renderer's own MuJoCo context, or None.

        ``mujoco.Renderer.render`` reads RGB, which Mesa converts pixel by pixel, and flips the rows in a copy: about
        0.3 ms a frame at 640x480 where reading RGBA as GL stores it takes 0.07. The direct path uses the renderer's
        context and viewport, attributes of ``mujoco.Renderer`` that are not public API (as in MuJoCo 4.0, tested
        here), and is kept only if its picture equals ``render()``'s, bit for bit, on this machine; otherwise every
        frame goes through ``render()``.
        """
        mujoco, renderer, pixels = self.mujoco, self.renderer, self.pixels
        try:
            import ctypes

            from OpenGL.raw.GL.VERSION.GL_1_0 import GL_RGBA, GL_UNSIGNED_BYTE, glReadPixels

            rect, context, gl_context = renderer._rect, renderer._mjr_context, renderer._gl_context
            scene = renderer.scene
        except Exception:  # noqa: BLE001 - another MuJoCo or no PyOpenGL: the public path
            return None
        # The unwrapped GL call, into the buffer's memory (PyOpenGL's array wrapper mishandles a uint32 array).
        address = pixels.ctypes.data_as(ctypes.c_void_p)

        def read_back() -> None:
            if gl_context is not None:
                gl_context.make_current()
            mujoco.mjr_render(rect, scene, context)
            glReadPixels(0, 0, self.width, self.height, GL_RGBA, GL_UNSIGNED_BYTE, address)

        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.option)
        try:
            read_back()
            direct = rgba_to_rgb(pixels)
        except Exception:  # noqa: BLE001
            return None
        return read_back if np.array_equal(direct, self.renderer.render()) else None

    def project(self, points: np.ndarray) -> np.ndarray:
        """(M, 2) pixel coordinates of points in the arm's plane, through the camera's pinhole."""
        data = self.data
        if self.camera < 0:  # free camera: no fixed projection to draw paths with
            return np.zeros((0, 2))
        rotation = data.cam_xmat[self.camera].reshape(3, 3)  # columns: camera x, y, z axes in the world
        world = np.column_stack([points, np.full(len(points), self.scene.plane_z)])
        local = (world - data.cam_xpos[self.camera]) @ rotation  # (M, 3) in the camera frame
        focal = 0.5 * self.height / np.tan(np.radians(self.model.cam_fovy[self.camera]) / 2)
        depth = -local[:, 2]
        return np.column_stack([0.5 * self.width + focal * local[:, 0] / depth,
                                0.5 * self.height - focal * local[:, 1] / depth])

    def _stroke(self, pixels: np.ndarray, seen: np.ndarray) -> np.ndarray:
        """Indices into the flattened frame of a 2 px polyline through ``pixels`` (M, 2), not in ``seen`` yet."""
        out = np.empty(self.height * self.width, dtype=np.int64)
        count = stroke_into(np.ascontiguousarray(pixels, dtype=float), 2, seen, out, 0)
        return out[:count].copy()

    def _extend_trace(self, trace: np.ndarray) -> None:
        """Add the segments of ``trace`` not stamped yet (a shorter trace starts over)."""
        if len(trace) < self._trace_points:
            self._trace_seen[:] = False
            self._trace_count = self._trace_points = 0
        if len(trace) > max(self._trace_points, 1):
            self._trace_count = stroke_into(self.project(trace[max(self._trace_points - 1, 0):]), 2,
                                            self._trace_seen, self._trace_pixels, self._trace_count)
            self._trace_points = len(trace)

    def draw(self, q: np.ndarray, obstacle_pos: np.ndarray, ghost_q: np.ndarray | None = None) -> None:
        """Render the scene by GL at ``q``, the obstacles at ``obstacle_pos``, into :attr:`pixels`."""
        mujoco, data, scene = self.mujoco, self.data, self.scene
        data.qpos[scene.joint_qpos] = q
        if len(obstacle_pos):
            data.mocap_pos[scene.obstacle_mocap, :2] = obstacle_pos
            data.mocap_pos[scene.obstacle_mocap, 2] = scene.plane_z
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)  # camera and light poses (not part of mj_kinematics)
        self.renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        if ghost_q is not None and self.link_lengths is not None:
            self._add_ghost_arm(ghost_q)
        if self._read_back is not None:
            self._read_back()
        else:
            rgb_to_rgba(self.renderer.render(), self.pixels)

    def picture(self, q: np.ndarray, obstacle_pos: np.ndarray, ghost_q: np.ndarray | None = None) -> np.ndarray:
        """The scene rendered by GL (no paths, no caption): (height, width, 3) uint8 RGB."""
        self.draw(q, obstacle_pos, ghost_q)
        return rgba_to_rgb(self.pixels)

    def compose(self, q: np.ndarray, obstacle_pos: np.ndarray, trace: np.ndarray, caption: str,
                ghost_q: np.ndarray | None = None) -> np.ndarray:
        """One frame into :attr:`pixels` (returned): the picture, the desired path and the traced tip path in the
        camera's projection, the caption. ``trace`` is the tip path so far (successive frames extend it)."""
        self.draw(q, obstacle_pos, ghost_q)
        flat = self.pixels.reshape(-1)
        flat[self._desired_pixels] = self._desired_word
        self._extend_trace(trace)
        flat[self._trace_pixels[:self._trace_count]] = self._trace_word
        top, left, gray = self._caption.box(caption, self.height, self.width)
        # The caption's rows, bottom row first like the buffer.
        self.pixels[self.height - top - gray.shape[0]:self.height - top, left:left + gray.shape[1]] = \
            gray[::-1].astype(np.uint32) * np.uint32(0x010101) | OPAQUE
        return self.pixels

    def frame(self, q: np.ndarray, obstacle_pos: np.ndarray, trace: np.ndarray, caption: str,
              ghost_q: np.ndarray | None = None) -> np.ndarray:
        """One frame as a new (height, width, 3) uint8 RGB image (see :meth:`compose`)."""
        return rgba_to_rgb(self.compose(q, obstacle_pos, trace, caption, ghost_q))

    def frame_yuv420(self, q: np.ndarray, obstacle_pos: np.ndarray, trace: np.ndarray, caption: str,
                     ghost_q: np.ndarray | None = None) -> np.ndarray:
        """One frame as a new planar YUV 4:2:0 buffer, the encoder's input (see :meth:`compose`)."""
        out = np.empty(self.height * self.width * 3 // 2, dtype=np.uint8)
        rgba_to_yuv420(self.compose(q, obstacle_pos, trace, caption, ghost_q), out)
        return out


class _Caption:
    """One-line captions, dark on a white box in the top-left corner, set from cached glyphs: laying text out with
    FreeType for every frame costs about half a millisecond, a sixth of the whole frame."""

    MARGIN = (8, 6)  # text origin in the frame [px]

    def __init__(self, size: int):
        self.font = _font(size)
        ascent, descent = self.font.getmetrics()
        self.line = ascent + descent
        self.glyphs: dict[str, tuple[np.ndarray, float]] = {}

    def _glyph(self, char: str) -> tuple[np.ndarray, float]:
        from PIL import Image, ImageDraw

        if char not in self.glyphs:
            advance = float(self.font.getlength(char))
            canvas = Image.new("L", (int(np.ceil(advance)) + 2 * self.line // 3 + 1, self.line))
            ImageDraw.Draw(canvas).text((0, 0), char, fill=235, font=self.font)
            self.glyphs[char] = (np.asarray(canvas), advance)
        return self.glyphs[char]

    def box(self, text: str, height: int, width: int) -> tuple[int, int, np.ndarray]:
        """The caption's box in a ``height`` x ``width`` frame: its top row, left column, and gray levels (rows top
        first)."""
        x0, y0 = self.MARGIN
        glyphs = [self._glyph(char) for char in text]
        extent = int(np.ceil(sum(advance for _, advance in glyphs)))
        bottom, right = min(y0 + self.line + 3, height), min(x0 + extent + 4, width)
        ink = np.zeros((bottom - y0 + 3, right - x0 + 4 + 2 * self.line), dtype=np.uint8)
        pen = 4.0
        for mask, advance in glyphs:
            left = int(round(pen))
            region = ink[3:3 + mask.shape[0], left:left + mask.shape[1]]
            np.maximum(region, mask[: region.shape[0], : region.shape[1]], out=region)
            pen += advance
        top = y0 - 3
        return top, x0 - 4, 255 - ink[: bottom - top, : right - x0 + 4]


_FONTS: dict[int, object] = {}


def _font(size: int):
    from PIL import ImageFont

    if size not in _FONTS:
        try:
            _FONTS[size] = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1 has one bitmap size
            _FONTS[size] = ImageFont.load_default()
    return _FONTS[size]


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Log rows of the video frames: one every ``1/fps`` s from t = 0 to the end (duration x fps + 1 frames)."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    n_frames = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return np.minimum(np.round(np.arange(n_frames) / fps / dt).astype(int), t.size - 1)


def frame_caption(log: dict, row: int) -> str:
    """The caption of the frame at log row ``row``: time and current minimum distance."""
    distance = log["min_distance"][row]
    return f"t = {log['t'][row]:5.2f} s   min distance = " + (
        f"{distance * 1000:6.1f} mm" if np.isfinite(distance) else "n/a")


def frame_trace(log: dict, row: int) -> np.ndarray:
    """The traced tip path drawn in the frame at log row ``row``: the tip every 10 ms up to then."""
    step = max(1, int(round(0.01 / max(float(log["t"][1] - log["t"][0]), 1e-9)))) if log["t"].size > 1 else 1
    return log["ee"][: row + 1: step]


def obstacles_from_summary(summary: dict, log: dict):
    """Scene obstacles of a run, rebuilt from its summary (radius, kind) and log (positions)."""
    from armsim.sim.scenarios import LinearMotion, Obstacle

    start = log["obstacle_pos"][0] if log["obstacle_pos"].size else np.zeros((0, 2))
    return tuple(Obstacle(LinearMotion(tuple(start[k])), radius=spec["radius"], solid=spec["kind"] == "solid",
                          name=spec["name"])
                 for k, spec in enumerate(summary["obstacles"]))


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


def gl_max_size(renderer) -> int | None:
    """The largest off-screen buffer side [px] of the renderer's GL, or None where it cannot be asked."""
    try:
        from OpenGL.GL import GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS, glGetIntegerv

        if renderer._gl_context is not None:  # not public API of mujoco.Renderer (MuJoCo 4.0): guarded
            renderer._gl_context.make_current()
        return int(min(int(glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE)), *np.ravel(glGetIntegerv(GL_MAX_VIEWPORT_DIMS))))
    except Exception:  # noqa: BLE001 - another MuJoCo or GL: the renderer itself is the check
        return None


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
    """ffmpeg, through imageio-ffmpeg's binary and pipe, encoding planar YUV 4:2:0 frames to H.264 in an MP4."""

    def __init__(self, path: Path, width: int, height: int, fps: float):
        import imageio_ffmpeg

        self._frames = imageio_ffmpeg.write_frames(
            str(path), (width, height), pix_fmt_in="yuv420p", pix_fmt_out="yuv420p", fps=fps, codec="libx264",
            quality=None, macro_block_size=16, ffmpeg_log_level="error", output_params=ENCODER_OPTIONS)
        self._frames.send(None)  # starts ffmpeg

    def __call__(self, frame: np.ndarray) -> None:
        self._frames.send(frame)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._frames.close()  # ffmpeg finishes the file and exits


def render_log(log: dict, summary: dict, video_path, fps: float = 30.0, width: int = 640, height: int = 480,
               ghost_log: dict | None = None, scene_path=None, progress: bool = False) -> dict:
    """Render a run's log to an MP4 at ``video_path``; with ``ghost_log``, that run's arm as a translucent ghost.

    Written under a temporary name and renamed when complete (replacing a file already there; the command line
    refuses that without ``--force``): a failure leaves no partial MP4.

    Returns:
        ``{"frames", "fps", "width", "height", "render_seconds", "ms_per_frame"}``.
    """
    import time

    from armsim.sim.model import DEFAULT_SCENE, load_scene

    # GL is not probed here: the renderer below fails with the same clear error.
    video_path = check_video_request(video_path, fps, width, height, probe_gl=False, overwrite=True)
    params = summary.get("params", {})
    scene = load_scene(obstacles_from_summary(summary, log), scene_path or DEFAULT_SCENE,
                       params.get("safety_distance", 0.1))
    renderer = FrameRenderer(scene, width, height, log["ee_des"], link_lengths=summary.get("link_lengths"))
    rows = frame_indices(log["t"], fps)
    video_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = video_path.with_name(video_path.name + ".part.mp4")
    start = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=rows.size, unit="frame", desc=f"video {video_path.name}", leave=False)
    try:
        with _Encoder(tmp, width, height, fps) as encoder, _Background(encoder) as append:
            for row in rows:
                ghost_q = ghost_log["q"][min(row, ghost_log["q"].shape[0] - 1)] if ghost_log is not None else None
                # Encoded by ffmpeg, on the other core, while the next frame renders.
                append(renderer.frame_yuv420(log["q"][row], log["obstacle_pos"][row],
                                             frame_trace(log, row), frame_caption(log, row),
                                             ghost_q=ghost_q))
                if bar is not None:
                    bar.update(1)
        tmp.replace(video_path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        renderer.close()
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start
    return {"frames": int(rows.size), "fps": fps, "width": width, "height": height, "render_seconds": seconds,
            "ms_per_frame": 1000 * seconds / max(rows.size, 1)}
