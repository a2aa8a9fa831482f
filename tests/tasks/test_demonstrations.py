"""D-LEARN-5: follower demonstrations on the real task push the ball row to the goal."""

from __future__ import annotations

import numpy as np
import pytest

from experiments import srl_vic
from srlvic.core import offline, rollout
from tasks.demonstrations import demonstrations


@pytest.mark.slow
def test_two_demonstrations_reach_the_goal_without_a_violation():
    config = srl_vic.get_config("quick")
    config.offline.demo_episodes = 2
    env = rollout.make_env(config, 5)
    data = demonstrations(env, config.offline, np.random.default_rng(0), index=8)
    n = len(data["cost"])
    assert {k: len(v) for k, v in data.items()} == dict.fromkeys(data, n)
    assert (data["point"] == 8).all() and data["cost"].sum() == 0
    # Each episode ends once, at the goal: mask 0 twice, the last transition among them.
    ends = np.flatnonzero(data["mask"] == 0)
    assert len(ends) == 2 and ends[-1] == n - 1
    goal = np.asarray(env.layout.goal)
    for i in ends:
        assert np.linalg.norm(data["next_obs"][i, 6:8] - goal) <= config.task.goal_tolerance
    # The calibrated push: ~65 actions per episode at 2 cm (tasks.ball_facts), well inside the
    # 150-action horizon; the moves are the follower's (stiffness entries at demo_stiffness).
    assert 2 * 50 <= n <= 2 * 110
    np.testing.assert_array_equal(data["action"][:, :2], 1.0)
    step = np.linalg.norm(data["action"][:, 2:], axis=1) * config.task.dp_max
    assert step.max() <= config.offline.demo_dp[1] + 1e-6


def test_demo_keys_in_the_hash_only_when_used():
    base = srl_vic.get_config("quick")
    h0 = offline.collection_hash(base)
    old = srl_vic.get_config("quick")  # written before the keys existed
    for k in offline.DEMO_COLLECTION_KEYS:
        del old.offline[k]
    assert offline.collection_hash(old) == h0
    demo = srl_vic.get_config("quick")
    demo.offline.demo_episodes = 5
    assert set(offline.DEMO_COLLECTION_KEYS) <= set(offline.collection_config(demo)["offline"])
    assert offline.collection_hash(demo) != h0


def test_demonstration_starts_do_not_key_the_offline_data():
    """D-START-2 shapes only the training env's starts: a config with them, or written before
    their keys existed, finds the same cached dataset."""
    base = srl_vic.get_config("quick")
    h0 = offline.collection_hash(base)
    lead = srl_vic.get_config("quick")
    lead.task.demo_start_fraction, lead.task.demo_start_actions = 0.5, 30
    assert offline.collection_hash(lead) == h0
    old = srl_vic.get_config("quick")
    for k in ("demo_start_fraction", "demo_start_actions", "demo_start_k", "demo_start_dp"):
        del old.task[k]
    assert offline.collection_hash(old) == h0
