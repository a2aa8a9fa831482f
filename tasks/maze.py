"""Maze arena built from a layout (S3).

The arena is the composer root entity: a table (box) whose top is the maze floor, and the maze walls
as static box geoms in one jointless body (dm_control locomotion mazes use the same pattern; static
pairs cost nothing). The maze frame (origin at the entrance centre, on the floor, +y into the maze
for the default layouts) sits at `maze_origin + (0, 0, table_height)` in the robot base frame, with
its axes parallel to the base frame's. Walls are `wall_height` tall and `wall_thickness` thick; the
channel is `channel_width` wide; every turn has an outer-corner chamfer (`tasks/layouts.py`).
Walls and table: contype 1, conaffinity 6 (balls and the peg capsule collide with them; see peg.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from dm_control import composer

from tasks.layouts import Layout


class MazeArena(composer.Arena):
    """Table + maze walls from a `Layout` (S3); also the scene root (lights, options)."""

    def _build(
        self,
        layout: Layout,
        maze_origin: Sequence[float],
        table_height: float,
        wall_height: float,
        physics_timestep: float,
        wall_friction: float,
        floor_friction=(1.0, 0.005, 0.0001),
        floor_condim: int = 3,
        floor_priority: int = 0,
        name: str = "maze",
    ) -> None:
        super()._build(name=name)
        root = self._mjcf_root
        self.layout = layout
        self.origin = np.array(
            [maze_origin[0], maze_origin[1], maze_origin[2] + table_height], dtype=float
        )
        # S9: 1 ms physics; implicitfast integrates joint-level terms implicitly
        # (docs/design.md B-CTRL).
        root.option.timestep = physics_timestep
        root.option.integrator = "implicitfast"
        root.visual.headlight.ambient = (0.4, 0.4, 0.4)
        root.worldbody.add("light", pos=(0.5, 0.0, 2.0), dir=(0, 0, -1))
        # The maze floor: its friction (sliding, torsional, rolling), condim and priority. With a
        # priority above the balls' it governs the ball-floor pairs: the floor's rolling
        # resistance is what a push must overcome to move a ball (D-CAL-7).
        self._table = root.worldbody.add(
            "geom", name="table", type="box", rgba=(0.55, 0.45, 0.35, 1), contype=1, conaffinity=6,
            friction=tuple(floor_friction), condim=int(floor_condim), priority=int(floor_priority),
        )
        self._maze_body = root.worldbody.add("body", name="maze", pos=tuple(self.origin))
        self._wall_height, self._wall_friction = wall_height, wall_friction
        self._walls = []
        self._offset = np.zeros(2)
        self.set_layout(layout)

    def set_offset(self, offset) -> None:
        """Moves the maze (walls, table) by `offset` (x, y, m) from where `origin` says it is: a
        base that is not where the robot believes (tasks/perturbations base_offset). `origin` and
        `to_world` keep the believed frame."""
        self._offset = np.asarray(offset, dtype=float)[:2]
        self._maze_body.pos = tuple(self.origin + np.array([*self._offset, 0.0]))
        self.set_layout(self.layout)

    def set_layout(self, layout: Layout) -> None:
        """(Re)builds the table and the walls for `layout`; takes effect at the next compile
        (the gen:* family rebuilds the model every episode, D-GEN-4)."""
        self.layout = layout
        for geom in self._walls:
            geom.remove()
        oz = self.origin[2]
        cl = layout.centreline
        lo, hi = cl.min(axis=0) - 0.15, cl.max(axis=0) + 0.15
        cx, cy = (lo + hi) / 2 + self.origin[:2] + self._offset
        hx, hy = (hi - lo) / 2
        self._table.pos, self._table.size = (cx, cy, oz - 0.01), (hx, hy, 0.01)
        h = self._wall_height
        self._walls = [
            self._maze_body.add(
                "geom", name=f"wall_{i}", type="box", pos=(w.center[0], w.center[1], h / 2),
                size=(w.half_length, w.half_thickness, h / 2), euler=(0, 0, w.yaw),
                rgba=(0.3, 0.35, 0.45, 1), contype=1, conaffinity=6,
                friction=(self._wall_friction, 0.005, 0.0001),
            )
            for i, w in enumerate(layout.walls)
        ]

    @property
    def walls(self):
        return self._walls

    def to_world(self, xyz) -> np.ndarray:
        """Maze frame -> world (base) frame (pure translation)."""
        p = np.zeros(3)
        v = np.asarray(xyz, dtype=float)
        p[: v.shape[0]] = v
        return p + self.origin
