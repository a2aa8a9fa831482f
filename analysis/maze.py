"""Maze geometry of the records (maze.json): progress along a centreline, wall boxes."""

from __future__ import annotations

from typing import Any

import numpy as np


def progress_along(centreline: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Arc length (m) of the closest centreline point for each row of xy (n, 2)."""
    a, b = centreline[:-1], centreline[1:]
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    direction = seg / length[:, None]
    cum = np.concatenate([[0.0], np.cumsum(length)])
    rel = xy[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nkj,kj->nk", rel, direction), 0.0, length)
    closest = a[None] + t[..., None] * direction[None]
    k = np.argmin(((closest - xy[:, None, :]) ** 2).sum(-1), axis=1)
    return cum[k] + t[np.arange(len(xy)), k]


def maze_walls(maze: dict[str, Any]) -> list[tuple[float, float, float, float, float]]:
    """maze.json walls as (cx, cy, half_x, half_y, yaw) boxes, half sizes in the wall's own frame.

    Accepts both the list form [cx, cy, half_x, half_y, yaw] and the layout's dict form
    {"center": [x, y, ...], "half_length": ..., "half_thickness": ..., "yaw": ...}.
    """
    boxes = []
    for wall in maze.get("walls", []):
        if isinstance(wall, dict):
            cx, cy = wall["center"][:2]
            boxes.append((float(cx), float(cy), float(wall["half_length"]),
                          float(wall["half_thickness"]), float(wall.get("yaw", 0.0))))
        else:
            cx, cy, hx, hy, yaw = wall
            boxes.append((float(cx), float(cy), float(hx), float(hy), float(yaw)))
    return boxes
