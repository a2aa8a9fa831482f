"""agent.critic = 'crossq' (D-LEARN-12): CrossQ's task critic, agent.policy_delay, agent.adam_beta1.

The critic's loss is the hand-computed one of one joint forward pass, its next-state half held
constant; the BatchNorms use the joint batch's statistics in training and the running statistics
in the actor's frozen path; there is no target network; the actor steps every `policy_delay`
critic steps; a checkpoint resumes exactly; and the config refuses CrossQ with LayerNorm.
"""

import pytest
import torch
from torch import nn

from experiments import srl_vic
from srlvic.agents.networks import BN_EPS, TwinQ
from srlvic.agents.sac import SAC, crossq_critic_loss, soft_target
from srlvic.run import config_checks
from tests.srlvic.agents.test_compiled import _batches

OBS, ACT, B, H = 9, 4, 6, 8


def _sac(**kw) -> SAC:
    return SAC(OBS, ACT, H, 3e-3, 0.9, 0.005, 0.2, True, seed=3, critic="crossq", **kw)


def _hand_q(twin, xu):
    """One twin in training mode: each BatchNorm at the batch's own mean and biased variance."""
    bn0, l1, bn1, _, l2, bn2, _, l3 = twin
    def bn(h, n):  # noqa: E306
        return (h - h.mean(0)) / torch.sqrt(h.var(0, unbiased=False) + n.eps) * n.weight + n.bias
    h = torch.relu(bn(bn(xu, bn0) @ l1.weight.T + l1.bias, bn1))
    h = torch.relu(bn(h @ l2.weight.T + l2.bias, bn2))
    return (h @ l3.weight.T + l3.bias).squeeze(-1)


def test_the_loss_is_one_joint_pass_with_the_next_half_held_constant():
    torch.manual_seed(0)
    q = TwinQ(OBS, ACT, H, "linear", batchnorm=True)
    b = _batches(1)[0]
    n = b["obs"].shape[0]
    next_act = torch.rand(n, ACT) * 2 - 1
    y_of = lambda next_q: soft_target(b["rew"], b["mask"], 0.9, next_q, 0.2,  # noqa: E731
                                      torch.zeros(n))
    loss, q_sa = crossq_critic_loss(q, b["obs"], b["act"], b["next_obs"], next_act, y_of)
    xu = torch.cat([torch.cat([b["obs"], b["next_obs"]]), torch.cat([b["act"], next_act])], -1)
    hand = torch.stack([_hand_q(t, xu) for t in q.twins])
    y = b["rew"] + b["mask"] * 0.9 * hand[:, n:].min(0).values
    torch.testing.assert_close(q_sa, hand[:, :n])
    torch.testing.assert_close(loss, (hand[:, :n] - y).pow(2).mean(1).sum())
    # The batch statistics are those of both halves: (s, a) alone gives other values.
    assert not torch.allclose(q(b["obs"], b["act"]), q_sa)
    # No gradient through the target: the loss's gradient equals that of the loss with y fixed.
    g = torch.autograd.grad(loss, list(q.parameters()))
    fixed = (q(xu[:, :OBS], xu[:, OBS:])[:, :n] - y.detach()).pow(2).mean(1).sum()
    g_fixed = torch.autograd.grad(fixed, list(q.parameters()))
    for a, c in zip(g, g_fixed, strict=True):
        torch.testing.assert_close(a, c)


def test_the_frozen_path_reads_the_running_statistics_and_the_forward_moves_them():
    torch.manual_seed(1)
    q = TwinQ(OBS, ACT, H, "linear", batchnorm=True)
    x, a = torch.randn(B, OBS) * 3 + 1, torch.rand(B, ACT) * 2 - 1
    bn = q.twins[0][0]
    before = bn.running_mean.clone()
    q(x, a)  # training mode: moves the running statistics 1 % towards the batch's
    batch_mean = torch.cat([x, a], -1).mean(0)
    torch.testing.assert_close(bn.running_mean, 0.99 * before + 0.01 * batch_mean)
    assert bn.eps == BN_EPS
    frozen, no_grad = q.frozen(x, a), q.no_grad(x, a)
    q.eval()
    torch.testing.assert_close(frozen, q(x, a))
    torch.testing.assert_close(no_grad, q(x, a))


def _same(before, params) -> bool:
    return all(torch.equal(p, c) for p, c in zip(before, params, strict=True))


def test_no_target_network_the_actor_every_third_step_and_beta1():
    sac = _sac(policy_delay=3, adam_beta1=0.5)
    assert sac.critic_target is None and sac.state_dict()["critic_target"] is None
    assert all(g["betas"] == (0.5, 0.999) for o in (sac.actor_opt, sac.critic_opt, sac.alpha_opt)
               for g in o.param_groups)
    assert any(isinstance(m, nn.BatchNorm1d) for m in sac.critic.modules())
    moved = []
    for batch in _batches(6):
        actor = [p.detach().clone() for p in sac.actor.parameters()]
        critic = [p.detach().clone() for p in sac.critic.parameters()]
        info = sac.update(batch)
        moved.append(not _same(actor, sac.actor.parameters()))
        assert not _same(critic, sac.critic.parameters())
        assert ("actor_loss" in info) == moved[-1]
    assert moved == [False, False, True, False, False, True]


def test_a_checkpoint_resumes_exactly():
    batches = _batches(7)
    straight, resumed = _sac(policy_delay=3), _sac(policy_delay=3)
    for batch in batches[:4]:
        straight.update(batch)
        resumed.update(batch)
    state = resumed.state_dict()
    resumed = _sac(policy_delay=3)
    resumed.load_state_dict(state)
    for batch in batches[4:]:
        straight.update(batch)
        resumed.update(batch)
    for a, b in zip(straight.critic.state_dict().values(), resumed.critic.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)  # the BatchNorms' running statistics too
    for a, b in zip(straight.actor.parameters(), resumed.actor.parameters(), strict=True):
        assert torch.equal(a, b)


def test_the_config_refuses_crossq_with_a_layernorm_critic():
    config = srl_vic.get_config("quick")
    config.agent.critic = "crossq"
    with pytest.raises(config_checks.ConfigError, match="agent.critic_layernorm"):
        config_checks.validate(config)
    config.agent.critic_layernorm = False
    config_checks.validate(config)
