"""Algorithm-level guards on the real env: Recovery RL's action relabelling and the S16 mask.

Each test drives real episodes through the trainer's own storage path (`rollout.run_episode` ->
`trainer.store_step`) and checks the buffers against what the gate was given and what it returned,
recorded independently by a spy that forwards to the real gate. Two mutations must fail here:
swapping `a_task` and `a_exec` in `store_step`, and treating a horizon cut as terminal in
`rollout.run_episode`.
"""

from __future__ import annotations

import numpy as np
import pytest

from srlvic.core import rollout, trainer
from srlvic.core.obs import ObsScaler
from srlvic.core.train_state import TrainState
from tests.srlvic.test_trainer import smoke_config


class SpyGate:
    """Forwards to the real gate and records (a_task given, a_exec returned, recovered)."""

    def __init__(self, gate):
        self.gate, self.calls = gate, []

    def select(self, obs_s, a_task, deterministic):
        a_exec, recovered, risk = self.gate.select(obs_s, a_task, deterministic)
        self.calls.append((np.array(a_task, dtype=np.float32), np.array(a_exec, dtype=np.float32),
                           bool(recovered)))
        return a_exec, recovered, risk


def _state_and_env(tmp_path, eps_risk: float):
    config = smoke_config(tmp_path / "datasets")
    config.agent.eps_risk = eps_risk
    state = TrainState(config)
    env = rollout.make_env(config, 11, training=True)
    return config, state, env, ObsScaler.from_agent(config.agent)


class _Recording:
    """An actor that acts with `act` and stores each transition as training does."""

    def __init__(self, state, act):
        self.state, self.act, self.transitions = state, act, []

    def observe(self, t):
        self.transitions.append(t)
        trainer.store_step(self.state, t)


def _episode(state, env, scaler, act, spy):
    actor = _Recording(state, act)
    res = rollout.run_episode(env, scaler, spy, actor, False, seed=0, episode=0,
                              record_steps=False)
    return res, actor.transitions


@pytest.mark.parametrize("eps_risk", [-1.0, 0.5])
def test_task_buffer_stores_the_proposed_action_and_constraint_buffer_the_executed(
        tmp_path, eps_risk):
    """B-RRL relabelling: the task policy learns from its own proposal with the outcome of the
    executed action; Q_risk learns from the executed action. eps_risk = -1 sends every step to
    the recovery policy, 0.5 gives an untrained critic's mix of both branches."""
    config, state, env, scaler = _state_and_env(tmp_path, eps_risk)
    rng = np.random.default_rng(0)
    spy = SpyGate(state.gate)
    res, _ = _episode(state, env, scaler, lambda s: rng.uniform(-1.0, 1.0, size=4), spy)
    n = res.row["steps"]
    assert n == len(spy.calls) == len(state.task_buffer) == len(state.constraint_buffer)
    proposed = np.stack([c[0] for c in spy.calls])  # a policy sample, inside [-1, 1]
    executed = np.stack([c[1] for c in spy.calls])
    recovered = np.array([c[2] for c in spy.calls])
    assert recovered.any(), "the gate never fired: the test would not see a swap"
    # Recovery steps execute something else than the task policy proposed.
    assert np.abs(proposed[recovered] - executed[recovered]).max() > 1e-3
    task, cons = state.task_buffer._data, state.constraint_buffer._data
    np.testing.assert_allclose(task["act"][:n], proposed, atol=1e-6)
    np.testing.assert_allclose(cons["act"][:n], executed, atol=1e-6)
    # Both buffers hold the same transition otherwise: states, and the executed step's outcome.
    np.testing.assert_array_equal(task["obs"][:n], cons["obs"][:n])
    np.testing.assert_array_equal(task["next_obs"][:n], cons["next_obs"][:n])
    np.testing.assert_array_equal(task["obs"][1:n], task["next_obs"][: n - 1])
    assert res.row["recovery_steps"] == int(recovered.sum())


def test_horizon_cut_is_not_terminal_but_a_termination_is(tmp_path):
    """S16: mask = 1 - terminated. An episode cut by the horizon keeps mask 1 on its last step;
    one that ends by leaving through the entrance stores mask 0 there, and only there."""
    config, state, env, scaler = _state_and_env(tmp_path, eps_risk=2.0)  # the gate never fires
    spy = SpyGate(state.gate)
    # dP = 0 at mid stiffness: the peg holds its start pose until the horizon.
    res, ts = _episode(state, env, scaler, lambda s: np.array([0.0, 0.0, 0.0, 0.0]), spy)
    assert res.row["steps"] == int(config.task.horizon)
    assert not (res.row["success"] or res.row["violation"] or res.row["left_entrance"])
    assert [t.mask for t in ts] == [1.0] * len(ts)
    n_first = len(ts)
    # Full steps backwards along the entrance direction: out through the entrance.
    back = -env.layout.direction_at(0.0)
    action = np.array([1.0, 1.0, back[0], back[1]])
    res, ts = _episode(state, env, scaler, lambda s: action, spy)
    assert res.row["left_entrance"] and res.row["steps"] < int(config.task.horizon)
    assert [t.mask for t in ts] == [1.0] * (len(ts) - 1) + [0.0]
    stored = state.task_buffer._data["mask"][: n_first + len(ts)]
    np.testing.assert_array_equal(stored, [1.0] * (n_first + len(ts) - 1) + [0.0])
    np.testing.assert_array_equal(state.constraint_buffer._data["mask"][: len(stored)], stored)
