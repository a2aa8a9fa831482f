"""What one trial of the paper's protocol (`:paper`) costs, measured on a short `:paper` trial and
extrapolated to the whole one (D-STUDY-3, docs/cluster.md).

    python benchmarks/paper_trial_cost.py [--json] [--experiment=srl_vic] [--steps=2000]
        [--moves=2000] [--pretrain=1000] [--workdir=DIR]

The short trial is the `:paper` trial itself (width 256, 10 updates per step, horizon 500, the
paper's reward) with smaller counts: `--moves` offline moves, `--pretrain` pre-training updates,
`--steps` environment steps of training (`protocol.step_budget`), no periodic evaluation and a
2-episode final test. Its records give the cost of one unit of each stage:
- offline move and pre-training update: from the timestamps of log.txt;
- training step: wall time / steps over the episodes that start in the second half of the
  trial's steps (the first half holds the warm-up without updates and the one-off compiles,
  which the whole trial pays once: `compile_s`, what the first half took beyond that rate);
- final-test step: the final test's time / its steps.
The whole trial is then the paper's counts times these costs. Its training length is bounded by
1500 episodes x 500 actions; `training_h_bound` is that bound, `training_h_per_100k_steps` scales
to any length. The peak memory is the short trial's maximum resident set plus what its replay
buffers grow by at the bound. Absolute times on a shared machine are noise: rerun on the target.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import os
import resource
import subprocess
import sys
import tempfile

import pandas as pd

from srlvic.core.train_state import ACT_DIM, OBS_DIM

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLOAT32_PER_TRANSITION = 2 * OBS_DIM + ACT_DIM + 2  # obs, next_obs, act, reward or cost, mask


def _stamp(line: str) -> float:
    return datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()


def _stage_times(log: list[str]) -> tuple[float, float]:
    """Seconds of offline collection and of pre-training, from the trial's log lines (0 and 0
    for an experiment without the offline stage)."""
    if not any("srlvic.offline: pre-training:" in s for s in log):
        return 0.0, 0.0
    start = next(_stamp(s) for s in log if "srlvic.trainer: trial" in s)
    collected = next(_stamp(s) for s in log if "srlvic.offline: offline:" in s)
    pretrained = next(_stamp(s) for s in log if "srlvic.offline: pre-training:" in s)
    return collected - start, pretrained - collected


def measure(experiment: str, steps: int, moves: int, pretrain: int, workdir: str) -> dict:
    args = [
        sys.executable, "-m", "srlvic.launch", f"--config=experiments/{experiment}.py:paper",
        f"--workdir={workdir}", "--noprogress",
        f"--config.protocol.step_budget={steps}", f"--config.offline.transitions={moves}",
        f"--config.offline.pretrain_updates={pretrain}",
        f"--config.offline.dataset_dir={os.path.join(workdir, 'datasets')}",
        "--config.protocol.eval_every=0", "--config.protocol.final_test_episodes=2",
        "--config.protocol.final_test_stochastic_episodes=0", "--config.protocol.probe_actions=0",
    ]
    code = subprocess.run(args, cwd=ROOT).returncode
    if code:
        sys.exit(f"error: the short :paper trial exited {code} (its message is above)")
    peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20  # KiB -> GiB
    trial = os.path.join(workdir, f"{experiment}-paper", "seed_0")
    with open(os.path.join(trial, "log.txt")) as f:
        log = f.read().splitlines()
    with open(os.path.join(trial, "DONE")) as f:
        done = json.load(f)
    episodes = pd.read_csv(os.path.join(trial, "episodes.csv"))
    test = pd.read_csv(os.path.join(trial, "evaluation.csv"))
    started = episodes.steps.cumsum() - episodes.steps  # the step each episode starts at
    later = episodes[started >= episodes.steps.sum() / 2]
    step_s = float(later.wall_time_s.sum() / later.steps.sum())
    compile_s = max(0.0, float(episodes.wall_time_s.sum()) - step_s * float(episodes.steps.sum()))
    test_step_s = float(done["time_s"]["final_test"]) / float(test.steps.sum())
    collect_s, pretrain_s = _stage_times(log)

    paper = importlib.import_module(f"experiments.{experiment}").get_config("paper")
    a, o, p, t = paper.agent, paper.offline, paper.protocol, paper.task
    bound_steps = p.episodes * t.horizon
    test_episodes = p.final_test_episodes + p.final_test_stochastic_episodes
    eval_episodes = p.episodes // p.eval_every * p.eval_episodes
    buffers = 2 if a.algorithm == "recovery_rl" else 1  # the task and the constraint buffer
    buffer_gb = buffers * bound_steps * FLOAT32_PER_TRANSITION * 4 / 2**30
    hours = {
        "offline_h": (collect_s / max(moves, 1) * o.transitions
                      + pretrain_s / max(pretrain, 1) * o.pretrain_updates) / 3600,
        "training_h_bound": (compile_s + step_s * bound_steps) / 3600,
        "tests_h_bound": test_step_s * (test_episodes + eval_episodes) * t.horizon / 3600,
    }
    return {
        "experiment": experiment,
        "measured": {"steps": int(episodes.steps.sum()), "episodes": len(episodes),
                     "moves": moves, "pretrain_updates": pretrain},
        "offline_move_s": collect_s / max(moves, 1),
        "pretrain_update_s": pretrain_s / max(pretrain, 1),
        "training_step_s": step_s,
        "compile_s": compile_s,
        "test_step_s": test_step_s,
        "training_h_per_100k_steps": step_s * 100_000 / 3600,
        **hours,
        "trial_h_bound": sum(hours.values()),
        "paper_counts": {"episodes": p.episodes, "horizon": t.horizon,
                         "updates_per_step": a.updates_per_step, "hidden": a.hidden,
                         "offline_moves": o.transitions, "pretrain_updates": o.pretrain_updates,
                         "test_and_eval_episodes": test_episodes + eval_episodes},
        "peak_rss_gb_measured": peak_gb,
        "peak_rss_gb_bound": peak_gb + buffer_gb,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", default="srl_vic")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--moves", type=int, default=2000)
    parser.add_argument("--pretrain", type=int, default=1000)
    parser.add_argument("--workdir", default=None, help="default: a new temporary directory")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    for name in ("steps", "moves", "pretrain"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be a positive integer")
    workdir = args.workdir or tempfile.mkdtemp(prefix="paper_cost_")
    result = measure(args.experiment, args.steps, args.moves, args.pretrain, workdir)
    if args.json:
        print(json.dumps(result))
        return
    for key, value in result.items():
        print(f"{key}: {value}")


if __name__ == "__main__":
    main()
