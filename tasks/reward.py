"""The S7 reward and the S5 goal / entrance judgement as pure functions of the peg tip's position.

One definition for every user: the task (`MazeTask.after_step`), the scripted follower
(`tasks.follow`, every variant side by side) and the learner, which recomputes the reward of the
scripted offline transitions from their recorded states under a trial's own reward (D-LEARN-1).
Positions are the peg tip in the maze frame (obs[6:9]); `offset` is a perturbation's base offset
(the maze as it really lies, D-GEN-7), zero on the training task.
"""

from __future__ import annotations

import numpy as np

from tasks.choices import REWARDS  # noqa: F401  (re-exported: tasks.follow)


def step_reward(cfg, variant: str, layout, position: np.ndarray, progress_gain: float,
                violation: bool, left: bool, success: bool) -> float:
    """S7 reward of one action under reward `variant` ('paper' or 'progress')."""
    if variant == "paper":
        goal3 = np.array([layout.goal[0], layout.goal[1], cfg.tip_height])
        reward = -cfg.c_pos * float(np.linalg.norm(position - goal3))
    else:
        reward = cfg.c_progress * progress_gain
    # S7: each terminal reward that applies is added to this step's dense term.
    return float(reward + cfg.r_col * violation + cfg.r_ent * left + cfg.r_goal * success)


def judge_position(cfg, layout, position, offset=(0.0, 0.0)) -> tuple[bool, bool, float]:
    """(success, left_entrance, progress_m) of the tip at `position`: S5 goal (within
    goal_tolerance of the exit) and entrance termination, S7 progress along the centreline."""
    # Judged where the maze really is.
    xy = np.asarray(position, dtype=float)[:2] - np.asarray(offset, dtype=float)
    success = float(np.linalg.norm(xy - layout.goal)) < cfg.goal_tolerance
    return bool(success), bool(layout.left_entrance(xy)), float(layout.progress(xy))


def transition_reward(cfg, variant: str, layout, position, next_position, violation: bool,
                      terminal: bool | None = None,
                      offset=(0.0, 0.0)) -> tuple[float, bool, bool]:
    """(reward, success, left) of one action from the tip before and after it and its violation
    flag, as the task computes it. `terminal` (the episode ended there) gates the goal and
    entrance terms: a transition the env did not end earns neither (D-LEARN-1)."""
    _, _, before = judge_position(cfg, layout, position, offset)
    success, left, after = judge_position(cfg, layout, next_position, offset)
    if terminal is not None:
        success, left = success and terminal, left and terminal
    next_position = np.asarray(next_position, dtype=float)
    reward = step_reward(cfg, variant, layout, next_position, after - before, violation, left,
                         success)
    return reward, success, left
