"""Scripted demonstrations for the offline dataset (D-LEARN-5): whole follower episodes.

`offline.demo_episodes` episodes of the centreline follower (`tasks.follower.follower_move`), each
from the task's own start (entrance, start noise) with the stiffness entries at
`offline.demo_stiffness` (normalised, 1 = k_max) and a move size drawn uniformly per episode from
`offline.demo_dp` (m). They push the ball row round the maze the way the calibration measured
(`tasks.ball_facts`: K = 1000, 2 cm reaches the goal in 65 actions at 19.9 N), so the offline data
hold the pushes that move the row, which single random moves almost never show. Each transition
is recorded as a scripted move is (`scripted_moves.Recorder`), with the point index `index`; the
episode runs to its end (violation, goal, entrance) or the task's horizon. Under constant stiffness
(SRL-K300/K1000) the environment holds its own K, so the demonstrations are that experiment's.
"""

from __future__ import annotations

import numpy as np

from tasks.follower import LOOKAHEAD, follower_move
from tasks.scripted_moves import Recorder


def demonstrations(env, offline_cfg, rng: np.random.Generator, index: int) -> dict[str, np.ndarray]:
    """The transitions of `offline_cfg.demo_episodes` follower episodes on `env`."""
    rec = Recorder(env, rng, 0, None)
    lo, hi = (float(v) for v in offline_cfg.demo_dp)
    k = float(offline_cfg.demo_stiffness)
    dp_max = float(env.task.cfg.dp_max)
    for _ in range(int(offline_cfg.demo_episodes)):
        dp = float(rng.uniform(lo, hi))
        obs, ended = env.reset(), False
        while not ended:
            move = follower_move(env.layout, env.task.position[:2], dp, LOOKAHEAD)
            obs, ended = rec.step(obs, np.array([k, k, *np.clip(move / dp_max, -1.0, 1.0)]),
                                  index)
    return rec.data()
