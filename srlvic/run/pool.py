"""The local process pool of a batch or a study (S36; stopping: D-REL-1, D-REL-2).

One spawned process per trial (no forked torch/MuJoCo state), at most `workers` at a time, each
reporting its progress, stages and result on one queue. The pool owns its workers:

- a stop signal to the launcher (`srlvic.run.interrupt`) starts no further trial and sends SIGTERM
  to the running ones, which stop where they are (LOCK released, resumed from their last checkpoint
  on the next launch); a worker still alive after `interrupt.STOP_GRACE_S` is killed (its LOCK
  is then stale and taken over with a warning);
- workers ignore SIGINT (a Ctrl-C reaches the whole process group: the launcher decides), and each
  watches its launcher, so none outlives it (kill -9 included);
- a full disk in one trial (`records.DiskFull`) stops the batch the same way: the others would
  fail on the same disk.

`run_pool` returns the results keyed by the trial's index, or raises
`interrupt.BatchStopped`.
"""

from __future__ import annotations

import os
import pickle
import queue as queue_module
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import ml_collections

from srlvic.core.records import DiskFull
from srlvic.run import interrupt


def _picklable(e: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:
        return RuntimeError(f"{type(e).__name__}: {e}")


def _worker(q, threads: int, config: ml_collections.ConfigDict, path: str, key: int) -> None:
    """One trial in a spawned process (the pool's worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    interrupt.install((signal.SIGTERM,))
    interrupt.watch_parent()
    try:
        # No torch here: run_one sets agent.reproducible's environment before torch loads, and
        # the trainer sets the thread count (D-REPRO-1).
        from srlvic.run.cli import quiet_library_logs
        from srlvic.run.launchers import run_one

        quiet_library_logs()
        result = run_one(
            config, path,
            progress=lambda counters: q.put((key, "episode", dict(counters))),
            on_stage=lambda name, info: q.put((key, "stage", (name, dict(info)))))
        q.put((key, "result", result))
    except interrupt.Interrupted as e:
        q.put((key, "result", e))
    except BaseException as e:  # a failed trial must not stop its siblings
        q.put((key, "result", _picklable(e)))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def run_pool(
    trials: Sequence[tuple[ml_collections.ConfigDict, str]], workers: int, show_progress: bool
) -> dict[int, Mapping[str, Any] | BaseException]:
    """Runs `trials` in at most `workers` processes, one tqdm line each (module docstring)."""
    import multiprocessing as mp

    from srlvic.run.progress import Slots, TrialView, queued_line

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    threads = int(trials[0][0].agent.torch_threads)
    slots = Slots()  # a bar per running trial; queued ones get theirs when they start
    views = {i: TrialView(cfg, i, show_progress, slots) for i, (cfg, _) in enumerate(trials)}
    plan = queued_line(trials, workers)
    if plan and show_progress:
        print(plan, file=sys.stderr)
    results: dict[int, Any] = {}
    running: dict[int, Any] = {}
    waiting = list(range(len(trials)))
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))  # inherited by the spawned workers

    def dispatch(item) -> None:
        key, kind, payload = item
        if kind == "episode":
            views[key].episode(payload)
        elif kind == "stage":
            views[key].stage(*payload)
        else:
            results[key] = payload

    def drain(timeout: float) -> None:
        try:
            dispatch(q.get(timeout=timeout))
            while True:
                dispatch(q.get_nowait())
        except queue_module.Empty:
            pass

    def reap() -> None:
        for key, proc in list(running.items()):
            if proc.is_alive():
                continue
            proc.join()
            drain(0.2)  # its result was sent before it exited
            del running[key]
            if key not in results:
                results[key] = RuntimeError(
                    f"the worker of trial {trials[key][1]} ended with exit code {proc.exitcode} "
                    "without a result")

    signum, cause, stopped = None, None, []
    try:
        with interrupt.deferred():
            while waiting or running:
                signum = interrupt.requested()
                cause = next((r for r in results.values() if isinstance(r, DiskFull)), None)
                if signum is not None or cause is not None:
                    break
                while waiting and len(running) < workers:
                    key = waiting.pop(0)
                    cfg, path = trials[key]
                    proc = ctx.Process(target=_worker, name=f"srlvic-trial-{key}",
                                       args=(q, threads, cfg, path, key))
                    with interrupt.sigint_ignored():
                        proc.start()
                    running[key] = proc
                drain(0.5)
                reap()
            stopped = sorted(running)
    finally:
        _stop(running, drain, reap)
        for view in views.values():
            view.close()
    if signum is not None or cause is not None:
        raise interrupt.BatchStopped(results, stopped, waiting, signum=signum, cause=cause)
    return results


def _stop(running: dict[int, Any], drain, reap) -> None:
    """SIGTERM to every running worker, then SIGKILL to those still there after the grace."""
    if not running:
        return
    for proc in running.values():
        if _alive(proc.pid):
            os.kill(proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + interrupt.STOP_GRACE_S
    while running and time.monotonic() < deadline:
        drain(0.2)
        reap()
    for proc in running.values():
        proc.kill()
        proc.join()
    drain(0.2)
    running.clear()
