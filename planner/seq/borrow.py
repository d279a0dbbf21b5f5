"""Borrowed array views, and kernels compiled without reference counting.

numba reference-counts every array each time it is passed to a function, read
from a tuple or struct, or bound to a variable. With the instance and the search
state as named tuples of ~20 arrays, that was half the local search's time on
multi-vehicle instances (perf: 48 % in NRT_incref and NRT_decref's atomics).
Three measures:

- a view without a meminfo (`borrowed`) is not counted: the atomic is skipped,
  but each count is still a call (NRT_incref is never inlined), ~20 per call of
  an operator;
- so the local search (`planner.seq.search`, `segments`, `routes`) and the ants
  (`construction.construct`) are compiled with
  ``@nb.njit(cache=True, _nrt=False)``, which emits no counts at all. Such a
  kernel may not allocate (no np.empty, no .copy(): scratch comes from
  `search.state.workspace`, `construction._new_ant`) nor read a StructRef, and may only call kernels
  compiled the same way (a counting kernel first compiled from inside one fails
  with "NRT required but not enabled"). Counting kernels may call it freely.
  On R101.50 this took the local search from 1.9x to ~1.4x the old
  single-function kernel's time (StructRefs instead of tuples: 2x);
- they are also ``forceinline`` (LLVM alwaysinline; numba passes the flag on to
  the kernels they call unless those set it): an operator's many small calls
  and its ~20 array arguments vanish into the driver's loops, as in the old
  single function. `search.state.refresh` and `search.driver.descend` opt out
  (called on success only / once). That took R101.50 to ~0.85x the old time.

The caller must keep the owning arrays alive while the views are in use: views
are made in `planner.seq.entry` from the arguments (alive for the whole call) or
from arrays it keeps alive with `keep_alive` after the work is done; no view is
ever returned.
"""

from __future__ import annotations

import functools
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

# @nb.njit(cache=True) without reference counting and inlined into its callers, as
# @uncounted or @uncounted(inline="always"): see the module docstring for what it
# may not do.
uncounted: Any = functools.partial(nb.njit, cache=True, _nrt=False, forceinline=True)


@nb.njit(cache=True)
def keep_alive(owner):  # type: ignore[no-untyped-def]
    """A use of `owner` (an array or a tuple of them): numba releases a value after
    its last use, so the views borrowed from it stay valid up to this call."""
    return 0


__all__ = ["borrowed", "keep_alive", "uncounted"]
