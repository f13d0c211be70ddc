"""Plain arrays at the boundary of compiled code: the layout of a block's parameter and state
arrays, and inputs converted once to float64 with their shape checked."""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.errors import ParameterError

__all__ = ["Layout", "float_array", "require_sample", "writable"]


class Layout:
    """Consecutive offsets into one float64 array: ``o = layout.add(n)`` reserves n floats
    at offset o; ``layout.size`` is the array's length."""

    def __init__(self) -> None:
        self.size = 0

    def add(self, n: int) -> int:
        o = self.size
        self.size += n
        return o


#: what an array of these kinds holds is not a measurement in SI units (numpy would convert
#: true to 1.0, "1.2" to 1.2, a complex number to its real part, a date to its day count)
_NOT_NUMBERS = {"b": "must be numeric (true/false is not a number)",
                "c": "must be real (numpy would drop the imaginary part)",
                "U": "must be numeric (text is not a number)",
                "S": "must be numeric (bytes are not a number)",
                "M": "must be numeric (a date is not a number)",
                "m": "must be numeric (a time span is not a number in SI units)",
                "V": "must be numeric (a record is not a number)"}


def float_array(key: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``value`` as a C-contiguous float64 array of ``shape`` (no copy when it already is);
    anything else is a ParameterError (a ValueError) naming ``key``: compiled code never
    reads past an array, and never compiles a new version for another dtype. Integers and
    floats of any width are converted; booleans, complex numbers, text, dates, records and
    masked entries are refused (numpy would convert them to numbers silently)."""
    if not (isinstance(value, np.ndarray) and value.dtype.kind == "f"
            and not isinstance(value, np.ma.MaskedArray)):
        _check_numbers(key, value)
    try:
        arr = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(key, "must be numeric", value) from None
    if arr.shape != shape:
        raise ParameterError(key, f"must have shape {shape}, has shape {np.shape(value)}")
    return arr


def _check_numbers(key: str, value: object) -> None:
    """Refuse what numpy would turn into numbers that are not the ones meant."""
    if np.ma.isMaskedArray(value) and np.ma.is_masked(value):
        raise ParameterError(key, "has masked entries (a missing reading is not a number)",
                             value)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(key, "must be numeric", value) from None
    kind = raw.dtype.kind
    if kind in _NOT_NUMBERS:
        raise ParameterError(key, _NOT_NUMBERS[kind], value)
    if kind == "O" or isinstance(value, list | tuple):  # [True, 1.0] is a float64 array
        for x in raw.flat if kind == "O" else _flat(cast(list, value)):
            if x is None:  # a missing reading: NaN, which a block refuses as a sample
                continue
            if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.number) \
                    or isinstance(x, complex | np.complexfloating):
                raise ParameterError(key, "must be numeric", value)


def _flat(value: list | tuple) -> list:
    """The leaves of a (nested) list, for a small one (a vector or a 3x3 matrix)."""
    out: list = []
    stack: list = [value]
    while stack and len(out) <= 1000:
        v = stack.pop()
        if isinstance(v, list | tuple):
            stack.extend(v)
        else:
            out.append(v)
    return out


def writable(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a``, or a copy of it when it is read-only: to numba a read-only array is another
    type, and a compiled kernel would be compiled again for it."""
    return a if a.flags.writeable else a.copy()


def require_sample(*named: tuple[str, NDArray[np.float64], float]) -> None:
    """Refuse a sample with a value that is not finite or beyond its bound (key, array,
    bound), naming it: a block's state would hold the NaN (or the overflow) from then on."""
    for key, a, bound in named:
        if not float(np.abs(a).max()) <= bound:  # False for NaN
            raise ParameterError(key, f"must be finite and within +-{bound:g} (a NaN, inf or "
                                 "absurd value stays in the block's state)", a)
