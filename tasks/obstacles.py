"""Obstacle kinds in the maze (S4, S34 generalisation; docs/decisions.md D-GEN-5).

`task.obstacle` picks what sits in the row of `task.ball_count` slots along the centreline (first
slot at the ball start, `task.ball_spacing` apart):
- 'ball': one heavy sphere per slot (tasks/balls.py; the training task, S4);
- 'box': one cube per slot, edge BOX_SCALE x the ball diameter, mass ball_mass (it slides, never
  rolls);
- 'bolts': a pile of two bolts per slot (a head and a shank; the paper's real test used a pile of
  bolts), one on the floor and one crossing it on top, each ball_mass / 2, so a slot weighs what a
  ball does.
All are free bodies with the balls' friction, condim, priority and contact bits (contype 2 /
conaffinity 11: walls, table, each other and the peg cylinder). `build` returns the entities with
their placement in the slot; the task sets their free joints at every episode start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf

from tasks.balls import Ball
from tasks.choices import OBSTACLES

# Box edge relative to the ball diameter: a 4 cm cube jams at a 90-degree turn of the 5 cm channel
# (the scripted follower stops there); a 3 cm cube passes the chamfer.
BOX_SCALE = 0.75
# Bolt geometry (m): shank capsule radius and half-length, head cylinder radius and half-height.
# Lying flat a bolt is 2.8 cm tall, well above the peg tip's 1.5 cm working height, so the peg's
# side meets it (at 2 cm the peg climbs over it), and 4.8 cm long.
SHANK_RADIUS, SHANK_HALF = 0.010, 0.010
HEAD_RADIUS, HEAD_HALF = 0.014, 0.004
# A pile per slot: (along, across the channel from the slot centre (m), yaw to the channel (rad),
# centre height (m)): one bolt on the floor at 45 degrees, one crossing it on top.
PILE = ((0.0, 0.0, np.pi / 4, HEAD_RADIUS), (0.0, 0.0, -np.pi / 4, 3 * HEAD_RADIUS))
BOLTS_PER_PILE = len(PILE)


@dataclass(frozen=True)
class Placement:
    entity: composer.Entity
    slot: int  # index of the slot in the row
    offset: tuple[float, float]  # (along, across) the channel from the slot centre, m
    yaw: float  # about z, relative to the channel direction
    height: float  # centre height above the floor at rest, m


class Box(composer.Entity):
    """A free cube (S34 'other obstacles')."""

    def _build(self, half: float, mass: float, friction, condim: int, priority: int,
               name: str = "box") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        body = self._mjcf_root.worldbody.add("body", name="box")
        self._geom = body.add("geom", name="box", type="box", size=(half, half, half), mass=mass,
                              friction=tuple(friction), condim=condim, priority=priority,
                              contype=2, conaffinity=11, rgba=(0.1, 0.4, 0.75, 1))

    @property
    def mjcf_model(self):
        return self._mjcf_root


class Bolt(composer.Entity):
    """A small bolt lying on its side: shank capsule along x, head as a cylinder."""

    def _build(self, mass: float, friction, condim: int, priority: int,
               name: str = "bolt") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        body = self._mjcf_root.worldbody.add("body", name="bolt")
        common = dict(friction=tuple(friction), condim=condim, priority=priority, contype=2,
                      conaffinity=11, rgba=(0.6, 0.6, 0.62, 1))
        # Mass split between shank and head about as their volumes (0.6 / 0.4).
        body.add("geom", name="shank", type="capsule", size=(SHANK_RADIUS, SHANK_HALF),
                 pos=(HEAD_HALF, 0, 0), euler=(0, np.pi / 2, 0), mass=0.6 * mass, **common)
        body.add("geom", name="head", type="cylinder", size=(HEAD_RADIUS, HEAD_HALF),
                 pos=(-SHANK_HALF, 0, 0), euler=(0, np.pi / 2, 0), mass=0.4 * mass, **common)

    @property
    def mjcf_model(self):
        return self._mjcf_root


def build(cfg) -> list[Placement]:
    """The obstacle entities of task config `cfg` (task.obstacle, task.ball_*), slot by slot."""
    if cfg.obstacle not in OBSTACLES:
        raise ValueError(f"task.obstacle={cfg.obstacle!r}: must be one of {OBSTACLES}")
    out: list[Placement] = []
    common = (cfg.ball_friction, cfg.ball_condim, cfg.ball_priority)
    for i in range(int(cfg.ball_count)):
        if cfg.obstacle == "ball":
            ent = Ball(cfg.ball_radius, cfg.ball_mass, *common, name=f"ball{i}")
            out.append(Placement(ent, i, (0.0, 0.0), 0.0, float(cfg.ball_radius)))
        elif cfg.obstacle == "box":
            half = BOX_SCALE * float(cfg.ball_radius)
            ent = Box(half, cfg.ball_mass, *common, name=f"box{i}")
            out.append(Placement(ent, i, (0.0, 0.0), 0.0, half))
        else:
            for k, (along, across, yaw, height) in enumerate(PILE):
                ent = Bolt(cfg.ball_mass / BOLTS_PER_PILE, *common, name=f"bolt{i}_{k}")
                out.append(Placement(ent, i, (along, across), yaw, height))
    return out


def pose(layout, s: float, p: Placement) -> tuple[np.ndarray, np.ndarray]:
    """(xy in the maze frame, quaternion) of placement `p` in the slot centred at arc length s."""
    d = layout.direction_at(s)
    n = np.array([-d[1], d[0]])
    xy = layout.point_at(s) + p.offset[0] * d + p.offset[1] * n
    yaw = float(np.arctan2(d[1], d[0])) + p.yaw
    return xy, np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
