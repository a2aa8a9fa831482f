"""Post-hoc tools on a finished smoke trial (S29, S30, S38): evaluate, probe, export."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from srlvic import launch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"

pytestmark = pytest.mark.slow


def _tool(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("tools")
    datasets = tmp_path_factory.getbasetemp() / "datasets"
    result = _tool("srlvic.launch", f"--config={SMOKE}", f"--workdir={workdir}",
                   f"--config.offline.dataset_dir={datasets}", "--noprogress")
    assert result.returncode == 0, result.stderr[-3000:]
    return workdir / "srl_vic-smoke" / "seed_0"


def _close(a: list[dict[str, str]], b: list[dict[str, str]]) -> None:
    """Same episodes; floats to 1e-9 relative (a fresh env vs the trainer's reused eval env can
    differ in the last bits, e.g. MuJoCo's warm start carried across episodes)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:
            if "." in ra[k] or "e" in ra[k]:
                assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-9, abs=1e-12), k
            else:
                assert ra[k] == rb[k], k


def test_evaluate_reproduces_the_final_test(trial):
    before = _without_wall_time(_rows(trial / "evaluation.csv"))
    # No --episodes: the trial's own protocol.final_test_episodes, so the whole test is redone.
    result = _tool("srlvic.evaluate", f"--run={trial}")
    assert result.returncode == 0, result.stderr[-3000:]
    assert len(before) == 2 and f"{len(before)} episodes" in result.stderr
    _close(_without_wall_time(_rows(trial / "evaluation.csv")), before)


def test_evaluate_on_another_layout(trial):
    result = _tool("srlvic.evaluate", f"--run={trial}", "--episodes=1", "--layout=shape_2")
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(trial / "evaluation_shape_2.csv")
    assert len(rows) == 1 and rows[0]["seed"] == "0"


@pytest.mark.parametrize(
    "args,field",
    [(["--episodes=0"], "--episodes"), (["--layout=nowhere"], "--layout"), ([], None)],
)
def test_evaluate_bad_arguments(trial, tmp_path, args, field):
    run = trial if field else tmp_path  # [] = a directory that is no trial
    result = _tool("srlvic.evaluate", f"--run={run}", *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and (field or "--run") in lines[0], result.stderr


def test_probe_csv_columns_and_determinism(trial):
    written = (trial / "probe.csv").read_text()  # written by the launcher after training (S30)
    rows = _rows(trial / "probe.csv")
    assert list(rows[0]) == ["probe", "start_x", "start_y", "kx", "ky", "dpx", "dpy", "k_norm",
                             "dp_norm", "risk", "force_norm", "violation"]
    config = launch.load_trial_config(str(trial))
    assert len(rows) == config.protocol.probe_actions
    for r in rows:
        assert config.task.k_min <= float(r["kx"]) <= config.task.k_max
        # S30 random move: a direction and a size in [0, dp_max], so |dP| <= dp_max (a disc).
        assert float(r["dp_norm"]) == pytest.approx(np.hypot(float(r["dpx"]), float(r["dpy"])))
        assert float(r["dp_norm"]) <= config.task.dp_max + 1e-9
        assert float(r["k_norm"]) == pytest.approx(np.hypot(float(r["kx"]), float(r["ky"])))
        assert 0.0 <= float(r["force_norm"]) and r["violation"] in ("0", "1")
    result = _tool("srlvic.probe", f"--run={trial}")
    assert result.returncode == 0, result.stderr[-3000:]
    assert (trial / "probe.csv").read_text() == written


def test_export_torchscript_with_contract(trial, tmp_path):
    from srlvic import trainer
    from srlvic.obs import ObsScaler

    out = tmp_path / "policy.pt"
    result = _tool("srlvic.export", f"--run={trial}", f"--out={out}")
    assert result.returncode == 0, result.stderr[-3000:]
    sidecar = json.loads((tmp_path / "policy.pt.json").read_text())
    extra = {"contract.json": ""}
    module = torch.jit.load(str(out), _extra_files=extra)
    assert json.loads(extra["contract.json"]) == sidecar
    assert sidecar["observation"]["names"][:2] == ["Fx", "Fy"]
    assert sidecar["action"]["names"] == ["Kx", "Ky", "dPx", "dPy"]

    config = launch.load_trial_config(str(trial))
    a = config.agent
    scaler = ObsScaler(a.force_scale, a.torque_scale, a.position_scale)
    agents = trainer.load_trained_agents(config, trial)
    obs = np.random.default_rng(0).normal(size=(5, 9)) * [10, 10, 1, 1, 1, 1, 0.1, 0.1, 0.01]
    exported = module(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    expected = np.stack([agents.task_policy.act(scaler(o), True) for o in obs])
    np.testing.assert_allclose(exported, expected, atol=1e-6)
    physical = module.physical(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    t = config.task
    assert np.all((physical[:, :2] >= t.k_min - 1e-3) & (physical[:, :2] <= t.k_max + 1e-3))
    np.testing.assert_allclose(physical[:, 2:], exported[:, 2:] * t.dp_max, rtol=1e-6)
