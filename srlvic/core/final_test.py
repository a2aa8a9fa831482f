"""The trainer's final test (S29, D-LEARN-4): the deterministic policy -> evaluation.csv, the
sampled (training) policies from the same starts -> evaluation_stochastic.csv, then the
launcher's probe and DONE, the trial's last record (D-REL-5). `run` is the trainer's TrialRun."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from srlvic.core import records
from srlvic.core.rollout import FINAL_TEST_SEED_BASE, evaluate_policy
from srlvic.core.train_state import DONE, TrainState

log = logging.getLogger("srlvic.trainer")


def _test_summary(rows: list[dict]) -> dict:
    return {
        "episodes": len(rows),
        "successes": int(sum(r["success"] for r in rows)),
        "violations": int(sum(r["violation"] for r in rows)),
        "entrance_exits": int(sum(r["left_entrance"] for r in rows)),
        "mean_return": float(np.mean([r["return"] for r in rows])) if rows else math.nan,
    }


def _final_test_run(run: Any, state: TrainState, deterministic: bool) -> dict | None:
    """One way of the final test: its episodes -> its CSV; its summary (None when 0 episodes
    are asked for the stochastic way)."""
    proto = run.config.protocol
    if deterministic:
        name, episodes, csv = "final_test", int(proto.final_test_episodes), records.EVALUATION_CSV
    else:
        name, csv = "final_test_stochastic", records.EVALUATION_STOCHASTIC_CSV
        episodes = int(proto.final_test_stochastic_episodes)
        if episodes == 0:
            return None
    run.stage(name, {"episodes": episodes})
    tally = {"done": 0, "successes": 0, "violations": 0}

    def tested(row: dict) -> None:
        tally.update(done=tally["done"] + 1, successes=tally["successes"] + int(row["success"]),
                     violations=tally["violations"] + int(row["violation"]))
        run.stage("final_test_episode", dict(tally))

    rows = evaluate_policy(run.config, state.agents, run.eval_env, episodes,
                           seed_base=FINAL_TEST_SEED_BASE, gate=state.gate,
                           deterministic=deterministic, on_episode=tested)
    records.write_csv_atomic(run.trial_dir / csv, rows, records.EVALUATION_COLUMNS)
    return _test_summary(rows)


def final_test(run: Any, state: TrainState, budget_reached: bool,
               before_done: Callable[[Any], None] | None = None) -> dict:
    """S29: `final_test_episodes` deterministic episodes -> evaluation.csv (the paper's test, the
    one the findings judge), then D-LEARN-4: `final_test_stochastic_episodes` episodes of the
    sampled policies from the same starts -> evaluation_stochastic.csv; then `before_done(agents)`
    (the launcher's probe), and the summary -> DONE, last (D-REL-5)."""
    config, c = run.config, state.counters
    t0 = time.perf_counter()
    tests = {"final_test": _final_test_run(run, state, True)}
    stochastic = _final_test_run(run, state, False)
    if stochastic is not None:
        tests["final_test_stochastic"] = stochastic
    test_s = time.perf_counter() - t0
    summary = {
        "name": config.name, "seed": int(config.seed), "budget_reached": budget_reached,
        **c.counts(), "train_wall_time_s": c.wall_time_s,
        "wall_time_s": c.wall_time_s + test_s,
        # D-UX-4: THE trial time, one definition for console, report and study table.
        "time_s": {"offline": c.offline_wall_s, "training": c.wall_time_s, "final_test": test_s,
                   "total": c.offline_wall_s + c.wall_time_s + test_s},
        **tests,
    }
    if before_done is not None:
        before_done(state.agents)
    records.write_json_atomic(run.trial_dir / DONE, summary)
    log.info("done: %s", summary)
    return summary
