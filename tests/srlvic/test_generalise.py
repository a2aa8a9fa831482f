"""S33, S34: the generalisation matrix and the sim-to-sim transfer test on a real smoke trial."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from srlvic.tools import generalise, transfer

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"

pytestmark = pytest.mark.slow


def _tool(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          timeout=600, cwd=ROOT)


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("generalise")
    datasets = tmp_path_factory.getbasetemp() / "datasets"
    result = _tool("srlvic.launch", f"--config={SMOKE}", f"--workdir={workdir}",
                   f"--config.offline.dataset_dir={datasets}", "--noprogress")
    assert result.returncode == 0, result.stderr[-3000:]
    return workdir / "srl_vic-smoke" / "seed_0"


def test_matrix_writes_one_row_per_episode_and_a_heat_map(trial, tmp_path):
    out = tmp_path / "matrix"
    result = _tool("srlvic.generalise", f"--run={trial}", f"--out={out}", "--episodes=1",
                   "--generated=1")
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(out / generalise.CSV)
    expected = generalise.conditions(1)
    assert len(rows) == len(expected)  # one episode per condition
    assert list(rows[0]) == ["trial"] + list(generalise.COLUMNS)
    assert [r["condition"] for r in rows] == [f"{f}={v}" for f, v, _ in expected]
    by = {r["condition"]: r for r in rows}
    assert by["layout=gen:1000000"]["layout"] == "gen:1000000"
    assert by["flange_cm=4.0"]["peg_radius"] == "0.02"
    assert by["obstacle=bolts"]["obstacle"] == "bolts"
    assert by["obs_noise=True"]["obs_noise"] == "1" and by["obs_noise=False"]["obs_noise"] == "0"
    assert by["ball_count=0"]["ball_count"] == "0"
    # Conditions change the task: even the barely trained smoke policy meets different episodes.
    assert len({(r["steps"], r["progress_m"]) for r in rows}) > 1
    assert (out / generalise.FIGURE).stat().st_size > 1000
    # The same seed gives the same episodes; an existing matrix is kept without --overwrite.
    again = _tool("srlvic.generalise", f"--run={trial}", f"--out={out}", "--episodes=1",
                  "--generated=1")
    assert "exists already; add --overwrite" in _one_error_line(again)
    redo = _tool("srlvic.generalise", f"--run={trial}", f"--out={out}", "--episodes=1",
                 "--generated=1", "--overwrite")
    assert redo.returncode == 0, redo.stderr[-3000:]
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]
    assert [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in _rows(out / generalise.CSV)] == strip
    # The report includes the matrix when the runs directory holds one.
    report = _tool("analysis.report", f"--runs={tmp_path}", f"--out={tmp_path / 'report'}")
    if report.returncode == 0:  # the matrix alone (no trial) may not make a report
        text = (tmp_path / "report" / "report.md").read_text()
        assert "Generalisation matrix" in text


def test_transfer_before_and_after(trial, tmp_path):
    out = tmp_path / "transfer"
    result = _tool("srlvic.transfer", f"--run={trial}", f"--retrained={trial}", f"--out={out}",
                   "--episodes=1")
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(out / transfer.CSV)
    assert list(rows[0]) == list(transfer.COLUMNS)
    assert [(r["policy"], r["task"]) for r in rows] == [
        ("trained", "nominal"), ("trained", "deploy"), ("retrained", "nominal"),
        ("retrained", "deploy")]
    assert all(r["obs_noise"] == "0" for r in rows)
    assert "trained seed 0: nominal " in result.stderr and "6/6" in result.stderr


@pytest.mark.parametrize("module", ["srlvic.generalise", "srlvic.transfer"])
def test_bad_run_one_line_exit_2(module, tmp_path):
    line = _one_error_line(_tool(module, f"--run={tmp_path / 'nope'}", f"--out={tmp_path}"))
    assert "--run=" in line and "not a trial directory" in line
    assert not any(tmp_path.iterdir())


def test_bad_perturbation_and_episodes(trial, tmp_path):
    line = _one_error_line(_tool("srlvic.transfer", f"--run={trial}", f"--out={tmp_path}",
                                 "--perturbation=nope"))
    assert "--perturbation='nope'" in line and "deploy" in line
    line = _one_error_line(_tool("srlvic.generalise", f"--run={trial}", f"--out={tmp_path}",
                                 "--episodes=0"))
    assert "--episodes=0" in line
