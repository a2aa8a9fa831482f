"""D-LEARN-10: a curriculum over the obstacles' mass, for training episodes only.

A training episode's obstacles may weigh less than the task's: from task.train_ball_mass_from
(kg), the mass rises linearly to task.ball_mass over the first task.train_ball_mass_steps training
steps, then stays there. Periodic evaluations, the final test and every tool run the task's own
mass. The trainer sets the factor on the training env before each reset (`MazeTask.
ball_mass_scale`); the task scales the compiled mass and inertia of every obstacle body by it.
"""

from __future__ import annotations

import numpy as np


def train_mass_scale(task_cfg, global_step: int) -> float:
    """The obstacles' mass factor of a training episode that starts after `global_step`
    training steps; 1 when the curriculum is off (train_ball_mass_from = 0)."""
    start = float(task_cfg.get("train_ball_mass_from", 0.0))
    if start <= 0:
        return 1.0
    steps = int(task_cfg.get("train_ball_mass_steps", 0))
    frac = 1.0 if steps <= 0 else min(1.0, max(0, int(global_step)) / steps)
    first = start / float(task_cfg.ball_mass)
    return first + (1.0 - first) * frac


class ObstacleMass:
    """The compiled mass and inertia of the bodies in the subtrees of `roots` (the obstacles'
    attachment frames), and `apply(scale)`, which sets them to scale x the compiled values."""

    def __init__(self, model, roots):
        roots = {int(r) for r in roots}
        self.bodies = np.array([b for b in range(model.nbody) if _under(model, b, roots)],
                               dtype=int)
        self.mass0 = model.body_mass[self.bodies].copy()
        self.inertia0 = model.body_inertia[self.bodies].copy()

    def apply(self, model, scale: float) -> None:
        model.body_mass[self.bodies] = self.mass0 * scale
        model.body_inertia[self.bodies] = self.inertia0 * scale


def _under(model, body: int, roots: set[int]) -> bool:
    while body > 0:
        if body in roots:
            return True
        body = int(model.body_parentid[body])
    return False
