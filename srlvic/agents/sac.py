"""SAC task policy (S19), in the normalised action space [-1, 1]^act_dim.

Twin critics with a Polyak target, tanh-Gaussian actor, fixed or learned temperature, as Recovery
RL's SAC (pranz24) but without its quirks: the actor loss runs after the critic step through a
frozen critic (no critic gradients built), no `.item()` in the update. The three losses are pure
functions of the networks (at their parameters), the batch and the sampling noise; `SAC._update` is
the one update, run eager or, with `compile_after` set (`agent.compile`, D-PERF-1), as one compiled
graph (`agents/gradient.py`).

`critic='crossq'` (D-LEARN-12) is CrossQ's critic instead: BatchNorm in the twins, no target
network, and one forward pass of (s, a) and (s', a') together, so the batch statistics are those of
both; the actor loss reads the critic at its running statistics. It runs eager.

`critic_heads` > 2 (D-LEARN-13) makes the critic a REDQ-style ensemble: every head learns the
same target, the Bellman target takes the minimum over `target_heads` heads drawn at random for
each update (from the learner's generator, outside the graph), and the actor maximises the mean
over all heads. At `target_heads == critic_heads` (2 and 2: SAC) the target and the actor take
the minimum over all heads and nothing is drawn.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

import srlvic.agents.gradient as gradient
from srlvic.agents.networks import GaussianActor, TwinQ, polyak_, squashed_sample
from tasks.choices import CRITICS  # D-LEARN-12: agent.critic


def critic_loss(critic, obs, act, y) -> tuple[Tensor, Tensor]:
    """sum_k MSE(Q_k, y): every head at (s, a) against the Bellman target y; aux Q (heads, B)."""
    q = critic(obs, act)
    return (q - y).pow(2).mean(1).sum(), q


def target_min(next_q: Tensor, subset: Tensor | None) -> Tensor:
    """min_k Q_k(s', a') over the heads `subset` (D-LEARN-13), or over all heads (None), (B,)."""
    if subset is not None:
        next_q = next_q.index_select(0, subset)
    return next_q.min(0).values


def soft_target(rew, mask, gamma: float, next_q, alpha, next_log_prob) -> Tensor:
    """The soft Bellman target y = r + mask * gamma * (next_q - alpha log pi(a'|s'))."""
    return rew + mask * gamma * (next_q - alpha * next_log_prob)


def crossq_critic_loss(critic, obs, act, next_obs, next_act, y_of,
                       subset: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """CrossQ: MSE(Q_k(s, a), y) summed over the heads, with Q(s, a) and Q(s', a') from one
    forward pass of the joint batch (the BatchNorms see both); y = y_of(min_k Q_k(s', a')) over
    the heads `subset` (all: None), the next values held constant. aux Q (heads, B)."""
    n = obs.shape[0]
    q_all = critic(torch.cat([obs, next_obs]), torch.cat([act, next_act]))
    q, next_q = q_all[:, :n], q_all[:, n:].detach()
    y = y_of(target_min(next_q, subset))
    return (q - y).pow(2).mean(1).sum(), q


def actor_loss(actor, critic: TwinQ, obs, noise, alpha,
               reduce: str = "min") -> tuple[Tensor, Tensor]:
    """mean(alpha log pi(a~|s) - min_k Q_k(s, a~)), a~ = tanh(mean + std * noise), through the
    critic frozen (detached weights: no critic gradients); with reduce='mean' the mean over the
    heads instead of the minimum (REDQ, D-LEARN-13); aux log pi(a~|s)."""
    pi_act, log_prob = squashed_sample(*actor(obs), noise)
    pi_q = critic.frozen_select(obs, pi_act, reduce=reduce)
    return (alpha * log_prob - pi_q).mean(), log_prob


def alpha_loss(log_alpha, log_prob: Tensor, target_entropy: float) -> tuple[Tensor, tuple]:
    """Temperature: -mean(log_alpha * (log pi + target_entropy)), log pi held constant; no aux."""
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean(), ()


class SAC:
    """S19 task policy. All state (nets, targets, optimisers, log_alpha, RNG) is in
    `state_dict()`."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: int,
        lr: float,
        gamma: float,
        tau: float,
        alpha: float,
        learn_alpha: bool,
        seed: int,
        compile_after: int | None = None,
        critic_layernorm: bool = False,
        actor_layernorm: bool = False,
        target_entropy: float | None = None,
        critic: str = "target",
        policy_delay: int = 1,
        adam_beta1: float = 0.9,
        critic_heads: int = 2,
        target_heads: int = 2,
    ):
        if critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {critic!r}")
        if not 1 <= target_heads <= critic_heads:
            raise ValueError(f"target_heads must be in [1, critic_heads={critic_heads}], "
                             f"got {target_heads}")
        self.gamma, self.tau, self.learn_alpha = gamma, tau, learn_alpha
        # D-LEARN-12: CrossQ's critic (no target network) and the actor's step every
        # `policy_delay` critic steps (1 = SAC's every step), counted by `self.updates`.
        self.crossq, self.policy_delay, self.updates = critic == "crossq", int(policy_delay), 0
        # The learned temperature's target: -act_dim (SAC's heuristic) unless given (D-LEARN-9).
        self.target_entropy = -float(act_dim) if target_entropy is None else float(target_entropy)
        # D-LEARN-13: a random subset of the heads for each target, the mean for the actor.
        self.heads, self.target_heads = int(critic_heads), int(target_heads)
        self.actor_reduce = "min" if self.target_heads == self.heads else "mean"
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.actor = GaussianActor(obs_dim, act_dim, hidden, layernorm=actor_layernorm)
            self.critic = TwinQ(obs_dim, act_dim, hidden, "linear", layernorm=critic_layernorm,
                                batchnorm=self.crossq, heads=self.heads)
        self.critic_target = None
        if not self.crossq:
            self.critic_target = TwinQ(obs_dim, act_dim, hidden, "linear",
                                       layernorm=critic_layernorm, heads=self.heads)
            self.critic_target.load_state_dict(self.critic.state_dict())
            self.critic_target.requires_grad_(False)
        # log_alpha is a parameter even when fixed, so the state has one shape in both modes.
        self.log_alpha = torch.tensor(float(np.log(alpha)), requires_grad=learn_alpha)
        self.actor_opt = gradient.adam(self.actor.parameters(), lr, adam_beta1)
        self.critic_opt = gradient.adam(self.critic.parameters(), lr, adam_beta1)
        self.alpha_opt = gradient.adam([self.log_alpha], lr, adam_beta1) if learn_alpha else None
        self._online = list(self.critic.parameters())
        self._target = [] if self.crossq else list(self.critic_target.parameters())
        self.generator = torch.Generator().manual_seed(seed)
        # D-PERF-1: None = eager only; CrossQ's BatchNorm statistics move inside the update, which
        # the functional graph does not carry, so it runs eager.
        self.compile_after = None if self.crossq else compile_after

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.detach().exp()

    def sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """a ~ pi(.|obs) (reparameterised) and log pi(a|obs); used for a' by the safety critic."""
        return self.actor.sample(obs, self.generator)

    def act(self, obs: np.ndarray, deterministic: bool,
            noise: np.ndarray | None = None) -> np.ndarray:
        """One action for one scaled observation: the tanh mean or a sample, in [-1, 1]. `noise`
        (act_dim standard-normal values, D-LEARN-8) replaces the sample's own draw from the
        generator, which then draws nothing."""
        with torch.inference_mode():
            obs_t = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
            if deterministic:
                a = torch.tanh(self.actor(obs_t)[0])
            elif noise is not None:
                mean, log_std = self.actor(obs_t)
                eps = torch.as_tensor(np.asarray(noise), dtype=mean.dtype).reshape(mean.shape)
                a = squashed_sample(mean, log_std, eps)[0]
            else:
                a = self.actor.sample(obs_t, self.generator)[0]
        return np.clip(a[0].numpy().astype(np.float64), -1.0, 1.0)

    def update(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """One gradient step of critic, actor (and temperature). batch: obs, act, rew, next_obs,
        mask."""
        # The noise of a' (Bellman target) and of a~ (actor loss), in this order on both paths.
        noise = [torch.randn(batch["act"].shape, generator=self.generator) for _ in range(2)]
        # D-LEARN-13: then the target's heads, drawn only when they are a strict subset.
        subset = None
        if self.target_heads < self.heads:
            subset = torch.randperm(self.heads, generator=self.generator)[:self.target_heads]
        opts = (self.critic_opt, self.actor_opt, self.alpha_opt)
        update = SAC._update
        if gradient.use_compiled(self.compile_after, self.critic_opt):
            opts = tuple(gradient.adam_state(o) for o in opts)
            update = gradient.compiled_function(SAC._update)
        # Counted outside the graph (a constant argument: one graph per value, two at most).
        self.updates += 1
        return update(self, batch, *noise, opts, self.updates % self.policy_delay == 0, subset)

    def _update(self, batch, noise_next: Tensor, noise_pi: Tensor, opts: tuple,
                actor_step: bool = True, subset: Tensor | None = None) -> dict:
        """The update, eager or traced into one graph: the critic step, then (`actor_step`) the
        actor and temperature steps through the updated critic, then Polyak. opts: the optimisers
        of critic, actor and temperature (`gradient.Optimiser`); subset: the target's heads
        (None: all)."""
        obs, act, rew, next_obs, mask = (
            batch[k] for k in ("obs", "act", "rew", "next_obs", "mask")
        )
        alpha = self.alpha
        with torch.no_grad():
            next_act, next_log_prob = squashed_sample(*self.actor(next_obs), noise_next)
            if not self.crossq:
                y = self._bellman_target(rew, next_obs, mask, next_act, next_log_prob, alpha,
                                         subset)
        if self.crossq:
            y_of = lambda next_q: soft_target(rew, mask, self.gamma, next_q, alpha,  # noqa: E731
                                              next_log_prob)
            c_loss, q = gradient.step(opts[0], lambda q_fn: crossq_critic_loss(
                q_fn, obs, act, next_obs, next_act, y_of, subset), self.critic)
        else:
            c_loss, q = gradient.step(opts[0], lambda q_fn: critic_loss(q_fn, obs, act, y),
                                      self.critic)
        info = {"critic_loss": c_loss, "q": q.detach().mean(), "alpha": alpha}
        if actor_step:
            # The actor through the just-updated critic, the temperature on the actor's log pi.
            info["actor_loss"], log_prob = gradient.step(
                opts[1], lambda pi: actor_loss(pi, self.critic, obs, noise_pi, alpha,
                                               self.actor_reduce), self.actor)
            info["entropy"] = -log_prob.detach().mean()
            if self.learn_alpha:
                info["alpha_loss"], _ = gradient.step(
                    opts[2], lambda la: alpha_loss(la, log_prob, self.target_entropy),
                    self.log_alpha)
        if not self.crossq:
            polyak_(self._target, self._online, self.tau)
        return info

    def _bellman_target(self, rew, next_obs, mask, next_act, next_log_prob, alpha,
                        subset: Tensor | None = None) -> Tensor:
        """Critic target y = r + mask * gamma * (min_k Q'_k(s', a') - alpha log pi(a'|s')),
        a' ~ pi(s'), the minimum over the heads `subset` (all: None); call without autograd."""
        next_q = target_min(self.critic_target.no_grad(next_obs, next_act), subset)
        return soft_target(rew, mask, self.gamma, next_q, alpha, next_log_prob)

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": None if self.crossq else self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": None if self.alpha_opt is None else self.alpha_opt.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "generator": self.generator.get_state(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        if not self.crossq:
            self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        if self.alpha_opt is not None:
            self.alpha_opt.load_state_dict(state["alpha_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.generator.set_state(state["generator"])
        self.updates = int(state.get("updates", 0))  # checkpoints before D-LEARN-12: delay 1
