"""tasks.snapshot: a restored MazeEnv continues bit for bit as the original did (safety audit)."""

import numpy as np
import pytest

from tasks import snapshot
from tasks.env import MazeEnv

ACTIONS = [np.array([1.0, 1.0, 0.6, 0.0]), np.array([0.2, -0.3, -0.4, 0.5]),
           np.array([-1.0, 0.5, 0.3, 0.3])]


def _run(env, actions):
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs.copy(), reward, terminated, truncated, info["force_norm"],
                    info["balls_xy"]))
    return out


def _assert_same(a, b):
    for (o1, *r1), (o2, *r2) in zip(a, b, strict=True):
        assert np.array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize("ft_cutoff_hz", [0.0, 30.0])  # also the filtered F/T state
def test_restore_continues_exactly(config, ft_cutoff_hz):
    config.task.ft_cutoff_hz = ft_cutoff_hz
    env = MazeEnv(config.task, config.controller, seed=3)
    env.reset(start_xy=np.array([0.0, 0.14]))
    for _ in range(3):  # pressed into the +x wall: contacts, a moving controller state
        obs, *_ = env.step(np.array([1.0, 1.0, 0.5, 0.0]))
    assert np.hypot(obs[0], obs[1]) > 1.0
    snap = snapshot.take(env)
    reference = _run(env, ACTIONS)  # the original continuation, never restored
    _run(env, [np.array([1.0, -1.0, -1.0, 1.0])] * 2)  # wander off
    for _ in range(2):
        snapshot.restore(env, snap)
        _assert_same(_run(env, ACTIONS), reference)


def test_restore_after_a_terminal_step(config):
    env = MazeEnv(config.task, config.controller, seed=0)
    env.reset(start_xy=np.array([0.0, 0.02]))
    snap = snapshot.take(env)
    for _ in range(3):  # out through the entrance: the episode is over
        *_, terminated, _, _ = env.step(np.array([0.0, 0.0, 0.0, -1.0]))
        if terminated:
            break
    assert terminated
    with pytest.raises(RuntimeError):
        env.step(np.zeros(4))
    snapshot.restore(env, snap)
    obs, *_ = env.step(np.zeros(4))  # a live episode again
    assert obs.shape == (9,)


def test_restore_refuses_another_model(config):
    env = MazeEnv(config.task, config.controller, seed=0)
    other = MazeEnv(config.task, config.controller, seed=0)
    env.reset()
    other.reset()
    with pytest.raises(ValueError, match="another model"):
        snapshot.restore(env, snapshot.take(other))
