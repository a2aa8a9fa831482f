"""Seeded short run of scripts/sac_cartpole.py: our SAC must clearly beat the random policy."""

import os
import sys

import pytest
import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "..", "scripts"))


@pytest.mark.slow
def test_sac_learns_cartpole_balance_quickly():
    import sac_cartpole  # noqa: PLC0415  (needs dm_control; imported only here)

    torch.set_num_threads(1)
    # 200-step episodes (time limit 2 s) so 4000 steps give 20 episodes; small net, lr 1e-3.
    r = sac_cartpole.train(
        steps=4000,
        seed=0,
        hidden=64,
        batch_size=128,
        warmup=500,
        eval_episodes=3,
        lr=1e-3,
        time_limit=2.0,
    )
    assert r["eval_return"] > 1.25 * r["random_return"], r
    assert r["eval_return"] > 150.0, r  # of at most 200
