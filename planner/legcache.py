"""A roadmap's own store of leg searches (planner.legs fills it).

The cache belongs to the roadmap (`Roadmap.leg_cache`), not to the process: a
`plan()` call's cost depends on its roadmap and what was planned on that roadmap
before, two roadmaps never share searches, and the searches go when the roadmap
goes. No numba here: agents build roadmaps without loading the compiled planner.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.legs import Csr, Leg, _Backward, _Lattice, _Search
    from schemas.config import Kinematics


class LegCache:
    """Lattice arrays, searches and legs computed on one roadmap.

    `lock` guards every field (re-entrant: a table build looks up legs while holding
    it). A pickled or deep-copied cache starts empty: a worker process, or a roadmap
    copied to be changed, must not inherit searches over a graph it may not have.
    """

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.lattice: _Lattice | None = None  # built on first use from the owning roadmap
        self.searches: dict[tuple[object, ...], _Search] = {}
        self.forward: dict[Kinematics, Csr] = {}
        self.reverse: dict[Kinematics, Csr] = {}
        self.backward: dict[tuple[Kinematics, int], _Backward] = {}
        self.legs: dict[tuple[object, ...], Leg | None] = {}

    def clear(self) -> None:
        """Forget everything (to time a cold build, or after the roadmap changed in place)."""
        with self.lock:
            self.lattice = None
            for store in (self.searches, self.forward, self.reverse, self.backward, self.legs):
                store.clear()

    def __reduce__(self) -> tuple[type[LegCache], tuple[()]]:
        return LegCache, ()

    def __deepcopy__(self, memo: dict[int, object]) -> LegCache:
        return LegCache()


__all__ = ["LegCache"]
