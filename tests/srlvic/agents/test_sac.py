import copy

import numpy as np
import pytest
import torch

from srlvic.agents.sac import SAC
from tests.srlvic.agents._reference import actor_sample, clone_generator, twin_q

OBS, ACT, B = 3, 2, 5


def _batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(B, OBS, generator=g),
        "act": torch.rand(B, ACT, generator=g) * 2 - 1,
        "rew": torch.randn(B, generator=g),
        "next_obs": torch.randn(B, OBS, generator=g),
        "mask": torch.tensor([1.0, 0.0, 1.0, 1.0, 0.0]),
    }


def _sac(learn_alpha, alpha=0.2):
    return SAC(
        OBS,
        ACT,
        hidden=4,
        lr=1e-3,
        gamma=0.9,
        tau=0.05,
        alpha=alpha,
        learn_alpha=learn_alpha,
        seed=3,
    )


@pytest.mark.parametrize("learn_alpha", [False, True])
def test_losses_match_hand_computation(learn_alpha):
    sac, batch = _sac(learn_alpha, alpha=0.3), _batch()
    before = copy.deepcopy(sac)
    gen = clone_generator(sac.generator)
    noise_next = torch.randn(B, ACT, generator=gen)  # a' for the target comes first ...
    noise_pi = torch.randn(B, ACT, generator=gen)  # ... then a~ for the actor loss
    info = sac.update(batch)
    alpha = 0.3

    # Critic: y = r + mask*gamma*(min Q'(s', a') - alpha log pi(a'|s')); loss = MSE1 + MSE2.
    a_next, logp_next = actor_sample(before.actor, batch["next_obs"], noise_next)
    q_next = twin_q(before.critic_target, batch["next_obs"], a_next, "linear").min(0).values
    y = batch["rew"].double() + batch["mask"].double() * 0.9 * (q_next - alpha * logp_next)
    q = twin_q(before.critic, batch["obs"], batch["act"], "linear")
    critic_loss = ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean()
    assert float(info["critic_loss"]) == pytest.approx(float(critic_loss), rel=1e-5)

    # Actor: mean(alpha log pi - min Q) with the critic AFTER its step (unchanged by the actor
    # step).
    a_pi, logp_pi = actor_sample(before.actor, batch["obs"], noise_pi)
    q_pi = twin_q(sac.critic, batch["obs"], a_pi, "linear").min(0).values
    actor_loss = (alpha * logp_pi - q_pi).mean()
    assert float(info["actor_loss"]) == pytest.approx(float(actor_loss), rel=1e-5, abs=1e-6)

    if learn_alpha:
        alpha_loss = -(np.log(alpha) * (logp_pi - ACT)).mean()  # target entropy = -act_dim
        assert float(info["alpha_loss"]) == pytest.approx(float(alpha_loss), rel=1e-5)
        assert float(sac.log_alpha.detach()) != pytest.approx(np.log(alpha))
    else:
        assert "alpha_loss" not in info
        assert float(sac.log_alpha.detach()) == pytest.approx(np.log(alpha))

    # Polyak: target <- (1 - tau) target + tau online (the online critic after its step).
    for t_old, t_new, w in zip(
        before.critic_target.parameters(),
        sac.critic_target.parameters(),
        sac.critic.parameters(),
        strict=True,
    ):
        torch.testing.assert_close(t_new, 0.95 * t_old + 0.05 * w)
    assert all(not isinstance(v, float) and v.requires_grad is False for v in info.values())


def test_actor_step_leaves_critic_untouched_and_gradient_matches_autograd():
    sac, batch = _sac(False), _batch(1)
    obs = batch["obs"]
    act = (torch.rand(B, ACT) * 2 - 1).requires_grad_()
    value = sac.critic.frozen_select(obs, act, reduce="min")
    value.sum().backward()
    assert all(p.grad is None for p in sac.critic.parameters())
    act2 = act.detach().clone().requires_grad_()
    sac.critic(obs, act2).min(0).values.sum().backward()
    torch.testing.assert_close(value, sac.critic(obs, act.detach()).min(0).values)
    torch.testing.assert_close(act.grad, act2.grad)


def test_log_prob_has_tanh_correction():
    sac = _sac(False)
    obs = torch.randn(7, OBS)
    gen = clone_generator(sac.generator)
    a, logp = sac.sample(obs)
    a_ref, logp_ref = actor_sample(sac.actor, obs, torch.randn(7, ACT, generator=gen))
    torch.testing.assert_close(a.double(), a_ref, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(logp.double(), logp_ref, rtol=1e-4, atol=1e-4)


def test_act_shapes_and_determinism():
    sac = _sac(False)
    obs = np.random.default_rng(0).normal(size=OBS)
    a1, a2 = sac.act(obs, deterministic=True), sac.act(obs, deterministic=True)
    assert a1.shape == (ACT,) and np.all(np.abs(a1) <= 1) and np.array_equal(a1, a2)
    assert not np.array_equal(sac.act(obs, False), sac.act(obs, False))


def test_state_dict_round_trip_continues_identically():
    sac, batch = _sac(True), _batch(2)
    sac.update(batch)
    state = copy.deepcopy(sac.state_dict())
    other = SAC(
        OBS, ACT, hidden=4, lr=1e-3, gamma=0.9, tau=0.05, alpha=0.3, learn_alpha=True, seed=99
    )
    other.load_state_dict(state)
    i1, i2 = sac.update(batch), other.update(batch)
    for k in i1:
        torch.testing.assert_close(i1[k], i2[k], rtol=0, atol=0)
    for p1, p2 in zip(sac.actor.parameters(), other.actor.parameters(), strict=True):
        torch.testing.assert_close(p1, p2, rtol=0, atol=0)
