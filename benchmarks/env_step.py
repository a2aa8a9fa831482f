"""Cost of one physics step of the full environment vs bare mujoco.mj_step (S39).

    python benchmarks/env_step.py [--json] [--actions=300] [--implementation=fast|reference]

Full environment = MazeEnv.step (controller at 1 kHz, F/T contact wrench, constraint, reward,
composer overhead) divided by the physics steps per action. Bare = mujoco.mj_step on the same
compiled model, started from a copy of the same state before each action and run for the same
number of steps (ctrl held), interleaved with the environment in the same run so machine load
hits both. ratio = median over actions of (env / bare) for the same action; the step costs are
medians too.
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import time

import mujoco
import numpy as np

from experiments.base import get_config
from tasks.env import MazeEnv


def measure(actions: int, implementation: str, seed: int = 0) -> dict:
    cfg = copy.deepcopy(get_config())
    cfg.controller.implementation = implementation
    env = MazeEnv(cfg.task, cfg.controller, seed)
    n = env.task.n_substeps
    rng = np.random.RandomState(seed)
    env.reset()
    m = env.physics.model.ptr
    scratch = mujoco.MjData(m)
    env_t, bare_t = [], []
    for i in range(actions + 10):
        d = env.physics.data.ptr
        mujoco.mj_copyData(scratch, m, d)
        a = rng.uniform(-1, 1, 4)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        t1 = time.perf_counter()
        mujoco.mj_step(m, scratch, n)
        t2 = time.perf_counter()
        if i >= 10:  # warm-up
            env_t.append((t1 - t0) / n)
            bare_t.append((t2 - t1) / n)
        if term or trunc:
            env.reset()
    env_us = float(np.median(env_t) * 1e6)
    bare_us = float(np.median(bare_t) * 1e6)
    return {
        # Median of per-action ratios: each pair runs back to back, so slow drifts of the
        # (shared) machine's load cancel.
        "ratio": float(np.median(np.asarray(env_t) / np.asarray(bare_t))),
        "env_step_us": env_us,
        "mj_step_us": bare_us,
        "substeps_per_action": n,
        "actions": actions,
        "implementation": implementation,
        "mujoco": mujoco.__version__,
        "machine": platform.processor() or platform.machine(),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--actions", type=int, default=300)
    p.add_argument("--implementation", choices=("fast", "reference"), default="fast")
    args = p.parse_args()
    res = measure(args.actions, args.implementation)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"full env physics step ({res['implementation']}): {res['env_step_us']:.1f} us")
        print(f"bare mj_step:                  {res['mj_step_us']:.1f} us")
        print(f"ratio:                         {res['ratio']:.2f}x")


if __name__ == "__main__":
    main()
