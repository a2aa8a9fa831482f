"""agent.critic_layernorm / agent.actor_layernorm (D-LEARN-2): LayerNorm before each hidden ReLU.

Every path of the critic (forward, the no-grad Bellman target, the frozen actor-loss path) computes
the same hand-written LayerNorm MLP; the compiled SAC update equals the eager one with it on; off,
the nets and their state-dict layout are exactly the paper's (old checkpoints still load).
"""

import pytest
import torch
from torch import nn

from experiments.base import agent_config
from srlvic.agents import build
from srlvic.agents.networks import GaussianActor, TwinQ
from tests.srlvic.agents.test_compiled import _batches, _flat

OBS, ACT, B, H = 9, 4, 6, 8


def _hand_layernorm(h, norm):
    mean = h.mean(-1, keepdim=True)
    var = h.var(-1, unbiased=False, keepdim=True)
    return (h - mean) / torch.sqrt(var + norm.eps) * norm.weight + norm.bias


def _hand_q(twin, xu):
    l1, n1, _, l2, n2, _, l3 = twin
    h = torch.relu(_hand_layernorm(xu @ l1.weight.T + l1.bias, n1))
    h = torch.relu(_hand_layernorm(h @ l2.weight.T + l2.bias, n2))
    return (h @ l3.weight.T + l3.bias).squeeze(-1)


@pytest.mark.parametrize("head", ["linear", "sigmoid"])
def test_every_critic_path_is_the_hand_written_layernorm_mlp(head):
    torch.manual_seed(0)
    q = TwinQ(OBS, ACT, H, head, layernorm=True)
    with torch.no_grad():  # LayerNorm gains and shifts away from their initial 1 and 0
        for twin in q.twins:
            for m in twin:
                if isinstance(m, nn.LayerNorm):
                    m.weight.uniform_(0.5, 1.5)
                    m.bias.uniform_(-0.3, 0.3)
    x, a = torch.randn(B, OBS), torch.rand(B, ACT) * 2 - 1
    hand = torch.stack([_hand_q(t, torch.cat([x, a], -1)) for t in q.twins])
    hand = torch.sigmoid(hand) if head == "sigmoid" else hand
    out = q(x, a)
    assert out.shape == (2, B)
    torch.testing.assert_close(out, hand)
    torch.testing.assert_close(q.no_grad(x, a), hand)
    act = a.clone().requires_grad_()
    frozen = q.frozen(x, act)
    torch.testing.assert_close(frozen, hand)
    q.frozen_select(x, act, reduce="min").sum().backward()
    assert act.grad is not None and all(p.grad is None for p in q.parameters())
    keys = set(q.state_dict())
    assert {"twins.0.1.weight", "twins.0.4.bias", "twins.1.6.weight"} <= keys  # LN at 1 and 4


def test_off_is_the_paper_net_and_the_actor_takes_layernorm_too():
    plain = TwinQ(OBS, ACT, H, "linear")
    assert sorted(plain.state_dict()) == sorted(
        f"twins.{k}.{i}.{p}" for k in (0, 1) for i in (0, 2, 4) for p in ("weight", "bias"))
    assert not any(isinstance(m, nn.LayerNorm) for m in plain.modules())
    actor = GaussianActor(OBS, ACT, H, layernorm=True)
    assert sum(isinstance(m, nn.LayerNorm) for m in actor.trunk) == 2
    mean, log_std = actor(torch.randn(B, OBS))
    assert mean.shape == log_std.shape == (B, ACT)
    assert [type(m) for m in GaussianActor(OBS, ACT, H).trunk] == [
        nn.Linear, nn.ReLU, nn.Linear, nn.ReLU]


def _sac(compile):
    cfg = agent_config()
    cfg.algorithm = "sac"
    cfg.hidden = 16
    cfg.learn_alpha = True
    cfg.critic_layernorm = cfg.actor_layernorm = True
    cfg.compile, cfg.compile_after = compile, 1
    return build(cfg, obs_dim=OBS, risk_dim=6, act_dim=ACT, seed=0).task_policy


@pytest.mark.slow
def test_compiled_sac_update_with_layernorm_equals_eager():
    eager, comp = _sac(False), _sac(True)
    assert any(isinstance(m, nn.LayerNorm) for m in comp.critic.modules())
    start = _flat(_sac(False).state_dict())
    for batch in _batches(4):
        e_info, c_info = eager.update(batch), comp.update(batch)
        for k in e_info:
            torch.testing.assert_close(c_info[k], e_info[k], rtol=1e-5, atol=1e-6, msg=k)
    e_state, c_state = _flat(eager.state_dict()), _flat(comp.state_dict())
    assert set(e_state) == set(c_state)
    for k, v in e_state.items():
        torch.testing.assert_close(c_state[k], v, rtol=1e-5, atol=1e-6, msg=k)
    for k in ("critic.twins.0.1.weight", "actor.trunk.1.bias", "critic_target.twins.1.4.bias"):
        assert not torch.equal(start[k], c_state[k]), k  # the LayerNorm parameters learned
