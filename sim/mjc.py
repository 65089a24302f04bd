"""MuJoCo's C functions, callable from compiled (numba) code.

The 1 ms loop calls MuJoCo a handful of times per step. Through the Python bindings each call costs far more than
the work it does, so the loop's compiled kernels call the same shared library the bindings use, on the raw
``mjModel*`` and ``mjData*`` of the bindings' objects (``model._address``, ``data._address``). Only functions whose
C signatures have been stable across MuJoCo 3 and 4 are used. ``tests/test_model.py`` checks the kernels against
the bindings. One difference: a MuJoCo *error* (not a warning; none of these functions raises one on a valid model
and data) inside a kernel cannot become a Python exception, and ends the process.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from armsim.controller.errors import ArmSimError
from armsim.controller.native import POINTER, address, call_void2


def _library_path() -> Path:
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(folder.glob(pattern))
        if found:
            return found[-1]
    raise ArmSimError(f"MuJoCo's shared library was not found next to its Python package in {folder}")


_LIB = ctypes.CDLL(str(_library_path()))

#: Indices into :data:`FUNCTIONS`.
STEP1, STEP2, KINEMATICS, COLLISION, GEOM_DISTANCE, COM_POS, COM_VEL, JAC, JAC_DOT, FORWARD = range(10)

#: Addresses of ``mj_step1``, ``mj_step2``, ``mj_kinematics``, ``mj_collision``, ``mj_comPos``, ``mj_comVel``,
#: ``mj_forward`` (each ``void f(const mjModel*, mjData*)``), ``mj_geomDistance`` (``mjtNum f(const mjModel*,
#: const mjData*, int geom1, int geom2, mjtNum distmax, mjtNum fromto[6])``), ``mj_jac`` and ``mj_jacDot`` (``void
#: f(const mjModel*, const mjData*, mjtNum* jacp, mjtNum* jacr, const mjtNum point[3], int body)``) in this process,
#: in the order of the indices above. The kernels take them as an argument (never as compile-time constants), so
#: that their compiled code can be cached across processes.
FUNCTIONS = np.array([address(_LIB, name) for name in (
    "mj_step1", "mj_step2", "mj_kinematics", "mj_collision", "mj_geomDistance", "mj_comPos", "mj_comVel", "mj_jac",
    "mj_jacDot", "mj_forward")], dtype=np.int64)


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """The raw ``mjModel*`` and ``mjData*`` of the bindings' objects, for the kernels."""
    return model._address, data._address


#: In compiled code: ``call(FUNCTIONS[STEP1], model, data)`` and the like.
call = call_void2


#: A reported distance of exactly zero whose nearest points are farther apart than this [m] is a false zero.
FALSE_ZERO_GAP = 1e-9


@njit(cache=True, inline="always")
def checked_distance(distance, fromto):  # pragma: no cover - compiled
    """``mj_geomDistance``'s ``distance`` checked against its nearest points ``fromto`` (6,): a false zero (exactly
    0.0 with the points apart, which MuJoCo has given for separated convex meshes: upstream issue 3383, fixed in
    the versions this project tests) is replaced by the points' distance; any other value is returned as it is."""
    if distance != 0.0:
        return distance
    g0, g1, g2 = fromto[0] - fromto[3], fromto[1] - fromto[4], fromto[2] - fromto[5]
    gap = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    return gap if gap > FALSE_ZERO_GAP else distance


@intrinsic
def geom_distance(typingctx, function, model, data, geom1, geom2, distmax, fromto):  # pragma: no cover
    """In compiled code: ``mj_geomDistance(model, data, geom1, geom2, distmax, fromto)``, ``fromto`` the address
    of 6 doubles; returns the surface distance [m]."""
    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.DoubleType(), [POINTER, POINTER, ir.IntType(32), ir.IntType(32),
                                                 ir.DoubleType(), POINTER])
        target = builder.inttoptr(args[0], kind.as_pointer())
        return builder.call(target, [builder.inttoptr(args[1], POINTER), builder.inttoptr(args[2], POINTER),
                                     args[3], args[4], args[5], builder.inttoptr(args[6], POINTER)])

    return types.float64(types.int64, types.int64, types.int64, types.int32, types.int32, types.float64,
                         types.int64), codegen


@intrinsic
def jacobian(typingctx, function, model, data, jacp, jacr, point, body):  # pragma: no cover
    """In compiled code: ``mj_jac`` or ``mj_jacDot`` (``function``) of the point at the address ``point`` (3
    doubles) on ``body``, into the (3, nv) row-major arrays at the addresses ``jacp`` and ``jacr``."""
    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.VoidType(), [POINTER, POINTER, POINTER, POINTER, POINTER, ir.IntType(32)])
        target = builder.inttoptr(args[0], kind.as_pointer())
        builder.call(target, [builder.inttoptr(value, POINTER) for value in args[1:6]] + [args[6]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64, types.int64, types.int64,
                      types.int32), codegen
