"""D-LEARN-4: the final test both ways, the deterministic policy (evaluation.csv, S29) and the
stochastic policy that trained (evaluation_stochastic.csv), on a real smoke trial."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import torch

from srlvic.core import records, rollout, train_state, trainer
from tests.srlvic.test_trainer import _check_rows, smoke_config


def _states(agents):
    return [g.get_state() for g in rollout._policy_generators(agents)]


@pytest.mark.slow
def test_final_test_both_ways_on_a_smoke_trial(tmp_path):
    config = smoke_config(tmp_path / "datasets", episodes=3)
    config.protocol.final_test_stochastic_episodes = 3
    trial = tmp_path / "trial" / "seed_3"
    summary = trainer.run_trial(config, trial)
    det = pd.read_csv(trial / records.EVALUATION_CSV)
    sto = pd.read_csv(trial / records.EVALUATION_STOCHASTIC_CSV)
    _check_rows(sto, records.EVALUATION_COLUMNS, config.task.horizon)
    assert len(det) == 2 and len(sto) == 3 and sto["episode"].tolist() == [0, 1, 2]
    done = json.loads((trial / "DONE").read_text())
    assert done == summary
    for key, frame in (("final_test", det), ("final_test_stochastic", sto)):
        assert done[key]["episodes"] == len(frame)
        assert done[key]["successes"] == frame["success"].sum()
        assert done[key]["violations"] == frame["violation"].sum()
        assert done[key]["mean_return"] == pytest.approx(frame["return"].mean())

    # The same test again from the final checkpoint, its learners' noise streams moved on: the
    # same episodes (seeded per episode) and the streams left as they were. The deterministic
    # test repeats itself too; the sampled first moves differ between episodes.
    agents = train_state.load_trained_agents(config, trial)
    env = rollout.make_env(config, rollout.eval_env_seed(config.seed))
    for g in rollout._policy_generators(agents):  # streams elsewhere than the trial left them
        torch.randn(7, generator=g)
    before = _states(agents)
    assert len(before) == 2  # task policy and recovery policy both sample

    def test(deterministic, n=3):
        steps: list[dict] = []
        rows = rollout.evaluate_policy(config, agents, env, n, deterministic=deterministic,
                                       seed_base=rollout.FINAL_TEST_SEED_BASE, steps_out=steps)
        return pd.DataFrame(rows).drop(columns="wall_time_s"), pd.DataFrame(steps)

    again, steps = test(False)
    pd.testing.assert_frame_equal(again, sto.drop(columns="wall_time_s"), check_dtype=False)
    assert all(torch.equal(a, b) for a, b in zip(before, _states(agents), strict=True))
    det_again, det_steps = test(True, 2)
    pd.testing.assert_frame_equal(det_again, det.drop(columns="wall_time_s"), check_dtype=False)
    first = steps.groupby("episode")[["dpx", "dpy"]].first()
    assert first.duplicated().sum() == 0  # three different sampled first moves
    det_first = det_steps.groupby("episode")[["dpx", "dpy"]].first()
    assert not det_first.iloc[0].equals(first.iloc[0])


@pytest.mark.slow
def test_zero_stochastic_episodes_writes_neither_file_nor_summary(tmp_path):
    config = smoke_config(tmp_path / "datasets", episodes=2, algorithm="sac")
    config.protocol.final_test_stochastic_episodes = 0
    trial = tmp_path / "sac" / "seed_3"
    summary = trainer.run_trial(config, trial)
    assert "final_test_stochastic" not in summary and summary["final_test"]["episodes"] == 2
    assert not (trial / records.EVALUATION_STOCHASTIC_CSV).exists()
