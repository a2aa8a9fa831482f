"""D-SAFE-11: agent.risk_obs sets what Q_risk, the recovery policy and the gate read: the wrench
(S15, the default) or the whole scaled observation, the wrench and the peg's position."""

import numpy as np
import pytest
import torch

from experiments import srl_vic
from srlvic.core.gate import make_gate
from srlvic.core.obs import RISK_OBS
from srlvic.core.train_state import ACT_DIM, build_agents


def _two_states():
    """Two scaled observations with one wrench and two peg positions."""
    a = np.array([0.5, -0.3, 0.1, 0.02, -0.01, 0.0, 0.4, 1.2, 0.5], dtype=np.float32)
    b = a.copy()
    b[6:] = [-0.9, 2.5, 0.1]
    return a, b


@pytest.mark.parametrize("risk_obs", sorted(RISK_OBS))
def test_the_critic_the_recovery_and_the_gate_read_what_risk_obs_names(risk_obs):
    config = srl_vic.get_config("smoke")
    config.agent.risk_obs = risk_obs
    agents = build_agents(config.agent, seed=3)
    critic, recovery = agents.safety_critic, agents.recovery_policy
    assert critic.risk_dim == RISK_OBS[risk_obs]
    first = next(m for m in critic.q_risk.modules() if isinstance(m, torch.nn.Linear))
    assert first.in_features == critic.risk_dim + ACT_DIM
    s_a, s_b = _two_states()
    act = torch.full((1, ACT_DIM), 0.3)
    with torch.inference_mode():
        risk_a, risk_b = (float(critic.risk(torch.as_tensor(s[None, : critic.risk_dim]), act))
                          for s in (s_a, s_b))
    rec_a, rec_b = (recovery.act(s[: critic.risk_dim], True) for s in (s_a, s_b))
    # The gate slices the observation itself: the task action's risk it reports must be the
    # critic's on the input risk_obs names, for both states.
    gate = make_gate(agents, eps_risk=0.7)
    gate_a, gate_b = (gate.select(s, np.full(ACT_DIM, 0.3), True)[2] for s in (s_a, s_b))
    assert gate_a == pytest.approx(risk_a, abs=1e-6) and gate_b == pytest.approx(risk_b, abs=1e-6)
    if risk_obs == "wrench":  # the position cannot act on anything
        assert risk_a == risk_b and np.array_equal(rec_a, rec_b)
    else:
        assert risk_a != risk_b and not np.array_equal(rec_a, rec_b)


def test_the_position_critic_learns_from_the_position():
    """One Q_risk step on a batch whose cost depends on the position only moves the position
    critic's risk apart at two positions; the wrench critic cannot tell them apart."""
    gaps = {}
    for risk_obs in RISK_OBS:
        config = srl_vic.get_config("smoke")
        config.agent.risk_obs = risk_obs
        config.agent.risk_lr = 3e-3
        agents = build_agents(config.agent, seed=0)
        s_a, s_b = (torch.as_tensor(s) for s in _two_states())
        obs = torch.stack([s_a, s_b] * 32)
        batch = {"obs": obs, "act": torch.zeros(64, ACT_DIM),
                 "cost": torch.tensor([1.0, 0.0] * 32), "next_obs": obs.clone(),
                 "mask": torch.zeros(64)}
        for _ in range(50):
            agents.safety_critic.update(batch, agents.task_policy)
        d = agents.safety_critic.risk_dim
        with torch.inference_mode():
            r = agents.safety_critic.risk(torch.stack([s_a, s_b])[:, :d], torch.zeros(2, ACT_DIM))
        gaps[risk_obs] = float(r[0] - r[1])
    assert gaps["wrench"] == 0.0 and gaps["wrench_position"] > 0.3
