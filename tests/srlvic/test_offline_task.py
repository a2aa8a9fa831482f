"""D-LEARN-1: the scripted offline transitions in the task critic's batches.

The rewards of the offline data are recomputed from the recorded states (`offline.task_rewards`);
here they are checked against the real MazeEnv's own reward on the same transitions, stored as the
dataset stores them (float32), for both reward variants, with every kind of terminal move.
"""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from experiments import base
from srlvic.core import offline, train_state, trainer
from srlvic.core.obs import ObsScaler
from tasks import scripted_moves
from tasks.env import MazeEnv
from tests.srlvic.test_resume import Killed, kill_after
from tests.srlvic.test_trainer import smoke_config


def _moves(env, rng):
    """(start_xy, actions) sequences: the scripted single moves from every offline point, a move
    back out of the entrance and moves along the last straight into the goal."""
    lay = env.layout
    seqs = [(p, [scripted_moves.random_move(rng) for _ in range(3)])
            for p in lay.offline_points(6)]
    toward = lambda s: np.array([1.0, 1.0, *lay.direction_at(s)])  # noqa: E731 (K max, 3 cm)
    seqs.append((lay.entrance + 0.015 * lay.entrance_dir, [-toward(0.0)]))
    s = lay.length - 0.045
    seqs.append((lay.point_at(s), [toward(s)] * 3))
    d = lay.direction_at(0.1)
    seqs.append((lay.point_at(0.1), [np.array([1.0, 1.0, -d[1], d[0]])] * 3))  # into a wall
    return seqs


def _transitions(task_cfg, controller_cfg, perturbation="none"):
    """Real transitions of the env as the offline dataset stores them, plus the env's rewards."""
    cfg = copy.deepcopy(task_cfg)
    cfg.perturbation = perturbation
    env = MazeEnv(cfg, controller_cfg, seed=5)
    out = {k: [] for k in scripted_moves.DATASET_FIELDS}
    rewards, flags = [], []
    for start, actions in _moves(env, np.random.default_rng(2)):
        obs = env.reset(start_xy=start)
        for action in actions:
            next_obs, reward, terminated, truncated, info = env.step(action)
            for key, value in zip(scripted_moves.DATASET_FIELDS,
                                  (obs, action, float(info["violation"]), next_obs,
                                   0.0 if terminated else 1.0), strict=True):
                out[key].append(value)
            rewards.append(reward)
            flags.append((info["success"], info["left_entrance"]))
            obs = next_obs
            if terminated or truncated:
                break
    data = {k: np.asarray(v, dtype=np.float32) for k, v in out.items()}
    return env, data, np.array(rewards), np.array(flags)


@pytest.mark.parametrize("reward,perturbation", [("paper", "none"), ("progress", "none"),
                                                 ("progress", "deploy")])
def test_recomputed_rewards_equal_the_envs_own(reward, perturbation):
    config = base.get_config()
    config.task.reward = reward
    config.task.horizon = 20
    config.task.force_threshold = 8.0  # so that the push into the wall violates (S6)
    env, data, rewards, flags = _transitions(config.task, config.controller, perturbation)
    counts = flags[:, 0].sum(), flags[:, 1].sum(), data["cost"].sum()
    assert min(counts) >= 1, counts  # every terminal reward exercised: goal, entrance, collision
    recomputed = offline.task_rewards(data, env)
    assert recomputed.dtype == np.float32 and recomputed.shape == rewards.shape
    np.testing.assert_allclose(recomputed, rewards, rtol=1e-5, atol=2e-3)
    # A move the env did not end earns no goal or entrance reward, wherever it stops.
    end = int(np.flatnonzero(flags[:, 0])[0])
    data["mask"][end] = 1.0
    assert offline.task_rewards(data, env)[end] == pytest.approx(
        rewards[end] - config.task.r_goal, abs=2e-3)
    data["mask"][end] = 0.0
    # The arrays the task buffer gets: scaled observations, the executed action, these rewards.
    arrays = offline.task_transitions(data, env, ObsScaler.from_agent(config.agent))
    np.testing.assert_array_equal(arrays["rew"], recomputed)
    np.testing.assert_allclose(arrays["obs"], ObsScaler.from_agent(config.agent)(data["obs"]))


def _lever_config(datasets, algorithm="sac"):
    c = smoke_config(datasets, episodes=8, algorithm=algorithm)
    c.agent.batch_size = 8
    c.agent.offline_task_fraction = 0.5
    c.protocol.checkpoint_every = 1
    c.task.reward = "progress"
    return c


@pytest.mark.slow
def test_std_rl_vic_with_offline_task_data_runs_and_resumes_exactly(tmp_path):
    """Std_RL-VIC with the lever collects the same dataset SRL-VIC would use (no pre-training,
    no constraint buffer), keeps the offline part in its checkpoint and resumes exactly."""
    datasets = tmp_path / "datasets"
    config = _lever_config(datasets)
    assert offline.collection_hash(config) == offline.collection_hash(
        _lever_config(datasets, "recovery_rl"))
    full = tmp_path / "full" / "seed_3"
    summary = trainer.run_trial(config, full)
    assert summary["offline_transitions"] == config.offline.transitions
    assert len(list(datasets.glob("offline_*.npz"))) == 1
    assert not (full / "pretrain.csv").exists()
    ckpt = train_state.load_checkpoint(full / train_state.CHECKPOINT)
    assert ckpt["constraint_buffer"] is None
    part = ckpt["task_buffer"]["offline"]
    assert part["size"] == config.offline.transitions
    assert summary["updates"] > 0

    resumed = tmp_path / "resumed" / "seed_3"
    with pytest.raises(Killed):
        trainer.run_trial(_lever_config(datasets), resumed, progress=kill_after(5))
    assert trainer.run_trial(_lever_config(datasets), resumed)["updates"] == summary["updates"]
    for name in ("episodes.csv", "evals.csv", "evaluation.csv", "steps.csv"):
        pd.testing.assert_frame_equal(
            pd.read_csv(full / name).drop(columns="wall_time_s", errors="ignore"),
            pd.read_csv(resumed / name).drop(columns="wall_time_s", errors="ignore"),
            check_exact=True, obj=name)
    # Without the lever the same seed learns from other batches: the records differ.
    plain = _lever_config(datasets)
    plain.agent.offline_task_fraction = 0.0
    trainer.run_trial(plain, tmp_path / "plain" / "seed_3")
    assert not pd.read_csv(tmp_path / "plain" / "seed_3" / "episodes.csv")["return"].equals(
        pd.read_csv(full / "episodes.csv")["return"])
