"""agent.critic_heads, agent.critic_target_heads (D-LEARN-13): the REDQ-style task critic.

One eager update of a 5-head critic is recomputed by hand: the noise and then the target's two
heads drawn from the learner's generator, the Bellman target as the minimum over those two target
heads, every head's MSE, one Adam step, then the actor's step through the updated critic on the
mean over all heads. The compiled update matches the eager one; at a subset of all the heads
nothing is drawn and the actor takes the minimum (SAC); the config passes the keys through and
refuses a subset larger than the heads.
"""

import copy

import pytest
import torch

from experiments import srl_vic
from experiments.base import agent_config
from srlvic.agents import build
from srlvic.agents.networks import squashed_sample
from srlvic.agents.sac import SAC
from srlvic.run import config_checks
from tests.srlvic.agents.test_compiled import _batches

OBS, ACT, H, HEADS = 9, 4, 8, 5
GAMMA, LR = 0.9, 3e-3


def _sac(heads=HEADS, target_heads=2, **kw) -> SAC:
    return SAC(OBS, ACT, H, LR, GAMMA, 0.005, 0.2, False, seed=4, critic_heads=heads,
               target_heads=target_heads, **kw)


def _hand_update(sac: SAC, batch: dict) -> dict:
    """The update of D-LEARN-13 written out on `sac` (eager, fixed temperature): the subset it
    drew, every target head's Q(s', a') (HEADS, B), the critic's loss, and the actor's loss with
    the mean over the heads and with their minimum."""
    noise_next = torch.randn(batch["act"].shape, generator=sac.generator)
    noise_pi = torch.randn(batch["act"].shape, generator=sac.generator)
    subset = torch.randperm(HEADS, generator=sac.generator)[:2]
    alpha = sac.alpha
    with torch.no_grad():
        next_act, log_prob = squashed_sample(*sac.actor(batch["next_obs"]), noise_next)
        next_q = torch.stack([twin(torch.cat([batch["next_obs"], next_act], -1)).squeeze(-1)
                              for twin in sac.critic_target.twins])
        drawn = next_q[subset.tolist()].min(0).values
        y = batch["rew"] + batch["mask"] * GAMMA * (drawn - alpha * log_prob)
    q = sac.critic(batch["obs"], batch["act"])
    c_loss = sum((q[k] - y).pow(2).mean() for k in range(HEADS))
    sac.critic_opt.zero_grad()
    c_loss.backward()
    sac.critic_opt.step()
    pi_act, log_pi = squashed_sample(*sac.actor(batch["obs"]), noise_pi)
    critic = copy.deepcopy(sac.critic).requires_grad_(False)
    pi_q = critic(batch["obs"], pi_act)
    a_loss = (alpha * log_pi - pi_q.mean(0)).mean()
    a_loss_min = (alpha * log_pi - pi_q.min(0).values).mean()
    return {"subset": subset, "next_q": next_q, "critic_loss": c_loss.detach(),
            "actor_loss": a_loss.detach(), "actor_loss_min": a_loss_min.detach()}


def test_one_update_is_redqs_written_out_by_hand():
    batch = _batches(1)[0]
    sac = _sac()
    hand = copy.deepcopy(sac)
    hand_gen = hand.generator
    assert sac.actor_reduce == "mean" and len(sac.critic.twins) == HEADS
    info = sac.update(batch)
    hand = _hand_update(hand, batch)
    # One Adam step turns a near-zero gradient into a step of +-lr, so a float-rounding flip of
    # its sign moves a weight by 2 lr: the losses are compared, not the weights after the step.
    torch.testing.assert_close(info["critic_loss"], hand["critic_loss"], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(info["actor_loss"], hand["actor_loss"], atol=1e-4, rtol=1e-3)
    assert (hand["actor_loss"] - hand["actor_loss_min"]).abs() > 1e-2  # the mean, not the min
    # Both drew the same numbers, so the generators stand at the same state.
    assert torch.equal(sac.generator.get_state(), hand_gen.get_state())
    # The subset matters: the minimum over all five target heads is another target.
    subset, next_q = hand["subset"].tolist(), hand["next_q"]
    assert len(set(subset)) == 2
    assert not torch.equal(next_q.min(0).values, next_q[subset].min(0).values)


def test_every_head_learns_and_the_subset_changes_from_update_to_update():
    sac = _sac()
    before = [p.clone() for p in sac.critic.parameters()]
    draws = set()
    for batch in _batches(6):
        state = sac.generator.get_state()
        sac.update(batch)
        g = torch.Generator()
        g.set_state(state)
        torch.randn(batch["act"].shape, generator=g), torch.randn(batch["act"].shape, generator=g)
        draws.add(tuple(torch.randperm(HEADS, generator=g)[:2].tolist()))
    assert len(draws) > 1
    moved = [not torch.equal(b, p) for b, p in zip(before, sac.critic.parameters(), strict=True)]
    assert all(moved)


def test_the_whole_set_of_heads_draws_nothing_and_takes_the_minimum():
    batch = _batches(1)[0]
    sac = _sac(heads=3, target_heads=3)
    assert sac.actor_reduce == "min"
    g = torch.Generator()
    g.set_state(sac.generator.get_state())
    sac.update(batch)
    torch.randn(batch["act"].shape, generator=g), torch.randn(batch["act"].shape, generator=g)
    assert torch.equal(sac.generator.get_state(), g.get_state())
    with pytest.raises(ValueError, match="target_heads"):
        _sac(heads=3, target_heads=4)
    with pytest.raises(ValueError, match="at least 2 heads"):
        _sac(heads=1, target_heads=1)


def test_the_config_keys_build_the_ensemble():
    cfg = agent_config()
    cfg.algorithm, cfg.hidden = "sac", 16
    cfg.critic_heads, cfg.critic_target_heads = 10, 2
    sac = build(cfg, obs_dim=OBS, risk_dim=6, act_dim=ACT, seed=0).task_policy
    assert len(sac.critic.twins) == len(sac.critic_target.twins) == 10
    assert (sac.heads, sac.target_heads, sac.actor_reduce) == (10, 2, "mean")
    assert build(agent_config(), obs_dim=OBS, risk_dim=6, act_dim=ACT,
                 seed=0).task_policy.actor_reduce == "min"


@pytest.mark.slow
def test_the_compiled_update_matches_the_eager_one():
    eager, comp = _sac(critic_layernorm=True), _sac(critic_layernorm=True, compile_after=1)
    for batch in _batches(4):
        e, c = eager.update(batch), comp.update(batch)
        torch.testing.assert_close(c["critic_loss"], e["critic_loss"], atol=1e-5, rtol=1e-4)
    for p, q in zip(eager.critic.parameters(), comp.critic.parameters(), strict=True):
        torch.testing.assert_close(p, q, atol=1e-5, rtol=1e-4)
    for p, q in zip(eager.actor.parameters(), comp.actor.parameters(), strict=True):
        torch.testing.assert_close(p, q, atol=1e-5, rtol=1e-4)


def test_the_config_refuses_a_subset_above_the_heads():
    config = srl_vic.get_config("quick")
    config.agent.critic_heads, config.agent.critic_target_heads = 10, 2
    config_checks.validate(config)
    config.agent.critic_target_heads = 11
    with pytest.raises(config_checks.ConfigError, match="agent.critic_target_heads"):
        config_checks.validate(config)
