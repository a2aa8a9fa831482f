"""Safety critic Q_risk(w, a) (S16): expected discounted future constraint violation.

Input: the scaled 6-D wrench w (S15) and the normalised action (with agent.risk_obs =
'wrench_position' the whole scaled 9-D observation in place of w, D-SAFE-11: `risk_dim`). Twin
MLPs with sigmoid heads; the MAX over the twins is the risk everywhere (Bellman target, gate and,
by default, the recovery loss: agent.recovery_risk_reduce, D-SAFE-2), as Recovery RL does.
Target: c + mask * gamma_risk * max_k Q'_k(w', a'), a' ~ task policy on the FULL scaled s' (9-D),
so batches carry obs/next_obs of the task policy and the critic reads their first `risk_dim`
dims. `q_risk_loss` is a pure function of the net (at its parameters) and the batch;
`SafetyCritic.step` is the one Q_risk step, run eager or, with `compile_after` set (D-PERF-1), in
one compiled graph with the recovery step (`srlvic.agents.update_risk`).
"""

from __future__ import annotations

import torch
from torch import Tensor

import srlvic.agents.gradient as gradient
from srlvic.agents.networks import TwinQ, polyak_


def q_risk_loss(q_risk, wrench, act, target) -> tuple[Tensor, Tensor]:
    """MSE(Q1, target) + MSE(Q2, target): both twins at (w, a); aux Q_risk (2, B)."""
    q = q_risk(wrench, act)
    return (q - target).pow(2).mean(1).sum(), q


class SafetyCritic:
    """S16 Q_risk. All state (nets, target, optimiser) is in `state_dict()`."""

    def __init__(
        self,
        risk_dim: int,
        act_dim: int,
        hidden: int,
        lr: float,
        gamma_risk: float,
        tau_risk: float,
        seed: int,
        compile_after: int | None = None,
    ):
        self.risk_dim, self.gamma_risk, self.tau_risk = risk_dim, gamma_risk, tau_risk
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.q_risk = TwinQ(risk_dim, act_dim, hidden, head="sigmoid")
        self.q_risk_target = TwinQ(risk_dim, act_dim, hidden, head="sigmoid")
        self.q_risk_target.load_state_dict(self.q_risk.state_dict())
        self.q_risk_target.requires_grad_(False)
        self.opt = gradient.adam(self.q_risk.parameters(), lr)
        self._online = list(self.q_risk.parameters())
        self._target = list(self.q_risk_target.parameters())
        self.compile_after = compile_after  # D-PERF-1: None = eager only

    def risk(self, wrench: Tensor, act: Tensor) -> Tensor:
        """max_k Q_risk_k(w, a) of the online net, shape (B,). Differentiable; use no_grad to
        gate."""
        return self.q_risk(wrench, act).max(0).values

    def frozen_risk(self, wrench: Tensor, act: Tensor, reduce: str = "max") -> Tensor:
        """Twin risk reduced by `reduce` ('max' as Recovery RL, 'mean' or 'min': the recovery
        objective's agent.recovery_risk_reduce, D-SAFE-2), gradients to `act` only (recovery
        loss: the critic stays frozen)."""
        if reduce == "mean":
            return self.q_risk.frozen(wrench, act).mean(0)
        return self.q_risk.frozen_select(wrench, act, reduce=reduce)

    def update(self, batch: dict[str, Tensor], task_policy) -> dict[str, Tensor]:
        """One eager Q_risk step, a' ~ `task_policy.sample`. batch: obs, act, cost, next_obs, mask
        (obs 9-D scaled, act executed)."""
        with torch.no_grad():
            next_act, _ = task_policy.sample(batch["next_obs"])
        return self.step(batch, next_act, self.opt)

    def step(self, batch: dict[str, Tensor], next_act: Tensor, opt) -> dict[str, Tensor]:
        """The Q_risk step, eager or traced into one graph, for given a' (`opt`: `self.opt` or
        its `gradient.AdamState`)."""
        obs, act, cost, next_obs, mask = (
            batch[k] for k in ("obs", "act", "cost", "next_obs", "mask")
        )
        with torch.no_grad():
            target = self._bellman_target(cost, next_obs, mask, next_act)
        wrench = obs[:, : self.risk_dim]
        loss, q = gradient.step(opt, lambda q_fn: q_risk_loss(q_fn, wrench, act, target),
                                self.q_risk)
        polyak_(self._target, self._online, self.tau_risk)
        return {"q_risk_loss": loss, "q_risk": q.detach().max(0).values.mean()}

    def _bellman_target(self, cost, next_obs, mask, next_act) -> Tensor:
        """c + mask * gamma_risk * max_k Q'_risk_k(w', a'); call without autograd."""
        next_risk = (
            self.q_risk_target.no_grad(next_obs[:, : self.risk_dim], next_act).max(0).values
        )
        return cost + mask * self.gamma_risk * next_risk

    def state_dict(self) -> dict:
        return {
            "q_risk": self.q_risk.state_dict(),
            "q_risk_target": self.q_risk_target.state_dict(),
            "opt": self.opt.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.q_risk.load_state_dict(state["q_risk"])
        self.q_risk_target.load_state_dict(state["q_risk_target"])
        self.opt.load_state_dict(state["opt"])
