"""Post-hoc tools on a finished smoke trial (S29, S30, S38): evaluate, probe, export."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from srlvic.run import identity
from tests.srlvic.test_config_checks import SHAPE_1, layout_file  # noqa: F401 (a fixture)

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
            if k != "layout" and ("." in ra[k] or "e" in ra[k]):  # a float cell
                assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-9, abs=1e-12), k
            else:
                assert ra[k] == rb[k], k


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_evaluate_reproduces_the_final_test_in_a_file_of_its_own(trial):
    final = trial / "evaluation.csv"
    record, mtime = final.read_bytes(), final.stat().st_mtime_ns
    before = _without_wall_time(_rows(final))
    # No --episodes: the trial's own protocol.final_test_episodes, so the whole test is redone.
    result = _tool("srlvic.evaluate", f"--run={trial}")
    assert result.returncode == 0, result.stderr[-3000:]
    posthoc = trial / "evaluation_shape_1_2ep.csv"  # the trial's own layout, 2 episodes
    assert len(before) == 2 and f"{posthoc}: 2 episodes" in result.stderr
    _close(_without_wall_time(_rows(posthoc)), before)
    # The trainer's record of the final test is never touched.
    assert final.read_bytes() == record and final.stat().st_mtime_ns == mtime
    # Nor is the post-hoc file replaced silently.
    written = posthoc.read_bytes()
    line = _one_error_line(_tool("srlvic.evaluate", f"--run={trial}"))
    assert str(posthoc) in line and "--overwrite" in line and posthoc.read_bytes() == written
    result = _tool("srlvic.evaluate", f"--run={trial}", "--overwrite")
    assert result.returncode == 0, result.stderr[-3000:]
    _close(_without_wall_time(_rows(posthoc)), before)


def test_evaluate_on_another_layout(trial):
    result = _tool("srlvic.evaluate", f"--run={trial}", "--episodes=1", "--layout=shape_2")
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(trial / "evaluation_shape_2_1ep.csv")
    assert len(rows) == 1 and rows[0]["seed"] == "0"


def test_evaluate_on_a_broken_layout_file(trial, layout_file):  # noqa: F811
    name = layout_file(dict(SHAPE_1, segments=[{"straight": 0.3}, {"turn": "around"}]))
    line = _one_error_line(_tool("srlvic.evaluate", f"--run={trial}", f"--layout={name}"))
    assert name in line and "turn='around'" in line
    assert not list(trial.glob(f"evaluation_{name}*"))


def test_damaged_final_checkpoint(trial, tmp_path):
    """latest.pt damaged: previous.pt holds an earlier episode, so the final model is lost and the
    tools say so in one line instead of testing the wrong policy."""
    copy = tmp_path / "seed_0"
    shutil.copytree(trial, copy)
    latest = copy / "checkpoints" / "latest.pt"
    latest.write_bytes(latest.read_bytes()[:500])
    for tool, args in [("srlvic.evaluate", ["--episodes=1"]),
                       ("srlvic.export", [f"--out={tmp_path / 'p.pt'}"])]:
        line = _one_error_line(_tool(tool, f"--run={copy}", *args))
        assert "latest.pt: truncated or garbage" in line and "not the final 3" in line, line
        assert "final model is lost" in line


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
    config = identity.load_trial_config(str(trial))
    assert len(rows) == config.protocol.probe_actions
    for r in rows:
        assert config.task.k_min <= float(r["kx"]) <= config.task.k_max
        # S30 random move: a direction and a size in [0, dp_max], so |dP| <= dp_max (a disc).
        assert float(r["dp_norm"]) == pytest.approx(np.hypot(float(r["dpx"]), float(r["dpy"])))
        assert float(r["dp_norm"]) <= config.task.dp_max + 1e-9
        assert float(r["k_norm"]) == pytest.approx(np.hypot(float(r["kx"]), float(r["ky"])))
        assert 0.0 <= float(r["force_norm"]) and r["violation"] in ("0", "1")
    # probe.csv is the launcher's record: the probe command shows it, replaces it only when
    # asked to, and writes a new probe to --out (D-UX-5).
    shown = _tool("srlvic.probe", f"--run={trial}")
    assert shown.returncode == 0, shown.stderr[-3000:]
    assert "the trial's own probe" in shown.stderr and f"{len(rows)} probe actions" in shown.stderr
    assert (trial / "probe.csv").read_text() == written
    new = _tool("srlvic.probe", f"--run={trial}", "--out=probe_again.csv")
    assert new.returncode == 0, new.stderr[-3000:]
    assert (trial / "probe_again.csv").read_text() == written  # same seed -> same probe
    (trial / "probe_again.csv").unlink()
    line = _one_error_line(_tool("srlvic.probe", f"--run={trial}", "--out=probe.csv"))
    assert "probe.csv exists already" in line and (trial / "probe.csv").read_text() == written
    result = _tool("srlvic.probe", f"--run={trial}", "--overwrite")
    assert result.returncode == 0, result.stderr[-3000:]
    assert (trial / "probe.csv").read_text() == written


def test_export_torchscript_with_contract(trial, tmp_path):
    from srlvic.core import train_state
    from srlvic.core.obs import ObsScaler

    out = tmp_path / "policy.pt"
    result = _tool("srlvic.export", f"--run={trial}", f"--out={out}")
    assert result.returncode == 0, result.stderr[-3000:]
    sidecar = json.loads((tmp_path / "policy.pt.json").read_text())
    extra = {"contract.json": ""}
    module = torch.jit.load(str(out), _extra_files=extra)
    assert json.loads(extra["contract.json"]) == sidecar
    assert sidecar["observation"]["names"][:2] == ["Fx", "Fy"]
    assert sidecar["action"]["names"] == ["Kx", "Ky", "dPx", "dPy"]

    config = identity.load_trial_config(str(trial))
    a = config.agent
    scaler = ObsScaler(a.force_scale, a.torque_scale, a.position_scale)
    agents = train_state.load_trained_agents(config, trial)
    obs = np.random.default_rng(0).normal(size=(5, 9)) * [10, 10, 1, 1, 1, 1, 0.1, 0.1, 0.01]
    exported = module(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    expected = np.stack([agents.task_policy.act(scaler(o), True) for o in obs])
    np.testing.assert_allclose(exported, expected, atol=1e-6)
    physical = module.physical(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    t = config.task
    assert np.all((physical[:, :2] >= t.k_min - 1e-3) & (physical[:, :2] <= t.k_max + 1e-3))
    np.testing.assert_allclose(physical[:, 2:], exported[:, 2:] * t.dp_max, rtol=1e-6)

    # An existing output is kept; e.g. --out=TRIAL/config would have replaced config.json.
    written = out.read_bytes()
    assert "--overwrite" in _one_error_line(_tool("srlvic.export", f"--run={trial}",
                                                  f"--out={out}"))
    record = (trial / "config.json").read_bytes()
    line = _one_error_line(_tool("srlvic.export", f"--run={trial}", f"--out={trial / 'config'}"))
    assert "config.json exists already" in line and (trial / "config.json").read_bytes() == record
    assert not (trial / "config").exists() and out.read_bytes() == written
    result = _tool("srlvic.export", f"--run={trial}", f"--out={out}", "--overwrite")
    assert result.returncode == 0, result.stderr[-3000:]
