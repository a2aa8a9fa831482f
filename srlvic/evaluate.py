"""Final-model test of a finished trial (S29, S34): `python -m srlvic.evaluate --run=TRIAL_DIR
[--episodes=N] [--layout=NAME]` (N defaults to the trial's protocol.final_test_episodes, 100).

Loads the trial's config from its config.json and its final checkpoint, and runs
`srlvic.trainer.evaluate_policy` (deterministic, gate on). On the training layout the episodes are
the same ones as the trainer's own final test (same episode seeds), so `evaluation.csv` is
reproduced;
`--layout=NAME` tests generalisation on another layout and writes `evaluation_<NAME>.csv`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

from srlvic import config_checks, records
from srlvic.launch import DONE_FILE, LaunchError, fail, load_trial_config, run_app


def load_trial(run: str):
    """(config, agents of the final checkpoint) of a finished trial directory."""
    from srlvic import trainer

    config = load_trial_config(run)
    if not os.path.exists(os.path.join(run, DONE_FILE)):
        raise LaunchError(
            f"--run={run}: the trial has not finished (no {DONE_FILE}); relaunch it first"
        )
    if not os.path.isfile(os.path.join(run, trainer.CHECKPOINT)):
        raise LaunchError(f"--run={run}: no final checkpoint {trainer.CHECKPOINT}")
    return config, trainer.load_trained_agents(config, run)


def evaluate_run(
    run: str, episodes: int | None, layout: str | None = None
) -> tuple[str, list[dict[str, Any]]]:
    """Runs the test and writes evaluation.csv / evaluation_<layout>.csv; returns (path, rows).
    `episodes` None = the trial's own protocol.final_test_episodes (S29)."""
    from srlvic import trainer

    config, agents = load_trial(run)
    if episodes is None:
        episodes = int(config.protocol.final_test_episodes)
    name = "evaluation.csv"
    if layout and layout != config.task.layout:
        config.task.layout = layout
        name = f"evaluation_{layout}.csv"
    env = trainer.make_env(config, trainer.eval_env_seed(int(config.seed)))
    # The same episode seeds as the trainer's own final test.
    rows = trainer.evaluate_policy(config, agents, env, episodes,
                                   seed_base=trainer.FINAL_TEST_SEED_BASE)
    path = os.path.join(run, name)
    records.write_csv_atomic(path, rows, records.EVALUATION_COLUMNS)
    return path, rows


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_integer("episodes", None,
                         "Test episodes (default: the trial's protocol.final_test_episodes, S29).")
    flags.DEFINE_string("layout", None, "Another layout (tasks/layouts/<NAME>.json) to test on.")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS
    if len(argv) > 1:
        fail(f"unexpected arguments: {' '.join(argv[1:])}")
    if not FLAGS.run:
        fail("--run: required (a trial directory)")
    if FLAGS.episodes is not None and FLAGS.episodes < 1:
        fail(f"--episodes={FLAGS.episodes}: must be an integer >= 1")
    if FLAGS.layout is not None and FLAGS.layout not in config_checks.available_layouts():
        fail(f"--layout={FLAGS.layout!r}: " + config_checks.layout_name(FLAGS.layout))
    try:
        path, rows = evaluate_run(FLAGS.run, FLAGS.episodes, FLAGS.layout)
    except LaunchError as e:
        fail(str(e))
    n = len(rows)
    succ = sum(bool(r["success"]) for r in rows)
    viol = sum(bool(r["violation"]) for r in rows)
    print(f"{path}: {n} episodes, {succ} successes, {viol} violations", file=sys.stderr)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
