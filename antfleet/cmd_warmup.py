"""`antfleet warmup`: compile the planner's kernels once, so no later run waits for it."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "warmup", help="compile the planner's numba kernels into the cache (make does this)",
        description="Compile the planner's numba kernels into numba's cache (beside the "
        "sources, or under NUMBA_CACHE_DIR) so that the dispatcher and `antfleet plan` load "
        "them in under a second. Does nothing when the cache is already warm.")
    p.add_argument("--force", action="store_true",
                   help="run the warm-up plans even when the cache looks warm (default: off)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from planner import jit

    if not args.force and jit.cache_is_warm():
        print("antfleet warmup: planner kernels already compiled", flush=True)
        return 0
    print(f"antfleet warmup: {jit.COMPILE_NOTE} ...", flush=True)
    took = jit.warm(lambda s: print(f"antfleet warmup: still compiling ({s:.0f} s)",
                                    file=sys.stdout, flush=True))
    print(f"antfleet warmup: done in {took:.0f} s", flush=True)
    return 0
