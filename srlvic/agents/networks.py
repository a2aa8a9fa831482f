"""Network pieces shared by the task policy, the safety critic and the recovery policy.

- `TwinQ`: independent 2-hidden-layer MLPs on concat(input, action), two of them (SAC's twins) or
  `heads` (agent.critic_heads, D-LEARN-13: a REDQ-style ensemble). `no_grad` (targets) runs
  without autograd; `frozen`, `frozen_select` (actor, recovery losses) give gradients to the action
  only (detached weights), never building or filling critic gradients.
- `GaussianActor`: the SAC tanh-Gaussian actor (S19).
- `layernorm=True` (agent.critic_layernorm / agent.actor_layernorm, D-LEARN-2): a LayerNorm after
  each hidden Linear, before its ReLU (as RLPD's critics); False builds exactly the paper's nets.
- `batchnorm=True` (TwinQ only, agent.critic = 'crossq', D-LEARN-12): a BatchNorm on the input and
  after each hidden Linear, as CrossQ's critic. `forward` uses the batch's statistics (and moves the
  running ones) while the module trains; `no_grad` and `frozen` always use the running statistics.
- `polyak_`: target update theta' <- theta' + tau (theta - theta'), in place.

Every Linear is xavier-uniform initialised with zero bias, as Recovery RL / pranz24 SAC do.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

# S19: SAC's log-std clamp (Recovery RL / pranz24 LOG_SIG_MIN, LOG_SIG_MAX): an algorithm constant.
LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
_LOG2 = math.log(2.0)


def linear(in_dim: int, out_dim: int) -> nn.Linear:
    layer = nn.Linear(in_dim, out_dim)
    nn.init.xavier_uniform_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


def polyak_(target: list[Tensor], online: list[Tensor], tau: float) -> None:
    """theta_target <- (1 - tau) theta_target + tau theta_online, in place (public per-tensor
    lerps; in the compiled graph inductor fuses them with the rest of the update)."""
    with torch.no_grad():
        for t, o in zip(target, online, strict=True):
            t.lerp_(o, tau)


# D-LEARN-12: CrossQ's batch normalisation (torch's momentum convention: the running statistics move
# 1 % of the way to each batch's; CrossQ's flax momentum 0.99 is the same), and its epsilon.
BN_MOMENTUM = 0.01
BN_EPS = 1e-3


def batch_norm(dim: int) -> nn.BatchNorm1d:
    return nn.BatchNorm1d(dim, eps=BN_EPS, momentum=BN_MOMENTUM)


def hidden_layers(in_dim: int, hidden: int, layernorm: bool,
                  batchnorm: bool = False) -> list[nn.Module]:
    """Linear-(norm)-ReLU-Linear-(norm)-ReLU: the two hidden layers of every net; the norm is a
    LayerNorm (`layernorm`), a BatchNorm (`batchnorm`) or none."""
    layers: list[nn.Module] = []
    for d in (in_dim, hidden):
        norm = [nn.LayerNorm(hidden)] if layernorm else [batch_norm(hidden)] if batchnorm else []
        layers += [linear(d, hidden), *norm, nn.ReLU()]
    return layers


Norm = nn.LayerNorm | nn.BatchNorm1d


def _norm(h: Tensor, norm: Norm | None, detach: bool = False) -> Tensor:
    """The norm at h, as in evaluation: a BatchNorm at its running statistics (never moved)."""
    if norm is None:
        return h
    w, b = (norm.weight.detach(), norm.bias.detach()) if detach else (norm.weight, norm.bias)
    if isinstance(norm, nn.BatchNorm1d):
        return nn.functional.batch_norm(h, norm.running_mean, norm.running_var, w, b,
                                        training=False, eps=norm.eps)
    return nn.functional.layer_norm(h, norm.normalized_shape, w, b, norm.eps)


class TwinQ(nn.Module):
    """Q_1 .. Q_heads (input, action) -> (heads, B): independent Linear-ReLU-Linear-ReLU-Linear
    MLPs, two by default (SAC's twins; more: D-LEARN-13), with `layernorm` a LayerNorm before each
    ReLU (D-LEARN-2), with `batchnorm` a BatchNorm on the input and before each ReLU (D-LEARN-12).

    head: 'linear' (reward critic) or 'sigmoid' (Q_risk, S16: outputs in (0, 1)).
    """

    def __init__(self, in_dim: int, act_dim: int, hidden: int, head: str,
                 layernorm: bool = False, batchnorm: bool = False, heads: int = 2):
        super().__init__()
        if head not in ("linear", "sigmoid"):
            raise ValueError(f"head must be 'linear' or 'sigmoid', got {head!r}")
        if layernorm and batchnorm:
            raise ValueError("a TwinQ takes one norm: layernorm or batchnorm, not both")
        if heads < 2:
            raise ValueError(f"a TwinQ has at least 2 heads, got {heads}")
        self.head = head
        self.twins = nn.ModuleList(
            nn.Sequential(*([batch_norm(in_dim + act_dim)] if batchnorm else []),
                          *hidden_layers(in_dim + act_dim, hidden, layernorm, batchnorm),
                          linear(hidden, 1))
            for _ in range(heads)
        )
        # Per twin: its three Linears, its input norm (None without) and its two hidden norms
        # (None, None without).
        self._linears = [tuple(m for m in t if isinstance(m, nn.Linear)) for t in self.twins]
        norms = [tuple(m for m in t if isinstance(m, Norm)) for t in self.twins]
        self._in_norms = [n[0] if batchnorm else None for n in norms]
        self._norms = [(n[1:] if batchnorm else n) or (None, None) for n in norms]

    def _layers(self, k: int) -> tuple[nn.Linear, nn.Linear, nn.Linear]:
        return self._linears[k]

    def _out(self, q: Tensor) -> Tensor:
        return torch.sigmoid(q) if self.head == "sigmoid" else q

    def forward(self, x: Tensor, act: Tensor) -> Tensor:
        """Q_k(x, act) for every head k with gradients to the weights, shape (heads, B)."""
        xu = torch.cat([x, act], dim=-1)
        return self._out(torch.stack([twin(xu).squeeze(-1) for twin in self.twins]))

    @torch.no_grad()
    def _twin_activations(self, x: Tensor, act: Tensor) -> tuple[list, list, Tensor]:
        """No-grad forward; returns the hidden activations h1[k], h2[k] and the outputs
        (heads, B)."""
        xu = torch.cat([x, act], dim=-1)
        h1, h2, q = [], [], []
        for k in range(len(self.twins)):
            (l1, l2, l3), (n1, n2) = self._layers(k), self._norms[k]
            xu_k = _norm(xu, self._in_norms[k])
            h1.append(_norm(torch.addmm(l1.bias, xu_k, l1.weight.T), n1).relu_())
            h2.append(_norm(torch.addmm(l2.bias, h1[k], l2.weight.T), n2).relu_())
            q.append(torch.addmm(l3.bias, h2[k], l3.weight.T).squeeze(-1))
        return h1, h2, self._out(torch.stack(q))

    def no_grad(self, x: Tensor, act: Tensor) -> Tensor:
        """Q_k(x, act), shape (heads, B), without autograd (Bellman targets)."""
        return self._twin_activations(x, act)[2]

    def frozen(self, x: Tensor, act: Tensor) -> Tensor:
        """Same value as forward, but gradients reach only `x`/`act`, never the weights."""
        xu = torch.cat([x, act], dim=-1)
        q = []
        for k in range(len(self.twins)):
            (l1, l2, l3), (n1, n2) = self._layers(k), self._norms[k]
            h = _norm(xu, self._in_norms[k], detach=True)
            h = nn.functional.linear(h, l1.weight.detach(), l1.bias.detach())
            h = torch.relu(_norm(h, n1, detach=True))
            h = nn.functional.linear(h, l2.weight.detach(), l2.bias.detach())
            h = torch.relu(_norm(h, n2, detach=True))
            q.append(nn.functional.linear(h, l3.weight.detach(), l3.bias.detach()).squeeze(-1))
        return self._out(torch.stack(q))

    def frozen_select(self, x: Tensor, act: Tensor, reduce: str) -> Tensor:
        """min_k (reduce='min'), max_k ('max') or the mean over k ('mean', D-LEARN-13) of
        Q_k(x, act), shape (B,), differentiable in `act` only, the weights frozen: plain autograd
        through `frozen` (D-PERF-2: a hand-derived backward through the selected twin only gained
        at most 5 % and lost at hidden 64)."""
        q = self.frozen(x, act)
        if reduce == "mean":
            return q.mean(0)
        return q.min(0).values if reduce == "min" else q.max(0).values


class GaussianActor(nn.Module):
    """S19 tanh-Gaussian policy: a = tanh(u), u ~ N(mean(s), std(s)), with the tanh log-prob
    correction log pi(a|s) = sum_i [log N(u_i) - log(1 - tanh(u_i)^2)]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, layernorm: bool = False):
        super().__init__()
        self.trunk = nn.Sequential(*hidden_layers(obs_dim, hidden, layernorm))
        self.mean = linear(hidden, act_dim)
        self.log_std = linear(hidden, act_dim)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        h = self.trunk(obs)
        return self.mean(h), self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: Tensor, generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
        """Reparameterised sample and its log-prob, shapes (B, act_dim), (B,)."""
        mean, log_std = self(obs)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return squashed_sample(mean, log_std, noise)


def squashed_sample(mean: Tensor, log_std: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
    """a = tanh(u), u = mean + std * noise, and log pi(a|s) (S19), for given standard-normal noise
    (the compiled path draws the noise outside its graph, D-PERF-1)."""
    u = mean + log_std.exp() * noise
    # log N(u; mean, std) = -noise^2/2 - log_std - log(2 pi)/2;
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), the stable form of the correction.
    log_prob = (
        -0.5 * noise.pow(2)
        - log_std
        - 0.5 * math.log(2 * math.pi)
        - 2.0 * (_LOG2 - u - nn.functional.softplus(-2.0 * u))
    ).sum(-1)
    return torch.tanh(u), log_prob
