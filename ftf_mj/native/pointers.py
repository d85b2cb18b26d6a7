"""Typed views of raw addresses inside numba code (the one place that casts integers to pointers).

A plugin callback receives ``mjModel*`` / ``mjData*`` as integers; ``f64`` / ``i32`` /
``i64`` turn an address into an array view of ``n`` elements, ``load_f64`` ... read one word.
"""

from __future__ import annotations

import numba
from numba import types
from numba.extending import intrinsic


def _pointer_intrinsic(element):
    pointer = types.CPointer(element)

    @intrinsic
    def cast(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return pointer(types.intp), codegen

    return cast


as_f64_pointer = _pointer_intrinsic(types.float64)
as_i32_pointer = _pointer_intrinsic(types.int32)
as_i64_pointer = _pointer_intrinsic(types.int64)


@numba.njit(cache=True, inline="always")
def f64(address, n):
    """float64 array view of ``n`` elements at ``address``."""
    return numba.carray(as_f64_pointer(address), n)


@numba.njit(cache=True, inline="always")
def i32(address, n):
    """int32 array view of ``n`` elements at ``address``."""
    return numba.carray(as_i32_pointer(address), n)


@numba.njit(cache=True, inline="always")
def load_i64(address):
    """The 64-bit word at ``address`` (a pointer field of a MuJoCo struct)."""
    return as_i64_pointer(address)[0]


@numba.njit(cache=True, inline="always")
def load_i32(address):
    """The 32-bit int at ``address`` (a size field of a MuJoCo struct)."""
    return as_i32_pointer(address)[0]


@numba.njit(cache=True, inline="always")
def load_f64(address):
    """The double at ``address`` (e.g. ``mjData.time``)."""
    return as_f64_pointer(address)[0]


@numba.njit(cache=True, inline="always")
def i64(address, n):
    """int64 array view of ``n`` elements at ``address`` (e.g. ``mjData.plugin_data``)."""
    return numba.carray(as_i64_pointer(address), n)
