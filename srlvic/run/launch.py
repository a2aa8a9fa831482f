"""Run one experiment: one trial per seed, records under WORKDIR/<name>/seed_<n>/.

    python -m srlvic.launch --config=experiments/srl_vic.py:quick --workdir=runs
    python -m srlvic.launch --config=experiments/std_rl_vic.py:quick --workdir=runs --seeds=0-2
    python -m srlvic.launch ... --seeds=0-2 --launcher=slurm --slurm_partition=P --slurm_time_min=T

--config=FILE[:VARIANT] names an experiment file (experiments/srl_vic.py, std_rl_vic.py,
srl_k300.py, srl_k1000.py) and a protocol variant:
  paper  the paper's protocol (1500 episodes; the default when no variant is given)
  quick  250 episodes or 10000 environment steps, narrower networks: about 1 h on 2 cores
  smoke  3 short episodes, the whole pipeline in about a minute (tests)
  example: --config=experiments/srl_vic.py:smoke

--config.<path>=<value> overrides any config value (experiments/base.py lists them all, with
their meaning); a bad path or value stops before any work with one line naming it.
  example: --config.agent.eps_risk=0.5   (also --config.task.reward=progress,
           --config.task.scenario=open, --config.protocol.episodes=100)

Relaunching is safe: finished trials are skipped, interrupted ones resume from their last
checkpoint, and a trial directory that holds another config is refused. Each trial shows one
progress bar per stage (offline data, pre-training, training, final test, probe) and ends with
one summary line.
"""
# For developers: this module is the command line alone (flags, validation, the batch, S36, S38);
# `python -m srlvic.launch` runs it. It drives srlvic.run.plan (seeds, scenario, one config per
# seed: shared with the study), srlvic.run.identity (hash, run record, trial state),
# srlvic.run.launchers (one trial, submitit), srlvic.run.pool (the local pool),
# srlvic.run.progress (bars, summary lines) and srlvic.run.cli (one-line errors, exit 2). A running
# trial holds TRIAL/LOCK (srlvic.run.lock).

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import ml_collections

from srlvic.core import numerics
from srlvic.run import config_checks, interrupt
from srlvic.run.cli import (
    LaunchError,
    check_writable_dir,
    fail,
    last_line,
    require,
    require_when,
    run_app,
)
from srlvic.run.identity import trial_dir, trial_state
from srlvic.run.launchers import (
    check_offline_dataset,
    check_resumable,
    ensure_offline_dataset,
    run_inline,
    run_submitit,
    stop_line,
)
from srlvic.run.plan import LAUNCHERS, parse_seeds, resolve_scenario, with_seed
from srlvic.run.pool import run_pool
from srlvic.run.progress import format_duration, summary_line


def _define_flags() -> None:
    from absl import flags
    from ml_collections import config_flags

    config_flags.DEFINE_config_file(
        "config", None, "Experiment file, optionally with a variant: experiments/srl_vic.py:quick.",
        lock_config=True,
    )
    flags.DEFINE_string("workdir", None,
                        "Root of the run directories (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_string("seeds", None,
                        "Seeds to run as a batch: 0,1,2 or 0-2 (default: config.seed).")
    flags.DEFINE_enum("launcher", "local", LAUNCHERS,
                      "local: in-process / local process pool; slurm: submitit on Slurm; "
                      "submitit_local: submitit's local executor (for tests).")
    flags.DEFINE_integer("workers", 0, "Local pool size (0 = min(cores, trials)).",
                         lower_bound=0)
    flags.DEFINE_string("slurm_partition", None, "Slurm partition.")
    flags.DEFINE_integer("slurm_time_min", 24 * 60, "Slurm time limit per trial, minutes.",
                         lower_bound=1)
    flags.DEFINE_integer("slurm_cpus", 2, "CPUs per Slurm task.", lower_bound=1)
    flags.DEFINE_integer("slurm_mem_gb", 8, "Memory per Slurm task, GB (a trial's peak: "
                         "docs/cluster.md).", lower_bound=1)
    flags.DEFINE_boolean("slurm_wait", False,
                         "With --launcher=slurm: wait for the jobs and report each (default: "
                         "submit and exit).")
    flags.DEFINE_boolean("progress", True, "Show tqdm progress bars.")
    require("config", "e.g. --config=experiments/srl_vic.py:quick")
    require("workdir", "root of the run directories")
    require_when("slurm_partition", "launcher", "slurm")


def _resolve(argv: Sequence[str]):
    """Everything the command line says, validated, before anything touches the disk."""
    from absl import flags

    FLAGS = flags.FLAGS
    if len(argv) > 1:
        raise LaunchError(f"unexpected arguments: {' '.join(argv[1:])}")
    try:
        config = FLAGS.config
    except Exception as e:  # missing or broken experiment file
        raise LaunchError(f"--config: {last_line(str(e))}") from None
    if not isinstance(config, ml_collections.ConfigDict):  # config_flags' stand-in: a failed load
        try:
            config.to_dict()
        except Exception as e:
            raise LaunchError(f"--config: {last_line(str(e))}") from None
        raise LaunchError("--config: the experiment file's get_config() must return a ConfigDict")
    check_writable_dir(FLAGS.workdir, "--workdir")
    try:
        config_checks.validate(config)
        resolve_scenario(config, FLAGS["config"].override_values)
        config_checks.validate(config)
    except config_checks.ConfigError as e:
        raise LaunchError(str(e)) from None
    except ValueError as e:  # a broken scenario file
        raise LaunchError(str(e)) from None
    # D-REPRO-1: before anything here loads torch (the checks below do); pool and submitit
    # workers inherit the environment.
    numerics.set_env(config.agent)
    seeds = parse_seeds(FLAGS.seeds) if FLAGS.seeds is not None else [int(config.seed)]
    trials = []
    for seed in seeds:
        cfg = with_seed(config, seed)
        path = trial_dir(FLAGS.workdir, cfg)
        state = trial_state(path, cfg)
        if state == "resume":
            check_resumable(path)
        trials.append((cfg, path, state))
    check_offline_dataset(config, trials[0][1])
    return config, trials


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS
    try:
        config, trials = _resolve(argv)
    except LaunchError as e:
        fail(str(e))
    to_run = []
    for cfg, path, state in trials:
        if state == "done":
            print(f"[{cfg.name}] seed {cfg.seed}: finished already ({path}), skipped",
                  file=sys.stderr)
        else:
            if state == "resume":
                print(f"[{cfg.name}] seed {cfg.seed}: resuming {path}", file=sys.stderr)
            to_run.append((cfg, path))
    if not to_run:
        return
    interrupt.install()  # one SIGINT / SIGTERM stops the launch (D-REL-1)
    start = time.time()
    if len(to_run) == 1 and FLAGS.launcher == "local" and FLAGS.seeds is None:
        results = {0: _run_inline(*to_run[0], FLAGS.progress)}
    else:
        results = _run_batch(config, to_run, FLAGS)
        if results is None:
            return
    failed = [i for i, r in results.items() if isinstance(r, BaseException)]
    if len(to_run) > 1:
        print(f"[{config.name}] {len(to_run)} trials in {format_duration(time.time() - start)}: "
              f"{len(to_run) - len(failed)} done, {len(failed)} failed", file=sys.stderr)
    if FLAGS.launcher == "local":  # run_submitit reports each job as it finishes
        for i, (cfg, path) in enumerate(to_run):  # last: one summary line per trial
            print(f"[{cfg.name}] seed {cfg.seed}: {summary_line(results[i], path)}",
                  file=sys.stderr)
    if failed:
        sys.exit(1)


def _run_inline(cfg: ml_collections.ConfigDict, path: str, show_progress: bool) -> Any:
    from srlvic.core.checkpoints import CheckpointError
    from srlvic.core.records import DiskFull
    from srlvic.run.lock import LockError

    try:
        return run_inline(cfg, path, show_progress)
    except (LockError, CheckpointError, DiskFull) as e:  # a race since _resolve; a full disk
        fail(str(e))
    except interrupt.Interrupted as e:
        print(f"[{cfg.name}] seed {cfg.seed}: {e}, stopped in {path} (LOCK released); relaunch "
              "the same command to resume from its last checkpoint", file=sys.stderr)
        sys.exit(e.exit_code)


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _run_batch(config: ml_collections.ConfigDict, to_run, FLAGS) -> dict[int, Any] | None:
    """A batch of seeds: the local pool or submitit, under the batch's lock (D-REL-4); a stop
    signal or a full disk ends it with one line (exit 128 + signal, or 2)."""
    from srlvic.core.records import DiskFull
    from srlvic.run.lock import BATCH_LOCK_FILE, LockError, TrialLock

    batch_lock = None
    if FLAGS.launcher != "slurm" or FLAGS.slurm_wait:
        batch_lock = TrialLock(os.path.join(FLAGS.workdir, config.name), warn=_warn,
                               file=BATCH_LOCK_FILE,
                               what=f"a launch of {config.name}",
                               reason="two launches of one batch would run the same trials")
        try:
            batch_lock.acquire()
        except LockError as e:
            fail(str(e))
    try:
        if FLAGS.launcher == "local":
            ensure_offline_dataset(*to_run[0], show_progress=FLAGS.progress)
            workers = FLAGS.workers or min(os.cpu_count() or 1, len(to_run))
            return run_pool(to_run, min(workers, len(to_run)), FLAGS.progress)
        if FLAGS.launcher == "submitit_local":  # on Slurm the first job to miss the cache collects
            ensure_offline_dataset(*to_run[0])
        folder = os.path.join(FLAGS.workdir, "submitit", config.name)
        return run_submitit(to_run, FLAGS.launcher, folder, FLAGS.slurm_partition,
                            FLAGS.slurm_time_min, FLAGS.slurm_cpus,
                            wait=FLAGS.launcher == "submitit_local" or FLAGS.slurm_wait,
                            mem_gb=FLAGS.slurm_mem_gb)
    except interrupt.BatchStopped as stop:
        print(f"{'error: ' if stop.cause else ''}{stop_line(stop, to_run)}", file=sys.stderr)
        sys.exit(stop.exit_code)
    except DiskFull as e:  # the offline dataset, before the batch fans out
        fail(str(e))
    except interrupt.Interrupted as e:
        print(f"[{config.name}] {e} before any trial started; relaunch the same command",
              file=sys.stderr)
        sys.exit(e.exit_code)
    finally:
        if batch_lock is not None:
            batch_lock.release()


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
