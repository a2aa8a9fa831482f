"""The paper's findings F1-F5, judged strictly from run records.

    python -m analysis.findings --runs=DIR [--last=50] [--json] [--out=FILE.md]

Each trial is given its role from its own config, not its name: `agent.algorithm='sac'` is
Std_RL-VIC; Recovery RL with `task.constant_stiffness` 300 or 1000 is SRL-K300 or SRL-K1000, and
with variable stiffness (0) SRL-VIC. Per role and seed the study table holds cumulative successes S
and violations V over training, the ratio (S + 1) / (V + 1), the first success episode, the
success rate over the last `last` training episodes, the recovery share of executed actions, the
the trial time in hours (offline stage + training + final test, S32) and the 100-episode final
test (S29; the stochastic final test of the sampled policies alongside, D-LEARN-4, shown but never
judged). Then each finding gets a verdict:

- F1: SRL-VIC has the best mean ratio of the four, and successes in every seed.
- F2: Std_RL-VIC has the second-best mean ratio, with successes.
- F3: SRL-K300 has the fewest mean violations, never succeeds (training and final test) and is
  stuck at the obstacles: from the second half of training, every recorded (steps.csv) SRL-K300
  episode that does not violate ends with the peg in front of or inside the ball row.
- F4: SRL-K1000 succeeds and violates more than SRL-VIC (mean V).
- F5: the final SRL-VIC policy succeeds in at least 95 of 100 test episodes with at most 1
  violation, in every seed (the paper: 100 / 100, 0). The test is the trainer's final test when it
  has at least 100 episodes, else the largest post-hoc deterministic test of the trial's own layout
  with at least 100 (`python -m srlvic.evaluate --run=TRIAL --episodes=100`, the same episode
  seeds; columns `f5_test_*`, D-STUDY-2); a seed with neither leaves F5 not judged.

F1 and F2 also say whether their ranking is settled over seeds: an exact one-sided Mann-Whitney
test of the ratios against each other role, settled at p <= 0.05 (3 seeds against 3 can just
reach it, and only with no overlap). A ratio finding counts only when there are successes: a
ranking among experiments without any success is "not reproduced" whatever the ratios say.
Nothing here imports training code.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from absl import app, flags

from analysis.clihelp import help_exits_zero
from analysis.ladder import ladder_table
from analysis.load import Runs, config_value, load_runs, progress_along
from analysis.metrics import mann_whitney_greater
from analysis.trialtime import trial_time

ROLES = ("SRL-VIC", "Std_RL-VIC", "SRL-K300", "SRL-K1000")
TEST_SUCCESSES, TEST_VIOLATIONS = 95, 1  # F5 (per 100 test episodes)
TEST_EPISODES = 100  # F5: the fewest test episodes it is judged on
CLAIMS = {
    "F1": "SRL-VIC has the best (S+1)/(V+1), with successes in every seed",
    "F2": "Std_RL-VIC is second, with successes",
    "F3": "SRL-K300 has the fewest violations and never succeeds, stuck at the balls",
    "F4": "SRL-K1000 succeeds and violates more than SRL-VIC",
    "F5": "the final SRL-VIC policy succeeds in >= 95/100 test episodes with <= 1 violation "
          "(paper 100/100, 0)",
}
CONTACT_MARGIN = 0.01  # m: a peg this close to a ball's surface is "at the balls" (F3)


def role(config: dict[str, Any]) -> str | None:
    """The paper's experiment a trial config implements (S23-S25), or None."""
    if config_value(config, "agent.algorithm") == "sac":
        return "Std_RL-VIC"
    k = float(config_value(config, "task.constant_stiffness", 0.0) or 0.0)
    return {0.0: "SRL-VIC", 300.0: "SRL-K300", 1000.0: "SRL-K1000"}.get(k)


def cohort(group: str, experiment: str) -> str:
    """The trials compared with each other: same group, same name after the experiment stem
    ('srl_vic-quick' and 'srl_k300-quick' -> 'quick'; '-paper_reward' names form their own)."""
    rest = experiment.split("-", 1)[1] if "-" in experiment else ""
    return "/".join(p for p in (group, rest) if p) or "-"


def study_table(runs: Runs, last: int = 50) -> pd.DataFrame:
    """One row per trial: role, seed and the study columns (module docstring)."""
    table = ladder_table(runs.episodes, runs.evaluation, last, runs.evaluation_stochastic)
    if table.empty:
        return table
    info = {}
    for trial in runs.trials:
        hours = trial_time(trial.done or {})["total"]  # D-UX-4: the one trial time
        info[(trial.group, trial.experiment, trial.seed)] = (
            role(trial.config), None if hours is None else float(hours) / 3600.0)
    keys = list(zip(table["scenario"], table["experiment"], table["seed"], strict=True))
    table.insert(0, "role", [info.get(k, (None, None))[0] for k in keys])
    table.insert(0, "cohort", [cohort(g, e) for g, e, _ in keys])
    table["ratio"] = (table["successes"] + 1) / (table["violations"] + 1)
    table["hours"] = [info.get(k, (None, None))[1] for k in keys]
    f5 = [_f5_test(runs, row) for _, row in table.iterrows()]
    for i, col in enumerate(("f5_test_episodes", "f5_test_successes", "f5_test_violations")):
        table[col] = pd.array([t[i] for t in f5], dtype="Int64")
    return table.rename(columns={"scenario": "group"})


def _f5_test(runs: Runs, row: pd.Series) -> tuple[int | None, int | None, int | None]:
    """(episodes, successes, violations) of the trial's F5 test (module docstring, D-STUDY-2)."""
    if row["test_episodes"] >= TEST_EPISODES:
        return int(row["test_episodes"]), int(row["test_successes"]), int(row["test_violations"])
    post = runs.evaluation_layouts
    trial = next((t for t in runs.trials if (t.group, t.experiment, t.seed)
                  == (row["scenario"], row["experiment"], row["seed"])), None)
    if post.empty or trial is None:
        return None, None, None
    own = post[(post["group"] == row["scenario"]) & (post["experiment"] == row["experiment"])
               & (post["seed"] == row["seed"])
               & (post["layout"] == config_value(trial.config, "task.layout"))
               & (post["episodes_per_seed"] >= TEST_EPISODES)]
    if own.empty:
        return None, None, None
    test = own[own["episodes_per_seed"] == own["episodes_per_seed"].max()]
    return len(test), int(test["success"].sum()), int(test["violation"].sum())


def episode_ends(runs: Runs) -> pd.DataFrame:
    """Where each recorded episode (steps.csv) ends: peg progress, the rearmost ball's progress
    and whether the peg touches a ball (within CONTACT_MARGIN of its surface)."""
    steps = runs.steps
    balls = sorted(c[:-2] for c in steps.columns if c.startswith("ball") and c.endswith("_x"))
    if steps.empty or not balls:
        return pd.DataFrame()
    rows = []
    by_path = {(t.group, t.experiment, t.seed): t for t in runs.trials}
    for key, st in steps.groupby(["group", "experiment", "seed"], sort=True):
        trial = by_path.get(key)
        maze = runs.mazes.get(trial.path) if trial else None
        if maze is None or not maze.get("centreline"):
            continue
        line = np.asarray(maze["centreline"], dtype=float)
        reach = (float(config_value(trial.config, "task.ball_radius", 0.02))
                 + float(config_value(trial.config, "task.peg_radius", 0.015)) + CONTACT_MARGIN)
        last_rows = st.sort_values("step").groupby("episode").tail(1)
        flags = _episode_flags(runs.episodes, key)
        half = (max(flags) + 1) / 2.0 if flags else float("inf")
        for _, r in last_rows.iterrows():
            peg = np.array([[r["px"], r["py"]]])
            bxy = np.array([[r[f"{b}_x"], r[f"{b}_y"]] for b in balls], dtype=float)
            rows.append({
                "cohort": cohort(key[0], key[1]),
                "role": role(trial.config), "group": key[0], "experiment": key[1],
                "seed": int(key[2]), "episode": int(r["episode"]), "steps": int(r["step"]),
                "peg_progress_m": float(progress_along(line, peg)[0]),
                "rear_ball_progress_m": float(progress_along(line, bxy).min()),
                "front_ball_progress_m": float(progress_along(line, bxy).max()),
                "reach_m": reach,
                "at_balls": bool(np.linalg.norm(bxy - peg, axis=1).min() < reach),
                "violation": flags.get(int(r["episode"]), False),
                "late": int(r["episode"]) >= half,
            })
    return pd.DataFrame(rows)


def _episode_flags(episodes: pd.DataFrame, key: tuple) -> dict[int, bool]:
    """episode -> violated, for one (group, experiment, seed) of episodes.csv."""
    if episodes.empty:
        return {}
    e = episodes[(episodes["group"] == key[0]) & (episodes["experiment"] == key[1])
                 & (episodes["seed"] == key[2])]
    return {int(k): bool(v) for k, v in zip(e["episode"], e["violation"], strict=True)}


def _per_seed(df: pd.DataFrame, col: str) -> str:
    return ", ".join(f"s{int(s)}: {_fmt(v)}" for s, v in zip(df["seed"], df[col], strict=True))


def _fmt(v: Any) -> str:
    if v is None or v is pd.NA or (isinstance(v, float) and np.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


# The roles each finding compares (F5 is about SRL-VIC alone, F4 about K1000 against SRL-VIC).
NEEDS = {"F1": ROLES, "F2": ROLES, "F3": ROLES, "F4": ("SRL-K1000", "SRL-VIC"),
         "F5": ("SRL-VIC",)}


def _ranked(by: dict[str, pd.DataFrame]) -> tuple[dict[str, tuple], list[str]]:
    mean = {r: (by[r]["ratio"].mean(), by[r]["violations"].mean(), by[r]["successes"].sum())
            for r in ROLES if not by[r].empty}
    return mean, sorted(mean, key=lambda r: -mean[r][0])


def _ratios(by, mean, ranked) -> str:
    return "; ".join(f"{r} mean ratio {mean[r][0]:.3g} ({_per_seed(by[r], 'ratio')}), "
                     f"S {_per_seed(by[r], 'successes')}" for r in ranked)


def _in_the_row(e: pd.DataFrame) -> pd.Series:
    """The peg ends in front of (within reach of the rearmost ball) or inside the ball row."""
    return ((e["peg_progress_m"] >= e["rear_ball_progress_m"] - e["reach_m"])
            & (e["peg_progress_m"] <= e["front_ball_progress_m"]))


def _f3(by, mean, ends: pd.DataFrame) -> tuple[bool, str]:
    """F3 as the paper states it: fewest violations, no success, and stuck at the obstacles,
    judged on training episodes after the warm-up: every recorded non-violating SRL-K300 episode
    of the second half of training ends in front of or inside the ball row."""
    k3 = by["SRL-K300"]
    fewest = min(mean, key=lambda r: mean[r][1]) == "SRL-K300"
    never = int(k3["successes"].sum()) == 0 and int(k3["test_successes"].fillna(0).sum()) == 0
    where, stuck = "; no recorded K300 episode (steps.csv) to see where it stops", False
    if not ends.empty and (ends["role"] == "SRL-K300").any():
        e = ends[ends["role"] == "SRL-K300"]
        late = e[e["late"] & ~e["violation"]]
        in_row = _in_the_row(late)
        stuck = len(late) > 0 and bool(in_row.all())
        per_seed = ", ".join(f"s{int(sd)}: {int(_in_the_row(g).sum())}/{len(g)}"
                             for sd, g in late.groupby("seed"))
        where = (f"; second half of training, recorded non-violating K300 episodes ending in "
                 f"front of or inside the ball row: {int(in_row.sum())} of {len(late)}"
                 + (f" ({per_seed})" if per_seed else "")
                 + (f", peg progress at the end {late['peg_progress_m'].median():.3f} m (median)"
                    f" vs rearmost ball {late['rear_ball_progress_m'].median():.3f} m"
                    if len(late) else ""))
    others = sum(mean[r][2] for r in ROLES if r != "SRL-K300") > 0
    return (fewest and never and others and stuck,
            "mean V " + ", ".join(f"{r} {mean[r][1]:.1f}" for r in ROLES)
            + f"; K300 S {_per_seed(k3, 'successes')}, test S {_per_seed(k3, 'test_successes')}"
            + where + ("" if others else "; no other experiment succeeds, so being stuck does "
                       "not set K300 apart"))


SETTLED_P = 0.05  # one-sided exact Mann-Whitney over seeds (F1, F2)


def _settled(by, first: str, others: list[str]) -> str:
    """Whether `first`'s ratios exceed each of `others`' over seeds, in words, with the p."""
    parts, worst = [], 0.0
    for r in others:
        if by[r].empty or by[first].empty:
            continue
        _, p = mann_whitney_greater(by[first]["ratio"], by[r]["ratio"])
        worst = max(worst, p)
        parts.append(f"{r} p = {p:.2g}")
    if not parts:
        return ""
    n = len(by[first])
    verdict = ("settled" if worst <= SETTLED_P else
               f"not settled over {n} seeds (one-sided p must be <= {SETTLED_P})")
    return (f"; ranking of {first} above the others {verdict}: exact Mann-Whitney on the "
            f"ratios, " + ", ".join(parts))


def judge(table: pd.DataFrame, ends: pd.DataFrame) -> list[dict[str, Any]]:
    """The verdict of each finding: {'id', 'claim', 'verdict', 'evidence'}; a finding whose
    roles (NEEDS) have no trials is 'not judged' and names those roles."""
    by = {r: table[table["role"] == r].sort_values("seed") for r in ROLES}
    mean, ranked = _ranked(by)
    out = []

    def add(fid: str, judged) -> None:
        missing = [r for r in NEEDS[fid] if by[r].empty]
        if missing:
            ok, evidence = None, f"no trials for {', '.join(missing)}"
        else:
            ok, evidence = judged()
        verdict = "reproduced" if ok else ("not judged" if ok is None else "not reproduced")
        out.append({"id": fid, "claim": CLAIMS[fid], "verdict": verdict, "evidence": evidence})

    def f5() -> tuple[bool | None, str]:
        v = by["SRL-VIC"]
        n = v["f5_test_episodes"]
        ok = (v["f5_test_successes"].fillna(-1) >= TEST_SUCCESSES / TEST_EPISODES * n) & (
            v["f5_test_violations"].fillna(10**9) <= TEST_VIOLATIONS / TEST_EPISODES * n)
        evidence = (f"test S {_per_seed(v, 'f5_test_successes')}, test V "
                    f"{_per_seed(v, 'f5_test_violations')}, of "
                    f"{_per_seed(v, 'f5_test_episodes')} episodes")
        if n.isna().any():
            return None, (f"no test of >= {TEST_EPISODES} episodes in seeds "
                          + ", ".join(str(int(s)) for s in v.loc[n.isna(), "seed"])
                          + f" (python -m srlvic.evaluate --episodes={TEST_EPISODES}); "
                          + evidence)
        met = ok.fillna(False)
        return bool(met.all()), f"met in {int(met.sum())} of {len(v)} seeds; {evidence}"

    v, k1 = by["SRL-VIC"], by["SRL-K1000"]
    add("F1", lambda: (ranked[0] == "SRL-VIC" and bool((v["successes"] > 0).all()),
                       _ratios(by, mean, ranked)
                       + _settled(by, "SRL-VIC", [r for r in ROLES if r != "SRL-VIC"])))
    add("F2", lambda: (len(ranked) > 1 and ranked[1] == "Std_RL-VIC"
                       and mean["Std_RL-VIC"][2] > 0, _ratios(by, mean, ranked)
                       + _settled(by, "Std_RL-VIC", ["SRL-K300", "SRL-K1000"])))
    add("F3", lambda: _f3(by, mean, ends))
    add("F4", lambda: (mean["SRL-K1000"][2] > 0 and mean["SRL-K1000"][1] > mean["SRL-VIC"][1],
                       f"K1000 S {_per_seed(k1, 'successes')}, V {_per_seed(k1, 'violations')}; "
                       f"SRL-VIC V {_per_seed(v, 'violations')}"))
    add("F5", f5)
    return out


def judge_all(table: pd.DataFrame, ends: pd.DataFrame) -> dict[str, list[dict[str, Any]]]:
    """judge() for each cohort (the trials that compare with each other)."""
    out = {}
    for name, part in table.groupby("cohort", sort=True):
        e = ends[ends["cohort"] == name] if not ends.empty else ends
        out[str(name)] = judge(part, e)
    return out


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for _, r in df.iterrows()]
    return "\n".join(lines)


def findings_markdown(table: pd.DataFrame, verdicts: dict[str, list[dict[str, Any]]],
                      last: int) -> str:
    cols = ["cohort", "role", "experiment", "seed", "episodes", "env_steps", "successes",
            "violations", "ratio", "first_success", f"success_last{last}", "recovery_share",
            "hours", "test_successes", "test_violations"]
    cols += [c for c in ("f5_test_episodes", "f5_test_successes", "f5_test_violations")
             if c in table and (table[c] != table["test_" + c[8:]]).fillna(True).any()]
    cols += [c for c in ("test_stochastic_successes", "test_stochastic_violations")
             if c in table and table[c].notna().any()]
    md = ["## Study table", "", _md_table(table.sort_values(["cohort", "role", "seed"])[cols]),
          ""]
    for name, found in verdicts.items():
        md += [f"## Findings: {name}", ""]
        # D-UX-7: the paper's claim, what was measured here, then the verdict on it.
        md += [f"- **{f['id']}.** Claim (paper): {f['claim']}; here: {f['evidence']}; "
               f"**{f['verdict']}**." for f in found]
        md.append("")
    return "\n".join(md)


def _write_atomic(path: Path, text: str) -> None:
    """Write then rename, so a crash never leaves half a file."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv: list[str]) -> None:
    if len(argv) > 1:
        print(f"error: unexpected arguments: {argv[1:]}", file=sys.stderr)
        sys.exit(2)
    F = flags.FLAGS
    if F.out and Path(F.out).exists() and not F.overwrite:
        print(f"error: --out={F.out} exists; pass --overwrite to replace it", file=sys.stderr)
        sys.exit(2)
    runs = load_runs(F.runs)
    table = study_table(runs, F.last)
    if table.empty:
        print(f"error: --runs={F.runs}: no trial records (episodes.csv) found under it",
              file=sys.stderr)
        sys.exit(2)
    verdicts = judge_all(table, episode_ends(runs))
    if F.json:
        print(json.dumps({"trials": json.loads(table.to_json(orient="records")),
                          "findings": verdicts}))
        return
    text = findings_markdown(table, verdicts, F.last)
    if F.out:
        _write_atomic(Path(F.out), text)
    print(text)


if __name__ == "__main__":
    flags.DEFINE_string("runs", None, "Root of the study records.", required=True)
    flags.DEFINE_integer("last", 50, "Late window (training episodes).", lower_bound=1)
    flags.DEFINE_bool("json", False, "Print one JSON object.")
    flags.DEFINE_string("out", None, "Also write the markdown here.")
    flags.DEFINE_bool("overwrite", False, "Replace an existing --out file.")
    app.run(main, flags_parser=help_exits_zero(app.parse_flags_with_usage))
