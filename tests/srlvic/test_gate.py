import math

import numpy as np
import pytest
import torch

from srlvic.gate import PassThroughGate, RiskGate, make_gate


class StubCritic:
    wrench_dim = 6

    def __init__(self, risk):
        self.value, self.seen = risk, None

    def risk(self, wrench, act):
        self.seen = (wrench.clone(), act.clone())
        return torch.tensor([self.value], dtype=torch.float32)


class StubRecovery:
    def __init__(self):
        self.calls = []

    def act(self, wrench, deterministic):
        self.calls.append(deterministic)
        return np.array([0.5, -0.5, 0.1, -0.1])


OBS = np.arange(9, dtype=np.float32)
A_TASK = np.array([0.2, 0.3, -0.4, 1.0])
EPS = np.float32(0.7)


def test_risk_equal_to_threshold_keeps_task_action():
    gate = RiskGate(StubCritic(float(EPS)), StubRecovery(), eps_risk=float(EPS))
    a, recovered, risk = gate.select(OBS, A_TASK, deterministic=False)
    assert not recovered and np.array_equal(a, A_TASK) and risk == pytest.approx(float(EPS))
    wrench, _ = gate.safety_critic.seen
    assert np.array_equal(wrench[0].numpy(), OBS[:6])  # the critic sees the wrench only (S15)


def test_risk_just_above_threshold_recovers():
    above = float(np.nextafter(EPS, np.float32(1.0)))
    rec = StubRecovery()
    gate = RiskGate(StubCritic(above), rec, eps_risk=float(EPS))
    a, recovered, _ = gate.select(OBS, A_TASK, deterministic=True)
    assert recovered and np.array_equal(a, [0.5, -0.5, 0.1, -0.1]) and rec.calls == [True]


def test_task_action_is_clipped():
    gate = RiskGate(StubCritic(0.0), StubRecovery(), eps_risk=0.7)
    a, _, _ = gate.select(OBS, np.array([1.5, -2.0, 0.0, 0.3]), deterministic=False)
    assert np.array_equal(a, [1.0, -1.0, 0.0, 0.3])


def test_pass_through_gate():
    a, recovered, risk = PassThroughGate().select(OBS, A_TASK, deterministic=False)
    assert not recovered and np.array_equal(a, A_TASK) and math.isnan(risk)
    a, recovered, risk = PassThroughGate(StubCritic(0.9)).select(OBS, A_TASK, False)
    assert not recovered and np.array_equal(a, A_TASK) and risk == pytest.approx(0.9)


def test_make_gate():
    class Agents:
        safety_critic, recovery_policy = StubCritic(0.1), StubRecovery()

    assert isinstance(make_gate(Agents(), 0.7), RiskGate)
    Agents.recovery_policy = None
    assert isinstance(make_gate(Agents(), 0.7), PassThroughGate)
