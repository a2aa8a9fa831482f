"""Run a study: experiments x seeds (x a grid), then its report, in one command.

    python -m srlvic.study --study=experiments/studies/quick.py --workdir=runs/quick
    python -m srlvic.study --study=experiments/studies/quick.py:smoke --workdir=runs/smoke
    python -m srlvic.study --study=experiments/studies/quick.py --workdir=runs/quick-p \\
        --set=task.reward=progress

--study=FILE[:VARIANT] names a study file (experiments/studies/quick.py, paper.py,
generalisation.py) and, after the colon, one of the variants that file defines (quick.py: quick,
its default, 4 experiments x 3 seeds on the quick protocol; smoke, the 4 experiments at smoke
scale, seed 0, a few minutes).
  example: --study=experiments/studies/quick.py:smoke

--set=<path>=<value> overrides a config value in every trial of the study (repeatable; it wins
over the study file's overrides); the paths are those of --config.<path>=<value> in
srlvic.launch (experiments/base.py lists them all).
  example: --set=task.reward=progress

Every trial is validated before any work (a bad value: one line, exit 2). Finished trials are
skipped, interrupted ones resume, the rest run in a local pool (one per core): one progress line
per running trial, the queued ones listed once. Then the report is built into WORKDIR/report/
and a one-screen summary is printed.
"""
# For developers (S36): a study file defines get_study(variant) -> dict with `name`;
# `experiments`: stems under experiments/, or entries {"experiment": stem, "suffix": s,
# "overrides": {...}} (a cohort: trial name <stem>-<variant>-<s>, its overrides over the shared
# ones); `variant`; `seeds` ('0-2' or '0,1,2'); `overrides` (dotted path -> value, shared);
# `grid` (dotted path -> values; each point a trial name <stem>-<variant>-<leaf><value>). Each
# distinct offline dataset is collected once before the pool fans out.

from __future__ import annotations

import ast
import importlib.util
import itertools
import os
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import ml_collections

from srlvic.run import cli, config_checks, identity, launchers, plan, progress

STUDY_KEYS = {"name", "experiments", "variant", "seeds", "overrides", "grid"}
ENTRY_KEYS = {"experiment", "suffix", "overrides"}
STUDY_REASON = "two studies on one workdir would run the same trials"
EXPERIMENTS_DIR = os.path.join(cli.REPO, "experiments")


def _load_module(path: str, what: str):
    if not os.path.isfile(path):
        from analysis.clihelp import existing_files, missing_file

        raise cli.LaunchError(missing_file(what, path, "study files", existing_files(
            "experiments/studies/*.py", cli.REPO)) if what == "--study" else
            f"{what}: {path} is not a file")
    spec = importlib.util.spec_from_file_location(
        f"_srlvic_{what}_{os.path.basename(path)[:-3]}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # the user's file: name it, one line
        raise cli.LaunchError(
            f"{what}: {path}: {type(e).__name__}: {cli.last_line(str(e))}") from None
    return module


def resolve_file(name: str, directory: str, what: str) -> str:
    """A study or experiment name as its file (D-REL-8): a plain name (letters, digits, '_',
    '-', '.') is `directory/<name>.py` inside the repository's experiments/; anything else must
    be an explicit path to a .py file (relative to the working directory)."""
    if name.endswith(".py"):
        return name
    if not name or not all(c.isalnum() or c in "_-." for c in name) or name.startswith("."):
        raise cli.LaunchError(
            f"{what} {name!r}: not a name in {directory} (letters, digits, '_', '-', '.'); give "
            f"an explicit path ending in .py to use a file elsewhere")
    return os.path.join(directory, f"{name}.py")


def load_study(spec: str) -> dict[str, Any]:
    """'FILE[:variant]' or 'NAME[:variant]' (experiments/studies/NAME.py) -> the checked study
    dict; LaunchError naming the problem."""
    path, _, variant = spec.partition(":")
    path = resolve_file(path, os.path.join(EXPERIMENTS_DIR, "studies"), "--study")
    module = _load_module(path, "--study")
    if not callable(getattr(module, "get_study", None)):
        raise cli.LaunchError(f"--study: {path} defines no get_study(variant)")
    try:
        study = module.get_study(variant or None)
    except Exception as e:
        raise cli.LaunchError(f"--study={spec}: {cli.last_line(str(e))}") from None
    if not isinstance(study, Mapping):
        raise cli.LaunchError(f"--study: {path}: get_study() must return a dict")
    unknown = set(study) - STUDY_KEYS
    missing = {"name", "experiments", "variant", "seeds"} - set(study)
    if unknown or missing:
        raise cli.LaunchError(f"--study: {path}: unknown keys {sorted(unknown)}" if unknown else
                            f"--study: {path}: missing keys {sorted(missing)}")
    study = {"overrides": {}, "grid": {}, **study}
    if not study["experiments"] or isinstance(study["experiments"], str):
        raise cli.LaunchError(f"--study: {path}: 'experiments' must be a list of experiment stems "
                              f"or cohort dicts")
    for entry in study["experiments"]:
        entry_parts(entry, path)
    for key, values in study["grid"].items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise cli.LaunchError(f"--study: grid {key!r} must be a non-empty list of values")
    return study


def _literal(current: Any, value: Any, path: str) -> Any:
    """A --set string read as a Python literal when the field is no string ("0.5", "(1, 2)"),
    true / false for a bool field. ml-collections converts no string (it only widens int to float
    and list to tuple), so this reading stays ours."""
    if not isinstance(value, str) or isinstance(current, str):
        return value
    text = value.strip()
    if isinstance(current, bool):
        if text.lower() not in ("true", "false"):
            raise cli.LaunchError(f"{path}={value!r}: must be true or false")
        return text.lower() == "true"
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        raise cli.LaunchError(f"{path}={value!r}: not a {type(current).__name__}") from None


def set_path(config: ml_collections.ConfigDict, path: str, value: Any) -> None:
    """config.<path> = value, the field's type kept (a study file's value or a --set string).
    ml-collections sets it (update_from_flattened_dict: int -> float, list -> tuple, any other
    type a TypeError); an unknown field is named first with its nearest names, since
    ml-collections would add a new leaf to an unlocked config."""
    from analysis.clihelp import nearest

    node, parts = config, path.split(".")
    for part in parts[:-1]:
        if part not in node or not isinstance(node[part], ml_collections.ConfigDict):
            raise cli.LaunchError(f"{path}: no such config field{nearest(part, node.keys())}")
        node = node[part]
    leaf = parts[-1]
    if leaf not in node or isinstance(node[leaf], ml_collections.ConfigDict):
        raise cli.LaunchError(f"{path}: no such config field{nearest(leaf, node.keys())}")
    current = node[leaf]
    value = _literal(current, value, path)
    try:
        config.update_from_flattened_dict({path: value})
    except TypeError:
        raise cli.LaunchError(f"{path}={value!r}: must be a {type(current).__name__}") from None


def parse_sets(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items or ():
        path, eq, value = item.partition("=")
        if not eq or not path:
            raise cli.LaunchError(f"--set={item!r}: must be PATH=VALUE, e.g. task.reward=progress")
        out[path.strip()] = value
    return out


def entry_parts(entry: Any, path: str = "study") -> tuple[str, str, dict[str, Any]]:
    """An `experiments` entry as (stem, suffix, overrides): a stem alone, or a cohort dict."""
    if isinstance(entry, str):
        return entry, "", {}
    if not isinstance(entry, Mapping) or not isinstance(entry.get("experiment"), str) \
            or set(entry) - ENTRY_KEYS:
        raise cli.LaunchError(
            f"--study: {path}: experiment entry {entry!r} must be a stem or a dict with keys "
            f"'experiment' (a stem), optional 'suffix' and 'overrides'")
    overrides = entry.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise cli.LaunchError(f"--study: {path}: overrides of {entry['experiment']!r} must be "
                              f"a dict of dotted paths")
    suffix = str(entry.get("suffix", ""))
    if suffix and not all(c.isalnum() or c in "_." for c in suffix):
        raise cli.LaunchError(f"--study: {path}: suffix {suffix!r} of {entry['experiment']!r}: "
                              f"use letters, digits, '_' or '.' (it names a directory)")
    return entry["experiment"], suffix, dict(overrides)


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    keys = sorted(grid)
    return [dict(zip(keys, values, strict=True))
            for values in itertools.product(*(grid[k] for k in keys))]


def point_suffix(point: Mapping[str, Any]) -> str:
    return "".join(f"-{k.split('.')[-1]}{v}" for k, v in sorted(point.items()))


def experiment_config(stem: str, variant: str) -> ml_collections.ConfigDict:
    path = resolve_file(stem, EXPERIMENTS_DIR, "experiment")
    module = _load_module(path, f"experiment {stem}")
    try:
        return module.get_config(variant)
    except Exception as e:
        raise cli.LaunchError(f"experiment {stem}:{variant}: {cli.last_line(str(e))}") from None


def resolve_trials(study: Mapping[str, Any], workdir: str, sets: Mapping[str, str]):
    """Every trial of the study as (config, trial_dir, state), all validated first."""
    seeds = plan.parse_seeds(str(study["seeds"]))
    trials = []
    for entry in study["experiments"]:
        stem, suffix, own = entry_parts(entry)
        # Shared overrides, then the cohort's own, then --set, then the grid point.
        overrides = {**study["overrides"], **own, **sets}
        for point in grid_points(study["grid"]):
            config = experiment_config(stem, study["variant"])
            for path, value in {**overrides, **point}.items():
                set_path(config, path, value)
            with config.unlocked():
                config.name = f"{config.name}{'-' + suffix if suffix else ''}{point_suffix(point)}"
            try:
                config_checks.validate(config)
                plan.resolve_scenario(config, {**overrides, **point})
                config_checks.validate(config)
            except (config_checks.ConfigError, ValueError) as e:
                raise cli.LaunchError(f"[{config.name}] {e}") from None
            for seed in seeds:
                cfg = plan.with_seed(config, seed)
                path = identity.trial_dir(workdir, cfg)
                state = identity.trial_state(path, cfg)
                if state == "resume":
                    launchers.check_resumable(path)
                trials.append((cfg, path, state))
    names = [identity.trial_dir(workdir, c) for c, _, _ in trials]
    if len(set(names)) != len(names):
        raise cli.LaunchError("two trials of the study share a trial directory; give the "
                            "experiments distinct names (cohorts: distinct 'suffix' values)")
    from srlvic.core import offline

    checked = set()
    for cfg, path, _ in trials:  # a cached dataset that does not match its sidecar: exit 2 now
        key = offline.collection_hash(cfg)
        if key not in checked:
            checked.add(key)
            launchers.check_offline_dataset(cfg, path)
    return trials


def _run(to_run, FLAGS, study_name: str) -> dict[int, Any] | None:
    if FLAGS.launcher == "local":
        from collections import Counter

        from srlvic.core import offline

        # A dataset that several trials share is collected once before the pool fans out (else
        # each would collect the same one at once); one used by a single trial is collected by
        # that trial's worker, in parallel with the others.
        recovery = [(cfg, path) for cfg, path in to_run if cfg.agent.algorithm == "recovery_rl"]
        uses = Counter(offline.collection_hash(cfg) for cfg, _ in recovery)
        seen = set()
        for cfg, path in recovery:
            key = offline.collection_hash(cfg)
            if uses[key] > 1 and key not in seen:
                seen.add(key)
                launchers.ensure_offline_dataset(cfg, path, show_progress=FLAGS.progress)
        workers = FLAGS.workers or min(os.cpu_count() or 1, len(to_run))
        from srlvic.run.pool import run_pool

        return run_pool(to_run, min(workers, len(to_run)), FLAGS.progress)
    folder = os.path.join(FLAGS.workdir, "submitit", study_name)
    return launchers.run_submitit(to_run, FLAGS.launcher, folder, FLAGS.slurm_partition,
                          FLAGS.slurm_time_min, FLAGS.slurm_cpus,
                          wait=FLAGS.launcher == "submitit_local" or FLAGS.slurm_wait,
                          mem_gb=FLAGS.slurm_mem_gb)


def main(argv: Sequence[str]) -> None:
    from absl import flags

    from srlvic.run.lock import STUDY_LOCK_FILE, LockError, TrialLock, check

    FLAGS = flags.FLAGS
    study_lock = None
    try:
        if len(argv) > 1:
            raise cli.LaunchError(f"unexpected arguments: {' '.join(argv[1:])}")
        study = load_study(FLAGS.study)
        cli.check_writable_dir(FLAGS.workdir, "--workdir")
        # One study per workdir at a time (D-REL-4): a second exits 2 at once, naming the first;
        # checked before the plan (which would trip over the first one's trial locks), taken after.
        study_lock = TrialLock(
            FLAGS.workdir, warn=lambda m: print(f"warning: {m}", file=sys.stderr, flush=True),
            file=STUDY_LOCK_FILE, what=f"study {study['name']}", reason=STUDY_REASON)
        try:
            check(FLAGS.workdir, STUDY_LOCK_FILE, STUDY_REASON)
            trials = resolve_trials(study, FLAGS.workdir, parse_sets(FLAGS.set))
            study_lock.acquire()
        except LockError as e:
            raise cli.LaunchError(str(e)) from None
    except cli.LaunchError as e:
        if study_lock is not None:
            study_lock.release()
        cli.fail(str(e))
    try:
        _run_study(trials, FLAGS, study)
    finally:
        study_lock.release()


def _run_study(trials, FLAGS, study: Mapping[str, Any]) -> None:
    from srlvic.core.records import DiskFull
    from srlvic.run import interrupt

    to_run = [(cfg, path) for cfg, path, state in trials if state != "done"]
    print(f"[study {study['name']}] {len(trials)} trials: {len(trials) - len(to_run)} finished "
          f"already, {sum(s == 'resume' for *_, s in trials)} to resume, "
          f"{sum(s == 'new' for *_, s in trials)} new", file=sys.stderr)
    start = time.time()
    failed = 0
    interrupt.install()  # one SIGINT / SIGTERM stops the study (D-REL-1)
    if to_run:
        try:
            results = _run(to_run, FLAGS, study["name"])
        except interrupt.BatchStopped as stop:
            print(f"{'error: ' if stop.cause else ''}[study {study['name']}] "
                  f"{launchers.stop_line(stop, to_run)}", file=sys.stderr)
            sys.exit(stop.exit_code)
        except DiskFull as e:  # an offline dataset collected before the pool
            cli.fail(str(e))
        except interrupt.Interrupted as e:
            print(f"[study {study['name']}] {e} before any trial started; relaunch the same "
                  "command", file=sys.stderr)
            sys.exit(e.exit_code)
        if results is None:  # slurm without waiting
            return
        for i, (cfg, path) in enumerate(to_run):
            failed += isinstance(results[i], BaseException)
            print(f"[{cfg.name}] seed {cfg.seed}: {progress.summary_line(results[i], path)}",
                  file=sys.stderr)
    report_dir = os.path.join(FLAGS.workdir, "report")
    report_md = None
    if FLAGS.report:
        from analysis.report import build_report

        try:
            report_md = build_report(FLAGS.workdir, report_dir)
        except ValueError as e:
            print(f"warning: report not built: {e}", file=sys.stderr)
    print(f"\nstudy {study['name']}: {len(trials)} trials in {FLAGS.workdir} "
          f"({progress.format_duration(time.time() - start)} this run)")
    print(progress.summary_table(trials))
    if report_md is not None:
        print(f"report: {report_md} (figures beside it)")
    if failed:
        sys.exit(1)


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("study", None, "Study file, optionally with a variant: "
                        "experiments/studies/quick.py:smoke.")
    flags.DEFINE_string("workdir", None, "Root of the run directories.")
    flags.DEFINE_multi_string("set", [], "Shared override PATH=VALUE (repeatable); wins over the "
                              "study file's overrides.")
    flags.DEFINE_enum("launcher", "local", plan.LAUNCHERS, "local pool, submitit_local or slurm.")
    flags.DEFINE_integer("workers", 0, "Local pool size (0 = min(cores, trials)).",
                         lower_bound=0)
    flags.DEFINE_string("slurm_partition", None, "Slurm partition.")
    flags.DEFINE_integer("slurm_time_min", 24 * 60, "Slurm time limit per trial, minutes.",
                         lower_bound=1)
    flags.DEFINE_integer("slurm_cpus", 2, "CPUs per Slurm task.", lower_bound=1)
    flags.DEFINE_integer("slurm_mem_gb", 8, "Memory per Slurm task, GB (a trial's peak: "
                         "docs/cluster.md).", lower_bound=1)
    flags.DEFINE_boolean("slurm_wait", False, "With --launcher=slurm: wait for the jobs.")
    flags.DEFINE_boolean("progress", True, "Show tqdm progress bars.")
    flags.DEFINE_boolean("report", True, "Build DIR/report/ at the end.")
    cli.require("study", "e.g. --study=experiments/studies/quick.py:smoke")
    cli.require("workdir", "root of the run directories")
    cli.require_when("slurm_partition", "launcher", "slurm")


def run() -> None:
    cli.run_app(_define_flags, main)


if __name__ == "__main__":
    run()
