"""Stopping on a signal, and workers that do not outlive their launcher (D-REL-1, D-REL-2).

One SIGINT (Ctrl-C) or SIGTERM stops a launch or a study. In the process that runs a trial the
signal raises `Interrupted` at the next Python bytecode: the trial unwinds (its LOCK is released,
log.txt says so) and resumes from its last checkpoint on the next launch, as after a kill -9 (every
record is atomic). A launcher that drives a pool only notes the signal (`deferred`) and stops the
pool itself: nothing new starts, the running workers get SIGTERM. The exit status is 128 + the
signal number (130 for SIGINT, 143 for SIGTERM).

Workers watch their launcher (`watch_parent`): when it is gone (kill -9 included) a worker sends
itself SIGTERM, so it stops like an interrupted trial instead of running on as an orphan.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Seconds a stopped worker gets to unwind (release its LOCK) before it is killed.
STOP_GRACE_S = 30.0


class BatchStopped(Exception):
    """A batch stopped before its end: `signum` (a stop signal) or `cause` (a full disk)."""

    def __init__(self, results: dict[int, Any], stopped: list[int], not_started: list[int],
                 signum: int | None = None, cause: BaseException | None = None):
        super().__init__("batch stopped")
        self.results, self.stopped, self.not_started = results, stopped, not_started
        self.signum, self.cause = signum, cause

    @property
    def exit_code(self) -> int:
        return 128 + self.signum if self.signum is not None else 2


# Seconds between two looks at a launcher that is watched by pid (submitit-local jobs).
WATCH_PERIOD_S = 1.0


class Interrupted(BaseException):
    """A stop signal arrived; like KeyboardInterrupt it passes `except Exception`."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        return f"interrupted by {self.name}"


_state: dict[str, object] = {"signum": None, "raise": True}


def _handler(signum: int, frame: object) -> None:
    if _state["signum"] is not None:  # one stop at a time: the first is being carried out
        return
    _state["signum"] = signum
    if _state["raise"]:
        raise Interrupted(signum)


def install(signals: tuple[int, ...] = SIGNALS) -> None:
    """SIGINT and SIGTERM raise `Interrupted` in the main thread (the first one only). A signal
    this process was started with ignored stays ignored (as Python itself keeps SIGINT: a
    background job of a shell)."""
    _state["signum"] = None
    for s in signals:
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _handler)


def requested() -> int | None:
    """The stop signal received so far, or None."""
    signum = _state["signum"]
    return None if signum is None else int(signum)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block a stop signal is only noted (`requested()`): the block stops by itself at
    a point of its choosing (a pool loop must not be cut inside a queue read)."""
    before = _state["raise"]
    _state["raise"] = False
    try:
        yield
    finally:
        _state["raise"] = before


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored for the block: a process spawned inside inherits SIG_IGN across exec, so a
    Ctrl-C to the terminal's process group reaches the launcher only, which then stops the
    workers itself (D-REL-1)."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _terminate_self() -> None:
    os.kill(os.getpid(), signal.SIGTERM)


def watch_parent(pid: int | None = None, start: str | None = None) -> None:
    """A daemon thread that sends this process SIGTERM once its launcher is gone (D-REL-2).

    Without `pid`: the multiprocessing parent (its sentinel becomes ready when it exits). With
    `pid` (and its start time, srlvic.run.lock.process_start): that process, looked at every
    WATCH_PERIOD_S (a submitit-local job's launcher is its grandparent)."""
    if pid is None:
        import multiprocessing
        from multiprocessing.connection import wait

        parent = multiprocessing.parent_process()
        if parent is None:
            return

        def run() -> None:
            wait([parent.sentinel])
            _terminate_self()
    else:
        from srlvic.run.lock import process_start

        def run() -> None:
            while True:
                time.sleep(WATCH_PERIOD_S)
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                except PermissionError:
                    pass
                if start is not None and process_start(pid) not in (None, start):
                    break  # the pid now belongs to another process
            _terminate_self()

    threading.Thread(target=run, name="srlvic-watch-parent", daemon=True).start()
