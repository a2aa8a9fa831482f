"""Offline data on the generated family: a new maze per reset vs a pool of layouts (D-GEN-9).

    python benchmarks/offline_family.py [--json] [--transitions=300] [--pool=2] [--rounds=3]

Collects the same number of scripted transitions (S21, one move per reset) on `task.layout=gen:*`
twice per round, interleaved so machine load hits both: with `offline.family_layouts=0` (every
reset draws a new layout and recompiles the model) and with `--pool` layouts (each compiled once).
ratio = median over rounds of (per-reset time / pool time), measured side by side in one run.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time

import numpy as np

from experiments.base import get_config
from srlvic.core import offline, rollout


def _config(transitions: int, pool: int):
    cfg = get_config()
    cfg.task.layout = "gen:*"
    cfg.offline.transitions = transitions
    cfg.offline.family_layouts = pool
    return cfg


def _seconds(cfg) -> float:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        offline.load_or_collect(cfg, d, rollout.make_env)
        return time.perf_counter() - t0


def measure(transitions: int, pool: int, rounds: int) -> dict:
    per_reset, pooled = [], []
    for _ in range(rounds):
        per_reset.append(_seconds(_config(transitions, 0)))
        pooled.append(_seconds(_config(transitions, pool)))
    a, b = np.asarray(per_reset), np.asarray(pooled)
    return {
        "ratio": float(np.median(a / b)),
        "per_reset_ms_per_transition": float(np.median(a) / transitions * 1e3),
        "pool_ms_per_transition": float(np.median(b) / transitions * 1e3),
        "transitions": transitions,
        "pool": pool,
        "rounds": rounds,
        "machine": platform.machine(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=300)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = measure(args.transitions, args.pool, args.rounds)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"gen:* offline data, {result['transitions']} transitions: a new layout per reset "
              f"{result['per_reset_ms_per_transition']:.1f} ms/transition, a pool of "
              f"{result['pool']} layouts {result['pool_ms_per_transition']:.1f} ms/transition: "
              f"{result['ratio']:.1f}x ({result['rounds']} rounds, side by side)")


if __name__ == "__main__":
    main()
