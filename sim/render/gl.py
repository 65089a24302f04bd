"""GL set-up for off-screen rendering: which ``MUJOCO_GL`` backends work, a ``mujoco.Renderer`` with the EGL to
OSMesa fallback, and the GL's largest buffer. MuJoCo is imported only when a renderer is asked for."""

from __future__ import annotations

import os

import numpy as np

import armsim.sim
from armsim.controller.errors import ArmSimError
from armsim.sim import DEFAULT_GL

#: Values of MUJOCO_GL this project can render with (MuJoCo refuses any other value at import).
GL_BACKENDS = ("egl", "osmesa", "glx", "glfw")
_INSTALL_HINT = ("off-screen rendering needs Mesa's EGL (Debian: apt install libegl1 libgl1-mesa-dri) with "
                 "MUJOCO_GL=egl, or OSMesa (apt install libosmesa6) with MUJOCO_GL=osmesa")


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


def gl_max_size(renderer) -> int | None:
    """The largest off-screen buffer side [px] of the renderer's GL, or None where it cannot be asked."""
    try:
        from OpenGL.GL import GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS, glGetIntegerv

        if renderer._gl_context is not None:  # not public API of mujoco.Renderer (MuJoCo 4.0): guarded
            renderer._gl_context.make_current()
        return int(min(int(glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE)), *np.ravel(glGetIntegerv(GL_MAX_VIEWPORT_DIMS))))
    except Exception:  # noqa: BLE001 - another MuJoCo or GL: the renderer itself is the check
        return None


