"""Subnormal numbers flushed to zero inside odv's control cycle.

A filter or an integrator whose input stops changing (a robot at rest with a constant encoder
reading and a zero velocity, a noise-free simulated sensor, a sensor stream stuck at one value)
decays towards zero through the subnormal range (below 2.2e-308), where x86 processors take
a microcode assist on every operation, and rounding there can hold the states in a limit
cycle instead of reaching zero. The control cycle then took four times as long (the SCARA's
2.5 us became 10 us) for as long as the robot stayed still: the jitter a real-time loop must
not have. Inside the cycle the processor is told to flush subnormal results to zero and to
read subnormal inputs as zero (MXCSR's FTZ and DAZ bits); the caller's mode is restored
before the cycle returns, so numpy, MuJoCo and Python outside it keep IEEE arithmetic.
Values below 2.2e-308 N, m or rad are not physics, so no result changes that matters.

``mode = flush_subnormals()`` sets the bits and returns the mode before; ``restore_mode(mode)``
puts it back. Both are compiled intrinsics (a few nanoseconds each), to be used in pairs in
compiled code, or from Python through :func:`flushed`. On processors other than x86-64 they
do nothing (the cycle is then as fast as its arithmetic lets it be at rest, not faster).
"""

from __future__ import annotations

import platform

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["flush_subnormals", "restore_mode", "flushed", "FTZ_DAZ", "SUPPORTED"]

#: MXCSR's flush-to-zero (bit 15) and denormals-are-zero (bit 6) bits
FTZ_DAZ = 0x8040
#: whether this processor's mode is set (x86-64); elsewhere the calls do nothing
SUPPORTED = platform.machine().lower() in ("x86_64", "amd64")

_I32 = ir.IntType(32)
_I8P = ir.IntType(8).as_pointer()


def _mxcsr_call(builder: ir.IRBuilder, name: str, slot: ir.Value) -> None:
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [_I8P]),
                                        name)
    builder.call(fn, [builder.bitcast(slot, _I8P)])


@intrinsic
def flush_subnormals(typingctx):
    """Set FTZ and DAZ; returns the mode before (an int32, for :func:`restore_mode`)."""

    def codegen(context, builder, signature, llargs):
        if not SUPPORTED:
            return ir.Constant(_I32, 0)
        slot = cgutils.alloca_once(builder, _I32)
        _mxcsr_call(builder, "llvm.x86.sse.stmxcsr", slot)
        old = builder.load(slot)
        builder.store(builder.or_(old, ir.Constant(_I32, FTZ_DAZ)), slot)
        _mxcsr_call(builder, "llvm.x86.sse.ldmxcsr", slot)
        return old

    return types.int32(), codegen


@intrinsic
def restore_mode(typingctx, mode):
    """Put back the mode :func:`flush_subnormals` returned."""
    if not isinstance(mode, types.Integer):
        return None

    def codegen(context, builder, signature, llargs):
        if SUPPORTED:
            slot = cgutils.alloca_once(builder, _I32)
            builder.store(builder.trunc(llargs[0], _I32)
                          if llargs[0].type.width > 32 else llargs[0], slot)
            _mxcsr_call(builder, "llvm.x86.sse.ldmxcsr", slot)
        return context.get_dummy_value()

    return types.void(mode), codegen


@njit(cache=True)
def _enter():  # compiled: numba types it
    return flush_subnormals()


@njit(cache=True)
def _leave(mode):
    restore_mode(mode)


@njit(cache=True)
def current_mode():
    """The mode now (MXCSR; 0 where not supported): for tests."""
    mode = flush_subnormals()
    restore_mode(mode)
    return mode


class flushed:  # noqa: N801 - used as a context manager, like a function
    """``with flushed(): ...``: Python code (several compiled calls) run with subnormals
    flushed, the mode restored on the way out whatever happens."""

    __slots__ = ("_mode",)

    def __enter__(self) -> None:
        self._mode = _enter()

    def __exit__(self, *exc: object) -> None:
        _leave(self._mode)
