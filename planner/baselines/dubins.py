"""Dubins curves: shortest forward paths with a minimum turning radius (Dubins 1957).

The six words LSL, RSR, LSR, RSL, RLR, LRL in the normalised form of Shkel and
Lumelsky (2001): distances are divided by the radius, so a word is three segment
lengths (t, p, q) in radians (turns) or radius units (straight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


def _mod2pi(a: float) -> float:
    return a - TWO_PI * math.floor(a / TWO_PI)


@dataclass(frozen=True)
class DubinsPath:
    """A Dubins word from `start` (x, y, theta) with turning radius `radius`."""

    start: tuple[float, float, float]
    word: str  # e.g. "LSR"
    segments: tuple[float, float, float]  # normalised lengths
    radius: float

    @property
    def length(self) -> float:
        return sum(self.segments) * self.radius

    def sample(self, step: float) -> np.ndarray:
        """Poses (N, 3) every `step` metres along the path (at most), both ends included."""
        n = max(2, int(math.ceil(self.length / step)) + 1)
        s = np.linspace(0.0, self.length / self.radius, n)  # normalised arc length
        out = np.empty((n, 3))
        x, y, th = self.start
        s0 = 0.0
        r = self.radius
        for kind, seg in zip(self.word, self.segments, strict=True):
            sel = (s >= s0) & (s <= s0 + seg + 1e-12)
            d = s[sel] - s0
            if kind == "S":
                out[sel] = np.stack([x + d * r * math.cos(th), y + d * r * math.sin(th),
                                     np.full_like(d, th)], axis=1)
            else:
                sgn = 1.0 if kind == "L" else -1.0
                nth = th + sgn * d
                out[sel] = np.stack([x + sgn * r * (np.sin(nth) - math.sin(th)),
                                     y - sgn * r * (np.cos(nth) - math.cos(th)), nth], axis=1)
            x, y, th = _step(x, y, th, kind, seg, r)
            s0 += seg
        return out

    def pose_at(self, s: float) -> tuple[float, float, float]:
        x, y, th = self.start
        rem = s / self.radius
        for kind, seg in zip(self.word, self.segments, strict=True):
            d = min(rem, seg)
            x, y, th = _step(x, y, th, kind, d, self.radius)
            rem -= d
            if rem <= 0:
                break
        return x, y, th


def _step(
    x: float, y: float, th: float, kind: str, d: float, r: float
) -> tuple[float, float, float]:
    """Advance by normalised length d along a segment of type L, R or S."""
    if kind == "S":
        return x + d * r * math.cos(th), y + d * r * math.sin(th), th
    sgn = 1.0 if kind == "L" else -1.0
    nth = th + sgn * d
    return (x + sgn * r * (math.sin(nth) - math.sin(th)),
            y - sgn * r * (math.cos(nth) - math.cos(th)), nth)


def _words(alpha: float, beta: float, d: float) -> list[tuple[str, tuple[float, float, float]]]:
    sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
    cab = math.cos(alpha - beta)
    out: list[tuple[str, tuple[float, float, float]]] = []
    # LSL
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out.append(("LSL", (_mod2pi(-alpha + tmp), math.sqrt(p2), _mod2pi(beta - tmp))))
    # RSR
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out.append(("RSR", (_mod2pi(alpha - tmp), math.sqrt(p2), _mod2pi(-beta + tmp))))
    # LSR
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", (_mod2pi(-alpha + tmp), p, _mod2pi(-_mod2pi(beta) + tmp))))
    # RSL
    p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", (_mod2pi(alpha - tmp), p, _mod2pi(beta - tmp))))
    # RLR
    v = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(v) <= 1.0:
        p = _mod2pi(TWO_PI - math.acos(v))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out.append(("RLR", (t, p, _mod2pi(alpha - beta - t + p))))
    # LRL
    v = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0
    if abs(v) <= 1.0:
        p = _mod2pi(TWO_PI - math.acos(v))
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        out.append(("LRL", (t, p, _mod2pi(_mod2pi(beta) - alpha - t + p))))
    return out


def dubins_paths(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius: float
) -> list[DubinsPath]:
    """Every feasible Dubins word from start to goal, shortest first."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = math.hypot(dx, dy) / radius
    th = math.atan2(dy, dx) if d > 0 else 0.0
    alpha = _mod2pi(start[2] - th)
    beta = _mod2pi(goal[2] - th)
    paths = [DubinsPath(start, w, seg, radius) for w, seg in _words(alpha, beta, d)]
    return sorted(paths, key=lambda p: p.length)


def dubins_shortest(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius: float
) -> DubinsPath:
    paths = dubins_paths(start, goal, radius)
    if not paths:  # cannot happen for radius > 0 (LSL or RSR always exists)
        raise ValueError(f"no Dubins word from {start} to {goal} with radius {radius}")
    return paths[0]


__all__ = ["DubinsPath", "dubins_paths", "dubins_shortest"]
