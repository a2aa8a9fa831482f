"""The safety-critic probe of a trained trial (S30, paper Fig. 9): `protocol.probe_actions`
single random actions, each from a reset to a random start point (one of the layout's offline
points plus uniform `protocol.probe_noise`), with a random direction, move size and stiffness (the
scripted move of S21). For each: the trained critic's risk of that action on the start
observation's critic input (the wrench, or with its position, D-SAFE-11; max over the twin heads,
as the gate judges it) and what the action then did (|F| at the end of the action, violation) ->
probe.csv. Part of a finished Recovery RL trial: the launcher probes before DONE (D-REL-5);
`python -m srlvic.probe` (srlvic.tools.probe) probes a finished trial again.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

from srlvic.core import records, rollout
from srlvic.core.obs import ObsScaler
from srlvic.core.seeds import derived_seed
from tasks.control import denormalise_action
from tasks.scripted_moves import random_move

PROBE_CSV = "probe.csv"
PROBE_COLUMNS = (
    "probe", "start_x", "start_y", "kx", "ky", "dpx", "dpy", "k_norm", "dp_norm", "risk",
    "force_norm", "violation",
)
# Seed purpose of the probe (independent of the trainer's training / evaluation streams).
_PROBE = 30


def probe_rows(
    config, safety_critic, env, n: int, rng: np.random.Generator,
    on_progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    import torch

    t = config.task
    scaler = ObsScaler.from_agent(config.agent)
    points = np.asarray(env.layout.offline_points(int(config.offline.num_points)), dtype=np.float64)
    noise = float(config.protocol.probe_noise)
    rows = []
    for i in range(int(n)):
        start = points[rng.integers(len(points))] + rng.uniform(-noise, noise, size=2)
        obs = env.reset(start_xy=start)
        action = random_move(rng)
        with torch.inference_mode():
            w = torch.as_tensor(scaler(obs)[: safety_critic.risk_dim], dtype=torch.float32)[None]
            a = torch.as_tensor(action, dtype=torch.float32)[None]
            risk = float(safety_critic.risk(w, a)[0])
        _, _, _, _, info = env.step(action)
        # The commanded stiffness, before the projection of S12 (S25: the constant K).
        kx, ky, dpx, dpy = denormalise_action(action, t.k_min, t.k_max, t.dp_max,
                                              t.constant_stiffness)
        rows.append({
            "probe": i, "start_x": float(obs[6]), "start_y": float(obs[7]),
            "kx": kx, "ky": ky, "dpx": dpx, "dpy": dpy,
            "k_norm": float(np.hypot(kx, ky)), "dp_norm": float(np.hypot(dpx, dpy)),
            "risk": risk, "force_norm": float(info["force_norm"]),
            "violation": bool(info["violation"]),
        })
        if on_progress is not None:
            on_progress(i + 1)
    return rows


def probe_critic(
    run: str, config, safety_critic, n: int | None = None, path: str | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> tuple[str, list[dict[str, Any]]]:
    """Probes `safety_critic` (a trial's, trained) and writes RUN/probe.csv; the launcher calls
    it with the trainer's learners before DONE is written (D-REL-5)."""
    path = os.path.join(run, PROBE_CSV) if path is None else path
    seed = int(config.seed)
    env = rollout.make_env(config, derived_seed(seed, _PROBE))
    rng = np.random.default_rng(derived_seed(seed, _PROBE, 1))
    n = int(config.protocol.probe_actions) if n is None else int(n)
    rows = probe_rows(config, safety_critic, env, n, rng, on_progress)
    records.write_csv_atomic(path, rows, PROBE_COLUMNS)
    return path, rows
