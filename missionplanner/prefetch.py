"""A software prefetch for numba kernels: ``prefetch(array, i)`` asks the CPU for the cache line of
``array[i]`` (a 1-D array) or ``array[i, 0]`` (a 2-D one) without waiting for it (LLVM's
``llvm.prefetch``: read, high temporal locality, data cache). Nothing is read or written; an index
outside the array is the caller's to avoid.

The compiled kernels read lattices whose neighbours along x lie a whole plane apart, which the
hardware prefetchers do not follow: `missionplanner.objectives.kernels.read_maps` prefetches the
cell of a sample a few ahead, `missionplanner.gridsearch`'s A* the columns of the nodes it will
take from its queue next.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir  # type: ignore[import-untyped]  # numba's own dependency, no stubs
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["prefetch"]


def _prefetch_typing(typingctx: Any, array: Any, index: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        at = [args[1]] + [context.get_constant(types.intp, 0)] * (signature.args[0].ndim - 1)
        ptr = cgutils.get_item_pointer(context, builder, signature.args[0], ary, at, wraparound=False)
        i8p, i32 = ir.PointerType(ir.IntType(8)), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        # read, high temporal locality, data cache
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    if not isinstance(array, types.Array) or array.ndim not in (1, 2) or not isinstance(index, types.Integer):
        return None
    return types.void(array, index), codegen


prefetch: Any = intrinsic(_prefetch_typing)
prefetch.__doc__ = """``prefetch(array, i)`` inside a numba kernel: fetch the cache line of ``array[i]`` (1-D) or
``array[i, 0]`` (2-D) ahead of its use; returns nothing.

Examples
--------
A sum that asks for the line 8 elements ahead of the one it adds (the result is the plain sum):

>>> import numba
>>> import numpy as np
>>> @numba.njit
... def total(a):
...     s = 0.0
...     for i in range(a.size):
...         if i + 8 < a.size:
...             prefetch(a, i + 8)
...         s += a[i]
...     return s
>>> total(np.arange(100.0))
4950.0
"""
# doctest does not look into an intrinsic object: its example is collected from here
__test__ = {"prefetch": prefetch.__doc__}
