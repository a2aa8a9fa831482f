"""A short real training on the maze (S40 smoke scale): all record files exist and agree."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from experiments import base
from srlvic.core import records, run_record, train_state, trainer


def smoke_config(dataset_dir, episodes: int = 3, algorithm: str = "recovery_rl"):
    """S40 smoke scale built from base.get_config() (the launcher owns experiments/*:smoke)."""
    c = base.get_config()
    c.name = "test-smoke"
    c.seed = 3
    c.agent.algorithm = algorithm
    c.offline.transitions = 300  # S40 says ~2000; fewer keeps the test fast
    c.offline.pretrain_updates = 200
    c.offline.log_every = 20
    c.offline.dataset_dir = str(dataset_dir)
    c.protocol.episodes = episodes
    c.task.horizon = 20
    c.agent.updates_per_step = 2
    c.agent.hidden = c.agent.risk_hidden = 32
    c.agent.recovery_hidden = 32
    c.agent.batch_size = 16
    c.agent.warmup_steps = 10
    c.agent.replay_capacity = 5_000
    c.protocol.eval_every = 2
    c.protocol.eval_episodes = 1
    c.protocol.checkpoint_every = 1
    c.protocol.steps_every = 2
    c.protocol.final_test_episodes = 2
    c.protocol.tb_every = 10
    return c


FLAGS = ("success", "violation", "left_entrance")


def _check_rows(df: pd.DataFrame, columns, horizon: int) -> None:
    assert tuple(df.columns) == tuple(columns)
    assert ((df["steps"] >= 1) & (df["steps"] <= horizon)).all()
    assert ((df["recovery_steps"] >= 0) & (df["recovery_steps"] <= df["steps"])).all()
    # An episode that ended before the horizon was terminated: some termination flag is set (a
    # step can set several, e.g. reaching the goal while violating; one on the last step too).
    early = df["steps"] < horizon
    assert (df.loc[early, list(FLAGS)].sum(axis=1) >= 1).all()


@pytest.mark.slow
def test_smoke_trial_writes_consistent_records(tmp_path):
    config = smoke_config(tmp_path / "datasets")
    trial = tmp_path / config.name / "seed_3"
    seen = []
    summary = trainer.run_trial(config, trial, progress=seen.append)
    horizon = config.task.horizon

    for name in ("config.json", "maze.json", "episodes.csv", "evals.csv", "evaluation.csv",
                 "steps.csv", "pretrain.csv", "log.txt", "DONE", train_state.CHECKPOINT):
        assert (trial / name).exists(), name
    assert any(p.name.startswith("events.out.tfevents") for p in (trial / "tb").iterdir())
    assert len(list((tmp_path / "datasets").glob("offline_*.npz"))) == 1
    record = json.loads((trial / "config.json").read_text())  # without the launcher: its record
    assert record["config_hash"] == run_record.config_hash(config) and record["seed"] == 3
    assert record["versions"]["torch"] and "numerics" in record

    ep = pd.read_csv(trial / "episodes.csv")
    _check_rows(ep, records.EPISODE_COLUMNS, horizon)
    assert ep["episode"].tolist() == [0, 1, 2] and (ep["seed"] == 3).all()
    ev = pd.read_csv(trial / "evals.csv")
    _check_rows(ev, records.EVAL_COLUMNS, horizon)
    assert ev["train_episode"].tolist() == [1]
    fin = pd.read_csv(trial / "evaluation.csv")
    _check_rows(fin, records.EVALUATION_COLUMNS, horizon)
    assert len(fin) == 2
    st = pd.read_csv(trial / "steps.csv")
    n_balls = config.task.ball_count
    balls = tuple(f"ball{i}_{c}" for i in range(n_balls) for c in "xy")
    assert tuple(st.columns) == records.STEP_COLUMNS + balls
    # Ball centres are real positions of distinct balls: finite, and never closer than a diameter.
    assert st[list(balls)].notna().all().all()
    for i in range(n_balls):
        for j in range(i + 1, n_balls):
            gap = ((st[f"ball{i}_x"] - st[f"ball{j}_x"]) ** 2
                   + (st[f"ball{i}_y"] - st[f"ball{j}_y"]) ** 2) ** 0.5
            assert (gap > 2 * config.task.ball_radius - 1e-3).all()
    assert sorted(st["episode"].unique()) == [0, 2]  # every 2nd plus the first and the last
    for e, n in ep.set_index("episode")["steps"].items():
        if e in (0, 2):
            assert st.loc[st.episode == e, "step"].tolist() == list(range(1, n + 1))
            assert st.loc[st.episode == e, "recovery"].sum() == ep.recovery_steps[e]
            assert st.loc[st.episode == e, "reward"].sum() == pytest.approx(ep["return"][e])
    assert st["risk"].between(0, 1).all()
    pre = pd.read_csv(trial / "pretrain.csv")
    assert tuple(pre.columns) == records.PRETRAIN_COLUMNS
    assert pre["update"].tolist() == list(range(20, 201, 20))

    done = json.loads((trial / "DONE").read_text())
    assert done == summary
    assert summary["episodes"] == 3 and summary["global_steps"] == ep["steps"].sum()
    assert summary["successes"] == ep["success"].sum()
    assert summary["violations"] == ep["violation"].sum()
    assert summary["recovery_steps"] == ep["recovery_steps"].sum()
    assert summary["final_test"]["episodes"] == 2 and summary["wall_time_s"] > 0
    # Updates start once the task buffer holds more than batch_size tuples, 2 per step after that.
    assert summary["updates"] == 2 * max(0, summary["global_steps"] - config.agent.batch_size - 1)
    assert [s["episodes"] for s in seen] == [1, 2, 3]
    assert json.loads((trial / "maze.json").read_text())
    # Finished: a rerun returns the summary without training.
    assert trainer.run_trial(config, trial) == summary


@pytest.mark.slow
def test_std_rl_vic_smoke(tmp_path):
    """S24: plain SAC, pass-through gate, no offline stage."""
    config = smoke_config(tmp_path / "datasets", episodes=2, algorithm="sac")
    trial = tmp_path / "sac" / "seed_3"
    summary = trainer.run_trial(config, trial)
    ep = pd.read_csv(trial / "episodes.csv")
    _check_rows(ep, records.EPISODE_COLUMNS, config.task.horizon)
    assert (ep["recovery_steps"] == 0).all() and summary["recovery_steps"] == 0
    assert not (tmp_path / "datasets").exists()
    assert pd.read_csv(trial / "steps.csv")["risk"].isna().all()


def test_episodes_record_each_episodes_layout(tmp_path):
    """D-GEN-4: under gen:* every training episode draws its own maze and episodes.csv names it;
    a named layout is named on every row."""
    config = smoke_config(tmp_path / "datasets", episodes=3, algorithm="sac")
    config.task.layout = "gen:*"
    config.protocol.final_test_episodes = 0
    trial = tmp_path / "family" / "seed_3"
    trainer.run_trial(config, trial)
    names = pd.read_csv(trial / "episodes.csv")["layout"].tolist()
    assert len(names) == 3 and all(n.startswith("gen:") for n in names), names
    assert len(set(names)) == 3, names  # a new maze every episode
    named = smoke_config(tmp_path / "datasets", episodes=2, algorithm="sac")
    named.protocol.final_test_episodes = 0
    trainer.run_trial(named, tmp_path / "named" / "seed_3")
    assert set(pd.read_csv(tmp_path / "named" / "seed_3" / "episodes.csv")["layout"]) == {
        "shape_1"}
