"""Protocol variants shared by every experiment file (S26, S36, S40).

An experiment file declares what makes it differ from `base.py`; this helper applies the protocol
variant named after the colon in `--config=experiments/<file>.py:<variant>` and sets the run name
`<file stem>-<variant>` (S36). Variants only scale the protocol (episodes, updates per step, network
width, horizon and the size of the offline stage); they never change the task (S26).
"""

from __future__ import annotations

import os

import ml_collections

VARIANTS = ("paper", "quick", "smoke")
DEFAULT_VARIANT = "paper"


def _quick(config: ml_collections.ConfigDict) -> None:
    """S26 scaled protocol: 4 experiments x 3 seeds in <= 2 h on 2 cores (2 trials at once)."""
    # S26 lever "episodes": 1500 -> 250 (the paper's curves flatten after a few hundred).
    config.protocol.episodes = 250
    # S26 lever "horizon": 500 -> 150 actions; shape-1 needs >= 24 actions (70 cm at <= 3 cm each)
    # and the K = 1000 follower needs 93 through the balls (150 >= 1.5 x 93, docs/calibration.md).
    config.task.horizon = 150
    # S26 lever "updates per step": 10 -> 4 (the updates dominate the cost of a step; the SAC
    # surrogate of the maze learned reliably at 4 and not at 1: docs/ladder.md).
    config.agent.updates_per_step = 4
    # S19 option: learned temperature (with the progress reward it learned faster than the fixed
    # 0.2 in the surrogate study; docs/decisions.md, ladder).
    config.agent.learn_alpha = True
    # Deterministic budget: no episode starts after 10000 environment steps, so a trial whose
    # policy runs to the horizon costs at most ~12 min on one core (never a wall-clock cap).
    config.protocol.step_budget = 10_000
    # S26 lever "network width": 256 -> 64 for SAC, Q_risk and the recovery policy.
    config.agent.hidden = 64
    config.agent.risk_hidden = 64
    config.agent.recovery_hidden = 64
    # Offline stage scaled with the rest (S21/S22 sizes): 40000 -> 10000 transitions (same six
    # points, same split), 10000 -> 2000 pre-training updates. Collected once per collection
    # config and shared by every seed.
    config.offline.transitions = 10_000
    config.offline.pretrain_updates = 2_000
    # Periodic deterministic evaluation every 25 episodes instead of 10 (fewer episodes in all).
    config.protocol.eval_every = 25
    # Per-step rows every 25th episode so the scaled run still gets ~10 trajectories (S31).
    config.protocol.steps_every = 25


def _smoke(config: ml_collections.ConfigDict) -> None:
    """S40 smoke scale for tests: the whole pipeline, end to end, in well under a minute."""
    # S40: about 2000 offline transitions and 200 pre-training updates.
    config.offline.transitions = 2_000
    config.offline.pretrain_updates = 200
    # S40: 3 episodes of at most 20 actions, 2 updates per step.
    config.protocol.episodes = 3
    config.task.horizon = 20
    config.agent.updates_per_step = 2
    # S40: small networks and batches (the batch must fit the few transitions a smoke run collects).
    config.agent.hidden = 32
    config.agent.risk_hidden = 32
    config.agent.recovery_hidden = 32
    config.agent.batch_size = 8
    config.agent.warmup_steps = 10
    config.agent.replay_capacity = 10_000
    # Every record kind is exercised: one periodic evaluation, a checkpoint per episode, per-step
    # rows for every episode, a 2-episode final test (each way) and a few probe actions.
    config.protocol.eval_every = 2
    config.protocol.eval_episodes = 1
    config.protocol.checkpoint_every = 1
    config.protocol.steps_every = 1
    config.protocol.final_test_episodes = 2
    config.protocol.final_test_stochastic_episodes = 2
    config.protocol.probe_actions = 5


_APPLY = {"paper": lambda config: None, "quick": _quick, "smoke": _smoke}


def apply_variant(
    config: ml_collections.ConfigDict, experiment_file: str, variant: str | None
) -> ml_collections.ConfigDict:
    """Applies `variant` (None or '' = 'paper') to `config` and names the run '<stem>-<variant>'."""
    variant = variant or DEFAULT_VARIANT
    if variant not in _APPLY:
        raise ValueError(f"unknown variant {variant!r} (allowed: {', '.join(VARIANTS)})")
    _APPLY[variant](config)
    stem = os.path.splitext(os.path.basename(experiment_file))[0]
    config.name = f"{stem}-{variant}"
    return config
