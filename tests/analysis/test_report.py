"""analysis.report builds figures and report.md from synthetic runs; exits 2 without trials."""

import subprocess
import sys
from pathlib import Path

from analysis import figures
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
    for name in ["learning_curves.png", "probe_srl_vic-smoke_seed0.png",
                 "traj_srl_vic-smoke.png", "profile_srl_vic-smoke.png"]:
        assert (out / name).stat().st_size > 1000, name
    text = report.read_text()
    assert "3 trials, 2 experiments" in text
    assert text.count("### srl_vic-smoke seed 0") == 1
    for needle in ["srl_vic-smoke", "std_rl_vic-smoke", "Final test", "Training time",
                   "Latest periodic evaluation",
                   "learning_curves.png", "traj_srl_vic-smoke.png", "Recovery RL quirk",
                   "episodes 1, 2, 4"]:
        assert needle in text, needle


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
