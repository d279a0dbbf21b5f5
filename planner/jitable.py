"""planner.motion's and planner.metrics' jitable functions, made known to numba once.

Those modules stay free of numba (the agents import them, and need no compiler); a
kernel that calls them (planner.legs, planner.blending) imports this module first, so
numba compiles the same arithmetic into it (`numba.extending.register_jitable`, which
leaves the Python functions as they are).
"""

from __future__ import annotations

import numba as nb

from planner.metrics import corner_angles, corner_terms
from planner.motion import JITABLE, turning_angle

for _fn in (*JITABLE, turning_angle, corner_angles, corner_terms):
    nb.extending.register_jitable(_fn)

__all__: list[str] = []
