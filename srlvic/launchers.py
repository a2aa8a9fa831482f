"""How trials run (S36): one trial under its lock, a local process pool, submitit (Slurm or its
local executor). `run_one` is what every way runs; pool and submitit workers import it by name.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import ml_collections

from srlvic import numerics
from srlvic.cli import LaunchError, quiet_library_logs
from srlvic.identity import config_dict, prepare_trial, tuples, versions_differ
from srlvic.progress import Slots, TrialView, format_duration, queued_line, summary_line


def check_resumable(path: str) -> None:
    """LaunchError if a trial to resume is held by a live process or has no usable checkpoint;
    one warning line if its recorded package versions differ from the running ones (D-REPRO-4)."""
    from srlvic import checkpoints, lock, train_state

    try:
        lock.check(path)
        train_state.check_resumable(path)
    except (lock.LockError, checkpoints.CheckpointError) as e:
        raise LaunchError(str(e)) from None
    differ = versions_differ(path)
    if differ:
        print(f"warning: {path} was recorded with other package versions ({differ}); the resumed "
              "episodes may not match an uninterrupted run", file=sys.stderr)


def run_one(
    config_data: dict[str, Any],
    path: str,
    progress: Callable[[Mapping[str, Any]], None] | None = None,
    on_stage: Callable[[str, dict], None] | None = None,
) -> dict[str, Any]:
    """Runs (or resumes) one trial under its lock; importable, so pool and submitit workers can
    call it. Returns the trainer's summary plus `trial_dir`, `run_wall_s` (this run, offline stage
    and probe included) and `offline_wall_s` (when this run did the offline stage)."""
    import logging

    from srlvic.lock import TrialLock

    start = time.perf_counter()
    config = ml_collections.ConfigDict(tuples(config_data))
    stage = on_stage or (lambda name, info: None)
    offline_s: list[float] = []

    def staged(name: str, info: dict) -> None:
        if name == "offline_done":
            offline_s.append(float(info["seconds"]))
        stage(name, info)

    def warn(message: str) -> None:
        if on_stage is not None:
            on_stage("warning", {"message": message})
        else:
            print(f"warning: {message}", file=sys.stderr, flush=True)

    # The trainer logs to the trial's log.txt; keep the console for the progress bars.
    logging.getLogger("srlvic").propagate = False
    numerics.prepare(config.agent, warn)  # D-REPRO-1: before the trainer imports torch
    from srlvic import trainer
    with TrialLock(path, warn=warn):
        prepare_trial(config, path)
        summary = dict(trainer.run_trial(config, path, progress=progress, on_stage=staged) or {})
        # S30: the safety-critic probe belongs to every finished Recovery RL trial (probe.csv).
        if (not summary.get("stopped") and config.agent.algorithm == "recovery_rl"
                and int(config.protocol.probe_actions) > 0
                and not os.path.exists(os.path.join(path, "probe.csv"))):
            from srlvic.probe import probe_run

            stage("probe", {"actions": int(config.protocol.probe_actions)})
            probe_run(path, on_progress=lambda done: stage("probe_step", {"done": done}))
    summary.update(trial_dir=path, run_wall_s=time.perf_counter() - start)
    if offline_s:
        summary["offline_wall_s"] = offline_s[0]
    return summary


def ensure_offline_dataset(
    config: ml_collections.ConfigDict, path: str, show_progress: bool = False
) -> None:
    """Collects the trial's offline dataset (S21) once, before a batch fans out.

    Every trial of a batch shares one collection config, so without this each worker would collect
    the same (seeded, identical) dataset at the same time; the trainer's cache then finds it.
    """
    if config.agent.algorithm != "recovery_rl":
        return
    from pathlib import Path

    from srlvic import offline, rollout

    dataset_dir = offline.dataset_dir(config, Path(path))
    npz, sidecar = offline.dataset_paths(dataset_dir, offline.collection_hash(config))
    if npz.exists() and sidecar.exists():
        return
    print(f"[{config.name}] collecting the offline dataset once for the batch: {npz}",
          file=sys.stderr)
    from tqdm import tqdm

    start = time.perf_counter()
    bar = tqdm(total=int(config.offline.transitions), desc=f"{config.name} offline data",
               unit="tr", dynamic_ncols=True, leave=True, disable=not show_progress)

    def advance(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        _, meta = offline.load_or_collect(config, dataset_dir, rollout.make_env, advance)
    finally:
        bar.close()
    print(f"[{config.name}] offline dataset: {meta['transitions']} transitions, "
          f"{meta['violations']} violations in {format_duration(time.perf_counter() - start)}",
          file=sys.stderr)


# Set in each pool worker by _init_worker: the queue the worker reports its progress on.
_QUEUE = None


def _init_worker(queue, threads: int) -> None:
    """No torch here: run_one sets agent.reproducible's environment before torch loads (the
    trainer sets the thread count)."""
    global _QUEUE
    _QUEUE = queue


def _pool_task(config_data: dict[str, Any], path: str, key: int) -> dict[str, Any]:
    def report(counters: Mapping[str, Any]) -> None:
        if _QUEUE is not None:
            _QUEUE.put((key, "episode", dict(counters)))

    def stage(name: str, info: dict) -> None:
        if _QUEUE is not None:
            _QUEUE.put((key, "stage", (name, dict(info))))

    quiet_library_logs()
    return run_one(config_data, path, progress=report, on_stage=stage)


def _submitit_task(config_data: dict[str, Any], path: str) -> dict[str, Any]:
    quiet_library_logs()  # run_one sets the numerics before torch loads, the trainer the threads
    return run_one(config_data, path)


def run_inline(config: ml_collections.ConfigDict, path: str, show_progress: bool) -> dict[str, Any]:
    view = TrialView(config, 0, show_progress)
    view.line(f"starting in {path} (loading torch and the simulator, building the task)")
    try:
        return run_one(config_dict(config), path, progress=view.episode, on_stage=view.stage)
    finally:
        view.close()


def run_pool(
    trials: Sequence[tuple[ml_collections.ConfigDict, str]], workers: int, show_progress: bool
) -> dict[int, dict[str, Any] | BaseException]:
    """Local process pool (spawn: no forked torch/MuJoCo state), one tqdm line per trial.
    Results are keyed by the trial's index in `trials` (a study runs several experiments with
    the same seeds)."""
    import multiprocessing as mp
    import queue as queue_module
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    threads = int(trials[0][0].agent.torch_threads)
    slots = Slots()  # a bar per running trial; queued ones get theirs when they start
    views = {i: TrialView(cfg, i, show_progress, slots) for i, (cfg, _) in enumerate(trials)}
    plan = queued_line(trials, workers)
    if plan and show_progress:
        print(plan, file=sys.stderr)

    def dispatch(item) -> None:
        key, kind, payload = item
        if kind == "episode":
            views[key].episode(payload)
        else:
            views[key].stage(*payload)

    results: dict[int, dict[str, Any] | BaseException] = {}
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))  # inherited by the spawned workers
    try:
        # Trials that differ in agent.reproducible cannot share a process (its torch loads once
        # with one environment): then each trial gets a fresh worker.
        mixed = len({tuple(numerics.wanted_env(cfg.agent).items()) for cfg, _ in trials}) > 1
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(q, threads),
                                 max_tasks_per_child=1 if mixed else None) as pool:
            futures = {
                pool.submit(_pool_task, config_dict(cfg), path, i): i
                for i, (cfg, path) in enumerate(trials)
            }
            pending = set(futures)
            while pending:
                try:
                    dispatch(q.get(timeout=0.5))
                except queue_module.Empty:
                    pass
                for fut in [f for f in pending if f.done()]:
                    pending.discard(fut)
                    key = futures[fut]
                    views[key].close()
                    try:
                        results[key] = fut.result()
                    except BaseException as e:  # a failed trial must not stop its siblings
                        results[key] = e
            while True:  # counters still in the queue after the last result
                try:
                    dispatch(q.get_nowait())
                except queue_module.Empty:
                    break
    finally:
        for view in views.values():
            view.close()
    return results


def run_submitit(
    trials: Sequence[tuple[ml_collections.ConfigDict, str]],
    launcher: str,
    folder: str,
    partition: str | None,
    time_min: int,
    cpus: int,
    wait: bool = True,
) -> dict[int, dict[str, Any] | BaseException] | None:
    """Slurm (or submitit's local executor) jobs, one per trial; one line per finished trial.
    Results are keyed by the trial's index in `trials`."""
    import submitit

    cluster = "local" if launcher == "submitit_local" else "slurm"
    executor = submitit.AutoExecutor(folder=folder, cluster=cluster)
    params: dict[str, Any] = {
        "timeout_min": time_min, "cpus_per_task": cpus, "name": trials[0][0].name,
    }
    if launcher == "slurm" and partition:
        params["slurm_partition"] = partition
    executor.update_parameters(**params)
    jobs = {}
    with executor.batch():
        for i, (cfg, path) in enumerate(trials):
            jobs[i] = executor.submit(_submitit_task, config_dict(cfg), path)
    for i, job in jobs.items():
        cfg = trials[i][0]
        print(f"[{cfg.name}] seed {cfg.seed}: submitted job {job.job_id}", file=sys.stderr)
    if not wait:
        print(f"job logs in {folder}; relaunch the same command to resume or skip",
              file=sys.stderr)
        return None
    results: dict[int, dict[str, Any] | BaseException] = {}
    for i, job in jobs.items():
        cfg, path = trials[i]
        try:
            results[i] = job.result()
        except BaseException as e:
            results[i] = e
        print(f"[{cfg.name}] seed {cfg.seed}: {summary_line(results[i], path)}", file=sys.stderr)
    return results
