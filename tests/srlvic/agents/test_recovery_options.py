"""The recovery loss options (D-SAFE-1, D-SAFE-2): the action Q_risk is evaluated at and the
reduction over the twin heads, checked against float64 hand computations on real nets."""

import copy

import pytest
import torch

from experiments.base import agent_config
from srlvic.agents import build
from srlvic.agents.recovery import RecoveryPolicy
from srlvic.agents.safety_critic import SafetyCritic
from tests.srlvic.agents._reference import clone_generator, recovery_sample, twin_q

W, ACT, B = 6, 4, 64


def _batch():
    g = torch.Generator().manual_seed(3)
    return {"obs": torch.randn(B, 9, generator=g)}


def _critic():
    return SafetyCritic(W, ACT, hidden=8, lr=1e-3, gamma_risk=0.65, tau_risk=0.1, seed=1)


def _hand_loss(rec_before, critic, batch, noise, clip: bool, reduce: str) -> float:
    w = batch["obs"][:, :W]
    a = recovery_sample(rec_before.policy, w, noise)
    if clip:
        a = a.clamp(-1.0, 1.0)
    q = twin_q(critic.q_risk, w, a.float(), "sigmoid")
    per = {"max": q.max(0).values, "min": q.min(0).values, "mean": q.mean(0)}[reduce]
    return float(per.mean())


@pytest.mark.parametrize("reduce", ["max", "mean", "min"])
@pytest.mark.parametrize("loss_action", ["raw", "executed"])
def test_recovery_loss_evaluates_the_chosen_action_and_reduction(loss_action, reduce):
    critic, batch = _critic(), _batch()
    # std 3: most samples leave the action box, where 'raw' and 'executed' differ.
    rec = RecoveryPolicy(W, ACT, hidden=8, lr=1e-2, init_std=3.0, seed=0,
                         loss_action=loss_action, risk_reduce=reduce)
    before = copy.deepcopy(rec)
    noise = torch.randn(B, ACT, generator=clone_generator(rec.generator))
    info = rec.update(batch, critic)
    mine = float(info["recovery_loss"])
    assert mine == pytest.approx(_hand_loss(before, critic, batch, noise,
                                            loss_action == "executed", reduce), rel=1e-5)
    # The other choice gives a clearly different loss: the test cannot pass by accident.
    other = _hand_loss(before, critic, batch, noise, loss_action != "executed", reduce)
    assert abs(mine - other) > 1e-4
    assert all(p.grad is None for p in critic.q_risk.parameters())  # Q_risk stays frozen


def test_executed_loss_gives_no_gradient_through_a_clamped_coordinate():
    """The clamp is exact (no straight-through): with every sample beyond +1 in one coordinate,
    that coordinate's risk gradient reaches neither its mean nor its std."""
    critic = _critic()
    rec = RecoveryPolicy(W, ACT, hidden=8, lr=1e-2, init_std=0.01, seed=0,
                         loss_action="executed")
    with torch.no_grad():  # the mean's last layer: coordinate 2 saturates at tanh(50) ~ 1
        last = rec.policy.net[4]
        last.weight[2].zero_()
        last.bias[2] = 50.0
    w = _batch()["obs"][:, :W]
    noise = torch.full((B, ACT), 3.0)  # mean ~1 + 0.01 * 3 > 1 in every coordinate 2
    mean, log_std = rec.policy(w)
    sample = mean + log_std.exp() * noise
    assert torch.all(sample[:, 2] > 1.0)
    loss = rec.loss(critic, w, sample)
    loss.backward()
    assert float(rec.policy.log_std.grad[2]) == 0.0
    assert float(rec.policy.log_std.grad[[0, 1, 3]].abs().sum()) > 0.0


def test_build_passes_the_options_and_old_configs_keep_recovery_rl():
    cfg = agent_config()
    cfg.hidden = cfg.risk_hidden = cfg.recovery_hidden = 8
    assert (cfg.recovery_loss_action, cfg.recovery_risk_reduce) == ("raw", "max")
    cfg.recovery_loss_action, cfg.recovery_risk_reduce = "executed", "mean"
    rec = build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0).recovery_policy
    assert (rec.loss_action, rec.risk_reduce) == ("executed", "mean")
    old = agent_config()  # a config.json written before the keys existed
    old.hidden = old.risk_hidden = old.recovery_hidden = 8
    del old["recovery_loss_action"], old["recovery_risk_reduce"]
    rec = build(old, obs_dim=9, risk_dim=6, act_dim=4, seed=0).recovery_policy
    assert (rec.loss_action, rec.risk_reduce) == ("raw", "max")
    with pytest.raises(ValueError, match="loss_action"):
        RecoveryPolicy(W, ACT, 8, 1e-3, 0.1, 0, loss_action="clipped")


@pytest.mark.slow
def test_compiled_update_matches_eager_with_the_options():
    """D-PERF-1 with the D-SAFE-1/2/8 options: the compiled Q_risk + recovery step computes the
    eager one (float rounding aside)."""
    from srlvic.agents import update_risk

    def agents(compile):
        cfg = agent_config()
        cfg.hidden = cfg.risk_hidden = cfg.recovery_hidden = 16
        cfg.recovery_init_std = 2.0  # samples leave the box, where the clamp matters
        cfg.recovery_loss_action, cfg.recovery_risk_reduce = "executed", "mean"
        cfg.recovery_relief = 0.5  # D-SAFE-8's term in the graph too
        cfg.compile, cfg.compile_after = compile, 1
        return build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0)

    g = torch.Generator().manual_seed(7)
    batches = [{"obs": torch.randn(32, 9, generator=g),
                "act": torch.rand(32, 4, generator=g) * 2 - 1,
                "cost": (torch.rand(32, generator=g) < 0.3).float(),
                "next_obs": torch.randn(32, 9, generator=g),
                "mask": (torch.rand(32, generator=g) > 0.2).float()} for _ in range(3)]
    eager, comp = agents(False), agents(True)
    for batch in batches:
        e = update_risk(eager.safety_critic, eager.recovery_policy, eager.task_policy, batch)
        c = update_risk(comp.safety_critic, comp.recovery_policy, comp.task_policy, batch)
        for k in e:
            torch.testing.assert_close(c[k], e[k], rtol=1e-5, atol=1e-6, msg=k)
