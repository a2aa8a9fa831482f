"""D-SAFE-8, the recovery loss's into-contact term: its value against hand computations, and a
recovery trained with it turning a push into the contact into a move along the measured force."""

import pytest
import torch

from analysis import safety
from experiments.base import agent_config
from srlvic.agents import build
from srlvic.agents.recovery import IN_CONTACT_N, RecoveryPolicy, into_contact
from srlvic.agents.safety_critic import SafetyCritic

W, ACT = 6, 4
FORCE_SCALE = 10.0  # the default agent.force_scale: 1 N is 0.1 in scaled units


def _wrench(fx, fy):
    w = torch.zeros(len(fx), W)
    w[:, 0], w[:, 1] = torch.tensor(fx), torch.tensor(fy)
    return w


def test_the_contact_threshold_is_the_audits():
    assert IN_CONTACT_N == safety.IN_CONTACT_N


def test_into_contact_is_the_move_against_the_unit_force_in_contact_only():
    # Scaled forces: 0.5 (5 N) along +x; 0.3, 0.4 (5 N) at an angle; 0.05 (0.5 N: not in contact).
    w = _wrench([0.5, 0.5, 0.5, 0.3, 0.05], [0.0, 0.0, 0.0, 0.4, 0.0])
    act = torch.tensor([[1.0, 1.0, -1.0, 0.0],   # straight into the contact: 1
                        [0.0, 0.0, 1.0, 0.5],    # away from it: 0
                        [0.0, 0.0, -0.5, 0.7],   # half into it: 0.5
                        [0.0, 0.0, -0.3, -0.4],  # against the angled force: 0.3*0.6 + 0.4*0.8
                        [0.0, 0.0, -1.0, 0.0]])  # out of contact: 0
    got = into_contact(w, act, IN_CONTACT_N / FORCE_SCALE)
    torch.testing.assert_close(got, torch.tensor([1.0, 0.0, 0.5, 0.5, 0.0]))


def test_the_loss_adds_the_weighted_term_to_the_risk():
    critic = SafetyCritic(W, ACT, hidden=8, lr=1e-3, gamma_risk=0.65, tau_risk=0.1, seed=1)
    g = torch.Generator().manual_seed(0)
    w = torch.randn(32, W, generator=g)
    sample = torch.rand(32, ACT, generator=g) * 2 - 1
    plain = RecoveryPolicy(W, ACT, 8, 1e-3, 0.1, 0, force_scale=FORCE_SCALE)
    relief = RecoveryPolicy(W, ACT, 8, 1e-3, 0.1, 0, relief=0.3, force_scale=FORCE_SCALE)
    risk = float(plain.loss(critic, w, sample))
    term = float(into_contact(w, sample, 0.1).mean())
    assert term > 0.05  # random wrenches and moves: the term is there to add
    assert float(relief.loss(critic, w, sample)) == pytest.approx(risk + 0.3 * term, rel=1e-6)


def _pressing_recovery(relief: float) -> RecoveryPolicy:
    """A recovery whose mean move starts at -0.96 in x (into a contact whose force is +x)."""
    rec = RecoveryPolicy(W, ACT, hidden=16, lr=3e-3, init_std=0.1, seed=0, relief=relief,
                         force_scale=FORCE_SCALE)
    with torch.no_grad():
        rec.policy.net[4].bias[2] = -2.0
    return rec


def _trained_push(relief: float) -> float:
    critic = SafetyCritic(W, ACT, hidden=8, lr=1e-3, gamma_risk=0.65, tau_risk=0.1, seed=1)
    with torch.no_grad():  # a flat Q_risk: every action equally safe, as at k_min in contact
        for twin in critic.q_risk.twins:
            twin[-1].weight.zero_()
    rec = _pressing_recovery(relief)
    g = torch.Generator().manual_seed(2)
    # Pressed into a wall at 5-20 N, the force on the peg pointing +x (away from the wall).
    wrench = _wrench((torch.rand(64, generator=g) * 1.5 + 0.5).tolist(), [0.0] * 64)
    batch = {"obs": torch.cat([wrench, torch.zeros(64, 3)], dim=1)}
    for _ in range(300):
        rec.update(batch, critic)
    with torch.no_grad():
        mean, _ = rec.policy(wrench)
    return float(into_contact(wrench, mean, 0.1).mean())


def test_a_recovery_trained_with_the_term_stops_pushing_into_the_contact():
    assert _trained_push(0.0) > 0.5  # the risk alone leaves it pressing
    assert _trained_push(1.0) < 0.05


def test_build_passes_the_weight_and_old_configs_have_none():
    cfg = agent_config()
    cfg.hidden = cfg.risk_hidden = cfg.recovery_hidden = 8
    assert cfg.recovery_relief == 0.0
    cfg.recovery_relief = 0.2
    rec = build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0).recovery_policy
    assert rec.relief == 0.2 and rec.contact_scaled == pytest.approx(IN_CONTACT_N / cfg.force_scale)
    del cfg["recovery_relief"]  # a config.json written before the key existed
    assert build(cfg, obs_dim=9, risk_dim=6, act_dim=4, seed=0).recovery_policy.relief == 0.0
