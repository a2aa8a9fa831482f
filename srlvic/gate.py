"""The action gate (S18): execute the task action unless Q_risk says it is too risky.

`RiskGate.select`: risk = max_k Q_risk_k(w, a_task) on the online critic; recovery iff risk >
eps_risk (strict, as Recovery RL), then a_exec = pi_rec(w) (its mean when deterministic: our
documented difference, Recovery RL samples it even in evaluation). The recovery action is not
re-checked. Every executed action is clipped to [-1, 1] (S14).

`PassThroughGate` (Std_RL-VIC, S24) always executes the task action. Given a safety critic it still
reports that critic's risk for logging; without one the risk is NaN.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def _risk(safety_critic, wrench: np.ndarray, a_task: np.ndarray) -> float:
    with torch.inference_mode():
        w = torch.as_tensor(wrench, dtype=torch.float32).unsqueeze(0)
        a = torch.as_tensor(a_task, dtype=torch.float32).unsqueeze(0)
        return float(safety_critic.risk(w, a)[0])


class RiskGate:
    def __init__(self, safety_critic, recovery_policy, eps_risk: float):
        self.safety_critic, self.recovery_policy, self.eps_risk = (
            safety_critic,
            recovery_policy,
            eps_risk,
        )

    def select(
        self, obs_scaled9: np.ndarray, a_task: np.ndarray, deterministic: bool
    ) -> tuple[np.ndarray, bool, float]:
        """-> (a_exec clipped to [-1, 1], recovered, risk of a_task)."""
        a_task = np.clip(np.asarray(a_task, dtype=np.float64), -1.0, 1.0)
        wrench = np.asarray(obs_scaled9)[: self.safety_critic.wrench_dim]
        risk = _risk(self.safety_critic, wrench, a_task)
        if risk > self.eps_risk:
            return self.recovery_policy.act(wrench, deterministic), True, risk
        return a_task, False, risk


class PassThroughGate:
    def __init__(self, safety_critic=None):
        self.safety_critic = safety_critic

    def select(
        self, obs_scaled9: np.ndarray, a_task: np.ndarray, deterministic: bool
    ) -> tuple[np.ndarray, bool, float]:
        a_task = np.clip(np.asarray(a_task, dtype=np.float64), -1.0, 1.0)
        if self.safety_critic is None:
            return a_task, False, math.nan
        wrench = np.asarray(obs_scaled9)[: self.safety_critic.wrench_dim]
        return a_task, False, _risk(self.safety_critic, wrench, a_task)


def make_gate(agents, eps_risk: float):
    """RiskGate when the agents have a safety critic and a recovery policy, else PassThroughGate."""
    if agents.safety_critic is not None and agents.recovery_policy is not None:
        return RiskGate(agents.safety_critic, agents.recovery_policy, eps_risk)
    return PassThroughGate(agents.safety_critic)
