"""analysis.report builds figures and report.md from synthetic runs; exits 2 without trials."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis import figures
from analysis.load import config_hash
from analysis.report import build_report, select_episodes
from tests.analysis.synthetic import (
    MAZE_LAYOUT_FORM,
    episodes_frame,
    probe_frame,
    steps_frame,
    write_trial,
)

ROOT = Path(__file__).resolve().parents[2]


def test_report_builds(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    for seed in (0, 1):
        write_trial(runs, "srl_vic-smoke", seed,
                    episodes=episodes_frame([0, 1, 1, 0], [1, 0, 0, 0]),
                    evaluation=episodes_frame([1, 1], [0, 0], recovery_steps=[1, 0]),
                    steps=steps_frame([1, 2, 4]) if seed == 0 else None,
                    probe=probe_frame() if seed == 0 else None,
                    done={"episodes": 4, "wall_time_s": 100.0}, maze=MAZE_LAYOUT_FORM)
    write_trial(runs, "std_rl_vic-smoke", 0, episodes=episodes_frame([0, 0, 1, 1], [1, 1, 0, 0]),
                evaluation=episodes_frame([0, 1], [1, 0]))
    evals = episodes_frame([1], [0]).assign(train_episode=[4])
    evals.to_csv(runs / "std_rl_vic-smoke" / "seed_0" / "evals.csv", index=False)
    report = build_report(runs, out, reward_quirk=True, reward_window=2)
    for name in ["learning_curves.png", "learning_curves_episodes.png", "final_test.png",
                 "probe_srl_vic-smoke_seed0.png", "traj_srl_vic-smoke.png",
                 "profile_srl_vic-smoke.png"]:
        assert (out / name).stat().st_size > 1000, name
    text = report.read_text()
    assert "3 trials, 2 experiments" in text
    assert text.count("### srl_vic-smoke seed 0") == 1
    for needle in ["srl_vic-smoke", "std_rl_vic-smoke", "Final test", "Trial time",
                   "Latest periodic evaluation",
                   "learning_curves.png", "traj_srl_vic-smoke.png", "Recovery RL quirk",
                   "![final test](final_test.png)", "(learning_curves_episodes.png)",
                   "episodes 1, 2, 4"]:
        assert needle in text, needle


def test_report_links_one_video_per_experiment(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    for seed in (0, 1):
        trial = write_trial(runs, "srl_vic-smoke", seed,
                            episodes=episodes_frame([0, 1], [1, 0]))
        (trial / "video_final.mp4").write_bytes(b"mp4")  # linked, never read
    other = write_trial(runs, "std_rl_vic-smoke", 0, episodes=episodes_frame([0, 1], [1, 0]))
    (other / "video_ep3.gif").write_bytes(b"gif")
    write_trial(runs, "srl_k300-smoke", 0, episodes=episodes_frame([0, 1], [1, 0]))
    text = build_report(runs, out).read_text()
    assert "![learning curves](learning_curves.png)" in text  # the main figure, embedded
    assert "[srl_vic-smoke seed 0: video_final.mp4](../runs/srl_vic-smoke/seed_0/" \
           "video_final.mp4)" in text
    assert "seed_1/video_final.mp4" not in text  # one per experiment
    assert "![std_rl_vic-smoke seed 0: video_ep3.gif](../runs/std_rl_vic-smoke/seed_0/" \
           "video_ep3.gif)" in text
    assert "srl_k300-smoke seed 0:" not in text


def test_select_episodes():
    assert select_episodes([4, 1, 2], "first,middle,last") == [1, 2, 4]
    assert select_episodes([1, 50, 100], "50,7,last") == [50, 100]
    assert select_episodes([], "first") == []


def test_palette_is_fixed_per_experiment():
    a = figures.palette(["srl_vic-quick", "std_rl_vic-quick"])
    b = figures.palette(["std_rl_vic-paper", "zzz", "q/srl_vic-paper"])
    assert a["srl_vic-quick"] == b["q/srl_vic-paper"]
    assert a["std_rl_vic-quick"] == b["std_rl_vic-paper"]
    assert len(set(b.values())) == 3


def test_cli_exits_2_without_trials(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "analysis.report", f"--runs={tmp_path}", f"--out={tmp_path}/o"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no trial directories" in lines[0]


def _report_cli(runs, out) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "analysis.report", f"--runs={runs}", f"--out={out}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)


def _one_error_line(proc) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


def test_trials_with_bad_config_are_named_and_left_out(tmp_path, capsys):
    runs = tmp_path / "runs"
    config = {"name": "srl_vic-smoke", "seed": 0}
    for seed, stored in [(0, config_hash(config)), (1, "0" * 64)]:
        write_trial(runs, "srl_vic-smoke", seed, episodes=episodes_frame([1, 1], [0, 0]),
                    evaluation=episodes_frame([1], [0]), meta={
                        "name": "srl_vic-smoke", "seed": seed, "config_hash": stored,
                        "config": dict(config, seed=seed) if seed else config})
    broken = write_trial(runs, "std_rl_vic-smoke", 0, episodes=episodes_frame([0], [1]))
    (broken / "config.json").write_text("{")
    report = build_report(runs, tmp_path / "out").read_text()
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 2
    assert any("seed_1" in w and "config_hash" in w for w in warnings)
    assert any("std_rl_vic-smoke" in w and "unreadable" in w for w in warnings)
    assert "1 trials, 1 experiments" in report and "## Warnings" in report
    assert report.count("left out of the tables") == 2
    assert "std_rl_vic-smoke" not in report.split("## Warnings")[0]
    assert "std_rl_vic-smoke |" not in report  # in no table


def test_cli_refuses_an_unwritable_out(tmp_path):
    runs = tmp_path / "runs"
    write_trial(runs, "srl_vic-smoke", 0, episodes=episodes_frame([1], [0]))
    file = tmp_path / "out.txt"
    file.write_text("x")
    assert "is a file" in _one_error_line(_report_cli(runs, file))
    assert "is a file" in _one_error_line(_report_cli(runs, file / "sub"))
    assert file.read_text() == "x"
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert "cannot write" in _one_error_line(_report_cli(runs, locked / "out"))
    if not os.path.isdir("/sys") or _can_create("/sys"):
        pytest.skip("no unwritable directory to try on this machine")
    assert "cannot write in /sys" in _one_error_line(_report_cli(runs, "/sys/srlvic-report"))


def test_cli_exits_2_when_every_trial_is_left_out(tmp_path):
    trial = write_trial(tmp_path / "runs", "srl_vic-smoke", 0, episodes=episodes_frame([1], [0]))
    (trial / "config.json").write_text(json.dumps({"config": {"seed": 0}, "config_hash": "x"}))
    line = _one_error_line(_report_cli(tmp_path / "runs", tmp_path / "out"))
    assert "no usable trial" in line and "1 left out" in line and "seed_0" in line


def _can_create(directory: str) -> bool:
    import tempfile

    try:
        fd, path = tempfile.mkstemp(dir=directory)
    except OSError:
        return False
    os.close(fd)
    os.unlink(path)
    return True
