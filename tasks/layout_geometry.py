"""Plane geometry of layout centrelines: the self-intersection test shared by the layout check
(tasks/layouts.py) and the maze generator (tasks/generate_layout.py)."""

from __future__ import annotations

import math

import numpy as np


def segment_distance(a0, a1, b0, b1) -> float:
    """Shortest distance between the 2-D segments a0-a1 and b0-b1 (0 if they cross)."""
    a0, a1, b0, b1 = (np.asarray(v, float) for v in (a0, a1, b0, b1))

    def point_seg(p, s0, s1):
        e = s1 - s0
        t = np.clip(np.dot(p - s0, e) / max(float(np.dot(e, e)), 1e-18), 0.0, 1.0)
        return float(np.linalg.norm(p - (s0 + t * e)))

    da, db = a1 - a0, b1 - b0
    cross = da[0] * db[1] - da[1] * db[0]
    if abs(cross) > 1e-12:
        r = b0 - a0
        t = (r[0] * db[1] - r[1] * db[0]) / cross
        u = (r[0] * da[1] - r[1] * da[0]) / cross
        if 0 <= t <= 1 and 0 <= u <= 1:
            return 0.0
    return min(point_seg(a0, b0, b1), point_seg(a1, b0, b1), point_seg(b0, a0, a1),
               point_seg(b1, a0, a1))


def closest_non_adjacent(verts: np.ndarray) -> tuple[float, int, int]:
    """(distance, i, j): the closest pair of straights i < j - 1 (no shared turn), by centreline;
    (inf, -1, -1) with fewer than three straights."""
    best = (np.inf, -1, -1)
    for i in range(len(verts) - 1):
        for j in range(i + 2, len(verts) - 1):
            d = segment_distance(verts[i], verts[i + 1], verts[j], verts[j + 1])
            best = min(best, (d, i, j))
    return best


def inside_wall(lay, p: np.ndarray) -> int | None:
    """Index of a wall box that contains the point p, else None."""
    for k, w in enumerate(lay.walls):
        c, yaw = np.asarray(w.center), w.yaw
        rel = p - c
        along = rel[0] * math.cos(yaw) + rel[1] * math.sin(yaw)
        across = -rel[0] * math.sin(yaw) + rel[1] * math.cos(yaw)
        if abs(along) < w.half_length and abs(across) < w.half_thickness:
            return k
    return None


# S4 (D-CAL-7): the ball row sits in the middle third of the path, its front ball ROW_TURN_GAP in
# front of the last turn that lies there, so the pushed row has to pass that curve.
ROW_TURN_GAP = 0.0395  # m, front ball centre to the turn (shape_1: 0.4235 - 0.384)
ROW_CLEAR = 0.025  # m of straight behind the rear ball centre (its radius + 5 mm)


def middle_row_start(turn_s, length: float, row: float) -> float | None:
    """First-ball arc length of a row `row` m long (first to last centre) by the D-CAL-7 rule: the
    whole row inside [length / 3, 2 length / 3] and on one straight, its front ball ROW_TURN_GAP
    before the last turn that allows it; None when no turn does."""
    turns = sorted(float(t) for t in turn_s)
    lo, hi = length / 3, 2 * length / 3
    for i in range(len(turns) - 1, -1, -1):
        front = turns[i] - ROW_TURN_GAP
        start = front - row
        behind = turns[i - 1] if i > 0 else 0.0
        if start >= lo and front <= hi and start - ROW_CLEAR >= behind:
            return round(start, 4)
    return None
