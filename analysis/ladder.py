"""The learning-ladder table: how each trial learned each rung (straight, open, paper).

    python -m analysis.ladder --runs=results/ladder [--last=50] [--json]

Reads `RUNS/<scenario>/<config.name>/seed_<n>/` (any grouping analysis.load accepts; the group is
the scenario) and prints one row per trial: training episodes, the first success episode, the
success rate over the last `last` training episodes, successes, violations, the recovery share
of executed actions, the mean furthest progress over the last episodes, and the final test
(deterministic; `test_stochastic_*` the sampled policies' test where a trial has one, D-LEARN-4).
A trial with exploring or demonstration starts (D-START-1/2) also gets `entrance_*`: its training
episodes that started at the entrance, their successes and late success rate.
Then, per scenario and experiment, how many seeds reached 80 per cent success over the last
episodes.
Nothing here imports training code.
"""

from __future__ import annotations

import json
import sys

import pandas as pd
from absl import app, flags

from analysis.clihelp import help_exits_zero
from analysis.load import load_runs
from analysis.metrics import from_entrance

TARGET_RATE = 0.8


def _of_trial(frame: pd.DataFrame, group, exp, seed) -> pd.DataFrame:
    if frame.empty:
        return frame
    return frame[(frame["group"] == group) & (frame["experiment"] == exp) & (frame["seed"] == seed)]


def ladder_table(episodes: pd.DataFrame, evaluation: pd.DataFrame, last: int = 50,
                 evaluation_stochastic: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per (group, experiment, seed); see the module docstring. Given
    `evaluation_stochastic` (Runs.evaluation_stochastic), the stochastic test's columns too."""
    rows = []
    for (group, exp, seed), ep in episodes.groupby(["group", "experiment", "seed"], sort=True):
        ep = ep.sort_values("episode")
        tail = ep.tail(last)
        wins = ep.loc[ep["success"].astype(bool), "episode"]
        test = _of_trial(evaluation, group, exp, seed)
        both = {}
        if evaluation_stochastic is not None:
            sto = _of_trial(evaluation_stochastic, group, exp, seed)
            both = {"test_stochastic_episodes": len(sto),
                    "test_stochastic_successes": int(sto["success"].sum()) if len(sto) else None,
                    "test_stochastic_violations": int(sto["violation"].sum()) if len(sto)
                    else None}
        entrance = ep[from_entrance(ep)]
        starts = {} if len(entrance) == len(ep) else {  # exploring or demonstration starts
            "entrance_episodes": len(entrance),
            "entrance_successes": int(entrance["success"].sum()),
            f"entrance_success_last{last}": float(entrance.tail(last)["success"].mean())
            if len(entrance) else None}
        rows.append({
            "scenario": group, "experiment": exp, "seed": int(seed),
            "episodes": len(ep), "env_steps": int(ep["steps"].sum()),
            "first_success": int(wins.iloc[0]) if len(wins) else None,
            f"success_last{last}": float(tail["success"].mean()),
            "successes": int(ep["success"].sum()), "violations": int(ep["violation"].sum()),
            f"violations_last{last}": int(tail["violation"].sum()),
            "recovery_share": float(ep["recovery_steps"].sum() / max(ep["steps"].sum(), 1)),
            f"progress_last{last}_m": float(tail["progress_m"].mean()),
            "test_episodes": len(test),
            "test_successes": int(test["success"].sum()) if len(test) else None,
            "test_violations": int(test["violation"].sum()) if len(test) else None, **both,
            **starts,
        })
    table = pd.DataFrame(rows)
    for col in ("first_success", "test_successes", "test_violations", "entrance_successes",
                "entrance_episodes",
                "test_stochastic_successes", "test_stochastic_violations"):
        if col in table:
            table[col] = table[col].astype("Int64")
    return table


def target_summary(table: pd.DataFrame, last: int = 50) -> pd.DataFrame:
    """Per scenario and experiment: seeds, seeds with any success, seeds at >= 80 % late success."""
    col = f"success_last{last}"
    g = table.groupby(["scenario", "experiment"], sort=True)
    return pd.DataFrame({
        "seeds": g.size(),
        "seeds_with_success": g["successes"].apply(lambda s: int((s > 0).sum())),
        f"seeds_at_{int(100 * TARGET_RATE)}pct": g[col].apply(
            lambda s: int((s >= TARGET_RATE).sum())),
    }).reset_index()


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if v is None or v is pd.NA or (isinstance(v, float) and pd.isna(v)):
                cells.append("-")
            elif isinstance(v, float):
                cells.append(f"{v:.2f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv):
    if len(argv) > 1:
        print(f"error: unexpected arguments: {argv[1:]}", file=sys.stderr)
        sys.exit(2)
    F = flags.FLAGS
    runs = load_runs(F.runs)
    if runs.episodes.empty:
        print(f"error: --runs={F.runs}: no trial records (episodes.csv) found under it",
              file=sys.stderr)
        sys.exit(2)
    table = ladder_table(runs.episodes, runs.evaluation, F.last, runs.evaluation_stochastic)
    summary = target_summary(table, F.last)
    if F.json:
        print(json.dumps({"trials": table.to_dict("records"),
                          "summary": summary.to_dict("records")}))
    else:
        print(_md(table))
        print()
        print(_md(summary))


if __name__ == "__main__":
    flags.DEFINE_string("runs", None, "Root of the ladder records.", required=True)
    flags.DEFINE_integer("last", 50, "Late window (training episodes).", lower_bound=1)
    flags.DEFINE_bool("json", False, "Print one JSON object.")
    app.run(main, flags_parser=help_exits_zero(app.parse_flags_with_usage))
