"""D-START-1 at the trial level: exploring starts (task.train_start_s) reach the training
episodes only; the periodic evaluations and the final test (the trial's eval env, through
`evaluate_policy`) always start at the entrance (S5)."""

from __future__ import annotations

import numpy as np

from srlvic.core import rollout, trainer
from tests.srlvic.test_trainer import smoke_config


def test_training_episodes_start_along_the_maze_and_tests_at_the_entrance(tmp_path):
    config = smoke_config(tmp_path / "datasets", episodes=8, algorithm="sac")
    config.task.train_start_s = 0.6
    config.task.horizon = 1  # one action per episode: its step row lies next to the start
    config.agent.batch_size = 2
    run, state = trainer.open_trial(config, tmp_path / "trial", None)
    try:
        lay, t = run.env.layout, config.task
        assert run.env.task.training and not run.eval_env.task.training
        starts = []
        for _ in range(8):
            res = trainer.train_episode(run, state)
            starts.append(lay.progress([res.step_rows[0]["px"], res.step_rows[0]["py"]])
                          if res.step_rows else np.nan)
            state.counters.episode += 1
        reach = t.start_offset + t.dp_max + 2 * t.start_noise  # one move from the entrance
        assert np.nanmax(starts) > reach + 0.1, starts  # trained from further along the maze
        steps: list[dict] = []
        rollout.evaluate_policy(config, state.agents, run.eval_env, 6,
                                seed_base=rollout.FINAL_TEST_SEED_BASE, gate=state.gate,
                                steps_out=steps)
        first = [r for r in steps if r["step"] == 1]
        assert len(first) == 6
        assert all(lay.progress([r["px"], r["py"]]) < reach for r in first), first
    finally:
        run.scalar_log.close()


def test_demonstration_starts_are_recorded_and_never_reach_the_tests(tmp_path):
    """D-START-2 at the trial level: the training episodes' rows carry their lead-in and start;
    the final test's rows (the eval env) have none and start at the entrance."""
    config = smoke_config(tmp_path / "datasets", episodes=6, algorithm="sac")
    config.task.demo_start_fraction = 1.0
    config.task.demo_start_actions = 20
    config.task.horizon = 1
    config.agent.batch_size = 2
    run, state = trainer.open_trial(config, tmp_path / "trial", None)
    try:
        rows = []
        for _ in range(6):
            rows.append(trainer.train_episode(run, state).row)
            state.counters.episode += 1
        assert all(1 <= r["lead_in"] <= 20 for r in rows), rows
        assert max(r["start_m"] for r in rows) > config.task.start_offset + 0.1, rows
        tests = rollout.evaluate_policy(config, state.agents, run.eval_env, 3,
                                        seed_base=rollout.FINAL_TEST_SEED_BASE, gate=state.gate)
        assert all(r["lead_in"] == 0 for r in tests), tests
        assert all(r["start_m"] < config.task.start_offset + 0.01 for r in tests), tests
    finally:
        run.scalar_log.close()
