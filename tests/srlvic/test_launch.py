"""The launcher (S36, S38): run identity, batches through the local pool and submitit's local
executor, safe relaunch (skip / resume / refuse) and same seed -> same records. Real env and trainer
at smoke scale (S40); the offline dataset is cached once per test session."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time

import pytest

from experiments import srl_vic
from srlvic import launch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"


# ------------------------------------------------------------------------ no environment needed
@pytest.mark.parametrize(
    "text,seeds", [("0", [0]), ("0,1,2", [0, 1, 2]), ("0-2", [0, 1, 2]), ("3-4,7", [3, 4, 7])]
)
def test_parse_seeds(text, seeds):
    assert launch.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "2-0", "0,0", "-1", "1-", "0-2,1"])
def test_parse_seeds_refuses(text):
    with pytest.raises(launch.LaunchError, match="--seeds"):
        launch.parse_seeds(text)


def test_config_hash_is_stable_and_includes_the_seed():
    a, b = srl_vic.get_config("smoke"), srl_vic.get_config("smoke")
    assert launch.config_hash(a) == launch.config_hash(b)
    assert launch.config_hash(launch.with_seed(a, 1)) != launch.config_hash(a)
    b.agent.lr = 1e-3
    assert launch.config_hash(b) != launch.config_hash(a)


def test_run_record_round_trips(tmp_path):
    config = launch.with_seed(srl_vic.get_config("smoke"), 4)
    launch.prepare_trial(config, str(tmp_path))
    record = json.loads((tmp_path / "config.json").read_text())
    assert record["config_hash"] == launch.config_hash(config)
    assert record["seed"] == 4 and record["name"] == "srl_vic-smoke"
    assert {"torch", "mujoco", "dm_control", "numpy"} <= set(record["versions"])
    assert "git" in record
    assert launch.config_hash(launch.load_trial_config(str(tmp_path))) == record["config_hash"]


def test_trial_dir_is_name_and_seed():
    config = launch.with_seed(srl_vic.get_config("quick"), 2)
    assert launch.trial_dir("runs", config) == os.path.join("runs", "srl_vic-quick", "seed_2")


# ----------------------------------------------------------------------------- end to end
def _launch(workdir, dataset_dir, *args: str, timeout: int = 400) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={workdir}",
           f"--config.offline.dataset_dir={dataset_dir}", "--noprogress", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    return tmp_path_factory.getbasetemp() / "datasets"


@pytest.fixture(scope="module")
def pool_batch(tmp_path_factory, dataset_dir):
    workdir = tmp_path_factory.mktemp("pool")
    start = time.time()
    result = _launch(workdir, dataset_dir, "--seeds=0-2", "--workers=2")
    assert result.returncode == 0, result.stderr[-3000:]
    print(f"pool batch of 3 smoke seeds: {time.time() - start:.1f} s")
    return workdir


@pytest.fixture(scope="module")
def submitit_batch(tmp_path_factory, dataset_dir):
    workdir = tmp_path_factory.mktemp("submitit")
    start = time.time()
    result = _launch(workdir, dataset_dir, "--seeds=0,1,2", "--launcher=submitit_local")
    assert result.returncode == 0, result.stderr[-3000:]
    print(f"submitit-local batch of 3 smoke seeds: {time.time() - start:.1f} s")
    return workdir


@pytest.mark.slow
def test_pool_batch_runs_every_seed(pool_batch):
    for seed in range(3):
        trial = pool_batch / "srl_vic-smoke" / f"seed_{seed}"
        assert (trial / "DONE").exists()
        assert json.loads((trial / "config.json").read_text())["seed"] == seed
        assert len(_rows(trial / "episodes.csv")) == 3
        assert {r["seed"] for r in _rows(trial / "episodes.csv")} == {str(seed)}


@pytest.mark.slow
def test_submitit_local_batch_runs_every_seed(submitit_batch):
    for seed in range(3):
        assert (submitit_batch / "srl_vic-smoke" / f"seed_{seed}" / "DONE").exists()
    assert (submitit_batch / "submitit" / "srl_vic-smoke").is_dir()  # submitit's job logs


@pytest.mark.slow
def test_same_seed_same_records(pool_batch, submitit_batch):
    """Same seed -> identical records apart from wall time, whichever way the trial ran."""
    for seed in range(3):
        a = pool_batch / "srl_vic-smoke" / f"seed_{seed}"
        b = submitit_batch / "srl_vic-smoke" / f"seed_{seed}"
        for name in ("episodes.csv", "evals.csv", "evaluation.csv"):
            assert _without_wall_time(_rows(a / name)) == _without_wall_time(_rows(b / name)), name
        for name in ("steps.csv", "probe.csv", "pretrain.csv"):
            assert (a / name).read_text() == (b / name).read_text(), name
    s0 = _rows(pool_batch / "srl_vic-smoke" / "seed_0" / "steps.csv")
    s1 = _rows(pool_batch / "srl_vic-smoke" / "seed_1" / "steps.csv")
    assert s0 != s1  # seeds differ


@pytest.mark.slow
def test_relaunch_skips_finished_trials(pool_batch, dataset_dir):
    episodes = pool_batch / "srl_vic-smoke" / "seed_0" / "episodes.csv"
    before = episodes.stat().st_mtime_ns
    result = _launch(pool_batch, dataset_dir, "--seeds=0-2")
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("skipped") == 3
    assert episodes.stat().st_mtime_ns == before


@pytest.mark.slow
def test_relaunch_with_another_config_is_refused(pool_batch, dataset_dir):
    episodes = pool_batch / "srl_vic-smoke" / "seed_1" / "episodes.csv"
    before = episodes.stat().st_mtime_ns
    result = _launch(pool_batch, dataset_dir, "--seeds=1", "--config.agent.lr=0.001")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "different config" in lines[0] and "seed_1" in lines[0]
    assert episodes.stat().st_mtime_ns == before


@pytest.mark.slow
def test_interrupted_trial_resumes_to_the_same_records(tmp_path, pool_batch, dataset_dir):
    from srlvic import trainer

    config = srl_vic.get_config("smoke")
    config.offline.dataset_dir = str(dataset_dir)
    trial = tmp_path / "srl_vic-smoke" / "seed_0"
    launch.prepare_trial(config, str(trial))
    partial = trainer.run_trial(config, trial, stop_after_episodes=1)  # an interrupted trial
    assert partial.get("stopped") and not (trial / "DONE").exists()

    result = _launch(tmp_path, dataset_dir)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "resuming" in result.stderr
    reference = pool_batch / "srl_vic-smoke" / "seed_0"
    for name in ("episodes.csv", "evaluation.csv"):
        resumed, uninterrupted = _rows(trial / name), _rows(reference / name)
        assert _without_wall_time(resumed) == _without_wall_time(uninterrupted), name
    assert (trial / "steps.csv").read_text() == (reference / "steps.csv").read_text()
