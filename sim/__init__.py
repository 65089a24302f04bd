"""Simulation around the controller: scenarios, the closed loop, MuJoCo physics, logs, command line.

Importing any module of this package sets the off-screen GL default before MuJoCo can be imported through it:
MuJoCo reads ``MUJOCO_GL`` once, at its own import, and without it picks GLFW, which needs a display (on a
headless machine the first renderer then aborts the interpreter). This is the one place that default is set.
"""

import os as _os
import sys as _sys

#: The GL backend used when ``MUJOCO_GL`` is not set: Mesa's EGL renders off-screen without a display or GPU.
DEFAULT_GL = "egl"

#: True when MuJoCo was imported before this package with no ``MUJOCO_GL``: it chose GLFW, too late to change;
#: the renderer then refuses in one line instead of letting GLFW abort the interpreter without a display.
GL_CHOSEN_TOO_LATE = "mujoco" in _sys.modules and "MUJOCO_GL" not in _os.environ
_os.environ.setdefault("MUJOCO_GL", DEFAULT_GL)
# Mesa's software rasterizer (llvmpipe) in the calling thread: its worker threads would compete with the video
# encoder (ffmpeg) for this project's two cores, and cost more than they gain on these small frames.
_os.environ.setdefault("LP_NUM_THREADS", "0")

# The compiled kernels' cache, one folder per source version (armsim.controller.kernel_cache), set before any
# module of this package defines a kernel.
import armsim.controller  # noqa: E402, F401
