"""Agents of SRL-VIC (S16-S19): SAC task policy, safety critic Q_risk, recovery policy.

`build(agent_cfg, ...)` turns `config.agent` into an `Agents` triple; `update_risk(...)` is Recovery
RL's combined safety update: one Q_risk step and then one recovery-policy step on the same batch.
"""

from __future__ import annotations

from typing import NamedTuple

from torch import Tensor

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


def build(agent_cfg, *, obs_dim: int, wrench_dim: int, act_dim: int, seed: int) -> Agents:
    """S23/S24: 'recovery_rl' builds all three parts, 'sac' only the task policy."""
    if agent_cfg.algorithm not in ALGORITHMS:
        raise ValueError(
            f"agent.algorithm must be one of {ALGORITHMS}, got {agent_cfg.algorithm!r}"
        )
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
    )
    if agent_cfg.algorithm == "sac":
        return Agents(task_policy, None, None)
    safety_critic = SafetyCritic(
        wrench_dim=wrench_dim,
        act_dim=act_dim,
        hidden=agent_cfg.risk_hidden,
        lr=agent_cfg.risk_lr,
        gamma_risk=agent_cfg.gamma_risk,
        tau_risk=agent_cfg.tau_risk,
        seed=seed + 1,
    )
    recovery_policy = RecoveryPolicy(
        wrench_dim=wrench_dim,
        act_dim=act_dim,
        hidden=agent_cfg.recovery_hidden,
        lr=agent_cfg.recovery_lr,
        init_std=agent_cfg.recovery_init_std,
        seed=seed + 2,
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
    info = safety_critic.update(batch, task_policy)
    info.update(recovery_policy.update(batch, safety_critic))
    return info


__all__ = ["SAC", "SafetyCritic", "RecoveryPolicy", "Agents", "build", "update_risk"]
