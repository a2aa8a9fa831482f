"""Read run directories into tidy DataFrames (S27, S36, S37).

A trial directory is any directory holding `config.json` or `episodes.csv`, found recursively under
the runs directory, so both `RUNS/<config.name>/seed_<n>/` and one extra grouping level such as
`RUNS/<variant>/<config.name>/seed_<n>/` work. Labels:

- `experiment`: `config.json["name"]`, else the name of the trial's parent directory;
- `group`: the relative path between the runs directory and `<config.name>/` ("" when none);
- `label`: `experiment` when every trial has the same group, else `group/experiment`, so two
  groups holding the same experiment name stay apart in tables and figures;
- `seed`: `config.json["seed"]`, else the `<n>` of `seed_<n>`.

Every optional record may be missing or empty; the matching frame is then empty. Nothing here
imports the training code, so a report can be built from copied records on any machine.

The final test (S29) is read from `evaluation.csv` only (the trainer's record); the trainer's
stochastic final test (D-LEARN-4) from `evaluation_stochastic.csv` into `evaluation_stochastic`.
Post-hoc tests of
`python -m srlvic.evaluate` are `evaluation_<layout>_<N>ep.csv` (older runs: `evaluation_<layout>
.csv`) and go to `evaluation_layouts` with `layout` and `episodes_per_seed` columns.

A trial whose config.json cannot be read, or whose `config_hash` does not match its `config`, is
left out and listed in `Runs.excluded` with the reason. The hash is recomputed by
`analysis.confighash`, the definition `srlvic.run.identity.config_hash` also uses
(tests/srlvic/test_launch.py checks that both agree).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import confighash
from analysis.maze import maze_walls, progress_along  # noqa: F401  (re-exported)
from analysis.trialtime import trial_time

ID_COLUMNS = ["label", "experiment", "group", "seed"]
EPISODE_COLUMNS = [
    "seed", "episode", "steps", "return", "success", "violation", "left_entrance",
    "recovery_steps", "progress_m", "sim_time_s", "wall_time_s", "layout", "start_m", "lead_in",
]
# Columns added after the first records (empty in rows written before them): never required.
LATER_COLUMNS = {"layout", "start_m", "lead_in"}
STEP_COLUMNS = [
    "episode", "step", "px", "py", "pz", "fx", "fy", "fz", "tx", "ty", "tz",
    "kx_star", "ky_star", "dpx", "dpy", "risk", "recovery", "reward",
]
PROBE_COLUMNS = [
    "probe", "start_x", "start_y", "kx", "ky", "dpx", "dpy", "k_norm", "dp_norm", "risk",
    "force_norm", "violation",
]
NUMERIC_COLUMNS = set(EPISODE_COLUMNS + STEP_COLUMNS + PROBE_COLUMNS + [
    "train_episode", "update", "q_risk_loss", "recovery_loss"]) - {"layout"}
_SEED_DIR = re.compile(r"^seed_(\d+)$")
_POSTHOC_FILE = re.compile(r"^evaluation_(.+)_(\d+)ep\.csv$")
_LEGACY_LAYOUT_FILE = re.compile(r"^evaluation_(.+)\.csv$")
STOCHASTIC_FILE = "evaluation_stochastic.csv"  # the trainer's, not a post-hoc test (D-LEARN-4)


@dataclasses.dataclass(frozen=True)
class Trial:
    """One seed of one experiment on disk."""

    path: Path
    experiment: str
    group: str
    seed: int
    meta: dict[str, Any]  # the whole config.json ({} when missing)
    done: dict[str, Any] | None  # the DONE summary, None while unfinished

    @property
    def config(self) -> dict[str, Any]:
        return self.meta.get("config", {}) or {}


@dataclasses.dataclass
class Runs:
    """All records under one runs directory; every frame carries `ID_COLUMNS`."""

    root: Path
    trials: list[Trial]
    labels: dict[Path, str]  # trial path -> label
    configs: pd.DataFrame  # one row per trial
    episodes: pd.DataFrame
    evals: pd.DataFrame
    evaluation: pd.DataFrame  # final test on the training layout (S29)
    evaluation_layouts: pd.DataFrame  # evaluation_<LAYOUT>.csv, with a `layout` column (S34)
    steps: pd.DataFrame
    probe: pd.DataFrame
    mazes: dict[Path, dict[str, Any]]  # trial path -> maze.json
    # trials left out: (path, why), e.g. an unreadable config.json or a config hash mismatch
    excluded: list[tuple[Path, str]] = dataclasses.field(default_factory=list)
    # the final test of the sampled policies (D-LEARN-4; empty for trials without one)
    evaluation_stochastic: pd.DataFrame = dataclasses.field(default_factory=pd.DataFrame)

    def label_of(self, trial: Trial) -> str:
        return self.labels[trial.path]


def config_value(config: dict[str, Any], dotted: str, default: Any = None) -> Any:
    """`config_value(cfg, "agent.hidden")` for a nested dict; `default` when any key is missing."""
    node: Any = config
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        with open(path) as f:
            value = json.load(f)
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else {"value": value}


class RecordError(ValueError):
    """A trial record that cannot be used; str() names the file (row and column of a cell)."""


# Columns that hold numbers wherever they appear (every S37 column but `layout`; steps.csv's ball
# columns), so a damaged cell is named instead of failing later inside pandas (D-REL-10).
_TEXT_COLUMNS = {"layout"}
_BALL = re.compile(r"^ball\d+_[xy]$")


def _bad_cell(frame: pd.DataFrame) -> tuple[int, str, Any] | None:
    """(row index, column, value) of the first cell of a numeric column that is not a number."""
    for col in frame.columns:
        if col in _TEXT_COLUMNS or pd.api.types.is_numeric_dtype(frame[col]):
            continue
        if col not in NUMERIC_COLUMNS and not _BALL.match(str(col)):
            continue
        bad = pd.to_numeric(frame[col], errors="coerce").isna() & frame[col].notna()
        if bad.any():
            row = int(bad.to_numpy().nonzero()[0][0])
            return row, str(col), frame[col].iloc[row]
    return None


def _read_csv(path: Path) -> pd.DataFrame:
    """The CSV, or an empty frame when it is missing, empty or only a header. RecordError naming
    the file (and the row and column of a cell that is not a number) if it cannot be read."""
    if not path.is_file():
        return pd.DataFrame()
    try:
        frame = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except UnicodeDecodeError as e:
        raise RecordError(f"{path}: not a text CSV (byte {e.start} is not UTF-8)") from None
    except (pd.errors.ParserError, ValueError, OSError) as e:
        raise RecordError(f"{path}: unreadable ({' '.join(str(e).split())[:120]})") from None
    bad = _bad_cell(frame)
    if bad is not None:
        row, col, value = bad
        raise RecordError(f"{path}: row {row + 1} (line {row + 2}), column {col!r}: {value!r} is "
                          "not a number")
    return frame


def _done_problem(trial: Trial, episodes: pd.DataFrame) -> str | None:
    """Why episodes.csv disagrees with the DONE summary (episode, success and violation counts;
    D-REL-10), or None (also when DONE carries no counts)."""
    done = trial.done or {}
    if not all(isinstance(done.get(k), int) for k in ("episodes", "successes", "violations")):
        return None
    try:
        have = (len(episodes), int(episodes["success"].fillna(0).sum()),
                int(episodes["violation"].fillna(0).sum()))
        complete = episodes[[c for c in EPISODE_COLUMNS if c in episodes and c not in LATER_COLUMNS]
                            ].notna().all().all() and "episode" in episodes
    except KeyError:
        have, complete = (len(episodes), 0, 0), False
    want = (done["episodes"], done["successes"], done["violations"])
    if have == want and complete:
        return None
    return (f"episodes.csv disagrees with DONE ({have[0]} episodes, {have[1]} successes, "
            f"{have[2]} violations on record; DONE says {want[0]}, {want[1]}, {want[2]}"
            f"{'; incomplete rows' if not complete else ''}): a damaged or edited record")


def config_hash(config: Any) -> str:
    """srlvic.run.identity.config_hash of a config as stored in config.json (plain JSON data)."""
    return confighash.config_hash(config)


def _config_problem(path: Path) -> str | None:
    """Why a trial's config.json cannot be trusted, or None (also None when there is none)."""
    file = path / "config.json"
    if not file.exists():
        return None
    try:
        with open(file) as f:
            meta = json.load(f)
    except (OSError, ValueError) as err:
        return f"config.json unreadable ({' '.join(str(err).split())[:120]})"
    if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict):
        return "config.json holds no config mapping"
    stored = meta.get("config_hash")
    if stored is None:
        return None  # a record written without the launcher has no hash to compare
    try:
        actual = config_hash(meta["config"])
    except (TypeError, ValueError):
        actual = None
    if actual != stored:
        return (f"config_hash {str(stored)[:12]} does not match its config "
                f"({str(actual)[:12]}): edited by hand?")
    return None


def find_trials(runs_dir: str | os.PathLike,
                excluded: list[tuple[Path, str]] | None = None) -> list[Trial]:
    """Every trial directory under `runs_dir` (itself included), sorted by path. Trials whose
    config.json is unreadable or fails its hash are left out and appended to `excluded`."""
    root = Path(runs_dir)
    if not root.is_dir():
        return []
    trials = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        if "config.json" not in filenames and "episodes.csv" not in filenames:
            continue
        path = Path(dirpath)
        # A trial directory is a leaf of the layout: don't descend into checkpoints/, tb/ etc.
        dirnames[:] = []
        problem = _config_problem(path)
        if problem is not None:
            if excluded is not None:
                excluded.append((path, problem))
            continue
        meta = _read_json(path / "config.json") or {}
        config = meta.get("config") or {}
        # The launcher writes name/seed at top level; a trial started without it only `config`.
        experiment = str(meta.get("name") or config.get("name") or path.parent.name or path.name)
        seed = meta.get("seed", config.get("seed"))
        if seed is None:
            match = _SEED_DIR.match(path.name)
            seed = int(match.group(1)) if match else 0
        rel = path.relative_to(root).parts
        group = "/".join(rel[:-2])
        done = _read_json(path / "DONE") if (path / "DONE").exists() else None
        if (path / "DONE").exists() and done is None:
            done = {}  # an empty marker still means finished
        trials.append(Trial(path, experiment, group, int(seed), meta, done))
    return sorted(trials, key=lambda t: (t.group, t.experiment, t.seed, str(t.path)))


def _labels(trials: list[Trial]) -> dict[Path, str]:
    groups = {t.group for t in trials}
    if len(groups) <= 1:
        return {t.path: t.experiment for t in trials}
    return {t.path: f"{t.group}/{t.experiment}" if t.group else t.experiment for t in trials}


def _tag(frame: pd.DataFrame, trial: Trial, label: str) -> pd.DataFrame:
    frame = frame.copy()
    # The trial's seed wins over a seed column in the file: the directory is the identity (S36).
    for col in ["seed", "group", "experiment", "label"]:
        if col in frame.columns:
            frame = frame.drop(columns=col)
    frame.insert(0, "seed", trial.seed)
    frame.insert(0, "group", trial.group)
    frame.insert(0, "experiment", trial.experiment)
    frame.insert(0, "label", label)
    return frame


def _concat(frames: list[pd.DataFrame], columns: list[str]) -> pd.DataFrame:
    frames = [f for f in frames if not f.empty]
    if not frames:
        return pd.DataFrame(columns=ID_COLUMNS + [c for c in columns if c not in ID_COLUMNS])
    return pd.concat(frames, ignore_index=True)


def _commit(meta: dict[str, Any]) -> str | None:
    git = meta.get("git")  # the launcher's {"commit": ..., "dirty": ...}
    if isinstance(git, dict):
        return git.get("commit")
    return meta.get("git_commit")


def _config_row(trial: Trial, label: str, episodes: pd.DataFrame) -> dict[str, Any]:
    cfg = trial.config
    name = trial.meta.get("name", trial.experiment)
    variant = trial.meta.get("variant") or config_value(cfg, "variant")
    if variant is None and "-" in str(name):
        # S36: name = '<file stem>-<variant>[-<cohort suffix or grid point>...]'
        variant = str(name).split("-")[1]
    # episodes.csv holds each episode's own wall time (S27), so an unfinished run's is their sum.
    summed_wall = float(episodes["wall_time_s"].sum()) if "wall_time_s" in episodes and len(
        episodes) else float("nan")
    parts = trial_time(trial.done or {})
    return {
        "label": label, "experiment": trial.experiment, "group": trial.group, "seed": trial.seed,
        "path": str(trial.path),
        "hash": trial.meta.get("config_hash", trial.meta.get("hash")),
        "git_commit": _commit(trial.meta),
        "variant": variant,
        "algorithm": config_value(cfg, "agent.algorithm"),
        "reward": config_value(cfg, "task.reward"),
        "episodes_config": config_value(cfg, "protocol.episodes"),
        "horizon": config_value(cfg, "task.horizon"),
        "updates_per_step": config_value(cfg, "agent.updates_per_step"),
        "hidden": config_value(cfg, "agent.hidden"),
        "episodes_recorded": int(len(episodes)),
        "done": trial.done is not None,
        # S32, D-UX-4: the trial's time (analysis.trialtime) from DONE, else the sum of the
        # episode rows' wall times; its parts where DONE records them.
        "wall_time_s": parts["total"] if parts["total"] is not None else summed_wall,
        "offline_s": parts["offline"], "training_s": parts["training"],
        "final_test_s": parts["final_test"],
    }


def _read_trial(trial: Trial) -> dict[str, Any]:
    """Every CSV record of one trial; RecordError if one is unreadable or episodes.csv disagrees
    with DONE."""
    episodes = _read_csv(trial.path / "episodes.csv")
    problem = _done_problem(trial, episodes)
    if problem is not None:
        raise RecordError(problem)
    if "episode" in episodes:
        episodes = episodes.sort_values("episode", kind="stable").reset_index(drop=True)
    frames = {"episodes": episodes}
    for key, fname in [("evals", "evals.csv"), ("evaluation", "evaluation.csv"),
                       ("stochastic", STOCHASTIC_FILE), ("steps", "steps.csv"),
                       ("probe", "probe.csv")]:
        frames[key] = _read_csv(trial.path / fname)
    frames["layouts"] = [(file, _read_csv(file))
                         for file in sorted(trial.path.glob("evaluation_*.csv"))
                         if file.name != STOCHASTIC_FILE]
    return frames


def load_runs(runs_dir: str | os.PathLike) -> Runs:
    """Load every trial under `runs_dir` (see the module docstring for the labels). A trial with
    an unreadable record, or whose episodes.csv disagrees with its DONE, is left out and listed
    in `excluded` with the reason (file, row and column of a bad cell; D-REL-10)."""
    excluded: list[tuple[Path, str]] = []
    found, read = find_trials(runs_dir, excluded), {}
    for trial in found:
        try:
            read[trial.path] = _read_trial(trial)
        except RecordError as e:
            excluded.append((trial.path, str(e)))
    trials = [t for t in found if t.path in read]
    labels = _labels(trials)
    parts: dict[str, list[pd.DataFrame]] = {
        k: [] for k in ["episodes", "evals", "evaluation", "stochastic", "layouts", "steps",
                        "probe"]}
    rows, mazes = [], {}
    for trial in trials:
        label, frames = labels[trial.path], read[trial.path]
        rows.append(_config_row(trial, label, frames["episodes"]))
        for key in ["episodes", "evals", "evaluation", "stochastic", "steps", "probe"]:
            parts[key].append(_tag(frames[key], trial, label))
        for file, raw in frames["layouts"]:
            match = _POSTHOC_FILE.match(file.name) or _LEGACY_LAYOUT_FILE.match(file.name)
            frame = _tag(raw, trial, label)
            if not frame.empty:  # the file name names the layout (rows may name it too)
                frame = frame.drop(columns="layout", errors="ignore")
                frame.insert(4, "layout", match.group(1))
                frame.insert(5, "episodes_per_seed", len(frame))
            parts["layouts"].append(frame)
        maze = _read_json(trial.path / "maze.json")
        if maze is not None:
            mazes[trial.path] = maze
    return Runs(
        root=Path(runs_dir),
        trials=trials,
        labels=labels,
        configs=pd.DataFrame(rows, columns=None if rows else ID_COLUMNS),
        episodes=_concat(parts["episodes"], EPISODE_COLUMNS),
        evals=_concat(parts["evals"], EPISODE_COLUMNS + ["train_episode"]),
        evaluation=_concat(parts["evaluation"], EPISODE_COLUMNS),
        evaluation_layouts=_concat(parts["layouts"],
                                   ["layout", "episodes_per_seed"]
                                   + [c for c in EPISODE_COLUMNS if c != "layout"]),
        steps=_concat(parts["steps"], STEP_COLUMNS),
        probe=_concat(parts["probe"], PROBE_COLUMNS),
        mazes=mazes,
        excluded=excluded,
        evaluation_stochastic=_concat(parts["stochastic"], EPISODE_COLUMNS),
    )
