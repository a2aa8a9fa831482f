"""Reproducible anywhere (D-REPRO-1..5): the same seed gives the same records whichever kernel
level torch picks (ATEN_CPU_CAPABILITY=avx2 and =default stand in for two machines) with
agent.reproducible, and not without it; the version warning; compare_records' first difference.

Every run is a fresh subprocess, since the kernel level is fixed when torch loads."""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import subprocess
import sys

import pytest

from srlvic.core import numerics
from srlvic.run import identity

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"
COMPARE = os.path.join(ROOT, "scripts", "compare_records.py")
# Pre-training at the quick protocol's width (64) and batch (256), 200 updates, on a small offline
# dataset; argv: OUT_DIR REPRODUCIBLE(0|1) DATASET_DIR.
PRETRAIN = """
import sys
from pathlib import Path
from experiments import srl_vic
from srlvic.core import numerics
out, repro, datasets = Path(sys.argv[1]), sys.argv[2] == "1", sys.argv[3]
config = srl_vic.get_config("quick")
config.agent.reproducible = repro
config.offline.contact_starts = config.offline.ball_starts = 0.0  # plain moves: a quick collection
config.agent.offline_task_fraction = 0.0  # pre-training alone (no task buffer to fill)
config.offline.transitions = 2000
config.offline.pretrain_updates = 200
config.offline.dataset_dir = datasets
numerics.prepare(config.agent)
import torch
from srlvic.core import offline
from srlvic.core.train_state import TrainState
torch.manual_seed(0)
out.mkdir(parents=True, exist_ok=True)
offline.offline_stage(config, out, TrainState(config), lambda name, info: None)
print(torch.backends.cpu.get_cpu_capability())
"""
CAPABILITIES = ("avx2", "default")


def _env(capability: str) -> dict[str, str]:
    """The user's environment on 'a machine' whose torch picks `capability`."""
    env = {k: v for k, v in os.environ.items() if k not in (*numerics.ENV, *numerics.X86_ENV)}
    return {**env, "ATEN_CPU_CAPABILITY": capability, "PYTHONPATH": ROOT}


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return " avx2" in f.read()
    except OSError:
        return False


needs_avx2 = pytest.mark.skipif(not _has_avx2(), reason="the stand-in needs an AVX2 CPU")


def _without_wall_time(path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    """pretrain.csv of each (reproducible, capability), and the kernel level each run used."""
    root = tmp_path_factory.mktemp("pretrain")
    out = {}
    for repro in (False, True):
        for cap in CAPABILITIES:
            path = root / f"{int(repro)}_{cap}"
            run = subprocess.run([sys.executable, "-c", PRETRAIN, str(path), str(int(repro)),
                                  str(root / "datasets")], capture_output=True, text=True,
                                 timeout=900, cwd=ROOT, env=_env(cap))
            assert run.returncode == 0, run.stderr[-3000:]
            out[repro, cap] = (path, run.stdout.strip().splitlines()[-1])
    return out


@needs_avx2
@pytest.mark.slow
def test_pretraining_is_identical_across_kernel_levels_with_the_setting(pretrained):
    (a, cap_a), (b, cap_b) = pretrained[True, "avx2"], pretrained[True, "default"]
    assert cap_a == cap_b == "DEFAULT"  # the setting overrides what the machine would pick
    assert (a / "pretrain.csv").read_bytes() == (b / "pretrain.csv").read_bytes()


@needs_avx2
@pytest.mark.slow
def test_pretraining_differs_across_kernel_levels_without_the_setting(pretrained):
    """The test above can fail: without the setting the two 'machines' split (measured here from
    the first logged update on, q_risk_loss 0.17820598 vs 0.17820597)."""
    (a, cap_a), (b, cap_b) = pretrained[False, "avx2"], pretrained[False, "default"]
    assert (cap_a, cap_b) == ("AVX2", "DEFAULT")
    assert (a / "pretrain.csv").read_bytes() != (b / "pretrain.csv").read_bytes()
    # compare_records names where they split: the first differing row and column.
    out = subprocess.run([sys.executable, COMPARE, str(a), str(b)], capture_output=True,
                         text=True, cwd=ROOT)
    assert out.returncode == 1
    assert "DIFF pretrain.csv: first difference at row" \
        in out.stdout, out.stdout
    same = subprocess.run([sys.executable, COMPARE, str(pretrained[True, "avx2"][0]),
                           str(pretrained[True, "default"][0])], capture_output=True, text=True)
    assert same.returncode == 0 and "same pretrain.csv" in same.stdout


@needs_avx2
@pytest.mark.slow
def test_smoke_trial_across_kernel_levels_same_with_the_setting_split_without(tmp_path):
    runs = {}
    for repro in (True, False):
        for cap in CAPABILITIES:
            work = tmp_path / f"{repro}_{cap}"
            run = subprocess.run(
                [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={work}",
                 f"--config.offline.dataset_dir={tmp_path / 'data'}",
                 f"--config.agent.reproducible={repro}", "--noprogress"],
                capture_output=True, text=True, timeout=900, cwd=ROOT, env=_env(cap))
            assert run.returncode == 0, run.stderr[-3000:]
            runs[repro, cap] = work / "srl_vic-smoke" / "seed_0"
    a, b = runs[True, "avx2"], runs[True, "default"]
    assert (a / "pretrain.csv").read_bytes() == (b / "pretrain.csv").read_bytes()
    assert _without_wall_time(a / "episodes.csv") == _without_wall_time(b / "episodes.csv")
    assert (a / "steps.csv").read_bytes() == (b / "steps.csv").read_bytes()
    record = json.loads((a / "config.json").read_text())
    assert record["numerics"]["ATEN_CPU_CAPABILITY"] == "default"
    assert record["numerics"]["torch_cpu_capability"] == "DEFAULT"
    # Without it (the default) the two split (measured: pre-training from its first logged row,
    # the episodes' returns in the last digits).
    a, b = runs[False, "avx2"], runs[False, "default"]
    assert (a / "pretrain.csv").read_bytes() != (b / "pretrain.csv").read_bytes()
    assert _without_wall_time(a / "episodes.csv") != _without_wall_time(b / "episodes.csv")


def test_first_difference_names_row_and_column():
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from compare_records import first_difference

    a = "episode,steps,return\n0,3,1.5\n1,4,2.0\n2,5,2.5\n"
    b = "episode,steps,return\n0,3,1.5\n1,4,2.25\n2,6,2.5\n"
    assert first_difference(a, b) == "row 2 (episode=1), column return: 2.0 vs 2.25; 2 of 3 " \
                                     "rows differ"
    assert first_difference(a, a + "3,1,0\n").endswith("0 of 3 rows differ, 3 rows vs 4")
    assert first_difference(a, "time\n1\n").startswith("the columns differ")
    # Records of two code versions: the columns both have are compared, the rest named.
    newer = "episode,steps,return,layout\n0,3,1.5,x\n1,4,2.0,x\n2,7,2.5,x\n"
    assert first_difference(a, newer) == (
        "row 3 (episode=2), column steps: 5 vs 7; 1 of 3 rows differ (columns only in the "
        "second: layout; the 3 common ones compared)")
    assert first_difference(io.StringIO(a).getvalue(), a) == "the first 3 rows agree; 0 of 3 " \
                                                            "rows differ"


def test_versions_differ_names_each_package(tmp_path):
    running = identity.package_versions()
    recorded = {**running, "mujoco": "3.3.0", "torch": "2.2.0"}
    (tmp_path / "config.json").write_text(json.dumps({"versions": recorded}))
    assert identity.versions_differ(str(tmp_path), running) == (
        f"mujoco 3.3.0 -> {running['mujoco']}, torch 2.2.0 -> {running['torch']}")
    (tmp_path / "config.json").write_text(json.dumps({"versions": running}))
    assert identity.versions_differ(str(tmp_path)) == ""
    assert identity.versions_differ(str(tmp_path / "none")) == ""


@pytest.mark.slow
def test_resuming_a_trial_of_other_versions_warns_in_one_line(tmp_path):
    """A trial recorded with other package versions resumes with one warning line; compare
    records warns too."""
    cmd = [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={tmp_path}",
           f"--config.offline.dataset_dir={tmp_path / 'data'}", "--noprogress",
           "--config.protocol.final_test_episodes=1", "--config.protocol.probe_actions=0"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert first.returncode == 0, first.stderr[-3000:]
    trial = tmp_path / "srl_vic-smoke" / "seed_0"
    shutil.copytree(trial, tmp_path / "copy")
    record = json.loads((trial / "config.json").read_text())
    record["versions"]["mujoco"] = "3.3.0"
    (trial / "config.json").write_text(json.dumps(record))
    (trial / "DONE").unlink()  # interrupted after its last checkpoint: a resume
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert again.returncode == 0, again.stderr[-3000:]
    warnings = [ln for ln in again.stderr.splitlines() if "other package versions" in ln]
    assert len(warnings) == 1 and "mujoco 3.3.0 -> " in warnings[0], again.stderr
    out = subprocess.run([sys.executable, COMPARE, str(tmp_path / "copy"), str(trial)],
                         capture_output=True, text=True, cwd=ROOT)
    assert "warning: the two were recorded with other package versions: mujoco" in out.stdout
