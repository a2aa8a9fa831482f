import copy

import pytest
import torch

from experiments.base import agent_config
from srlvic.agents import build, update_risk
from srlvic.agents.recovery import RecoveryPolicy
from srlvic.agents.safety_critic import SafetyCritic
from tests.srlvic.agents._reference import clone_generator, recovery_sample, twin_q

OBS, W, ACT, B = 9, 6, 4, 6


class FixedPolicy:
    """Task-policy stub: a' is a known function of s', so the target is hand-checkable."""

    def sample(self, obs):
        return torch.tanh(obs[:, -ACT:]), torch.zeros(len(obs))


def _batch():
    g = torch.Generator().manual_seed(0)
    return {
        "obs": torch.randn(B, OBS, generator=g),
        "act": torch.rand(B, ACT, generator=g) * 2 - 1,
        "cost": torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        "next_obs": torch.randn(B, OBS, generator=g),
        "mask": torch.tensor([0.0, 1.0, 1.0, 0.0, 1.0, 0.0]),
    }


def _critic():
    return SafetyCritic(W, ACT, hidden=5, lr=1e-3, gamma_risk=0.65, tau_risk=0.1, seed=0)


def test_q_risk_target_uses_max_twin_mask_and_wrench_only():
    critic, batch = _critic(), _batch()
    before = copy.deepcopy(critic)
    info = critic.update(batch, FixedPolicy())
    a_next = torch.tanh(batch["next_obs"][:, -ACT:])
    next_risk = twin_q(before.q_risk_target, batch["next_obs"][:, :W], a_next, "sigmoid").max(0)
    target = batch["cost"].double() + batch["mask"].double() * 0.65 * next_risk.values
    q = twin_q(before.q_risk, batch["obs"][:, :W], batch["act"], "sigmoid")
    loss = ((q[0] - target) ** 2).mean() + ((q[1] - target) ** 2).mean()
    assert float(info["q_risk_loss"]) == pytest.approx(float(loss), rel=1e-5)
    for t_old, t_new, w in zip(
        before.q_risk_target.parameters(),
        critic.q_risk_target.parameters(),
        critic.q_risk.parameters(),
        strict=True,
    ):
        torch.testing.assert_close(t_new, 0.9 * t_old + 0.1 * w)


def test_violating_terminal_transitions_have_target_one_whatever_follows():
    """S16: with cost 1 and mask 0 the target is exactly 1; the next state and the next action
    do not enter. The loss is then the twins' squared distance to 1, from Q_risk alone."""
    batch = _batch()
    batch["cost"], batch["mask"] = torch.ones(B), torch.zeros(B)
    other = dict(batch, next_obs=batch["next_obs"] * 7.0 + 3.0)
    losses = []
    for b in (batch, other):
        critic = _critic()
        q = twin_q(critic.q_risk, b["obs"][:, :W], b["act"], "sigmoid")
        expected = ((q[0] - 1.0) ** 2).mean() + ((q[1] - 1.0) ** 2).mean()
        losses.append(float(critic.update(b, FixedPolicy())["q_risk_loss"]))
        assert losses[-1] == pytest.approx(float(expected), rel=1e-6)
    assert losses[0] == losses[1]


def test_risk_is_max_twin_of_online_net_in_unit_interval():
    critic, batch = _critic(), _batch()
    w, a = batch["obs"][:, :W], batch["act"]
    with torch.no_grad():
        risk = critic.risk(w, a)
    torch.testing.assert_close(risk.double(), twin_q(critic.q_risk, w, a, "sigmoid").max(0).values)
    assert torch.all((risk > 0) & (risk < 1))


def test_recovery_loss_is_mean_max_risk_of_reparameterised_sample():
    critic, batch = _critic(), _batch()
    rec = RecoveryPolicy(W, ACT, hidden=5, lr=1e-2, init_std=0.1, seed=0)
    before = copy.deepcopy(rec)
    noise = torch.randn(B, ACT, generator=clone_generator(rec.generator))
    info = rec.update(batch, critic)
    w = batch["obs"][:, :W]
    a = recovery_sample(before.policy, w, noise)
    loss = twin_q(critic.q_risk, w, a.float(), "sigmoid").max(0).values.mean()
    assert float(info["recovery_loss"]) == pytest.approx(float(loss), rel=1e-5)
    assert all(p.grad is None for p in critic.q_risk.parameters())  # Q_risk frozen
    assert not torch.equal(before.policy.log_std, rec.policy.log_std)  # gradient reaches log_std


def test_recovery_act_is_clipped_and_deterministic_is_mean():
    rec = RecoveryPolicy(W, ACT, hidden=5, lr=1e-3, init_std=5.0, seed=0)
    w = torch.randn(W).numpy()
    samples = [rec.act(w, deterministic=False) for _ in range(20)]
    assert all(s.shape == (ACT,) and abs(s).max() <= 1.0 for s in samples)
    assert any(abs(s).max() == 1.0 for s in samples)  # std 5 leaves the box before clipping
    with torch.no_grad():
        mean = rec.policy(torch.as_tensor(w).float().unsqueeze(0))[0][0].double().numpy()
    assert rec.act(w, deterministic=True) == pytest.approx(mean)


def test_build_and_combined_update_round_trip():
    cfg = agent_config()
    cfg.hidden = cfg.risk_hidden = cfg.recovery_hidden = 8
    agents = build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0)
    assert all(part is not None for part in agents)
    info = update_risk(agents.safety_critic, agents.recovery_policy, agents.task_policy, _batch())
    assert {"q_risk_loss", "recovery_loss"} <= set(info)
    state = copy.deepcopy(agents.state_dict())
    other = build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=5)
    other.load_state_dict(state)
    i1 = update_risk(agents.safety_critic, agents.recovery_policy, agents.task_policy, _batch())
    i2 = update_risk(other.safety_critic, other.recovery_policy, other.task_policy, _batch())
    for k in i1:
        torch.testing.assert_close(i1[k], i2[k], rtol=0, atol=0)
    cfg.algorithm = "sac"
    sac_only = build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0)
    assert sac_only.safety_critic is None and sac_only.recovery_policy is None
    cfg.algorithm = "ppo"
    with pytest.raises(ValueError, match="algorithm"):
        build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0)
