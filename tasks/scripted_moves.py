"""Scripted offline moves (S21): the random single moves the offline dataset is made of.

For each of the layout's offline points in turn the peg is reset there (plus uniform coordinate
noise), then makes `moves_per_reset` moves, each in a uniformly random direction with a uniformly
random size in the action range and a random stiffness. Environment knowledge only, like
`tasks.follow`: the offline dataset (S21) and the critic probe (S30) are made of these moves, and
`tasks.calibrate` measures their violation rate.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

DATASET_FIELDS = ("obs", "action", "cost", "next_obs", "mask")


def split_counts(total: int, parts: int) -> list[int]:
    """`total` split as equally as possible into `parts` (the first ones get the remainder)."""
    base, extra = divmod(int(total), int(parts))
    return [base + (1 if i < extra else 0) for i in range(parts)]


def random_move(rng: np.random.Generator) -> np.ndarray:
    """One scripted action, normalised [Kx, Ky, dPx, dPy] (S21).

    Direction uniform in [0, 360) degrees, move size uniform in [0, dp_max] (normalised [0, 1], so
    the move stays inside the box), each stiffness uniform in its range; with the environment's
    constant-stiffness option the stiffness entries are ignored by the environment.
    """
    angle = rng.uniform(0.0, 2.0 * np.pi)
    size = rng.uniform(0.0, 1.0)
    k = rng.uniform(-1.0, 1.0, size=2)
    return np.array([k[0], k[1], size * np.cos(angle), size * np.sin(angle)], dtype=np.float64)


def collect(
    env, offline_cfg, rng: np.random.Generator,
    on_progress: Callable[[int, int], None] | None = None,
    counts: list[int] | None = None,
) -> dict[str, np.ndarray]:
    """Runs the scripted collection of S21 on `env` and returns the transition arrays.

    `counts` (one per offline point) overrides the equal split of `offline_cfg.transitions`.

    `mask` = 1 - terminated (violation, goal or entrance); a move that ends the episode (or hits
    the horizon) is followed by the next reset. `on_progress(done, total)` is called about every
    2 % of the transitions and at the end (console progress only; it draws no random numbers).
    """
    n_points = int(offline_cfg.num_points)
    points = np.asarray(env.layout.offline_points(n_points), dtype=np.float64)
    if counts is None:
        counts = split_counts(int(offline_cfg.transitions), len(points))
    elif len(counts) != len(points):
        raise ValueError(f"counts: {len(counts)} values for {len(points)} offline points")
    moves_per_reset = int(offline_cfg.moves_per_reset)
    noise = float(offline_cfg.point_noise)
    out: dict[str, list] = {k: [] for k in DATASET_FIELDS}
    point_index: list[int] = []
    total = int(sum(counts))
    report_every = max(total // 50, 1)
    for i, count in enumerate(counts):
        done = 0
        while done < count:
            # Point i of the episode's own layout (one maze, or a new one per episode for gen:*).
            jitter = rng.uniform(-noise, noise, size=2)
            obs = env.reset(start_xy=lambda lay, i=i, j=jitter: lay.offline_points(n_points)[i] + j)
            for _ in range(min(moves_per_reset, count - done)):
                action = random_move(rng)
                next_obs, _, terminated, truncated, info = env.step(action)
                out["obs"].append(obs)
                out["action"].append(action)
                out["cost"].append(float(bool(info["violation"])))
                out["next_obs"].append(next_obs)
                out["mask"].append(0.0 if terminated else 1.0)
                point_index.append(i)
                done += 1
                if on_progress is not None and len(point_index) % report_every == 0:
                    on_progress(len(point_index), total)
                obs = next_obs
                if terminated or truncated:
                    break
    if on_progress is not None and len(point_index) % report_every != 0:
        on_progress(len(point_index), total)
    data = {k: np.asarray(v, dtype=np.float32) for k, v in out.items()}
    data["point"] = np.asarray(point_index, dtype=np.int16)
    return data
