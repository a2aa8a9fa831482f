"""Agents of SRL-VIC (S16-S19): SAC task policy, safety critic Q_risk, recovery policy.

`build(agent_cfg, ...)` turns `config.agent` into an `Agents` triple; `update_risk(...)` is Recovery
RL's combined safety update: one Q_risk step and then one recovery-policy step on the same batch.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

import srlvic.agents.gradient as gradient
from srlvic.agents.networks import squashed_sample
from srlvic.agents.recovery import RecoveryPolicy
from srlvic.agents.sac import SAC
from srlvic.agents.safety_critic import SafetyCritic

ALGORITHMS = ("recovery_rl", "sac")


class Agents(NamedTuple):
    task_policy: SAC
    safety_critic: SafetyCritic | None
    recovery_policy: RecoveryPolicy | None

    def state_dict(self) -> dict:
        return {
            name: None if part is None else part.state_dict()
            for name, part in self._asdict().items()
        }

    def load_state_dict(self, state: dict) -> None:
        for name, part in self._asdict().items():
            if part is not None:
                part.load_state_dict(state[name])


def build(agent_cfg, *, obs_dim: int, risk_dim: int, act_dim: int, seed: int) -> Agents:
    """S23/S24: 'recovery_rl' builds all three parts, 'sac' only the task policy."""
    if agent_cfg.algorithm not in ALGORITHMS:
        raise ValueError(
            f"agent.algorithm must be one of {ALGORITHMS}, got {agent_cfg.algorithm!r}"
        )
    # D-PERF-1: eager for the first agent.compile_after updates of each learner, then compiled.
    # Run records written before agent.compile existed ran the eager path.
    compile_after = int(agent_cfg.compile_after) if agent_cfg.get("compile", False) else None
    # Distinct seeds per part so the three nets do not start from correlated weights/noise streams.
    task_policy = SAC(
        obs_dim=obs_dim,
        act_dim=act_dim,
        hidden=agent_cfg.hidden,
        lr=agent_cfg.lr,
        gamma=agent_cfg.gamma,
        tau=agent_cfg.tau,
        alpha=agent_cfg.alpha,
        learn_alpha=agent_cfg.learn_alpha,
        seed=seed,
        compile_after=compile_after,
        # D-LEARN-2; trials recorded before these keys existed had neither.
        critic_layernorm=bool(agent_cfg.get("critic_layernorm", False)),
        actor_layernorm=bool(agent_cfg.get("actor_layernorm", False)),
        # D-LEARN-9: the temperature's entropy target per action dimension (SAC: -1).
        target_entropy=float(agent_cfg.get("target_entropy_per_dim", -1.0)) * act_dim,
        # D-LEARN-12; configs written before these keys existed ran SAC's critic.
        critic=agent_cfg.get("critic", "target"),
        policy_delay=int(agent_cfg.get("policy_delay", 1)),
        adam_beta1=float(agent_cfg.get("adam_beta1", 0.9)),
        # D-LEARN-13; configs written before these keys existed ran SAC's twins.
        critic_heads=int(agent_cfg.get("critic_heads", 2)),
        target_heads=int(agent_cfg.get("critic_target_heads", 2)),
    )
    if agent_cfg.algorithm == "sac":
        return Agents(task_policy, None, None)
    safety_critic = SafetyCritic(
        risk_dim=risk_dim,
        act_dim=act_dim,
        hidden=agent_cfg.risk_hidden,
        lr=agent_cfg.risk_lr,
        gamma_risk=agent_cfg.gamma_risk,
        tau_risk=agent_cfg.tau_risk,
        seed=seed + 1,
        compile_after=compile_after,
    )
    recovery_policy = RecoveryPolicy(
        risk_dim=risk_dim,
        act_dim=act_dim,
        hidden=agent_cfg.recovery_hidden,
        lr=agent_cfg.recovery_lr,
        init_std=agent_cfg.recovery_init_std,
        seed=seed + 2,
        # D-SAFE-1/2; configs written before these keys existed ran Recovery RL's loss.
        loss_action=agent_cfg.get("recovery_loss_action", "raw"),
        risk_reduce=agent_cfg.get("recovery_risk_reduce", "max"),
        # D-SAFE-8; configs written before the key existed had no relief term.
        relief=float(agent_cfg.get("recovery_relief", 0.0)),
        force_scale=agent_cfg.force_scale,
    )
    return Agents(task_policy, safety_critic, recovery_policy)


def update_risk(
    safety_critic: SafetyCritic,
    recovery_policy: RecoveryPolicy,
    task_policy: SAC,
    batch: dict[str, Tensor],
) -> dict[str, Tensor]:
    """S16 + S17, as Recovery RL's QRiskWrapper.update_parameters: Q_risk step (a' from the task
    policy), then the recovery step on the same batch through the updated, frozen Q_risk."""
    # The noise of a' (task policy) and of a~ (recovery), the same on both paths.
    noise_next = torch.randn(batch["act"].shape, generator=task_policy.generator)
    noise_rec = torch.randn(batch["act"].shape, generator=recovery_policy.generator)
    opts = (safety_critic.opt, recovery_policy.opt)
    update = _update_risk
    if gradient.use_compiled(safety_critic.compile_after, safety_critic.opt):
        opts = tuple(gradient.adam_state(o) for o in opts)
        update = gradient.compiled_function(_update_risk)
    return update(safety_critic, recovery_policy, task_policy, batch, noise_next, noise_rec, opts)


def _update_risk(
    safety_critic, recovery_policy, task_policy, batch, noise_next, noise_rec, opts
) -> dict[str, Tensor]:
    """`update_risk`, eager or traced into one graph (D-PERF-1); opts: the optimisers of Q_risk
    and the recovery policy (`gradient.Optimiser`)."""
    with torch.no_grad():
        next_act, _ = squashed_sample(*task_policy.actor(batch["next_obs"]), noise_next)
    info = safety_critic.step(batch, next_act, opts[0])
    info.update(recovery_policy.step(batch, safety_critic, noise_rec, opts[1]))
    return info


__all__ = ["SAC", "SafetyCritic", "RecoveryPolicy", "Agents", "build", "update_risk"]
