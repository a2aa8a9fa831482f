"""The launcher (S36, S38): run identity, batches through the local pool and submitit's local
executor, safe relaunch (skip / resume / refuse) and same seed -> same records. Real env and trainer
at smoke scale (S40); the offline dataset is cached once per test session."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import time

import pytest

from experiments import srl_vic
from srlvic.run import cli, identity, plan

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"


# ------------------------------------------------------------------------ no environment needed
@pytest.mark.parametrize(
    "text,seeds", [("0", [0]), ("0,1,2", [0, 1, 2]), ("0-2", [0, 1, 2]), ("3-4,7", [3, 4, 7])]
)
def test_parse_seeds(text, seeds):
    assert plan.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "2-0", "0,0", "-1", "1-", "0-2,1"])
def test_parse_seeds_refuses(text):
    with pytest.raises(cli.LaunchError, match="--seeds"):
        plan.parse_seeds(text)


def test_config_hash_is_stable_and_includes_the_seed():
    a, b = srl_vic.get_config("smoke"), srl_vic.get_config("smoke")
    assert identity.config_hash(a) == identity.config_hash(b)
    assert identity.config_hash(plan.with_seed(a, 1)) != identity.config_hash(a)
    b.agent.lr = 1e-3
    assert identity.config_hash(b) != identity.config_hash(a)


def test_run_record_round_trips(tmp_path):
    config = plan.with_seed(srl_vic.get_config("smoke"), 4)
    identity.prepare_trial(config, str(tmp_path))
    record = json.loads((tmp_path / "config.json").read_text())
    assert record["config_hash"] == identity.config_hash(config)
    assert record["seed"] == 4 and record["name"] == "srl_vic-smoke"
    assert {"torch", "mujoco", "dm_control", "numpy"} <= set(record["versions"])
    assert "git" in record
    assert identity.config_hash(identity.load_trial_config(str(tmp_path))) == record["config_hash"]


def test_a_tree_from_git_archive_still_names_its_commit(tmp_path):
    """Without .git (a `git archive` snapshot), config.json's git commit comes from
    srlvic/ARCHIVE_COMMIT, which the archive fills in (export-subst); a checkout reads git."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    archive = subprocess.run(["git", "archive", "HEAD", "srlvic", "analysis", "tasks"], cwd=root,
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp_path)], input=archive, check=True)
    if not (tmp_path / "srlvic" / "ARCHIVE_COMMIT").exists():
        pytest.skip("HEAD predates srlvic/ARCHIVE_COMMIT")
    code = "from srlvic.core import run_record; print(run_record.git_commit())"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(tmp_path),
                                         "GIT_CEILING_DIRECTORIES": str(tmp_path.parent)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(
        {"commit": head.stdout.strip(), "dirty": None, "source": "git archive"})
    from srlvic.core import run_record
    assert run_record.git_commit()["commit"] == head.stdout.strip()  # the checkout itself


def test_trial_dir_is_name_and_seed():
    config = plan.with_seed(srl_vic.get_config("quick"), 2)
    assert identity.trial_dir("runs", config) == os.path.join("runs", "srl_vic-quick", "seed_2")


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
    from srlvic.core import trainer

    config = srl_vic.get_config("smoke")
    config.offline.dataset_dir = str(dataset_dir)
    trial = tmp_path / "srl_vic-smoke" / "seed_0"
    identity.prepare_trial(config, str(trial))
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


# ----------------------------------------------------------------------------- inputs
def test_analysis_hashes_config_json_like_the_launcher(tmp_path):
    """analysis.load re-implements config_hash (it may not import srlvic): both must agree."""
    from analysis.load import config_hash as analysis_hash

    config = plan.with_seed(srl_vic.get_config("quick"), 1)
    identity.prepare_trial(config, str(tmp_path))
    record = json.loads((tmp_path / "config.json").read_text())
    assert analysis_hash(record["config"]) == record["config_hash"] == identity.config_hash(config)


def _unfinished_trial(tmp_path):
    config = srl_vic.get_config("smoke")
    trial = tmp_path / "runs" / config.name / "seed_0"
    identity.prepare_trial(config, str(trial))
    return trial


def _launch_cli(workdir, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={workdir}",
           *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_no_usable_checkpoint_exits_2_before_any_work(tmp_path):
    trial = _unfinished_trial(tmp_path)
    (trial / "checkpoints").mkdir()
    (trial / "checkpoints" / "latest.pt").write_bytes(b"PK\x03\x04 truncated")
    (trial / "checkpoints" / "previous.pt").write_bytes(b"")
    before = sorted(os.listdir(trial))
    line = _one_error_line(_launch_cli(tmp_path / "runs"))
    assert "no usable checkpoint" in line and "latest.pt" in line and "previous.pt" in line
    assert f"delete the trial directory {trial}" in line
    assert sorted(os.listdir(trial)) == before


def test_records_without_a_checkpoint_are_not_replaced(tmp_path):
    trial = _unfinished_trial(tmp_path)
    episodes = trial / "episodes.csv"
    episodes.write_text("seed,episode\n0,0\n")
    line = _one_error_line(_launch_cli(tmp_path / "runs"))
    assert "1 episodes recorded but no checkpoint" in line
    assert episodes.read_text() == "seed,episode\n0,0\n"


ABSL_LINE = re.compile(r"^[IWEF]\d{4} \d\d:\d\d:\d\d")


def _lines(text: str) -> list[str]:
    return [ln.strip() for ln in re.split(r"[\r\n]", text) if ln.strip()]


@pytest.mark.slow
def test_second_launcher_refused_killed_one_taken_over_and_resumed(tmp_path, pool_batch,
                                                                   dataset_dir):
    """A runs the trial (with progress output); B on the same trial exits 2 naming A; A is killed
    (its LOCK stays); C takes the stale lock over and resumes to the uninterrupted records."""
    import signal

    trial = tmp_path / "srl_vic-smoke" / "seed_0"
    cmd = [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={tmp_path}",
           f"--config.offline.dataset_dir={dataset_dir}", "--progress"]
    a_log = tmp_path / "a.stderr"  # a file, not a pipe: A must never block on a full pipe
    with open(a_log, "w") as err:
        a = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT)
    try:
        deadline = time.time() + 300
        # previous.pt appears with the 2nd checkpoint, the one after the first episode.
        while not (trial / "checkpoints" / "previous.pt").exists():
            assert a.poll() is None and time.time() < deadline, "A ended before its 1st episode"
            time.sleep(0.05)
        os.kill(a.pid, signal.SIGSTOP)  # alive but paused: it keeps holding the lock
        assert not (trial / "DONE").exists()
        b = _launch(tmp_path, dataset_dir, timeout=120)
        line = _one_error_line(b)
        assert f"pid {a.pid} on " in line and str(trial) in line
    finally:
        a.kill()
        a.wait(timeout=60)
    a_err = a_log.read_text()
    assert (trial / "LOCK").exists()  # left behind by the killed process
    c = subprocess.run(cmd, capture_output=True, text=True, timeout=400, cwd=ROOT)
    assert c.returncode == 0, c.stderr[-3000:]
    assert not (trial / "LOCK").exists()
    a_lines, c_lines = _lines(a_err), _lines(c.stderr)
    assert not [ln for ln in a_lines + c_lines if ABSL_LINE.match(ln)]  # no library INFO lines
    for words in ["offline data: loading the cached dataset", "pre-training the safety critic",
                  "offline stage done in", "2000 moves"]:
        assert any(words in ln for ln in a_lines), words
    assert sum("took over the stale lock" in ln and f"pid {a.pid}" in ln for ln in c_lines) == 1
    for words in ["training resumes at episode", "final test: 2 deterministic episodes",
                  "safety-critic probe: 5 single actions"]:
        assert any(words in ln for ln in c_lines), words
    last = c_lines[-1]
    assert last.startswith(f"[srl_vic-smoke] seed 0: done in {trial}; 3 episodes, "), last
    assert re.search(r"final test \d/2 successes, \d violations; time \d+ (s|min)", last), last
    reference = pool_batch / "srl_vic-smoke" / "seed_0"
    for name in ("episodes.csv", "evals.csv", "evaluation.csv"):
        assert _without_wall_time(_rows(trial / name)) == _without_wall_time(
            _rows(reference / name)), name
    for name in ("steps.csv", "probe.csv"):
        assert (trial / name).read_text() == (reference / name).read_text(), name
