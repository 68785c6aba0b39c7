"""A monotonic clock for compiled code: ``clock_gettime`` of the C library, by name."""

from __future__ import annotations

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["monotonic"]

_clock_gettime = types.ExternalFunction("clock_gettime", types.int32(types.int32, types.voidptr))


@intrinsic
def _address(typingctx, arr):
    """The data pointer of a contiguous array as a ``void*``."""
    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.bitcast(ary.data, cgutils.voidptr_t)
    return types.voidptr(arr), codegen


@njit(cache=True)
def monotonic(clock_id, ts):
    """The clock ``clock_id`` (Python's ``time.CLOCK_MONOTONIC``) in seconds; ``ts`` is two int64
    of scratch (the C ``timespec``)."""
    _clock_gettime(clock_id, _address(ts))
    return ts[0] + 1e-9 * ts[1]
