"""The benchmark's Recovery-RL-style reference and srlvic compute the same update (S39)."""

import os
import sys

import torch

from srlvic.agents import update_risk
from srlvic.agents.recovery import RecoveryPolicy
from srlvic.agents.sac import SAC
from srlvic.agents.safety_critic import SafetyCritic

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "..", "benchmarks"))
import reference_update as ref  # noqa: E402


def _batch():
    g = torch.Generator().manual_seed(0)
    return {
        "obs": torch.randn(32, 9, generator=g),
        "act": torch.rand(32, 4, generator=g) * 2 - 1,
        "rew": torch.randn(32, generator=g),
        "cost": (torch.rand(32, generator=g) < 0.3).float(),
        "next_obs": torch.randn(32, 9, generator=g),
        "mask": (torch.rand(32, generator=g) > 0.2).float(),
    }


def test_sac_and_risk_updates_match_reference():
    kw = dict(lr=1e-3, gamma=0.9, tau=0.01, alpha=0.2, learn_alpha=True, seed=0)
    sac, r_sac = SAC(9, 4, 16, **kw), ref.ReferenceSAC(9, 4, 16, **kw)
    critic = SafetyCritic(6, 4, 16, lr=1e-3, gamma_risk=0.65, tau_risk=0.01, seed=1)
    rec = RecoveryPolicy(6, 4, 16, lr=1e-3, init_std=0.1, seed=2)
    r_risk = ref.ReferenceQRisk(6, 4, 16, 1e-3, 0.65, 0.01, 0.1, seed=1)
    # Keep the initial std small: Recovery RL's log(1 - tanh^2 + 1e-6) differs from our exact
    # correction once tanh saturates, and this test is about everything else being the same.
    with torch.no_grad():
        sac.actor.log_std.weight.mul_(0.1)
        sac.actor.log_std.bias.fill_(-1.0)
    ref.load_sac_from_srlvic(r_sac, sac)
    ref.load_qrisk_from_srlvic(r_risk, critic, rec)
    for _ in range(3):
        batch = _batch()
        ours = sac.update(batch)
        q1, q2, pl, al, _ = r_sac.update_parameters(batch)
        assert abs(float(ours["critic_loss"]) - (q1 + q2)) < 1e-4 * max(1, q1 + q2)
        assert abs(float(ours["actor_loss"]) - pl) < 1e-4 * max(1, abs(pl))
        assert abs(float(ours["alpha_loss"]) - al) < 1e-5 * max(1, abs(al))
        # The reference samples a' from its own copy of the task policy and generator.
        r_sac.generator.set_state(sac.generator.get_state())
        ours = update_risk(critic, rec, sac, batch)
        rq1, rq2, rpl = r_risk.update_parameters(batch, r_sac.policy, r_sac.generator)
        assert abs(float(ours["q_risk_loss"]) - (rq1 + rq2)) < 1e-5
        assert abs(float(ours["recovery_loss"]) - rpl) < 1e-5
        r_sac.generator.set_state(sac.generator.get_state())
    torch.testing.assert_close(
        sac.actor.mean.weight, r_sac.policy.mean_linear.weight, rtol=1e-4, atol=1e-5
    )
    torch.testing.assert_close(rec.policy.log_std, r_risk.policy.log_std, rtol=1e-4, atol=1e-6)
