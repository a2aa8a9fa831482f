"""Recovery policy pi_rec(w) (S17): a DDPG-style actor that minimises max_k Q_risk_k(w, pi_rec(w)).

As Recovery RL's MF recovery: mean = tanh(MLP(w)), a learned state-independent log_std (initial
std `init_std`, normalised action units), reparameterised samples a~ = mean + std * noise through
which the risk gradient reaches mean and log_std; no entropy term, no target actor. Deliberate
difference (S14): every action it hands out is clipped to [-1, 1].

Two options of the loss (D-SAFE-1, D-SAFE-2):
- `loss_action` 'raw' (Recovery RL) evaluates Q_risk at the unclipped sample, which can leave
  the action box the critic was trained on and exploit its extrapolation there; 'executed'
  evaluates it at clamp(a~, -1, 1), the action the gate hands out. The clamp is taken as it is
  (no straight-through estimator): its gradient is the exact gradient of the expected risk of the
  executed action, zero in a coordinate that the clamp holds at the bound.
- `risk_reduce` 'max' (Recovery RL), 'mean' or 'min' over the twin heads.

A third option, D-SAFE-8 (`relief`, default 0 = Recovery RL): the loss adds `relief` times the
share of the move that points into the contact, relu(-dP_hat . F_hat), in states in contact
(|F_xy| >= IN_CONTACT_N), with F the measured force on the peg (it points away from the contact)
and dP_hat the move in normalised units. Many actions are equally safe in contact (a move at k_min
into a wall holds at most k_min x dp_max = 9 N), so the risk alone leaves the recovery free to keep
pressing; the term breaks that tie toward moves that relieve the contact.

`recovery_loss` is a pure function of the policy net (at its parameters), the wrenches and the
sampling noise;
`RecoveryPolicy.step` is the one update, run eager or in the compiled graph of
`srlvic.agents.update_risk` (`agent.compile`, D-PERF-1).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

import srlvic.agents.gradient as gradient
from srlvic.agents.networks import linear

# Recovery RL clamps the recovery log-std only from below, at log(1e-6): an algorithm constant.
LOG_STD_MIN = math.log(1e-6)
LOSS_ACTIONS = ("raw", "executed")  # D-SAFE-1
RISK_REDUCTIONS = ("max", "mean", "min")  # D-SAFE-2
# In contact: |F| at least this (N), the audit's definition (analysis.safety.IN_CONTACT_N).
IN_CONTACT_N = 1.0


def into_contact(wrench: Tensor, act: Tensor, contact_scaled: float) -> Tensor:
    """Per row, relu(-dP . F_hat) of the normalised move act[:, 2:4] against the unit measured
    force in the plane, in rows with |F_xy| >= contact_scaled (scaled units), else 0 (D-SAFE-8)."""
    force = wrench[:, :2]
    norm = torch.linalg.vector_norm(force, dim=1, keepdim=True)
    unit = force / norm.clamp_min(1e-12)
    push = torch.relu(-(act[:, 2:4] * unit).sum(dim=1))
    return push * (norm[:, 0] >= contact_scaled).to(push.dtype)


class RecoveryMLP(nn.Module):
    def __init__(self, risk_dim: int, act_dim: int, hidden: int, init_std: float):
        super().__init__()
        self.net = nn.Sequential(
            linear(risk_dim, hidden),
            nn.ReLU(),
            linear(hidden, hidden),
            nn.ReLU(),
            linear(hidden, act_dim),
        )
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(init_std)))

    def forward(self, wrench: Tensor) -> tuple[Tensor, Tensor]:
        return torch.tanh(self.net(wrench)), self.log_std.clamp(min=LOG_STD_MIN)


def recovery_loss(policy, recovery, safety_critic, wrench: Tensor, noise: Tensor):
    """`recovery.loss` of the reparameterised sample a~ = tanh mean + std * noise of the policy
    net `policy` (at its parameters), Q_risk frozen; no aux."""
    mean, log_std = policy(wrench)
    return recovery.loss(safety_critic, wrench, mean + log_std.exp() * noise), ()


class RecoveryPolicy:
    """S17 recovery policy. All state (net, log_std, optimiser, RNG) is in `state_dict()`."""

    def __init__(
        self,
        risk_dim: int,
        act_dim: int,
        hidden: int,
        lr: float,
        init_std: float,
        seed: int,
        loss_action: str = "raw",
        risk_reduce: str = "max",
        relief: float = 0.0,
        force_scale: float = 1.0,
    ):
        if loss_action not in LOSS_ACTIONS or risk_reduce not in RISK_REDUCTIONS:
            raise ValueError(f"loss_action must be one of {LOSS_ACTIONS} and risk_reduce one of "
                             f"{RISK_REDUCTIONS}, got {loss_action!r}, {risk_reduce!r}")
        self.loss_action, self.risk_reduce = loss_action, risk_reduce
        # D-SAFE-8: the weight of the into-contact term, and the contact threshold in the
        # scaled wrench's units (obs / force_scale, S19).
        self.relief, self.contact_scaled = float(relief), IN_CONTACT_N / float(force_scale)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.policy = RecoveryMLP(risk_dim, act_dim, hidden, init_std)
        self.opt = gradient.adam(self.policy.parameters(), lr)
        self.generator = torch.Generator().manual_seed(seed)

    def sample(self, wrench: Tensor) -> Tensor:
        """Reparameterised, unclipped a~ = tanh mean + std * noise, shape (B, act_dim)."""
        mean, log_std = self.policy(wrench)
        noise = torch.randn(mean.shape, generator=self.generator, dtype=mean.dtype)
        return mean + log_std.exp() * noise

    def act(self, wrench: np.ndarray, deterministic: bool) -> np.ndarray:
        """One recovery action for one scaled wrench, clipped to [-1, 1] (S14)."""
        with torch.inference_mode():
            w = torch.as_tensor(wrench, dtype=torch.float32).unsqueeze(0)
            a = self.policy(w)[0] if deterministic else self.sample(w)
        return np.clip(a[0].numpy().astype(np.float64), -1.0, 1.0)

    def loss(self, safety_critic, wrench: Tensor, sample: Tensor) -> Tensor:
        """mean_b reduce_k Q_risk_k(w_b, a_b), a_b = the sample as `loss_action` says, plus
        `relief` x mean_b into_contact(w_b, a_b) when relief > 0 (D-SAFE-8)."""
        act = sample.clamp(-1.0, 1.0) if self.loss_action == "executed" else sample
        risk = safety_critic.frozen_risk(wrench, act, self.risk_reduce).mean()
        if self.relief == 0.0:
            return risk
        return risk + self.relief * into_contact(wrench, act, self.contact_scaled).mean()

    def update(self, batch: dict[str, Tensor], safety_critic) -> dict[str, Tensor]:
        """One eager step on `loss` (by default mean_b max_k Q_risk_k(w_b, a~_b)), Q_risk frozen.
        batch: obs (first dims = w)."""
        noise = torch.randn(len(batch["obs"]), len(self.policy.log_std), generator=self.generator)
        return self.step(batch, safety_critic, noise, self.opt)

    def step(self, batch: dict[str, Tensor], safety_critic, noise: Tensor, opt) -> dict:
        """The recovery step, eager or traced into one graph, for given sampling noise (`opt`:
        `self.opt` or its `gradient.AdamState`)."""
        wrench = batch["obs"][:, : safety_critic.risk_dim]
        loss, _ = gradient.step(
            opt, lambda net: recovery_loss(net, self, safety_critic, wrench, noise), self.policy)
        return {"recovery_loss": loss, "recovery_std": self.policy.log_std.detach().exp().mean()}

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(),
            "opt": self.opt.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.opt.load_state_dict(state["opt"])
        self.generator.set_state(state["generator"])
