"""Records checked against each other before the report uses them (D-REL-10): episodes.csv against
DONE, and unreadable cells named by file, row and column. Real files, the real loader and CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from analysis.load import load_runs
from tests.analysis.synthetic import episodes_frame, steps_frame, write_trial

ROOT = Path(__file__).resolve().parents[2]
DONE = {"episodes": 3, "successes": 1, "violations": 2, "wall_time_s": 10.0}


def _two_trials(root: Path) -> tuple[Path, Path]:
    frame = episodes_frame([0, 1, 0], [1, 0, 1])
    good = write_trial(root, "srl_vic-smoke", 0, episodes=frame, done=DONE)
    bad = write_trial(root, "srl_vic-smoke", 1, episodes=frame, done=DONE)
    return good, bad


@pytest.mark.parametrize("cut", ["last row", "half of the last row"])
def test_episodes_that_disagree_with_done_are_left_out_with_a_warning(tmp_path, cut):
    runs = tmp_path / "runs"
    good, bad = _two_trials(runs)
    text = (bad / "episodes.csv").read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    keep = 0 if cut == "last row" else len(last) // 2
    (bad / "episodes.csv").write_text(text[: len(text.rstrip("\n")) - len(last) + keep])
    loaded = load_runs(runs)
    assert [t.path for t in loaded.trials] == [good]
    assert [p for p, _ in loaded.excluded] == [bad]
    why = loaded.excluded[0][1]
    assert "episodes.csv disagrees with DONE" in why and "DONE says 3, 1, 2" in why, why
    assert set(loaded.episodes["seed"]) == {0}
    out = subprocess.run([sys.executable, "-m", "analysis.report", f"--runs={runs}",
                          f"--out={tmp_path / 'report'}"], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    warnings = [ln for ln in out.stderr.splitlines() if ln.startswith("warning:")]
    assert any(str(bad) in ln and "disagrees with DONE" in ln for ln in warnings), out.stderr
    assert "1 trials" in (tmp_path / "report" / "report.md").read_text()


def test_matching_records_are_kept(tmp_path):
    good, other = _two_trials(tmp_path)
    loaded = load_runs(tmp_path)
    assert [t.path for t in loaded.trials] == [good, other] and loaded.excluded == []


@pytest.mark.parametrize("record,column,row", [("episodes.csv", "violation", 2),
                                               ("steps.csv", "fx", 5)])
def test_a_cell_that_is_not_a_number_names_file_row_and_column(tmp_path, record, column, row):
    good, bad = _two_trials(tmp_path)
    for trial in (good, bad):
        steps_frame([1, 2, 3]).to_csv(trial / "steps.csv", index=False)
    lines = (bad / record).read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row].split(",")
    cells[header.index(column)] = "oops"
    lines[row] = ",".join(cells)
    (bad / record).write_text("\n".join(lines) + "\n")
    loaded = load_runs(tmp_path)
    assert [t.path for t in loaded.trials] == [good]
    why = loaded.excluded[0][1]
    assert why == (f"{bad / record}: row {row} (line {row + 1}), column {column!r}: 'oops' is "
                   "not a number"), why


def test_binary_junk_names_the_file(tmp_path):
    good, bad = _two_trials(tmp_path)
    (bad / "episodes.csv").write_bytes(b"seed,episode\n\x00\xff\xfe\x81junk\n")
    loaded = load_runs(tmp_path)
    assert [t.path for t in loaded.trials] == [good]
    assert loaded.excluded[0][1].startswith(f"{bad / 'episodes.csv'}: not a text CSV")
