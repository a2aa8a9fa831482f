"""Final-model test of a finished trial (S29, S34): `python -m srlvic.evaluate --run=TRIAL_DIR
[--episodes=N] [--layout=NAME] [--overwrite]` (N defaults to the trial's
protocol.final_test_episodes, 100; NAME to the trial's own layout).

Loads the trial's config from its config.json and its final checkpoint, and runs
`srlvic.core.rollout.evaluate_policy` (deterministic, gate on) with the same episode seeds as the
trainer's own final test. The trainer's `evaluation.csv` is the trial's record of the final test and
is never touched: a post-hoc test writes `evaluation_<NAME>_<N>ep.csv` (the `ep` suffix keeps layout
names that end in a number, such as shape_2, unambiguous for analysis.load). An existing file of
that name is kept unless --overwrite is given.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from srlvic.core import records
from srlvic.run import config_checks
from srlvic.run.cli import LaunchError, refuse_existing, require, run_app, run_tool
from srlvic.run.identity import load_trial, load_trial_config


def apply_layout(config, layout: str | None) -> None:
    """Sets task.layout to `layout` (None: the trial's own) and checks the layout's schema and
    the trial's offline points against it, before any work (LaunchError naming the problem)."""
    if layout:
        config.task.layout = layout
    try:
        config_checks.validate_layout(config)
    except config_checks.ConfigError as e:
        raise LaunchError(f"--layout={config.task.layout}: {e}") from None


def output_name(layout: str, episodes: int) -> str:
    """The file of a post-hoc test: never the trainer's evaluation.csv. Generated layouts get a
    file-name-safe form: gen:7 -> gen-7, gen:* -> gen-all."""
    layout = layout.replace(":", "-").replace("*", "all")
    return f"evaluation_{layout}_{int(episodes)}ep.csv"


def evaluate_run(
    run: str, episodes: int | None, layout: str | None = None, overwrite: bool = False
) -> tuple[str, list[dict[str, Any]]]:
    """Runs the test and writes evaluation_<layout>_<N>ep.csv; returns (path, rows).
    `episodes` None = the trial's own protocol.final_test_episodes (S29); `layout` None = the
    trial's own layout."""
    from srlvic.core import rollout

    config = load_trial_config(run)
    if episodes is None:
        episodes = int(config.protocol.final_test_episodes)
    if episodes < 1:
        raise LaunchError(f"--run={run}: protocol.final_test_episodes=0; give --episodes=N")
    apply_layout(config, layout)
    path = os.path.join(run, output_name(config.task.layout, episodes))
    refuse_existing(path, overwrite)
    from tqdm import tqdm

    _, agents = load_trial(run)
    env = rollout.make_env(config, rollout.eval_env_seed(int(config.seed)))
    bar = tqdm(total=episodes, desc="test episodes", unit="ep", leave=False, mininterval=1.0)
    try:  # the same episode seeds as the trainer's own final test
        rows = rollout.evaluate_policy(config, agents, env, episodes,
                                       seed_base=rollout.FINAL_TEST_SEED_BASE,
                                       on_episode=lambda row: bar.update(1))
    finally:
        bar.close()
    try:  # never onto a test another run wrote while this one ran (unless --overwrite)
        records.write_csv_atomic(path, rows, records.EVALUATION_COLUMNS, exclusive=not overwrite)
    except FileExistsError:
        raise LaunchError(f"{path}: written by another run while this one ran; kept it "
                          "(pass --overwrite to replace it)") from None
    return path, rows


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_integer("episodes", None,
                         "Test episodes (default: the trial's protocol.final_test_episodes, S29).",
                         lower_bound=1)
    flags.DEFINE_string("layout", None,
                        "Another layout (tasks/layouts/<NAME>.json, or gen:<seed>) to test on.")
    flags.DEFINE_boolean("overwrite", False, "Replace an existing evaluation_<NAME>_<N>ep.csv.")
    require("run", "a trial directory")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS

    def work() -> str:
        if FLAGS.layout is not None and config_checks.layout_name(FLAGS.layout):
            raise LaunchError(f"--layout={FLAGS.layout!r}: "
                              + config_checks.layout_name(FLAGS.layout))
        path, rows = evaluate_run(FLAGS.run, FLAGS.episodes, FLAGS.layout, FLAGS.overwrite)
        succ = sum(bool(r["success"]) for r in rows)
        viol = sum(bool(r["violation"]) for r in rows)
        return f"{path}: {len(rows)} episodes, {succ} successes, {viol} violations"

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
