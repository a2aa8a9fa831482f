"""Reference updates written like the Recovery RL code (S39), for `learner_update.py`.

Mirrors recovery_rl/model.py + sac.py + qrisk.py (pranz24 SAC): one QNetwork module with two
separate heads (linear1-3, linear4-6), a GaussianPolicy with separate mean/log_std layers, the actor
loss backpropagated through the (unfrozen) critic, a per-parameter Polyak loop, `.item()` on every
logged loss, plain (non-fused) Adam. Only the torch>=1.5 ordering bug is fixed (the actor loss runs
after the critic step), so the math is the same as srlvic's: `load_from_srlvic` copies our weights
in and the tests check both give the same losses and parameters.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

LOG_SIG_MIN, LOG_SIG_MAX, EPS = -20, 2, 1e-6


class QNetwork(nn.Module):
    def __init__(self, num_inputs, num_actions, hidden_dim, sigmoid=False):
        super().__init__()
        self.linear1 = nn.Linear(num_inputs + num_actions, hidden_dim)
        self.linear2 = nn.Linear(hidden_dim, hidden_dim)
        self.linear3 = nn.Linear(hidden_dim, 1)
        self.linear4 = nn.Linear(num_inputs + num_actions, hidden_dim)
        self.linear5 = nn.Linear(hidden_dim, hidden_dim)
        self.linear6 = nn.Linear(hidden_dim, 1)
        self.sigmoid = sigmoid

    def forward(self, state, action):
        xu = torch.cat([state, action], 1)
        x1 = F.relu(self.linear1(xu))
        x1 = F.relu(self.linear2(x1))
        x1 = self.linear3(x1)
        x2 = F.relu(self.linear4(xu))
        x2 = F.relu(self.linear5(x2))
        x2 = self.linear6(x2)
        if self.sigmoid:
            return torch.sigmoid(x1), torch.sigmoid(x2)
        return x1, x2


class GaussianPolicy(nn.Module):
    def __init__(self, num_inputs, num_actions, hidden_dim):
        super().__init__()
        self.linear1 = nn.Linear(num_inputs, hidden_dim)
        self.linear2 = nn.Linear(hidden_dim, hidden_dim)
        self.mean_linear = nn.Linear(hidden_dim, num_actions)
        self.log_std_linear = nn.Linear(hidden_dim, num_actions)

    def forward(self, state):
        x = F.relu(self.linear1(state))
        x = F.relu(self.linear2(x))
        mean = self.mean_linear(x)
        log_std = torch.clamp(self.log_std_linear(x), min=LOG_SIG_MIN, max=LOG_SIG_MAX)
        return mean, log_std

    def sample(self, state, generator=None):
        mean, log_std = self.forward(state)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator)
        x_t = mean + std * noise  # normal.rsample()
        y_t = torch.tanh(x_t)
        log_prob = -((x_t - mean) ** 2) / (2 * std**2) - log_std - math.log(math.sqrt(2 * math.pi))
        log_prob = log_prob - torch.log(1 - y_t.pow(2) + EPS)
        return y_t, log_prob.sum(1, keepdim=True), torch.tanh(mean)


class StochasticPolicy(nn.Module):
    def __init__(self, num_inputs, num_actions, hidden_dim, init_std):
        super().__init__()
        self.linear1 = nn.Linear(num_inputs, hidden_dim)
        self.linear2 = nn.Linear(hidden_dim, hidden_dim)
        self.mean = nn.Linear(hidden_dim, num_actions)
        self.log_std = nn.Parameter(torch.full((num_actions,), math.log(init_std)))

    def sample(self, state, generator=None):
        x = F.relu(self.linear1(state))
        x = F.relu(self.linear2(x))
        mean = torch.tanh(self.mean(x))
        std = self.log_std.clamp(min=math.log(1e-6)).exp()
        return mean + std * torch.randn(mean.shape, generator=generator)


def soft_update(target, source, tau):
    for target_param, param in zip(target.parameters(), source.parameters(), strict=True):
        target_param.data.copy_(target_param.data * (1.0 - tau) + param.data * tau)


class ReferenceSAC:
    def __init__(self, obs_dim, act_dim, hidden, lr, gamma, tau, alpha, learn_alpha, seed):
        torch.manual_seed(seed)
        self.gamma, self.tau, self.learn_alpha = gamma, tau, learn_alpha
        self.critic = QNetwork(obs_dim, act_dim, hidden)
        self.critic_target = QNetwork(obs_dim, act_dim, hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.policy = GaussianPolicy(obs_dim, act_dim, hidden)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.policy_optim = torch.optim.Adam(self.policy.parameters(), lr=lr)
        self.target_entropy = -float(act_dim)
        self.log_alpha = torch.tensor(math.log(alpha), requires_grad=True)
        self.alpha_optim = torch.optim.Adam([self.log_alpha], lr=lr)
        self.alpha = alpha
        self.generator = torch.Generator().manual_seed(seed)

    def update_parameters(self, batch):
        state, action = batch["obs"], batch["act"]
        reward, next_state = batch["rew"].unsqueeze(1), batch["next_obs"]
        mask = batch["mask"].unsqueeze(1)
        with torch.no_grad():
            next_action, next_log_pi, _ = self.policy.sample(next_state, self.generator)
            qf1_next, qf2_next = self.critic_target(next_state, next_action)
            min_qf_next = torch.min(qf1_next, qf2_next) - self.alpha * next_log_pi
            next_q_value = reward + mask * self.gamma * min_qf_next
        qf1, qf2 = self.critic(state, action)
        qf1_loss = F.mse_loss(qf1, next_q_value)
        qf2_loss = F.mse_loss(qf2, next_q_value)
        self.critic_optim.zero_grad()
        (qf1_loss + qf2_loss).backward()
        self.critic_optim.step()

        pi, log_pi, _ = self.policy.sample(state, self.generator)
        qf1_pi, qf2_pi = self.critic(state, pi)
        policy_loss = ((self.alpha * log_pi) - torch.min(qf1_pi, qf2_pi)).mean()
        self.policy_optim.zero_grad()
        policy_loss.backward()
        self.policy_optim.step()

        if self.learn_alpha:
            alpha_loss = -(self.log_alpha * (log_pi + self.target_entropy).detach()).mean()
            self.alpha_optim.zero_grad()
            alpha_loss.backward()
            self.alpha_optim.step()
            self.alpha = self.log_alpha.exp()
            alpha_tlogs = self.alpha.clone()
        else:
            alpha_loss = torch.tensor(0.0)
            alpha_tlogs = torch.tensor(self.alpha)
        soft_update(self.critic_target, self.critic, self.tau)
        return (
            qf1_loss.item(),
            qf2_loss.item(),
            policy_loss.item(),
            alpha_loss.item(),
            alpha_tlogs.item(),
        )


class ReferenceQRisk:
    """QRiskWrapper with MF recovery: Q_risk step then recovery step on the same batch."""

    def __init__(self, risk_dim, act_dim, hidden, lr, gamma_safe, tau_safe, init_std, seed):
        torch.manual_seed(seed)
        self.risk_dim, self.gamma_safe, self.tau = risk_dim, gamma_safe, tau_safe
        self.safety_critic = QNetwork(risk_dim, act_dim, hidden, sigmoid=True)
        self.safety_critic_target = QNetwork(risk_dim, act_dim, hidden, sigmoid=True)
        self.safety_critic_target.load_state_dict(self.safety_critic.state_dict())
        self.safety_critic_optim = torch.optim.Adam(self.safety_critic.parameters(), lr=lr)
        self.policy = StochasticPolicy(risk_dim, act_dim, hidden, init_std)
        self.policy_optim = torch.optim.Adam(self.policy.parameters(), lr=lr)
        self.generator = torch.Generator().manual_seed(seed)

    def update_parameters(self, batch, policy, policy_generator=None):
        state_batch = batch["obs"][:, : self.risk_dim]
        next_state_full = batch["next_obs"]
        next_state_batch = next_state_full[:, : self.risk_dim]
        action_batch = batch["act"]
        constraint_batch = batch["cost"].unsqueeze(1)
        mask_batch = batch["mask"].unsqueeze(1)
        with torch.no_grad():
            next_state_action, _, _ = policy.sample(next_state_full, policy_generator)
            qf1_next_target, qf2_next_target = self.safety_critic_target(
                next_state_batch, next_state_action
            )
            min_qf_next_target = torch.max(qf1_next_target, qf2_next_target)  # a max, as in RRL
            next_q_value = constraint_batch + mask_batch * self.gamma_safe * min_qf_next_target
        qf1, qf2 = self.safety_critic(state_batch, action_batch)
        qf1_loss = F.mse_loss(qf1, next_q_value)
        qf2_loss = F.mse_loss(qf2, next_q_value)
        self.safety_critic_optim.zero_grad()
        (qf1_loss + qf2_loss).backward()
        self.safety_critic_optim.step()
        soft_update(self.safety_critic_target, self.safety_critic, self.tau)

        pi = self.policy.sample(state_batch, self.generator)
        qf1_pi, qf2_pi = self.safety_critic(state_batch, pi)
        policy_loss = torch.max(qf1_pi, qf2_pi).mean()
        self.policy_optim.zero_grad()
        policy_loss.backward()
        self.policy_optim.step()
        return qf1_loss.item(), qf2_loss.item(), policy_loss.item()


def _copy_twin(ref: QNetwork, twin) -> None:
    """Our TwinQ (two Sequential MLPs) -> the reference's separate heads of one module."""
    heads = [(ref.linear1, ref.linear2, ref.linear3), (ref.linear4, ref.linear5, ref.linear6)]
    for k, layers in enumerate(heads):
        for dst, src in zip(layers, twin._layers(k), strict=True):
            dst.load_state_dict(src.state_dict())


def load_sac_from_srlvic(ref: ReferenceSAC, sac) -> None:
    """Copy srlvic SAC weights and RNG state into the reference (for the equivalence test)."""
    _copy_twin(ref.critic, sac.critic)
    _copy_twin(ref.critic_target, sac.critic_target)
    with torch.no_grad():
        trunk = sac.actor.trunk
        for dst, src in (
            (ref.policy.linear1, trunk[0]),
            (ref.policy.linear2, trunk[2]),
            (ref.policy.mean_linear, sac.actor.mean),
            (ref.policy.log_std_linear, sac.actor.log_std),
        ):
            dst.load_state_dict(src.state_dict())
        ref.log_alpha.copy_(sac.log_alpha)
    ref.alpha = float(sac.alpha) if not ref.learn_alpha else sac.alpha.clone()
    ref.generator.set_state(sac.generator.get_state())


def load_qrisk_from_srlvic(ref: ReferenceQRisk, critic, recovery) -> None:
    _copy_twin(ref.safety_critic, critic.q_risk)
    _copy_twin(ref.safety_critic_target, critic.q_risk_target)
    with torch.no_grad():
        net = recovery.policy.net
        for dst, src in (
            (ref.policy.linear1, net[0]),
            (ref.policy.linear2, net[2]),
            (ref.policy.mean, net[4]),
        ):
            dst.load_state_dict(src.state_dict())
        ref.policy.log_std.copy_(recovery.policy.log_std)
    ref.generator.set_state(recovery.generator.get_state())
