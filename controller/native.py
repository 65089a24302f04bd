"""Calling C functions by address from compiled (numba) code.

A few per-step calls into C libraries (DAQP here, MuJoCo in ``sim``) cost far less from inside a compiled kernel
than through their Python wrappers. The kernels take the function's address as an ordinary integer argument,
never as a compile-time constant, so that their compiled code stays valid, and cacheable, across processes.
"""

from __future__ import annotations

import ctypes

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

POINTER = ir.IntType(8).as_pointer()


def address(library: ctypes.CDLL, name: str) -> int:
    """The address of the function ``name`` in a loaded library."""
    return ctypes.cast(getattr(library, name), ctypes.c_void_p).value


@intrinsic
def call_void2(typingctx, function, a, b):  # pragma: no cover - compiled
    """In compiled code: ``function(a, b)`` for a C function ``void f(void*, void*)``; ``a, b`` are addresses."""
    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.VoidType(), [POINTER, POINTER])
        target = builder.inttoptr(args[0], kind.as_pointer())
        builder.call(target, [builder.inttoptr(args[1], POINTER), builder.inttoptr(args[2], POINTER)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def call_int3(typingctx, function, a, b, c):  # pragma: no cover - compiled
    """In compiled code: ``function(a, b, c)`` for a C function ``int f(void*, void*, void*)``."""
    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.IntType(32), [POINTER, POINTER, POINTER])
        target = builder.inttoptr(args[0], kind.as_pointer())
        return builder.call(target, [builder.inttoptr(value, POINTER) for value in args[1:]])

    return types.int32(types.int64, types.int64, types.int64, types.int64), codegen
