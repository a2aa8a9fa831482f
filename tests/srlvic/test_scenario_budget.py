"""The launcher resolves the task scenario into the trial's records; the step budget is exact."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from srlvic.core import trainer
from tests.srlvic.test_trainer import smoke_config


def _launch(workdir, *overrides):
    return subprocess.run(
        [sys.executable, "-m", "srlvic.launch", "--config=experiments/std_rl_vic.py:smoke",
         f"--workdir={workdir}", "--noprogress", "--config.protocol.episodes=1",
         "--config.protocol.final_test_episodes=1", "--config.protocol.eval_every=1",
         *overrides],
        capture_output=True, text=True)


@pytest.mark.slow
@pytest.mark.parametrize("overrides, layout, balls", [
    (["--config.task.scenario=open"], "shape_1", 0),
    (["--config.task.scenario=straight"], "straight", 0),
    (["--config.task.scenario=open", "--config.task.layout=shape_2"], "shape_2", 0),
])
def test_launcher_records_the_resolved_scenario(tmp_path, overrides, layout, balls):
    out = _launch(tmp_path, *overrides)
    assert out.returncode == 0, out.stderr[-2000:]
    record = json.loads((tmp_path / "std_rl_vic-smoke" / "seed_0" / "config.json").read_text())
    task = record["config"]["task"]
    assert (task["scenario"], task["layout"], task["ball_count"]) == (
        overrides[0].split("=")[1], layout, balls)
    maze = json.loads((tmp_path / "std_rl_vic-smoke" / "seed_0" / "maze.json").read_text())
    assert len(maze["centreline"]) == (2 if layout == "straight" else 4)


def test_unknown_scenario_exits_2_before_any_work(tmp_path):
    out = _launch(tmp_path, "--config.task.scenario=nope")
    assert out.returncode == 2
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "task.scenario" in errors[0], out.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_step_budget_stops_training_deterministically(tmp_path):
    """No episode starts once protocol.step_budget environment steps are done; the final test
    still runs and the summary says so. Two runs give identical episodes."""
    rows = []
    for run in ("a", "b"):
        c = smoke_config(tmp_path / "datasets", episodes=20, algorithm="sac")
        c.protocol.step_budget = 25
        summary = trainer.run_trial(c, tmp_path / run)
        ep = pd.read_csv(tmp_path / run / "episodes.csv")
        assert summary["budget_reached"] and len(ep) < 20
        assert ep["steps"].iloc[:-1].sum() < 25 <= ep["steps"].sum()
        assert summary["final_test"]["episodes"] == c.protocol.final_test_episodes
        rows.append(ep.drop(columns=["wall_time_s"]))
    pd.testing.assert_frame_equal(rows[0], rows[1])
