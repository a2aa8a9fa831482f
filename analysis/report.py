"""`python -m analysis.report --runs=DIR --out=DIR`: figures and report.md from run records.

Reads only the records under --runs (S37) and writes, under --out:
- learning_curves.png (S28, Fig. 7), one per report and the report's main figure (a results
  folder's README embeds it): ratio on a log axis, the reward once per reward variant, one colour
  per experiment and one line style per group (analysis.figures.styles), over environment steps;
  learning_curves_episodes.png: the same over training episodes;
- final_test.png: how each seed's final-test episodes ended, deterministic and stochastic
  (analysis.final_test_figure, D-FIG-8);
- probe_<label>_seed<n>.png (S30, Fig. 9) for each trial with a probe.csv;
- traj_<label>.png and profile_<label>.png (S31, Fig. 6/10/11) from the lowest seed of each
  experiment that has steps.csv;
- report.md: protocol, tables (final test S29, other layouts S34, training time S32, probe
  correlations S30), the figures, a link to one video per experiment when a trial directory
  holds one (`video*.mp4` / `video*.gif`, written by `python -m srlvic.video`), and the safety
  audit's table and figures (analysis.safety, D-SAFE-5) of every trial directory holding
  `safety_audit/audit_summary.json` (written by `python -m srlvic.safety_audit`).

--reward_window=100 --reward_quirk reproduces Recovery RL's reward curve (see analysis.metrics).
Exits with status 2 and one line (`error: ...`) when --runs holds no usable trial, --out is not a
writable directory, or a flag is bad. Every trial left out (unreadable config.json, config hash
mismatch) is named in a warning line on stderr and in report.md.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

import pandas as pd
from absl import app, flags

from analysis import figures, final_test_figure, findings, generalisation, metrics, safety
from analysis.clihelp import help_exits_zero
from analysis.load import Runs, config_value, load_runs
from analysis.profiles import profiles
from analysis.writable import check_writable_dir, disk_full_line, free_bytes, no_space

FLAGS = flags.FLAGS
# The report's main figure, at a fixed name so that a results folder's README can embed it
# (`![learning curves](report/learning_curves.png)`).
MAIN_FIGURE = "learning_curves.png"
EPISODE_FIGURE = "learning_curves_episodes.png"  # the same curves over training episodes
FINAL_TEST_FIGURE = "final_test.png"
flags.DEFINE_string("runs", None, "Directory holding trial directories (searched recursively).")
flags.DEFINE_string("out", None, "Output directory for the PNGs and report.md.")
flags.DEFINE_bool("reward_quirk", False,
                  "Reproduce Recovery RL's reward masking: NaN from the first violation onward.")
flags.DEFINE_integer("reward_window", 1,
                     "Trailing moving-average window of the reward curve in episodes "
                     "(1 = none; Recovery RL uses 100).", lower_bound=1)
flags.DEFINE_string("episodes_for_traj", "first,middle,last",
                    "Training episodes for the trajectory figures: integers and/or first, middle, "
                    "last, taken from the episodes that have per-step rows.")
flags.DEFINE_integer("traj_every", 5, "Draw a stiffness ellipse and arrow every k-th step.",
                     lower_bound=1)


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub markdown table (no tabulate dependency)."""
    if df.empty:
        return "_none_\n"
    lines = ["| " + " | ".join(map(str, df.columns)) + " |",
             "|" + "|".join(["---"] * len(df.columns)) + "|"]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def select_episodes(available: list[int], spec: str) -> list[int]:
    """Resolve '--episodes_for_traj' against the episodes that have per-step rows."""
    available = sorted(set(int(e) for e in available))
    if not available:
        return []
    chosen: list[int] = []
    for token in [t.strip() for t in spec.split(",") if t.strip()]:
        if token == "first":
            episode = available[0]
        elif token == "last":
            episode = available[-1]
        elif token == "middle":
            episode = available[len(available) // 2]
        else:
            try:
                episode = int(token)
            except ValueError:
                raise ValueError(f"--episodes_for_traj: bad entry {token!r}") from None
            if episode not in available:
                continue
        if episode not in chosen:
            chosen.append(episode)
    return chosen


def _distinct(values: pd.Series) -> str:
    """The distinct non-missing values, comma-separated ('–' when none)."""
    seen = sorted({str(v) for v in values if v is not None and not (
        isinstance(v, float) and math.isnan(v))})
    return ", ".join(seen) if seen else "–"


def protocol_table(runs: Runs) -> pd.DataFrame:
    """Per experiment: what ran (from config.json) and what was recorded."""
    cfg = runs.configs
    rows = []
    for label, df in cfg.groupby("label", sort=True):
        def one(col: str, df: pd.DataFrame = df) -> str:
            return _distinct(df[col])
        rec = df["episodes_recorded"]
        rows.append({
            "experiment": label, "variant": one("variant"), "algorithm": one("algorithm"),
            "reward": one("reward"), "episodes (config)": one("episodes_config"),
            "horizon": one("horizon"), "updates/step": one("updates_per_step"),
            "hidden": one("hidden"), "seeds": int(df["seed"].nunique()),
            "finished": int(df["done"].sum()),
            "episodes recorded": f"{rec.min()}" if rec.min() == rec.max()
            else f"{rec.min()}-{rec.max()}",
            # config hashes differ per seed (S36); the code version is what identifies a study.
            "git commit": _distinct(df["git_commit"].map(
                lambda c: str(c)[:10] if isinstance(c, str) else c)),
        })
    return pd.DataFrame(rows)


def check_out_dir(out: str | Path) -> None:
    """ValueError unless `out` is a directory we can write in, or can be created as one."""
    check_writable_dir(out, "--out")


def _outcome(row: pd.Series) -> str:
    for key, text in [("violation", "violation"), ("success", "success"),
                      ("left_entrance", "left the entrance")]:
        if bool(row.get(key, 0)):
            return text
    return "horizon"


def _curves_section(runs: Runs, out: Path, looks: dict[str, figures.Style], reward_desc: str,
                    reward_quirk: bool, reward_window: int) -> list[str]:
    md = ["## Learning curves (S28, Fig. 7)\n"]
    if runs.episodes.empty:
        return md + ["_no episodes.csv records_\n"]
    # D-FIG-7: over environment steps, every seed to its own end (a step budget gives seeds
    # different numbers of episodes).
    curves = metrics.learning_curves(runs.episodes, window=reward_window,
                                     reward_quirk=reward_quirk, x="env_step")
    reward_of = {label: _distinct(df["reward"]) for label, df in runs.configs.groupby("label")}
    seeds = metrics.reward_per_episode(runs.episodes, window=reward_window,
                                       reward_quirk=reward_quirk)
    figures.learning_curves(curves, looks, out / MAIN_FIGURE, reward_of=reward_of,
                            reward_desc=reward_desc, seeds=seeds,
                            reward_smooth=figures.REWARD_SMOOTH if reward_window <= 1 else 1)
    md.append(f"![learning curves]({MAIN_FIGURE})\n\nColour = experiment, line style = group; "
              "the ratio is on a log axis; each reward variant (task.reward) has its own panel; "
              f"with {figures.SMALL_N} seeds or fewer each seed's line is drawn thin under the "
              "mean, with more an SE band; the x axis is environment steps (D-FIG-7).\n")
    by_episode = metrics.learning_curves(runs.episodes, window=reward_window,
                                         reward_quirk=reward_quirk, x="episode")
    figures.learning_curves(by_episode, looks, out / EPISODE_FIGURE, reward_of=reward_of,
                            reward_desc=reward_desc, seeds=seeds,
                            reward_smooth=figures.REWARD_SMOOTH if reward_window <= 1 else 1)
    md.append(f"\nThe same over training episodes (the mean over the episodes every seed has): "
              f"[{EPISODE_FIGURE}]({EPISODE_FIGURE}).\n")
    ends = seeds.sort_values("env_step").groupby(["label", "seed"]).tail(1)
    final = ends.groupby("label")[[m for m in metrics.CURVE_METRICS if m != "reward"]].mean()
    final.insert(0, "seeds", ends.groupby("label")["seed"].nunique())
    final.insert(1, "episodes", (ends.groupby("label")["episode"].max() + 1).astype(int))
    final.insert(2, "env_steps", ends.groupby("label")["env_step"].mean())
    md.append("\nAt each seed's end (mean over seeds; episodes = the longest seed's count):\n\n")
    md.append(markdown_table(final.reset_index()))
    return md


def _tables_section(runs: Runs, out: Path) -> list[str]:
    md = []
    if not runs.evals.empty:
        md.append("\n### Latest periodic evaluation (evals.csv)\n\n")
        md.append(markdown_table(metrics.last_eval_table(runs.evals)))
    md.append("## Final test (S29)\n")
    md.append("Totals over seeds; `*_per_seed` are means over seeds; recovery_use = recovery "
              "actions / all actions.\n\n")
    md.append(markdown_table(metrics.final_test_table(runs.evaluation)))
    tests = {"evaluation": runs.evaluation, "evaluation_stochastic": runs.evaluation_stochastic}
    if final_test_figure.write(tests, out / FINAL_TEST_FIGURE) is not None:
        md.append(f"\n![final test]({FINAL_TEST_FIGURE})\n\nHow each seed's test episodes ended "
                  "(a violating episode counts as a violation; D-FIG-8).\n")
    if not runs.evaluation_stochastic.empty:
        md.append("\n### Final test, stochastic policy (evaluation_stochastic.csv)\n\n")
        md.append("The sampled task and recovery policies that trained, from the same starts as "
                  "the deterministic test above (D-LEARN-4); the findings judge the "
                  "deterministic one.\n\n")
        md.append(markdown_table(metrics.final_test_table(runs.evaluation_stochastic)))
    if not runs.evaluation_layouts.empty:
        md.append("\n### Post-hoc tests, other layouts (S34)\n\n")
        md.append("`python -m srlvic.evaluate` runs (evaluation_<layout>_<N>ep.csv); the table "
                  "above reads only the trainer's evaluation.csv.\n\n")
        md.append(markdown_table(metrics.final_test_table(
            runs.evaluation_layouts, by=("label", "layout", "episodes_per_seed"))))
    md.append("## Trial time (S32)\n")
    md.append("Hours per trial: offline stage + training + final test, the time the console's "
              "summary line gives (DONE's `time_s`; records made before it have no offline part, "
              "and a trial without DONE counts its episode rows); std over seeds (ddof=1).\n\n")
    md.append(markdown_table(metrics.training_time_table(runs.configs)))
    return md


def _findings_section(runs: Runs) -> list[str]:
    """The study table and the paper's findings F1-F5 (analysis.findings), when roles exist."""
    table = findings.study_table(runs)
    if table.empty or table["role"].isna().all():
        return []
    verdicts = findings.judge_all(table, findings.episode_ends(runs))
    return ["", findings.findings_markdown(table, verdicts, last=50)]


def _probe_section(runs: Runs, out: Path) -> list[str]:
    md = ["## Safety critic probe (S30, Fig. 9)\n"]
    if runs.probe.empty:
        return md + ["_no probe.csv records_\n"]
    md.append("Spearman rank correlation of risk with |K|, |dP|, |F|.\n\n")
    md.append(markdown_table(metrics.probe_correlations(runs.probe)))
    for (label, seed), df in runs.probe.groupby(["label", "seed"]):
        name = f"probe_{figures.slug(label)}_seed{seed}.png"
        figures.safety_critic(df, out / name, title=f"{label} seed {seed}")
        md.append(f"\n![probe {label} seed {seed}]({name})\n")
    return md


def _trajectory_section(runs: Runs, out: Path, labels: list[str], episodes_for_traj: str,
                        traj_every: int) -> list[str]:
    md = ["## Trajectories (S31, Fig. 6/10/11)\n"]
    for label in labels:
        for trial in [t for t in runs.trials if runs.label_of(t) == label]:  # lowest seed
            steps = runs.steps[(runs.steps["label"] == label) & (runs.steps["seed"] == trial.seed)]
            episodes = select_episodes(steps["episode"].unique().tolist(), episodes_for_traj)
            if not episodes:
                continue
            ep = runs.episodes[(runs.episodes["label"] == label)
                               & (runs.episodes["seed"] == trial.seed)]
            ends = {int(r["episode"]): _outcome(r) for _, r in ep.iterrows()}
            title = f"{label} seed {trial.seed}"
            traj = f"traj_{figures.slug(label)}.png"
            prof = f"profile_{figures.slug(label)}.png"
            figures.trajectories(steps, runs.mazes.get(trial.path), episodes, out / traj,
                                 every_k=traj_every, title=title, ends=ends,
                                 ball_radius=float(config_value(trial.config, "task.ball_radius",
                                                                0.02)))
            profiles(steps, episodes, out / prof, title=title,
                     maze=runs.mazes.get(trial.path))
            md.append(f"\n### {title}, episodes {', '.join(map(str, episodes))}\n\n"
                      f"![trajectories {label}]({traj})\n\n![profiles {label}]({prof})\n")
            break
    return md if len(md) > 1 else md + ["_no steps.csv records_\n"]


def _video_section(runs: Runs, out: Path, labels: list[str]) -> list[str]:
    """One video per experiment (the lowest seed's first `video*.mp4`/`.gif` in its trial
    directory, as `python -m srlvic.video` writes them), linked relative to the report."""
    md = []
    for label in labels:
        for trial in [t for t in runs.trials if runs.label_of(t) == label]:
            found = sorted(trial.path.glob("video*.mp4")) + sorted(trial.path.glob("video*.gif"))
            if not found:
                continue
            rel = Path(os.path.relpath(found[0], out)).as_posix()
            text = f"{label} seed {trial.seed}: {found[0].name}"
            md.append(f"- ![{text}]({rel})\n" if rel.endswith(".gif") else f"- [{text}]({rel})\n")
            break
    return ["## Videos (python -m srlvic.video)\n\n", *md] if md else []


def _say(text: str) -> None:
    """A progress line on stderr (the command prints the report's path last)."""
    print(f"report: {text}", file=sys.stderr, flush=True)


def build_report(runs_dir: str | Path, out_dir: str | Path, reward_quirk: bool = False,
                 reward_window: int = 1, episodes_for_traj: str = "first,middle,last",
                 traj_every: int = 5) -> Path:
    """Write the figures and report.md; returns the report's path. ValueError if no trials."""
    select_episodes([0], episodes_for_traj)  # a bad spec fails before any work
    check_out_dir(out_dir)
    runs = load_runs(runs_dir)
    if not runs.trials:
        if runs.excluded:
            path, why = runs.excluded[0]
            raise ValueError(f"no usable trial under {runs_dir}: {len(runs.excluded)} left out "
                             f"(first: {path}: {why})")
        raise ValueError(f"no trial directories (config.json or episodes.csv) under {runs_dir}")
    warnings = [f"{path}: {why}; left out of the tables" for path, why in runs.excluded]
    for line in warnings:
        print(f"warning: {line}", file=sys.stderr)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = sorted(set(runs.labels.values()))
    md = [f"# srlvic report\n\nRuns: `{runs_dir}` — {len(runs.trials)} trials, "
          f"{len(labels)} experiments: {', '.join(labels)}.\n"]
    if warnings:
        md.append(f"## Warnings\n\n{len(warnings)} trial(s) left out of every table:\n\n"
                  + "".join(f"- `{line}`\n" for line in warnings))
    md.append("## Protocol\n")
    md.append(markdown_table(protocol_table(runs)))
    reward_desc = "episode return"
    if reward_quirk:
        reward_desc += ", NaN from each seed's first violation onward (Recovery RL quirk)"
    if reward_window > 1:
        reward_desc += f", {reward_window}-episode trailing moving average"
    md.append(
        "\nCurves: per seed, then mean ± standard error (population std / sqrt(n)) over seeds, "
        "only over the episodes every seed of the experiment has. Ratio = (S + 1) / (V + 1) of "
        f"cumulative successes S and violations V. Reward curve: {reward_desc}.\n")
    _say(f"{len(runs.trials)} trials under {runs_dir}; learning curves")
    md += _curves_section(runs, out, figures.styles(labels), reward_desc, reward_quirk,
                          reward_window)
    _say("tables and findings")
    md += _tables_section(runs, out)
    md.extend(generalisation.report_section(runs_dir, out))  # when the runs hold such records
    md += _findings_section(runs)
    _say("probe figures")
    md += _probe_section(runs, out)
    md += safety.report_section([(runs.label_of(t), t.seed, t.path) for t in runs.trials], out,
                                markdown_table)  # trials with a safety audit (D-SAFE-5)
    _say("trajectories and profiles")
    md += _trajectory_section(runs, out, labels, episodes_for_traj, traj_every)
    md += _video_section(runs, out, labels)
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path


def _fail(message: str) -> None:
    """One line on stderr, exit status 2, no traceback (as srlvic.run.cli.fail)."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _parse_flags(argv: list[str]) -> list[str]:
    try:
        return FLAGS(argv)
    except flags.Error as e:
        _fail(str(e).splitlines()[0])
    return []


def main(argv: list[str]) -> None:
    if len(argv) > 1:
        _fail(f"unexpected arguments: {' '.join(argv[1:])}")
    if not FLAGS.runs or not FLAGS.out:
        _fail("--runs and --out are required")
    try:
        path = build_report(FLAGS.runs, FLAGS.out, reward_quirk=FLAGS.reward_quirk,
                            reward_window=FLAGS.reward_window,
                            episodes_for_traj=FLAGS.episodes_for_traj,
                            traj_every=FLAGS.traj_every)
    except ValueError as e:
        _fail(str(e))
    except Exception as e:  # a full disk (D-REL-3), or another write error
        full = no_space(e)
        if full is not None:
            _fail(disk_full_line(full.filename or FLAGS.out, None, free_bytes(FLAGS.out)))
        if not isinstance(e, OSError):
            raise
        _fail(f"--out={FLAGS.out}: cannot write {e.filename or ''} ({e.strerror or e})")
    print(path)


if __name__ == "__main__":
    app.run(main, flags_parser=help_exits_zero(_parse_flags))
