"""Frames of a run: the arm, obstacles and safety discs by GL, the desired and traced tip paths and the caption
stamped over them, as RGB or as the encoder's YUV 4:2:0."""

from __future__ import annotations

import numpy as np

from armsim.controller import PlanarChain
from armsim.controller.errors import ArmSimError
from armsim.sim.pixels import OPAQUE, pack_rgb, rgb_to_rgba, rgba_to_rgb, rgba_to_yuv420, stroke_into
from armsim.sim.render.gl import make_renderer
from armsim.sim.render.overlay import _Caption, _polyline
from armsim.sim.scenarios import LinearMotion, Obstacle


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

    def __init__(self, scene, width: int, height: int, desired_path: np.ndarray, link_lengths=None,
                 camera: str = "top"):
        import mujoco

        self.mujoco = mujoco
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.camera = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera < 0 and camera != "top":
            raise ArmSimError(f"camera {camera!r}: the scene has no camera of that name")
        self.renderer = make_renderer(self.model, width, height)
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
        data.qpos[self.model.jnt_qposadr[scene.joints]] = q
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


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Log rows of the video frames: one every ``1/fps`` s from t = 0 to the end (duration x fps + 1 frames)."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    n_frames = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return np.minimum(np.round(np.arange(n_frames) / fps / dt).astype(int), t.size - 1)


def obstacles_from_summary(summary: dict, log: dict):
    """Scene obstacles of a run, rebuilt from its summary (radius, kind) and log (positions)."""

    start = log["obstacle_pos"][0] if log["obstacle_pos"].size else np.zeros((0, 2))
    return tuple(Obstacle(LinearMotion(tuple(start[k])), radius=spec["radius"], solid=spec["kind"] == "solid",
                          name=spec["name"])
                 for k, spec in enumerate(summary["obstacles"]))


