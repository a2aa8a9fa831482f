"""How trials run (S36): one trial under its lock (`run_one`, what every way runs), submitit (Slurm
or its local executor), and the one line of a stopped batch; the local process pool is
`srlvic.run.pool`. Pool and submitit workers import `run_one` by name.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import ml_collections

from analysis.writable import free_bytes, no_space
from srlvic.core import numerics
from srlvic.run import interrupt
from srlvic.run.cli import LaunchError, quiet_library_logs
from srlvic.run.identity import (
    load_trial,
    prepare_trial,
    versions_differ,
)
from srlvic.run.progress import TrialView, format_duration, summary_line


def check_resumable(path: str) -> None:
    """LaunchError if a trial to resume is held by a live process or has no usable checkpoint;
    one warning line if its recorded package versions differ from the running ones (D-REPRO-4)."""
    from srlvic.core import checkpoints, train_state
    from srlvic.run import lock

    try:
        lock.check(path)
        train_state.check_resumable(path)
    except (lock.LockError, checkpoints.CheckpointError) as e:
        raise LaunchError(str(e)) from None
    differ = versions_differ(path)
    if differ:
        print(f"warning: {path} was recorded with other package versions ({differ}); the resumed "
              "episodes may not match an uninterrupted run", file=sys.stderr)


def _note(path: str, message: str) -> None:
    """A warning line in the trial's log.txt, in the trainer's format (after its handler left)."""
    import logging

    handler = logging.FileHandler(os.path.join(path, "log.txt"))
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logger = logging.getLogger("srlvic.launchers")  # the name log.txt records (D-ARCH-8)
    logger.addHandler(handler)
    try:
        logger.warning(message)
    finally:
        logger.removeHandler(handler)
        handler.close()


def run_one(
    config: ml_collections.ConfigDict,
    path: str,
    progress: Callable[[Mapping[str, Any]], None] | None = None,
    on_stage: Callable[[str, dict], None] | None = None,
) -> dict[str, Any]:
    """Runs (or resumes) one trial under its lock; importable, so pool and submitit workers can
    call it. Returns the trainer's summary plus `trial_dir`, `run_wall_s` (this run, offline stage
    and probe included) and `offline_wall_s` (when this run did the offline stage).

    The probe (S30) of a Recovery RL trial runs before the trainer writes DONE, so DONE is the
    last record (D-REL-5); a finished trial without its probe.csv (an older run) gets it here.
    A stop signal (`interrupt.Interrupted`) leaves a line in log.txt and releases the lock."""
    import logging

    from srlvic.core.probe import PROBE_CSV, probe_critic
    from srlvic.core.records import DiskFull
    from srlvic.run.lock import TrialLock

    start = time.perf_counter()
    stage = on_stage or (lambda name, info: None)
    offline_s: list[float] = []
    counters: dict[str, Any] = {}
    probe_file = os.path.join(path, PROBE_CSV)
    # S30: the safety-critic probe belongs to every finished Recovery RL trial (probe.csv).
    wants_probe = (config.agent.algorithm == "recovery_rl"
                   and int(config.protocol.probe_actions) > 0)

    def staged(name: str, info: dict) -> None:
        if name == "offline_done":
            offline_s.append(float(info["seconds"]))
        stage(name, info)

    def progressed(c: Mapping[str, Any]) -> None:
        counters.update(c)
        if progress is not None:
            progress(c)

    def probe(agents) -> None:
        if not os.path.exists(probe_file):
            stage("probe", {"actions": int(config.protocol.probe_actions)})
            probe_critic(path, config, agents.safety_critic)

    def warn(message: str) -> None:
        if on_stage is not None:
            on_stage("warning", {"message": message})
        else:
            print(f"warning: {message}", file=sys.stderr, flush=True)

    # The trainer logs to the trial's log.txt; keep the console for the progress bars.
    logging.getLogger("srlvic").propagate = False
    numerics.prepare(config.agent, warn)  # D-REPRO-1: before the trainer imports torch
    from srlvic.core import trainer
    with TrialLock(path, warn=warn):
        try:
            prepare_trial(config, path)
            summary = dict(trainer.run_trial(config, path, progress=progressed, on_stage=staged,
                                             before_done=probe if wants_probe else None) or {})
            if not summary.get("stopped") and wants_probe and not os.path.exists(probe_file):
                stage("probe", {"actions": int(config.protocol.probe_actions)})
                recorded, agents = load_trial(path)
                probe_critic(path, recorded, agents.safety_critic)
        except Exception as e:  # ENOSPC from a library (TensorBoard...) too: one DiskFull line
            full = no_space(e)
            if full is None or isinstance(e, DiskFull):
                raise
            raise (full if isinstance(full, DiskFull) else DiskFull(
                full.filename or path, None, free_bytes(path))) from e
        except interrupt.Interrupted as e:
            done = counters.get("episodes")
            at = f" after {done} training episodes" if done is not None else ""
            _note(path, f"{e}{at}: stopped; the next launch resumes from the last checkpoint")
            raise
    summary.update(trial_dir=path, run_wall_s=time.perf_counter() - start)
    if offline_s:
        summary["offline_wall_s"] = offline_s[0]
    return summary


def check_offline_dataset(config: ml_collections.ConfigDict, path: str) -> None:
    """LaunchError if the cached offline dataset a Recovery RL trial would reuse does not match
    its sidecar (content hash, row count) or cannot be read: checked before any work."""
    if config.agent.algorithm != "recovery_rl":
        return
    from srlvic.core import offline

    npz, sidecar = offline.dataset_paths(offline.dataset_dir(config, path),
                                         offline.collection_hash(config))
    if npz.exists() and sidecar.exists():
        try:
            offline.verified_dataset(npz, sidecar)
        except offline.DatasetError as e:
            raise LaunchError(str(e)) from None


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

    from srlvic.core import offline, rollout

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


def _submitit_task(config: ml_collections.ConfigDict, path: str,
                   watch: tuple[int, str | None] | None = None) -> dict[str, Any]:
    """One trial as a submitit job. A stop signal or a full disk comes back as a marker dict
    (submitit would turn the exception into text); `watch` = the launcher's (pid, start): the
    job stops once that process is gone (submitit-local jobs, D-REL-2)."""
    import signal

    from srlvic.core.records import DiskFull

    interrupt.install((signal.SIGTERM,))  # SIGINT: left as inherited (ignored when local)
    if watch is not None:
        interrupt.watch_parent(*watch)
    quiet_library_logs()  # run_one sets the numerics before torch loads, the trainer the threads
    try:
        return run_one(config, path)
    except interrupt.Interrupted as e:
        return {"interrupted": e.signum, "trial_dir": path}
    except DiskFull as e:
        return {"disk_full": [e.path, e.needed, e.free], "trial_dir": path}


def _job_result(value: Any) -> Any:
    from srlvic.core.records import DiskFull

    if isinstance(value, Mapping) and "interrupted" in value:
        return interrupt.Interrupted(int(value["interrupted"]))
    if isinstance(value, Mapping) and "disk_full" in value:
        return DiskFull(*value["disk_full"])
    return value


def run_inline(config: ml_collections.ConfigDict, path: str, show_progress: bool) -> dict[str, Any]:
    view = TrialView(config, 0, show_progress)
    view.line(f"starting in {path} (loading torch and the simulator, building the task)")
    try:
        return run_one(config, path, progress=view.episode, on_stage=view.stage)
    finally:
        view.close()


def run_submitit(
    trials: Sequence[tuple[ml_collections.ConfigDict, str]],
    launcher: str,
    folder: str,
    partition: str | None,
    time_min: int,
    cpus: int,
    wait: bool = True,
    mem_gb: int | None = None,
) -> dict[int, dict[str, Any] | BaseException] | None:
    """Slurm (or submitit's local executor) jobs, one per trial; one line per finished trial.
    Results are keyed by the trial's index in `trials`. A stop signal while waiting cancels the
    unfinished jobs (`interrupt.BatchStopped`); submitit-local jobs watch the launcher (D-REL-2)."""
    import submitit

    from srlvic.run.lock import process_start

    cluster = "local" if launcher == "submitit_local" else "slurm"
    executor = submitit.AutoExecutor(folder=folder, cluster=cluster)
    params: dict[str, Any] = {
        "timeout_min": time_min, "cpus_per_task": cpus, "name": trials[0][0].name,
    }
    if launcher == "slurm" and partition:
        params["slurm_partition"] = partition
    if launcher == "slurm" and mem_gb:
        params["mem_gb"] = mem_gb
    executor.update_parameters(**params)
    watch = (os.getpid(), process_start(os.getpid())) if cluster == "local" else None
    jobs = {}
    # Local jobs ignore SIGINT (inherited): a Ctrl-C reaches the launcher, which stops them.
    with interrupt.sigint_ignored(), executor.batch():
        for i, (cfg, path) in enumerate(trials):
            jobs[i] = executor.submit(_submitit_task, cfg, path, watch)
    for i, job in jobs.items():
        cfg = trials[i][0]
        print(f"[{cfg.name}] seed {cfg.seed}: submitted job {job.job_id}", file=sys.stderr)
    if not wait:
        print(f"job logs in {folder}; relaunch the same command to resume or skip",
              file=sys.stderr)
        return None
    from srlvic.core.records import DiskFull

    results: dict[int, dict[str, Any] | BaseException] = {}
    try:
        for i, job in jobs.items():
            cfg, path = trials[i]
            try:
                results[i] = _job_result(job.result())
            except Exception as e:
                results[i] = e
            if isinstance(results[i], DiskFull):
                raise _stop_jobs(jobs, results, cluster, cause=results[i])
            print(f"[{cfg.name}] seed {cfg.seed}: {summary_line(results[i], path)}",
                  file=sys.stderr)
    except interrupt.Interrupted as e:
        raise _stop_jobs(jobs, results, cluster, signum=e.signum) from None
    return results


def _stop_jobs(jobs: Mapping[int, Any], results: dict[int, Any], cluster: str,
               signum: int | None = None, cause: BaseException | None = None):
    """Stops every unfinished job (a local one: SIGTERM to its controller, which passes it on to
    the trial; Slurm: scancel) and waits up to interrupt.STOP_GRACE_S for them to end."""
    import signal

    unfinished = [i for i in jobs if i not in results]
    for i in unfinished:
        try:
            if cluster == "local":
                os.kill(int(jobs[i].job_id), signal.SIGTERM)
            else:
                jobs[i].cancel(check=False)
        except (OSError, ValueError, RuntimeError):
            pass
    deadline = time.monotonic() + interrupt.STOP_GRACE_S
    with interrupt.deferred():
        while cluster == "local" and time.monotonic() < deadline and not all(
                jobs[i].done() for i in unfinished):
            time.sleep(0.2)
        for i in unfinished:
            if cluster == "local" and jobs[i].done():
                try:
                    results[i] = _job_result(jobs[i].result())
                except Exception as e:
                    results[i] = e
    stopped = [i for i in unfinished if not isinstance(results.get(i), Mapping)]
    return interrupt.BatchStopped(results, stopped, [], signum=signum, cause=cause)


def stop_line(stop: Any, trials: Sequence[tuple[ml_collections.ConfigDict, str]]) -> str:
    """The one line of a stopped batch (interrupt.BatchStopped): why, what stopped, what next."""
    def names(keys: Sequence[int]) -> str:
        return ", ".join(f"{trials[k][0].name} seed {trials[k][0].seed}" for k in keys)

    finished = sum(isinstance(r, Mapping) for r in stop.results.values())
    parts = [f"{len(stop.stopped)} running trial(s) stopped"
             + (f" ({names(stop.stopped)})" if stop.stopped else ""),
             f"{len(stop.not_started)} not started", f"{finished} finished"]
    how = ("relaunch the same command to resume (finished trials are skipped, stopped ones "
           "resume from their last checkpoint)")
    if stop.cause is not None:
        return f"{stop.cause}; batch stopped: {', '.join(parts)}"
    return f"stopped by {interrupt.Interrupted(stop.signum).name}: {', '.join(parts)}; {how}"
