"""Protocol variants shared by every experiment file (S26, S36, S40).

An experiment file declares what makes it differ from `base.py`; this helper applies the protocol
variant named after the colon in `--config=experiments/<file>.py:<variant>` and sets the run name
`<file stem>-<variant>` (S36). Variants never change the task (S26): `paper` is the paper's
protocol and learner, `smoke` the smallest end-to-end run, and `quick` the laptop-scale protocol
with the learner set measured on the `paper` rung (D-LEARN-11), the same for all four experiments.
The task's training choices (the reward, exploring starts) are the quick study's
(`experiments/studies/quick.py`).
"""

from __future__ import annotations

import os

import ml_collections

VARIANTS = ("paper", "quick", "smoke")
DEFAULT_VARIANT = "paper"

# `quick` before it took the learner set (D-LEARN-11): 4 updates per step, 10,000 steps, no
# levers, the 100-episode final test both ways and Recovery RL's gate. A study measured under it
# declares these as overrides, so it still resolves to the trials it recorded (same identity).
EARLIER_QUICK = {
    "agent.updates_per_step": 4, "protocol.step_budget": 10_000, "protocol.episodes": 250,
    "agent.offline_task_fraction": 0.0, "agent.critic_layernorm": False,
    "offline.contact_starts": 0.0, "offline.ball_starts": 0.0,
    "protocol.final_test_episodes": 100, "protocol.final_test_stochastic_episodes": 100,
    "agent.recovery_loss_action": "raw", "agent.gate_recheck": False,
    "agent.gate_relieve": False, "agent.gate_relieve_retreat": 0.0,
}


def _quick(config: ml_collections.ConfigDict) -> None:
    """S26 scaled protocol with the learner set of D-LEARN-11 (docs/decisions.md, docs/ladder.md
    "Ten updates per step"): 20,000 environment steps, 10 updates per step, width 64."""
    # S26 lever "episodes": 1500 -> 500, an upper bound: the step budget ends training first.
    config.protocol.episodes = 500
    # S26 lever "horizon": 500 -> 150 actions; shape-1 needs >= 24 actions (70 cm at <= 3 cm each)
    # and the K = 1000 follower needs 93 through the balls (150 >= 1.5 x 93, docs/calibration.md).
    config.task.horizon = 150
    # S26 lever "updates per step": the paper's 10 (D-LEARN-11: at 4 the paper rung was learned
    # in 1 of 6 trials, at 10 in 5 of 6; the updates dominate the cost of a step).
    config.agent.updates_per_step = 10
    # S19 option: learned temperature (with the progress reward it learned faster than the fixed
    # 0.2 in the surrogate study; docs/decisions.md, ladder).
    config.agent.learn_alpha = True
    # Deterministic budget: no episode starts after 20000 environment steps (never a wall-clock
    # cap); a trial took 19-54 min with another on the second core (D-LEARN-11).
    config.protocol.step_budget = 20_000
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
    _learner_set(config)


def _learner_set(config: ml_collections.ConfigDict) -> None:
    """The sample-efficiency levers and the safety layer's options `quick` runs (D-LEARN-11)."""
    # D-LEARN-1: half of every task batch from the scripted offline transitions (RLPD-style),
    # their rewards recomputed under the trial's reward; D-LEARN-2: LayerNorm in the critics.
    config.agent.offline_task_fraction = 0.5
    config.agent.critic_layernorm = True
    # D-SAFE-4: offline moves that start pressed into a contact, or in front of the balls.
    config.offline.contact_starts = 0.2
    config.offline.ball_starts = 0.2
    # D-LEARN-4: a 20-episode deterministic final test (the mean action replays nearly one path);
    # F5's 100 episodes come from `srlvic.evaluate --episodes=100` (D-STUDY-2).
    config.protocol.final_test_episodes = 20
    config.protocol.final_test_stochastic_episodes = 0
    if config.agent.algorithm == "recovery_rl":
        # D-SAFE-1, -3, -9: the recovery loss on the executed action, the gate's re-check, and the
        # relief with a 9 mm retreat from the measured contact.
        config.agent.recovery_loss_action = "executed"
        config.agent.gate_recheck = True
        config.agent.gate_relieve = True
        config.agent.gate_relieve_retreat = 0.3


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
