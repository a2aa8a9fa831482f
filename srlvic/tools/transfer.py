"""Sim-to-sim transfer test: the paper's real-robot step rebuilt in simulation (S33; D-GEN-7).

    python -m srlvic.transfer --run=TRIAL [--retrained=TRIAL2] --out=DIR
        [--perturbation=deploy] [--episodes=N] [--overwrite]

Tests the trained policy of TRIAL on its own task ('nominal') and on the task with the named
perturbation set (tasks/perturbations/<name>.json, task.perturbation), and, given --retrained, the
same for TRIAL2: the policy retrained (or trained from scratch) with OU observation noise (S33),

    python -m srlvic.launch --config=experiments/srl_vic.py:quick --workdir=runs_ou \\
        --config.task.obs_noise.enabled=True

Every test runs with the OU noise off (the deployment brings its own sensor noise, ft_noise) and
the same start seeds (srlvic.tools.generalise.SEED_BASE). Writes DIR/transfer.csv (one row per
episode: policy, trial, seed, task, then the condition and S37 columns) and prints success and
violations before / after per policy and seed; an existing transfer.csv is kept unless --overwrite.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from srlvic.core import records
from srlvic.run.cli import LaunchError, require, run_app, run_tool
from srlvic.run.identity import load_trial_config
from srlvic.tools import generalise
from srlvic.tools.evaluate import load_trial

CSV = "transfer.csv"
COLUMNS = ("policy", "trial", "task") + generalise.COLUMNS
PAPER = "paper (real robot): 6/6 successes after retraining with OU noise"


def cells(config, perturbation: str) -> list[tuple[str, Any, Any]]:
    """(factor, value, validated config): the nominal task and the perturbed one, no OU noise."""
    base = {"obs_noise.enabled": False}
    return [("task", "nominal", generalise.condition_config(config, base)),
            ("task", perturbation, generalise.condition_config(
                config, {**base, "perturbation": perturbation}))]


def transfer_run(run: str, retrained: str | None, out: str, perturbation: str, episodes: int,
                 overwrite: bool = False) -> tuple[str, list[dict[str, Any]]]:
    """Validates both trials and every cell, then runs and writes transfer.csv."""
    policies = [("trained", run)] + ([("retrained", retrained)] if retrained else [])
    plan = []
    for label, trial in policies:
        config = load_trial_config(trial)
        plan.append((label, trial, config, cells(config, perturbation)))
    (csv_path,) = generalise.prepare_out(out, (CSV,), overwrite)
    loaded = [(label, trial, config, todo, load_trial(trial)[1])
              for label, trial, config, todo in plan]  # unfinished or damaged: refused first
    os.makedirs(out, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for label, trial, config, todo, agents in loaded:
        extra = {"policy": label, "trial": os.path.abspath(trial), "seed": int(config.seed)}
        for row in generalise.run_cells(config, agents, todo, episodes, extra=extra):
            rows.append({**row, "task": row["value"]})
    records.write_csv_atomic(csv_path, rows, COLUMNS)
    return csv_path, rows


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """'<policy> seed <s>: nominal a/n successes, b violations; <pert> c/n, d' lines."""
    lines = []
    keys = dict.fromkeys((r["policy"], r["seed"]) for r in rows)
    for policy, seed in keys:
        parts = []
        for task in dict.fromkeys(r["task"] for r in rows):
            sel = [r for r in rows if (r["policy"], r["seed"], r["task"]) == (policy, seed, task)]
            succ = sum(bool(r["success"]) for r in sel)
            viol = sum(bool(r["violation"]) for r in sel)
            parts.append(f"{task} {succ}/{len(sel)} successes, {viol} violations")
        lines.append(f"{policy} seed {seed}: " + "; ".join(parts))
    return lines


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory of the trained policy.")
    flags.DEFINE_string("retrained", None, "Trial directory of the OU-noise retrained policy.")
    flags.DEFINE_string("out", None, "Directory for transfer.csv.")
    flags.DEFINE_string("perturbation", "deploy", "Perturbation set (tasks/perturbations/).")
    flags.DEFINE_integer("episodes", 10, "Test episodes per policy and task.", lower_bound=1)
    flags.DEFINE_boolean("overwrite", False, "Replace an existing transfer.csv in --out.")
    require("run", "a trial directory")
    require("out", "a directory")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    from srlvic.run import config_checks

    F = flags.FLAGS

    def work() -> str:
        problem = config_checks.perturbation_name(F.perturbation)
        if problem or F.perturbation == "none":
            raise LaunchError(f"--perturbation={F.perturbation!r}: "
                              + (problem or "must name a perturbation set"))
        path, rows = transfer_run(F.run, F.retrained, F.out, F.perturbation, F.episodes,
                                  F.overwrite)
        return "\n".join([f"{path}: {len(rows)} episodes", *summary(rows), PAPER])

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
