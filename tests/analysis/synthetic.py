"""Writes synthetic S37 trial directories for the analysis tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.load import EPISODE_COLUMNS, PROBE_COLUMNS, STEP_COLUMNS

MAZE = {
    "walls": [[0.0, 0.06, 0.1, 0.005, 0.0], [0.0, -0.06, 0.1, 0.005, 0.0],
              [0.1, 0.0, 0.005, 0.06, 0.3]],
    "centreline": [[-0.1, 0.0], [0.0, 0.0], [0.08, 0.0]],
    "goal": [0.08, 0.0],
    "entrance": [-0.1, 0.0],
    "channel_width": 0.03,
}

# The same walls in the form tasks.layouts writes (Layout.as_dict).
MAZE_LAYOUT_FORM = dict(MAZE, walls=[
    {"center": [cx, cy, 0.02], "half_length": hx, "half_thickness": hy, "yaw": yaw}
    for cx, cy, hx, hy, yaw in MAZE["walls"]])


def episodes_frame(success: list[int], violation: list[int], returns: list[float] | None = None,
                   recovery_steps: list[int] | None = None, steps: int = 10,
                   wall_step_s: float = 60.0) -> pd.DataFrame:
    n = len(success)
    return pd.DataFrame({
        "seed": 99,  # deliberately wrong: the trial directory's seed must win
        "episode": np.arange(1, n + 1),
        "steps": steps,
        "return": returns if returns is not None else [-float(i) for i in range(n)],
        "success": success,
        "violation": violation,
        "left_entrance": 0,
        "recovery_steps": recovery_steps if recovery_steps is not None else [0] * n,
        "progress_m": 0.1,
        "sim_time_s": 1.0,
        "wall_time_s": wall_step_s,  # each episode's own wall time (S27)
        "layout": "shape_1", "start_m": 0.02, "lead_in": 0,
    })[EPISODE_COLUMNS]


def steps_frame(episodes: list[int], n: int = 12) -> pd.DataFrame:
    rows = []
    for e in episodes:
        for s in range(n):
            y = -0.05 + 0.1 * s / n
            rows.append([e, s, -0.1 + 0.015 * s, y, 0.0, 0.0, 2.0 * s, 0.0, 0.0, 0.0, 0.0,
                         300.0 + 50 * s, 500.0, 0.01, 0.004, 0.1, int(s % 4 == 0), -0.1])
    return pd.DataFrame(rows, columns=STEP_COLUMNS)


def probe_frame(n: int = 20) -> pd.DataFrame:
    i = np.arange(n, dtype=float)
    return pd.DataFrame({
        "probe": np.arange(n), "start_x": 0.0, "start_y": 0.0, "kx": 300 + i, "ky": 300 + i,
        "dpx": 0.001 * i, "dpy": 0.0, "k_norm": 400 + 10 * i, "dp_norm": 0.001 * i,
        "risk": 1 - np.exp(-i / 5), "force_norm": i ** 2, "violation": (i > 15).astype(int),
    })[PROBE_COLUMNS]


def write_trial(root: Path, name: str, seed: int, episodes: pd.DataFrame | None = None,
                evaluation: pd.DataFrame | None = None, steps: pd.DataFrame | None = None,
                probe: pd.DataFrame | None = None, done: dict | None = None,
                config: dict | None = None, with_maze: bool = True,
                with_config: bool = True, maze: dict | None = None,
                meta: dict | None = None) -> Path:
    """One trial directory; `meta` replaces the whole config.json (e.g. the launcher's form)."""
    trial = root / name / f"seed_{seed}"
    trial.mkdir(parents=True)
    if with_config:
        cfg = config or {"agent": {"algorithm": "recovery_rl", "updates_per_step": 10,
                                   "hidden": 256},
                         "task": {"reward": "paper", "horizon": 500},
                         "protocol": {"episodes": 1500}}
        meta = meta or {"name": name, "seed": seed, "hash": "abc123", "config": cfg,
                        "versions": {"python": "3"}, "git_commit": "deadbeef"}
        (trial / "config.json").write_text(json.dumps(meta))
    for fname, frame in [("episodes.csv", episodes), ("evaluation.csv", evaluation),
                         ("steps.csv", steps), ("probe.csv", probe)]:
        if frame is not None:
            frame.to_csv(trial / fname, index=False)
    if done is not None:
        (trial / "DONE").write_text(json.dumps(done))
    if with_maze:
        (trial / "maze.json").write_text(json.dumps(maze or MAZE))
    return trial
