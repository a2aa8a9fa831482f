"""Hand computations for the agent tests: plain float64 MLPs written from the equations."""

from __future__ import annotations

import math

import torch


@torch.no_grad()
def twin_q(twin, x, a, head):
    """(2, B) float64 Q values of a TwinQ from its weights, layer by layer."""
    xu = torch.cat([x, a], -1).double()
    out = []
    for k in range(2):
        h = xu
        for i, layer in enumerate(twin._layers(k)):
            h = h @ layer.weight.double().T + layer.bias.double()
            if i < 2:
                h = torch.clamp(h, min=0)
        q = h[:, 0]
        out.append(1 / (1 + torch.exp(-q)) if head == "sigmoid" else q)
    return torch.stack(out)


@torch.no_grad()
def actor_sample(actor, obs, noise):
    """tanh-Gaussian sample and log-prob with the textbook tanh correction, float64."""
    sd = {k: v.double() for k, v in actor.state_dict().items()}
    h = torch.clamp(obs.double() @ sd["trunk.0.weight"].T + sd["trunk.0.bias"], min=0)
    h = torch.clamp(h @ sd["trunk.2.weight"].T + sd["trunk.2.bias"], min=0)
    mean = h @ sd["mean.weight"].T + sd["mean.bias"]
    log_std = torch.clamp(h @ sd["log_std.weight"].T + sd["log_std.bias"], -20, 2)
    std = torch.exp(log_std)
    u = mean + std * noise.double()
    a = torch.tanh(u)
    log_n = -((u - mean) ** 2) / (2 * std**2) - log_std - 0.5 * math.log(2 * math.pi)
    return a, (log_n - torch.log(1 - a**2)).sum(-1)


@torch.no_grad()
def recovery_sample(policy, wrench, noise):
    sd = {k: v.double() for k, v in policy.state_dict().items()}
    h = torch.clamp(wrench.double() @ sd["net.0.weight"].T + sd["net.0.bias"], min=0)
    h = torch.clamp(h @ sd["net.2.weight"].T + sd["net.2.bias"], min=0)
    mean = torch.tanh(h @ sd["net.4.weight"].T + sd["net.4.bias"])
    return mean + torch.exp(sd["log_std"]) * noise.double()


def clone_generator(gen: torch.Generator) -> torch.Generator:
    g = torch.Generator()
    g.set_state(gen.get_state())
    return g
