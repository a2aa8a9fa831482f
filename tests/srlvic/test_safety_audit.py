"""python -m srlvic.safety_audit (D-SAFE-5) on a real smoke trial run through the launcher."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from analysis import safety
from experiments.base import task_config
from srlvic.tools import safety_audit
from tasks.control import denormalise_action, stiffness_projection

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"


def _tool(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          timeout=600, cwd=ROOT)


def test_recorded_action_inverts_the_projection():
    t = task_config()
    rng = np.random.default_rng(0)
    for _ in range(500):
        a = rng.uniform(-1, 1, size=4)
        kx, ky, dpx, dpy = denormalise_action(a, t.k_min, t.k_max, t.dp_max, 0.0)
        kx_s, ky_s = stiffness_projection(kx, ky, dpx, dpy)
        row = {"kx_star": kx_s, "ky_star": ky_s, "dpx": dpx, "dpy": dpy}
        back = safety_audit.recorded_action(row, t)
        k2 = denormalise_action(back, t.k_min, t.k_max, t.dp_max, 0.0)
        assert stiffness_projection(k2[0], k2[1], k2[2], k2[3]) == pytest.approx((kx_s, ky_s),
                                                                                  rel=1e-9)
        if abs(abs(dpx) - abs(dpy)) > 1e-3 * t.dp_max:  # off the diagonal: the action itself
            assert back == pytest.approx(a, abs=1e-7)
    t.constant_stiffness = 300.0
    back = safety_audit.recorded_action({"kx_star": 300.0, "ky_star": 300.0, "dpx": 0.01,
                                         "dpy": 0.0}, t)
    assert back[:2].tolist() == [0.0, 0.0] and back[2] == pytest.approx(1 / 3)


def test_grid_actions():
    g = safety_audit.grid_actions(3)
    assert g.shape == (18, 4) and set(g[:, 0]) == {-1.0, 1.0} and np.all(g[:, 0] == g[:, 1])
    assert set(g[:, 2]) == {-1.0, 0.0, 1.0} and safety_audit.grid_actions(1).shape == (2, 4)


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("audit")
    datasets = tmp_path_factory.getbasetemp() / "datasets"
    result = _tool("srlvic.launch", f"--config={SMOKE}", f"--workdir={workdir}",
                   f"--config.offline.dataset_dir={datasets}", "--noprogress")
    assert result.returncode == 0, result.stderr[-3000:]
    return workdir / "srl_vic-smoke" / "seed_0"


@pytest.mark.slow
def test_audit_of_a_smoke_trial(trial):
    result = _tool("srlvic.safety_audit", f"--run={trial}", "--states=6", "--grid=2")
    assert result.returncode == 0, result.stderr[-3000:]
    out = trial / safety.AUDIT_DIR
    summary = json.loads((out / safety.SUMMARY_JSON).read_text())
    f = summary["flat"]
    # shape_1's middle straight (the +x one, walls +y/-y) holds the ball row (D-CAL-7): no wall
    # site there; every other wall orientation and the balls are reached at every force.
    assert sorted(summary["unreached_contact_states"]) == sorted(
        f"{site}@{force:g}" for site in ("wall+y", "wall-y") for force in (5, 10, 15, 20))
    assert f["states_contact"] == 3 * 4 and f["states_records"] == 6
    with open(out / safety_audit.ROWS_CSV, newline="") as fh:
        rows = list(csv.DictReader(fh))
    per_state = {"records": 4 + 8, "contact": 3 + 8}  # task, recovery, gate (recorded), grid
    assert len(rows) == 6 * per_state["records"] + 3 * 4 * per_state["contact"]
    assert list(rows[0]) == list(safety_audit.ROW_COLUMNS)
    # The replay reproduces the trial's own records exactly.
    assert f["replay_error_max_m"] < 1e-9 and f["replay_force_error_max_n"] < 1e-6
    # Every figure is computed (a share is None only where its count is 0).
    for key in ("auc_audit", "auc_audit_contact", "recovery_relieves", "recovery_violates",
                "recovery_into_contact", "recovery_risk_mean", "recovery_risk_above_eps",
                "recovery_contact_states_relieves", "task_violates", "gate_violates",
                "gate_recovery_share", "auc_offline", "records_longest_recovery_run",
                "records_traps", "records_violations", "buffer_longest_recovery_run",
                "buffer_traps", "buffer_violations"):
        assert isinstance(f[key], (int, float)) and np.isfinite(f[key]), key
    # at least the recovery action of every pressed state (each is in contact)
    assert f["recovery_in_contact"] >= f["states_contact"] and 0 <= f["recovery_relieves"] <= 1
    by_force = pd.read_csv(out / safety_audit.BY_FORCE_CSV)  # the same actions, split by |F|
    recovery = by_force[by_force["kind"] == "recovery"]
    assert recovery["actions"].sum() == f["recovery_in_contact"]
    online = by_force[by_force["kind"] == "online"]  # the training's recovery steps, split too
    assert online["actions"].sum() == f["buffer_in_contact_recovery"]
    if len(online):
        share = (online["relieves"] * online["actions"]).sum() / online["actions"].sum()
        assert abs(share - f["buffer_in_contact_recovery_relieves"]) < 1e-9
    assert [r["actions"] for r in summary["by_force"]] == by_force["actions"].tolist()
    for prefix in ("records", "buffer"):
        for name in ("relieves", "into_contact", "violates"):
            value = f[f"{prefix}_in_contact_recovery_{name}"]
            assert (value is None) == (f[f"{prefix}_in_contact_recovery"] == 0)
        share = f[f"{prefix}_violations_by_recovery_share"]
        assert (share is None) == (f[f"{prefix}_violations"] == 0)
    # The buffers hold every online step of the 3 episodes; steps.csv records all of them too.
    assert f["buffer_steps"] == f["records_steps"] and f["buffer_violations"] == \
        f["records_violations"] and f["buffer_recovery_steps"] == f["records_recovery_steps"]
    assert (out / safety.FIGURE).stat().st_size > 10_000
    assert len(summary["calibration"]) == 10
    # No audit is replaced silently; bad flags are one line and exit 2.
    again = _tool("srlvic.safety_audit", f"--run={trial}", "--states=6", "--grid=2")
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    bad = _tool("srlvic.safety_audit", f"--run={trial}", "--forces=5,x", "--overwrite")
    assert bad.returncode == 2 and "--forces" in bad.stderr
    # analysis.report shows the audit of the trial.
    report = trial.parent.parent / "report"
    built = _tool("analysis.report", f"--runs={trial.parent.parent}", f"--out={report}")
    assert built.returncode == 0, built.stderr[-2000:]
    assert "## Safety audit" in (report / "report.md").read_text()


@pytest.mark.slow
def test_audit_with_the_gate_rechecked(trial, tmp_path):
    result = _tool("srlvic.safety_audit", f"--run={trial}", "--states=2", "--grid=1",
                   "--forces=10", "--gate_recheck=on", "--gate_fallback=along_force",
                   f"--out={tmp_path / 'a'}")
    assert result.returncode == 0, result.stderr[-3000:]
    f = json.loads((tmp_path / "a" / safety.SUMMARY_JSON).read_text())["flat"]
    assert f["gate_recheck"] is True and f["gate_fallback"] == "along_force"
    assert f["states_contact"] == 3 and not (trial / safety.AUDIT_DIR / "x").exists()


def test_audit_of_a_stopped_trial_uses_its_newest_checkpoint(trial, tmp_path):
    """A trial with a checkpoint but no DONE (stopped, or still running) can be audited."""
    import shutil

    stopped = tmp_path / "seed_0"
    shutil.copytree(trial, stopped, ignore=shutil.ignore_patterns(safety.AUDIT_DIR))
    (stopped / "DONE").unlink()
    result = _tool("srlvic.safety_audit", f"--run={stopped}", "--states=2", "--grid=1",
                   "--forces=10", f"--out={tmp_path / 'a'}")
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "a" / safety.SUMMARY_JSON).exists()
