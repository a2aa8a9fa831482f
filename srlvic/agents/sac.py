"""SAC task policy (S19), in the normalised action space [-1, 1]^act_dim.

Twin critics with a Polyak target, tanh-Gaussian actor, fixed or learned temperature, as Recovery
RL's SAC (pranz24) but without its quirks: the actor loss runs after the critic step through a
frozen critic (no critic gradients built), no `.item()` in the update, fused Adam and a foreach
Polyak update. With `compile_after` set (`agent.compile`, D-PERF-1) `update` runs
`_update_fused`, the same update in functional form, as one compiled graph (`agents/fused.py`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

import srlvic.agents.fused as fused
from srlvic.agents.networks import GaussianActor, TwinQ, polyak_, squashed_sample


def _losses_info(critic_loss, actor_loss, q, log_prob, alpha) -> dict[str, Tensor]:
    """The logged scalars of one SAC update, the same on the eager and the compiled path."""
    return {
        "critic_loss": critic_loss.detach(),
        "actor_loss": actor_loss.detach(),
        "q": q.detach().mean(),
        "entropy": -log_prob.detach().mean(),
        "alpha": alpha,
    }


def _adam(params, lr: float) -> torch.optim.Adam:
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # a torch build without the fused CPU kernel
        return torch.optim.Adam(params, lr=lr)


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
    ):
        self.gamma, self.tau, self.learn_alpha = gamma, tau, learn_alpha
        self.target_entropy = -float(act_dim)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.actor = GaussianActor(obs_dim, act_dim, hidden, layernorm=actor_layernorm)
            self.critic = TwinQ(obs_dim, act_dim, hidden, "linear", layernorm=critic_layernorm)
        self.critic_target = TwinQ(obs_dim, act_dim, hidden, "linear", layernorm=critic_layernorm)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        # log_alpha is a parameter even when fixed, so the state has one shape in both modes.
        self.log_alpha = torch.tensor(float(np.log(alpha)), requires_grad=learn_alpha)
        self.actor_opt = _adam(self.actor.parameters(), lr)
        self.critic_opt = _adam(self.critic.parameters(), lr)
        self.alpha_opt = _adam([self.log_alpha], lr) if learn_alpha else None
        self._online = list(self.critic.parameters())
        self._target = list(self.critic_target.parameters())
        self.generator = torch.Generator().manual_seed(seed)
        self.compile_after = compile_after  # D-PERF-1: None = eager only

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.detach().exp()

    def sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """a ~ pi(.|obs) (reparameterised) and log pi(a|obs); used for a' by the safety critic."""
        return self.actor.sample(obs, self.generator)

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        """One action for one scaled observation: the tanh mean or a sample, in [-1, 1]."""
        with torch.inference_mode():
            obs_t = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
            if deterministic:
                a = torch.tanh(self.actor(obs_t)[0])
            else:
                a = self.actor.sample(obs_t, self.generator)[0]
        return np.clip(a[0].numpy().astype(np.float64), -1.0, 1.0)

    def update(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """One gradient step of critic, actor (and temperature). batch: obs, act, rew, next_obs,
        mask."""
        obs, act, rew, next_obs, mask = (
            batch[k] for k in ("obs", "act", "rew", "next_obs", "mask")
        )
        if fused.use_compiled(self.compile_after, self.critic_opt):
            # The noise of a' and a~, drawn here in the eager order; the graph does the rest.
            noise = [torch.randn(act.shape, generator=self.generator) for _ in range(2)]
            adam = [fused.adam_args(o) for o in (self.critic_opt, self.actor_opt, self.alpha_opt)]
            return fused.compiled_function(SAC._update_fused)(self, batch, *noise, adam)
        alpha = self.alpha

        # Critic: MSE of both twins to the Bellman target (`_bellman_target`), a' ~ pi(s').
        with torch.no_grad():
            next_act, next_log_prob = self.sample(next_obs)
            y = self._bellman_target(rew, next_obs, mask, next_act, next_log_prob, alpha)
        q = self.critic(obs, act)  # (2, B)
        critic_loss = (q - y).pow(2).mean(1).sum()  # MSE(Q1, y) + MSE(Q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        # Actor: mean(alpha log pi(a~|s) - min_k Q_k(s, a~)), through the just-updated, frozen
        # critic.
        pi_act, log_prob = self.sample(obs)
        pi_q = self.critic.frozen_select(obs, pi_act, reduce="min")
        actor_loss = (alpha * log_prob - pi_q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        info = _losses_info(critic_loss, actor_loss, q, log_prob, alpha)
        # Temperature: -mean(log_alpha * (log pi + target_entropy)), target entropy -act_dim.
        if self.learn_alpha:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
            info["alpha_loss"] = alpha_loss.detach()

        polyak_(self._target, self._online, self.tau)
        return info

    def _bellman_target(self, rew, next_obs, mask, next_act, next_log_prob, alpha) -> Tensor:
        """Critic target y = r + mask * gamma * (min_k Q'_k(s', a') - alpha log pi(a'|s')),
        a' ~ pi(s'); call without autograd."""
        next_q = self.critic_target.no_grad(next_obs, next_act).min(0).values
        return rew + mask * self.gamma * (next_q - alpha * next_log_prob)

    def _update_fused(
        self, batch: dict[str, Tensor], noise_next: Tensor, noise_pi: Tensor, adam: list
    ) -> dict[str, Tensor]:
        """`update` in functional form for `torch.compile`: the same losses in the same order,
        gradients by torch.func, Adam's arithmetic on the optimisers' own state (`adam`: the
        fused.AdamArgs of critic_opt, actor_opt, alpha_opt)."""
        obs, act, rew, next_obs, mask = (
            batch[k] for k in ("obs", "act", "rew", "next_obs", "mask")
        )
        alpha = self.alpha
        actor_p, critic_p = fused.params_of(self.actor), fused.params_of(self.critic)
        with torch.no_grad():
            next_act, next_log_prob = squashed_sample(*self.actor(next_obs), noise_next)
            y = self._bellman_target(rew, next_obs, mask, next_act, next_log_prob, alpha)

        def critic_loss_fn(p):  # MSE(Q1, y) + MSE(Q2, y)
            q = torch.func.functional_call(self.critic, p, (obs, act))
            return (q - y).pow(2).mean(1).sum(), q

        grads, critic_loss, q = fused.value_and_grads(critic_loss_fn, critic_p)
        fused.adam_(list(critic_p.values()), list(grads.values()), adam[0])

        def actor_loss_fn(p):  # through the just-updated critic, frozen (detached weights)
            pi_act, log_prob = squashed_sample(*torch.func.functional_call(self.actor, p, obs),
                                               noise_pi)
            pi_q = self.critic.frozen_select(obs, pi_act, reduce="min")
            return (alpha * log_prob - pi_q).mean(), log_prob

        grads, actor_loss, log_prob = fused.value_and_grads(actor_loss_fn, actor_p)
        fused.adam_(list(actor_p.values()), list(grads.values()), adam[1])
        info = _losses_info(critic_loss, actor_loss, q, log_prob, alpha)
        if self.learn_alpha:

            def alpha_loss_fn(p):
                return -(p["log_alpha"] * (log_prob.detach() + self.target_entropy)).mean(), ()

            grads, alpha_loss, _ = fused.value_and_grads(
                alpha_loss_fn, {"log_alpha": self.log_alpha}
            )
            fused.adam_([self.log_alpha], [grads["log_alpha"]], adam[2])
            info["alpha_loss"] = alpha_loss.detach()
        polyak_(self._target, self._online, self.tau)
        return info

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": None if self.alpha_opt is None else self.alpha_opt.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        if self.alpha_opt is not None:
            self.alpha_opt.load_state_dict(state["alpha_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.generator.set_state(state["generator"])
