"""Borrowed array views: numba arrays that skip reference counting.

numba reference-counts every array inside a tuple each time the tuple is passed
to a function or unpacked (an atomic add and subtract per array). With the
instance and the search state passed as named tuples of ~20 arrays, that was
half the local search's time on multi-vehicle instances (perf: 48 % in two
instructions, NRT_incref and NRT_decref). A view without a meminfo is not
counted, so the kernels group borrowed views, which cost nothing to pass.

The caller must keep the owning arrays alive while the views are in use: views
are made in `planner.seq.entry` from the arguments (alive for the whole call) or
from arrays it keeps alive with `keep_alive` after the work is done; no view is
ever returned.
"""

from __future__ import annotations

from typing import Any

import numba as nb
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def _borrowed(typingctx, arr):  # type: ignore[no-untyped-def]
    """A view of `arr` without its meminfo (not reference-counted)."""

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        ary = context.make_array(arr)(context, builder, args[0])
        ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
        ary.parent = cgutils.get_null_value(ary.parent.type)
        return ary._getvalue()

    return arr(arr), codegen


borrowed: Any = _borrowed  # called from compiled code as borrowed(arr); untyped for mypy


@nb.njit(cache=True)
def keep_alive(owner):  # type: ignore[no-untyped-def]
    """A use of `owner` (an array or a tuple of them): numba releases a value after
    its last use, so the views borrowed from it stay valid up to this call."""
    return 0


__all__ = ["borrowed", "keep_alive"]
