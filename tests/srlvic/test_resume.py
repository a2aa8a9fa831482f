"""Determinism and exact resume of a trial (checkpoint contents, record truncation)."""

from __future__ import annotations

import pandas as pd
import pytest

from srlvic.core import train_state, trainer
from tests.srlvic.test_trainer import smoke_config

FILES = ("episodes.csv", "evals.csv", "evaluation.csv", "steps.csv", "pretrain.csv")


class Killed(Exception):
    pass


def kill_after(n: int):
    """A progress callback that stops the trial (raises Killed) once `n` episodes are done."""

    def progress(counters):
        if counters["episodes"] == n:
            raise Killed

    return progress


def _records(trial):
    out = {}
    for name in FILES:
        df = pd.read_csv(trial / name)
        out[name] = df.drop(columns=["wall_time_s"], errors="ignore")
    return out


def _assert_same(a, b):
    for name in FILES:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True, obj=name)


def _config(datasets):
    c = smoke_config(datasets, episodes=6)
    c.protocol.checkpoint_every = 2
    c.protocol.steps_every = 1
    c.protocol.eval_every = 1
    c.task.horizon = 15
    c.agent.warmup_steps = 5
    c.agent.batch_size = 8
    return c


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """(datasets dir, trial dir, summary) of one uninterrupted 6-episode run."""
    root = tmp_path_factory.mktemp("resume")
    datasets = root / "datasets"
    full = root / "full" / "seed_3"
    return datasets, full, trainer.run_trial(_config(datasets), full)


@pytest.mark.slow
def test_same_seed_same_records_and_resume_equals_uninterrupted(tmp_path, uninterrupted):
    datasets, full, summary_full = uninterrupted

    def config():
        return _config(datasets)

    again = tmp_path / "again" / "seed_3"
    summary_again = trainer.run_trial(config(), again)
    _assert_same(_records(full), _records(again))
    assert summary_again["global_steps"] == summary_full["global_steps"]
    assert summary_full["updates"] > 0 and summary_full["risk_updates"] > 0

    # Killed after the 3rd episode: the last checkpoint is after episode 2, so episode index 2
    # (already in episodes.csv) must be truncated and replayed.
    resumed = tmp_path / "resumed" / "seed_3"
    with pytest.raises(Killed):
        trainer.run_trial(config(), resumed, progress=kill_after(3))
    assert len(pd.read_csv(resumed / "episodes.csv")) == 3
    assert not (resumed / "DONE").exists()
    ckpt = train_state.load_checkpoint(resumed / train_state.CHECKPOINT)
    assert ckpt["counters"]["episode"] == 2
    assert set(ckpt) >= {"agents", "task_buffer", "constraint_buffer", "rng", "batch_rng",
                         "torch_rng", "counters"}
    # stop_after_episodes: a clean stop (checkpoint, no final test), then the resume to the end.
    stop = trainer.run_trial(config(), resumed, stop_after_episodes=5)
    assert stop["stopped"] and stop["episodes"] == 5 and not (resumed / "DONE").exists()
    assert train_state.load_checkpoint(resumed / train_state.CHECKPOINT)["counters"]["episode"] == 5
    summary_resumed = trainer.run_trial(config(), resumed)
    _assert_same(_records(full), _records(resumed))
    for k in ("episodes", "global_steps", "updates", "risk_updates", "successes", "violations",
              "recovery_steps", "final_test"):
        assert summary_resumed[k] == summary_full[k], k
    # The last two checkpoints are kept: the end (6) and the clean stop before it (5).
    assert [train_state.load_checkpoint(resumed / "checkpoints" / f)["counters"]["episode"]
            for f in ("latest.pt", "previous.pt")] == [6, 5]


@pytest.mark.slow
def test_damaged_latest_checkpoint_resumes_from_previous(tmp_path, uninterrupted, capsys):
    """Killed after episode 5: latest.pt holds episode 4, previous.pt episode 2. latest.pt is then
    damaged; the resume names it in one warning, replays from episode 2 and still ends with the
    uninterrupted records."""
    datasets, full, summary_full = uninterrupted

    trial = tmp_path / "damaged" / "seed_3"
    with pytest.raises(Killed):
        trainer.run_trial(_config(datasets), trial, progress=kill_after(5))
    latest = trial / train_state.CHECKPOINT
    assert train_state.load_checkpoint(latest)["counters"]["episode"] == 4
    assert train_state.load_checkpoint(latest.with_name("previous.pt"))["counters"]["episode"] == 2
    latest.write_bytes(latest.read_bytes()[:1000])
    capsys.readouterr()
    summary = trainer.run_trial(_config(datasets), trial)
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "latest.pt" in warnings[0] and "previous.pt" in warnings[0]
    assert "latest.pt is unusable" in (trial / "log.txt").read_text()
    _assert_same(_records(full), _records(trial))
    for k in ("episodes", "global_steps", "updates", "successes", "violations", "final_test"):
        assert summary[k] == summary_full[k], k
