"""Maze layouts as data (S3): a centreline of straight segments and in-place 90-degree turns.

A layout file `tasks/layouts/<name>.json` holds:
- `heading`: the unit direction into the maze at the entrance (maze frame, the entrance centre
  is the origin);
- `segments`: a list of `{"straight": length_m}` and `{"turn": "left" | "right"}` items. The
  centreline is the polyline through the straight sections (turns add no length), so shape_1's
  centreline is 27.35 + 15 + 28 = 70.35 cm;
- `offline_points_s`: arc lengths of the S21 offline start points (along the centreline, at the
  turns and near the balls);
- `extra_walls`: optional short wall segments `{"from": [x, y], "to": [x, y]}` ("complex", S34).
- `ball_start_s`: optional arc length (m) of the first ball (S4); without it the task config's
  `task.ball_start_s` applies. Generated layouts carry it (tasks/generate_layout.py, D-GEN-3).
- `name` (the file's stem) and an optional `description`; no other key.

`check_layout` checks a layout: the JSON Schema `tasks/schemas/layout.schema.json` (the keys
above and no others, their types, straights > 0, turns left / right; D-LAY-2), then in code
straights alternating with turns, offline points, the ball start and the goal (the end of the
centreline) inside the maze, and no self-intersection: the wall bands of two straights that share
no turn never overlap. The config validation (srlvic/run/config_checks.py) runs it before any work,
and `load_layout` runs it too.

`Layout` turns that data plus the channel geometry (width, wall thickness, outer-corner chamfer, all
from the task config) into box walls, and answers geometric questions: `progress(xy)` (arc length of
the closest centreline point), `offline_points(n)`, `goal`, `entrance`, `as_dict()`.
Everything is in the maze frame (metres), z up.
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from tasks import schemas
from tasks.layout_geometry import closest_non_adjacent, inside_wall
from tasks.layout_path import (  # noqa: F401 (the search path, re-exported)
    LAYOUT_DIR,
    LAYOUT_PATH_ENV,
    available_layouts,
    layout_dirs,
    layout_file,
)

# Spacing of the centreline samples that must lie in the free channel (m).
_SAMPLE_STEP = 0.005


class LayoutError(ValueError):
    """A layout file that cannot be used; str() is the one-line message for the user."""


@dataclass(frozen=True)
class Wall:
    """A box wall: centre (x, y), half-length along its axis, half-thickness, yaw (rad)."""

    center: tuple[float, float]
    half_length: float
    half_thickness: float
    yaw: float


def _rot90(v: np.ndarray, left: bool) -> np.ndarray:
    return np.array([-v[1], v[0]]) if left else np.array([v[1], -v[0]])


class Layout:
    """A maze layout in the maze frame (S3)."""

    def __init__(
        self,
        spec: dict,
        channel_width: float,
        wall_thickness: float,
        corner_chamfer: float,
    ):
        self.name = spec["name"]
        self.spec = spec
        self.channel_width = float(channel_width)
        self.wall_thickness = float(wall_thickness)
        self.corner_chamfer = float(corner_chamfer)
        heading = np.asarray(spec["heading"], dtype=float)
        heading = heading / np.linalg.norm(heading)
        self.entrance_dir = heading

        pts = [np.zeros(2)]
        d = heading.copy()
        for seg in spec["segments"]:
            if "straight" in seg:
                pts.append(pts[-1] + float(seg["straight"]) * d)
            elif "turn" in seg:
                if seg["turn"] not in ("left", "right"):
                    raise ValueError(f"layout {self.name}: turn must be 'left' or 'right'")
                d = _rot90(d, seg["turn"] == "left")
            else:
                raise ValueError(f"layout {self.name}: unknown segment {seg!r}")
        self.centreline = np.array(pts)  # (m, 2) vertices
        seg_vec = np.diff(self.centreline, axis=0)
        self._seg_len = np.linalg.norm(seg_vec, axis=1)
        self._seg_dir = seg_vec / self._seg_len[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.length = float(self._cum[-1])
        self.exit_dir = self._seg_dir[-1]
        self.turn_s = self._cum[1:-1].copy()
        self.walls = self._build_walls()

    # ---- geometry ------------------------------------------------------------------------------
    def _face(self, side: float) -> list[np.ndarray]:
        """Inner-face polyline of one wall side (side=+1 left, -1 right), mitered, outer corners
        chamfered (S3 'curves')."""
        half = self.channel_width / 2
        c = self.centreline
        face = []
        for i in range(len(c)):
            if i == 0:
                n = _rot90(self._seg_dir[0], True)
                face.append(c[0] + side * half * n)
                continue
            if i == len(c) - 1:
                n = _rot90(self._seg_dir[-1], True)
                face.append(c[-1] + side * half * n)
                continue
            d1, d2 = self._seg_dir[i - 1], self._seg_dir[i]
            n1, n2 = _rot90(d1, True), _rot90(d2, True)
            v = c[i] + side * half * (n1 + n2)  # mitered 90-degree corner
            # Outer corner of this side: the turn goes away from it (material side = side * n1).
            outer = float(np.dot(d2, side * n1)) < 0
            if outer and self.corner_chamfer > 0:
                face.append(v - self.corner_chamfer * d1)
                face.append(v + self.corner_chamfer * d2)
            else:
                face.append(v)
        return face

    def _walls_from_face(self, face: list[np.ndarray], side: float) -> list[Wall]:
        t = self.wall_thickness
        walls = []
        for k in range(len(face) - 1):
            a, b = face[k], face[k + 1]
            e = (b - a) / np.linalg.norm(b - a)
            material = side * _rot90(e, True)
            ext = [0.0, 0.0]
            # Extend past a vertex where the face turns away from its material (closes the outer
            # corner without protruding into the channel): t * tan(angle / 2).
            for j, (idx, sign) in enumerate(((k - 1, -1), (k + 2, +1))):
                if 0 <= idx < len(face):
                    if sign > 0:
                        e2 = (face[idx] - b) / np.linalg.norm(face[idx] - b)
                        e1 = e
                        n1 = material
                    else:
                        e1 = (a - face[idx]) / np.linalg.norm(a - face[idx])
                        e2 = e
                        n1 = side * _rot90(e1, True)
                    if float(np.dot(e2, n1)) < -1e-9:
                        ang = np.arccos(np.clip(np.dot(e1, e2), -1.0, 1.0))
                        ext[j] = t * np.tan(ang / 2)
            a2 = a - ext[0] * e
            b2 = b + ext[1] * e
            centre = (a2 + b2) / 2 + material * t / 2
            walls.append(
                Wall(
                    center=(float(centre[0]), float(centre[1])),
                    half_length=float(np.linalg.norm(b2 - a2) / 2),
                    half_thickness=t / 2,
                    yaw=float(np.arctan2(e[1], e[0])),
                )
            )
        return walls

    def _build_walls(self) -> list[Wall]:
        walls = self._walls_from_face(self._face(+1.0), +1.0)
        walls += self._walls_from_face(self._face(-1.0), -1.0)
        t = self.wall_thickness
        for w in self.spec.get("extra_walls", []):
            a, b = np.asarray(w["from"], float), np.asarray(w["to"], float)
            e = b - a
            centre = (a + b) / 2
            walls.append(
                Wall(
                    center=(float(centre[0]), float(centre[1])),
                    half_length=float(np.linalg.norm(e) / 2),
                    half_thickness=t / 2,
                    yaw=float(np.arctan2(e[1], e[0])),
                )
            )
        return walls

    # ---- queries -------------------------------------------------------------------------------
    @property
    def ball_start_s(self) -> float | None:
        """The layout's own first-ball arc length (S4), or None: the task config's applies."""
        v = self.spec.get("ball_start_s")
        return None if v is None else float(v)

    @property
    def entrance(self) -> np.ndarray:
        return self.centreline[0].copy()

    @property
    def goal(self) -> np.ndarray:
        """The exit point (end of the centreline), S5."""
        return self.centreline[-1].copy()

    def point_at(self, s: float) -> np.ndarray:
        """Centreline point at arc length s (clamped to [0, length])."""
        s = float(np.clip(s, 0.0, self.length))
        k = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._seg_len) - 1))
        return self.centreline[k] + (s - self._cum[k]) * self._seg_dir[k]

    def direction_at(self, s: float) -> np.ndarray:
        s = float(np.clip(s, 0.0, self.length))
        k = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._seg_len) - 1))
        return self._seg_dir[k].copy()

    def progress(self, xy) -> float:
        """Arc length (m) of the centreline point closest to xy (S7 progress, S37 progress_m)."""
        p = np.asarray(xy, dtype=float)[:2]
        rel = p - self.centreline[:-1]
        t = np.clip(np.einsum("ij,ij->i", rel, self._seg_dir), 0.0, self._seg_len)
        closest = self.centreline[:-1] + t[:, None] * self._seg_dir
        d2 = np.sum((closest - p) ** 2, axis=1)
        k = int(np.argmin(d2))
        return float(self._cum[k] + t[k])

    def offline_points(self, n: int) -> np.ndarray:
        """(n, 2) S21 start points at the layout's listed arc lengths (`offline_points_s`, chosen
        per layout at the turns and near the balls); n must match how many the layout lists."""
        listed = self.spec.get("offline_points_s", [])
        if len(listed) != n:
            raise ValueError(
                f"offline.num_points={n}: layout {self.name!r} lists {len(listed)} offline points "
                f"(offline_points_s in its layout file)"
            )
        return np.array([self.point_at(v) for v in np.asarray(listed, dtype=float)])

    def left_entrance(self, xy) -> bool:
        """True once xy lies outside the entrance line (S5 termination ii)."""
        return float(np.dot(np.asarray(xy, float)[:2] - self.entrance, self.entrance_dir)) < 0.0

    def as_dict(self) -> dict:
        """JSON-serialisable description (maze frame): walls, centreline, entrance, goal."""
        return {
            "name": self.name,
            "channel_width": self.channel_width,
            "wall_thickness": self.wall_thickness,
            "corner_chamfer": self.corner_chamfer,
            "centreline": self.centreline.tolist(),
            "length": self.length,
            "entrance": self.entrance.tolist(),
            "entrance_dir": self.entrance_dir.tolist(),
            "goal": self.goal.tolist(),
            "walls": [
                {
                    "center": list(w.center),
                    "half_length": w.half_length,
                    "half_thickness": w.half_thickness,
                    "yaw": w.yaw,
                }
                for w in self.walls
            ],
        }


def read_layout_file(path: str | pathlib.Path) -> dict:
    """The parsed JSON of a layout file; LayoutError naming the file and what is wrong."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise LayoutError(f"layout file {path}: unreadable ({err.strerror or err})") from None
    try:
        return json.loads(text)
    except ValueError as err:
        where = f" at line {err.lineno} column {err.colno}" if hasattr(err, "lineno") else ""
        msg = getattr(err, "msg", str(err))
        raise LayoutError(f"layout file {path}: broken JSON ({msg}{where}); fix the file") from None


def _order_problem(segments: list) -> str | None:
    """Where straights and turns fail to alternate (a turn needs a straight on both sides: the
    walls are mitred between two straights), or None."""
    for i, seg in enumerate(segments):
        expected = "straight" if i % 2 == 0 else "turn"
        if expected not in seg:
            return (f"segments[{i}] must be a {expected}: straights and turns alternate, "
                    "starting and ending with a straight")
    if "turn" in segments[-1]:
        return "the last segment must be a straight"
    return None


def check_layout(
    spec: Any, name: str, channel_width: float, wall_thickness: float, corner_chamfer: float
) -> None:
    """S3 schema of a layout (module docstring); LayoutError with one line for the first problem."""
    source = "generated" if name.startswith("gen:") else f"tasks/layouts/{name}.json"
    where = f"layout {name!r} ({source})"

    def bad(problem: str) -> None:
        raise LayoutError(f"{where}: {problem}; fix the file")

    problem = schemas.problem("layout", spec) or _order_problem(spec["segments"])
    if problem:
        bad(problem)
    if spec["name"] != name:
        bad(f"name={spec['name']!r} must be the file's name {name!r}")
    length = sum(float(seg["straight"]) for seg in spec["segments"] if "straight" in seg)
    for s in spec.get("offline_points_s", []):
        if not 0 < s < length:
            bad(f"offline point {s!r} lies outside the maze: arc lengths must be in "
                f"(0, {length:.4g}) m")
    for i, w in enumerate(spec.get("extra_walls", [])):
        if w["from"] == w["to"]:
            bad(f"extra_walls[{i}]={w!r} must be {{\"from\": [x, y], \"to\": [x, y]}}, "
                "two distinct points")
    ball = spec.get("ball_start_s")
    if ball is not None and not 0 < ball < length:
        bad(f"ball_start_s={ball!r} must be an arc length in (0, {length:.4g}) m")
    lay = Layout(spec, channel_width, wall_thickness, corner_chamfer)
    # Self-intersection: each straight's walls fill a band of half-width channel/2 + thickness
    # about its centreline; two straights without a shared turn must keep their bands apart.
    gap, i, j = closest_non_adjacent(lay.centreline)
    if gap < channel_width + 2 * wall_thickness:
        bad(f"straights {i} and {j} come {gap:.3f} m close: their walls overlap (the maze runs "
            f"back across itself; keep them >= {channel_width + 2 * wall_thickness:.3f} m apart)")
    # The goal (S5: the end of the centreline) must lie inside the maze: in front of the entrance
    # line (else the entrance termination fires first) and in free channel, as the whole
    # centreline must (a channel that runs back across itself puts walls on it).
    goal = lay.goal
    if float(np.dot(goal - lay.entrance, lay.entrance_dir)) <= 0:
        bad(f"goal {np.round(goal, 4).tolist()} is not inside the maze (behind the entrance)")
    hit = inside_wall(lay, goal)
    if hit is not None:
        bad(f"goal {np.round(goal, 4).tolist()} is not inside the maze (wall {hit} covers it)")
    for s in np.arange(0.0, lay.length, _SAMPLE_STEP):
        p = lay.point_at(float(s))
        if lay.left_entrance(p) or inside_wall(lay, p) is not None:
            bad(f"the channel is blocked or runs back across itself at s={s:.3f} m "
                f"({np.round(p, 4).tolist()})")


def load_layout(
    name: str, channel_width: float, wall_thickness: float, corner_chamfer: float
) -> Layout:
    """A named layout (tasks/layouts/<name>.json); `tasks.generate_layout.load_layout` also
    builds the generated ones (gen:<seed>)."""
    path = layout_file(name)
    if path is None:
        raise ValueError(f"unknown layout {name!r}; available: {', '.join(available_layouts())}")
    spec = read_layout_file(path)
    check_layout(spec, name, channel_width, wall_thickness, corner_chamfer)
    return Layout(spec, channel_width, wall_thickness, corner_chamfer)
