"""The console a user sees (D-UX-1..6): the stage sequence of one trial's progress display, read
from the captured output of a real smoke trial (with the one-off compile and the step budget),
`--help` exiting 0 for every tool, nearest-name suggestions, and the one trial time."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from analysis.clihelp import nearest, plain
from experiments import srl_vic
from srlvic.run import progress

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"
TOOLS = ("srlvic.launch", "srlvic.study", "srlvic.evaluate", "srlvic.probe", "srlvic.export",
         "srlvic.video", "srlvic.generalise", "srlvic.transfer", "tasks.calibrate", "tasks.follow",
         "tasks.export_xml", "tasks.generate_layout", "analysis.report", "analysis.findings",
         "analysis.ladder")
ID = re.compile(r"\b(S\d{1,2}|[BD]-[A-Z]+-\d+)\b")


def _run(*args: str, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _lines(stderr: str) -> list[str]:
    """The stage lines of a console capture (the bars' carriage-return redraws dropped)."""
    out = []
    for chunk in stderr.replace("\r", "\n").splitlines():
        if chunk.startswith("[srl_vic-smoke] seed 0: "):
            out.append(chunk.split(": ", 1)[1])
    return out


@pytest.mark.slow
def test_stage_sequence_of_a_smoke_trial_with_compile_and_budget(tmp_path):
    """One trial, console captured: every stage in order, the compile announced before it runs
    (pre-training: the safety critic; training: SAC) and the step budget's end of training."""
    result = _run("-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={tmp_path}",
                  f"--config.offline.dataset_dir={tmp_path / 'datasets'}",
                  "--config.agent.compile_after=10", "--config.protocol.episodes=60",
                  "--config.protocol.step_budget=40", "--config.protocol.eval_every=0",
                  timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = _lines(result.stderr)
    expected = [
        r"offline data: collecting 2000 scripted moves",
        r"pre-training the safety critic and the recovery policy: 200 updates",
        r"compiling the safety critic update, about \d+ s",
        r"compiled the safety critic update in \d+",
        r"offline stage done in .*: 2000 moves, \d+ violations, 200 pre-training updates",
        r"training: 60 episodes or 40 environment steps, whichever comes first",
        r"compiling the SAC update, about \d+ s",
        r"compiled the SAC update in \d+",
        r"step budget reached: \d+ environment steps after \d+ episodes; training ends here",
        r"final test: 2 deterministic episodes",
        r"safety-critic probe: 5 single actions",
        r"done in .*; time \d.* \(offline .*, training .*, final test .*\)",
    ]
    at = 0
    for pattern in expected:  # in this order, other lines (warnings) allowed between
        while at < len(lines) and not re.match(pattern, lines[at]):
            at += 1
        assert at < len(lines), f"{pattern!r} missing or out of order in:\n" + "\n".join(lines)
        at += 1
    assert not [ln for ln in lines if ID.search(ln)], lines  # no requirement IDs on the console
    # Each stage's bar has its own unit (its rate and ETA are its own).
    text = result.stderr
    for desc, unit in (("offline data", "move"), ("pre-training", "upd"), ("training", "step"),
                       ("final test", "ep"), ("probe", "act")):
        assert re.search(rf"srl_vic-smoke s0 {desc}: .*\d+/\d+ \[.*{unit}/s", text), desc


@pytest.mark.parametrize("tool", TOOLS)
def test_help_exits_0(tool):
    result = _run("-m", tool, "--help")
    assert result.returncode == 0, result.stderr[-2000:]
    assert "--" in result.stdout + result.stderr  # it printed the flags


def test_launch_and_study_help_explain_overrides_and_variants():
    launch = _run("-m", "srlvic.launch", "--help").stdout
    for words in ("--config.<path>=<value>", "example: --config.agent.eps_risk=0.5", "quick",
                  "smoke", "example: --config=experiments/srl_vic.py:smoke"):
        assert words in launch, words
    study = _run("-m", "srlvic.study", "--help").stdout
    for words in ("--set=<path>=<value>", "example: --set=task.reward=progress",
                  "example: --study=experiments/studies/quick.py:smoke"):
        assert words in study, words
    assert not ID.search(launch.split("flags:")[0] + study.split("flags:")[0])


def test_unknown_field_suggests_the_nearest_names(tmp_path):
    result = _run("-m", "srlvic.launch", f"--config={SMOKE}", f"--workdir={tmp_path}",
                  "--config.agent.eps_rsk=0.5")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "error: --config.agent.eps_rsk: unknown config field (did you mean eps_risk?)"]
    study = _run("-m", "srlvic.study", "--study=experiments/studies/quick.py:smoke",
                 f"--workdir={tmp_path}", "--set=agent.batch_sise=4")
    assert study.returncode == 2 and "did you mean batch_size?" in study.stderr, study.stderr
    assert nearest("eps_risk", ["eps_risk", "gamma_risk"]) == " (did you mean eps_risk?)"
    assert nearest("zzz", ["eps_risk"]) == ""


def test_missing_experiment_file_lists_the_existing_ones(tmp_path):
    result = _run("-m", "srlvic.launch", "--config=experiments/srl_vc.py:smoke",
                  f"--workdir={tmp_path}")
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert "experiments/srl_vc.py is not a file" in line
    for stem in ("srl_vic", "std_rl_vic", "srl_k300", "srl_k1000"):
        assert f"experiments/{stem}.py" in line
    assert "base.py" not in line and "variants.py" not in line


def test_plain_drops_requirement_ids():
    assert plain("collecting 10 moves (S21)") == "collecting 10 moves"
    assert plain("must be 0 (variable) or in [100, 1000] (S25)") == \
        "must be 0 (variable) or in [100, 1000]"
    assert plain("(default: the trial's episodes, S29).") == "(default: the trial's episodes)."
    assert plain("the task (D-CAL-6: 1.5 kg balls)") == "the task (1.5 kg balls)"


def test_one_trial_time_with_its_parts():
    done = {"time_s": {"offline": 250.0, "training": 2880.0, "final_test": 760.0,
                       "total": 3890.0}, "wall_time_s": 3640.0, "train_wall_time_s": 2880.0}
    assert progress.trial_time(done)["total"] == 3890.0
    assert progress.time_text(done) == ("1 h 04 min (offline 4 min 10 s, training 48 min 00 s, "
                                        "final test 12 min 40 s)")
    old = {"wall_time_s": 3640.0, "train_wall_time_s": 2880.0}  # before time_s existed
    assert progress.trial_time(old) == {"offline": None, "training": 2880.0,
                                        "final_test": 760.0, "total": 3640.0}
    line = progress.summary_line({"trial_dir": "T", "episodes": 3, "successes": 1,
                                  "violations": 2, **done}, "T")
    assert line.endswith("; time 1 h 04 min (offline 4 min 10 s, training 48 min 00 s, "
                         "final test 12 min 40 s)")


def test_queued_trials_have_no_bar_and_running_ones_share_the_lowest_lines(capsys):
    configs = [srl_vic.get_config("smoke") for _ in range(3)]
    for seed, cfg in enumerate(configs):
        cfg.seed = seed
    slots = progress.Slots()
    views = [progress.TrialView(cfg, i, True, slots) for i, cfg in enumerate(configs)]
    assert all(v.bar is None for v in views)  # queued: nothing shown, nothing ticking
    views[0].stage("train", {"episode": 0, "episodes": 3, "global_step": 0, "step_budget": 0})
    views[1].stage("train", {"episode": 0, "episodes": 3, "global_step": 0, "step_budget": 0})
    assert (views[0].position, views[1].position, views[2].bar) == (0, 1, None)
    views[0].close()
    views[2].stage("final_test", {"episodes": 2})
    assert views[2].position == 0  # the finished trial's line is reused
    for v in views:
        v.close()
    plan = progress.queued_line([(c, "") for c in configs], 2)
    assert plan.endswith("queued: srl_vic-smoke seed 2")
    assert progress.queued_line([(c, "") for c in configs], 3) is None


def test_the_study_summary_shows_each_seed_and_its_late_success():
    """The summary a study ends with (D-STUDY-5), on the committed quick study's SRL-VIC trials:
    one line per seed with its success over the last 50 training episodes and its final test,
    then the experiment's total; a trial that has not finished shows in the total's count only."""
    import pandas as pd

    runs = os.path.join(ROOT, "results", "quick", "progress", "srl_vic-quick")
    trials = []
    for seed in (0, 1, 7):  # seed 7 has no records
        cfg = srl_vic.get_config("quick")
        cfg.seed = seed
        trials.append((cfg, os.path.join(runs, f"seed_{seed}"), "done"))
    lines = progress.summary_table(trials).splitlines()
    assert len(lines) == 2 + 2 + 1
    late = []
    for seed in (0, 1):
        episodes = pd.read_csv(os.path.join(runs, f"seed_{seed}", "episodes.csv"))
        late.append(episodes.success.tail(50).mean())
        assert lines[2 + seed].split()[1:3] == [str(seed), str(len(episodes))]
        assert lines[2 + seed].split()[6] == f"{late[-1]:.2f}"
    total = lines[4].split()
    done = [json.load(open(os.path.join(runs, f"seed_{s}", "DONE"))) for s in (0, 1)]
    n, s, v = (sum(d[k] for d in done) for k in ("episodes", "successes", "violations"))
    assert total[1:6] == ["2/3", str(n), str(s), str(v), f"{(s + 1) / (v + 1):.3f}"]
    assert total[6] == f"{sum(late) / 2:.2f}"
    # One seed: its line, no total; no seed finished: a total of dashes.
    assert len(progress.summary_table(trials[1:2]).splitlines()) == 3
    assert progress.summary_table(trials[2:]).splitlines()[2].split()[1:] == ["0/1"] + ["-"] * 7
