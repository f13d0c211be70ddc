"""Calling C through addresses from compiled code: ``ccall(address, args)`` and ``f64_array``;
and arrays without reference counting for the hot loops: ``borrowed``.

numba types a ctypes function object anew at every call from Python (about 1 µs per
argument), and cannot cache machine code with an address frozen into it. These intrinsics take
the address as plain data instead, so a compiled kernel calls MuJoCo's C functions, and reads
and writes MuJoCo's ``mjData`` arrays, from an int64 array of addresses filled once when the
model is loaded (odv.robot.model). Arguments are int64 (pointers) or int32 (C ``int``), and
the call returns nothing: every MuJoCo function odv calls is ``void``.

numba counts references to every array with atomic instructions: each argument of a compiled
function and each view (``W[a:b]``) costs an atomic increment and decrement, and they were
about a quarter of a control cycle's time. ``borrowed(a)`` is the array ``a`` with no owner:
its views and calls count nothing. The entries of the hot loops (odv.cycle.cycle_step, the
closed loop) borrow their arguments, which the caller keeps alive for the call.
"""

from __future__ import annotations

from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["borrowed", "ccall", "f64_array", "i64_array"]


@intrinsic
def ccall(typingctx, address, args):
    """``ccall(address, (a, b, ...))``: call the void C function at ``address``."""
    if not isinstance(address, types.Integer) or not isinstance(args, types.BaseTuple):
        return None
    for t in args:
        if not isinstance(t, types.Integer):
            return None

    def codegen(context, builder, signature, llargs):
        addr, tup = llargs
        arg_types = [context.get_value_type(t) for t in signature.args[1]]
        fnty = ir.FunctionType(ir.VoidType(), arg_types)
        fn = builder.inttoptr(addr, fnty.as_pointer())
        values = [builder.extract_value(tup, i) for i in range(len(arg_types))]
        builder.call(fn, values)
        return context.get_dummy_value()

    return types.void(address, args), codegen


@intrinsic
def _f64_pointer(typingctx, address):
    if not isinstance(address, types.Integer):
        return None

    def codegen(context, builder, signature, llargs):
        return builder.inttoptr(llargs[0], ir.DoubleType().as_pointer())

    return types.CPointer(types.float64)(address), codegen


@njit(cache=True, inline="always")
def f64_array(address, n):
    """The ``n`` doubles at ``address`` as a 1-D array view (no copy)."""
    return carray(_f64_pointer(address), n)


@intrinsic
def _i64_pointer(typingctx, address):
    if not isinstance(address, types.Integer):
        return None

    def codegen(context, builder, signature, llargs):
        return builder.inttoptr(llargs[0], ir.IntType(64).as_pointer())

    return types.CPointer(types.int64)(address), codegen


@njit(cache=True, inline="always")
def i64_array(address, n):
    """The ``n`` 64-bit words at ``address`` (integers, or pointers such as a C function
    pointer variable) as a 1-D int64 array view (no copy)."""
    return carray(_i64_pointer(address), n)


def _borrow(context, builder, ty, value):
    src = context.make_array(ty)(context, builder, value)
    out = context.make_array(ty)(context, builder)
    for field in ("nitems", "itemsize", "data", "shape", "strides"):
        setattr(out, field, getattr(src, field))
    out.meminfo = cgutils.get_null_value(out.meminfo.type)
    out.parent = cgutils.get_null_value(out.parent.type)
    return out._getvalue()


@intrinsic
def borrowed(typingctx, a):
    """``borrowed(a)``: the array ``a`` (any type) without its owner, or a tuple of such
    arrays for a tuple of arrays: their views and the calls they are passed to count no
    references (module doc). Only for arrays a caller keeps alive for the whole call (the
    arguments of a compiled function): numba frees an array it allocated after its last use,
    whatever borrowed views of it remain."""
    if isinstance(a, types.Array):
        def codegen(context, builder, signature, llargs):
            return _borrow(context, builder, signature.args[0], llargs[0])

        return a(a), codegen
    if isinstance(a, types.BaseTuple) and all(isinstance(t, types.Array) for t in a):
        def codegen_tuple(context, builder, signature, llargs):
            tup = llargs[0]
            out = context.get_constant_undef(signature.return_type)
            for i, t in enumerate(signature.args[0]):
                v = _borrow(context, builder, t, builder.extract_value(tup, i))
                out = builder.insert_value(out, v, i)
            return out

        return a(a), codegen_tuple
    return None
