"""The lock of a running trial directory: one process works on a trial at a time (S36).

`TRIAL/LOCK` is created with O_CREAT | O_EXCL, so of two launchers exactly one gets it, and holds
JSON {pid, host, start, token, created_unix}. A lock whose process is gone (same host, pid not
running, or the pid now belongs to a process started later) is stale and taken over; a lock held
by a live process, or by a process on another host (which cannot be checked from here), is refused
with one line naming the holder. `srlvic.run.launchers.run_one` holds it around the whole trial,
so the inline, pool and submitit paths all take it.
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

LOCK_FILE = "LOCK"
# The lock of a whole study on its workdir, and of a launch batch on DIR/<config.name>/ (D-REL-4).
STUDY_LOCK_FILE = "STUDY.LOCK"
BATCH_LOCK_FILE = "BATCH.LOCK"
TRIAL_REASON = "a second launcher would corrupt the trial"
# A lock file that cannot be parsed is taken as being written by its creator (O_EXCL creates it
# empty, the content follows at once) for this long, and as left by a crash afterwards.
UNPARSED_GRACE_S = 30.0


class LockError(RuntimeError):
    """The trial is held by another process; str() is the one-line message."""


def _host() -> str:
    return socket.gethostname()


def process_start(pid: int) -> str | None:
    """The start time of `pid` in clock ticks since boot (Linux /proc), None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # Field 22 (starttime); the command name (field 2) may hold spaces, so split after its ')'.
    fields = stat.rsplit(")", 1)[-1].split()
    return fields[19] if len(fields) > 19 else None


def _read(path: Path) -> tuple[bytes, dict[str, Any] | None] | None:
    """(raw bytes, parsed holder or None) of a lock file; None if there is none."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    try:
        holder = json.loads(raw)
    except ValueError:
        return raw, None
    return raw, holder if isinstance(holder, dict) and "pid" in holder else None


def _alive(holder: dict[str, Any]) -> bool | None:
    """True / False whether the holder still runs; None when it is on another host."""
    if holder.get("host") != _host():
        return None
    try:
        pid = int(holder["pid"])
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        pass
    except (TypeError, ValueError, OverflowError):
        return False
    start = holder.get("start")
    return not (start is not None and process_start(pid) not in (None, start))  # pid reused?


def describe(holder: dict[str, Any]) -> str:
    since = holder.get("created_unix")
    when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(since)) if isinstance(
        since, (int, float)) else ""
    what = f"{holder['what']}, " if holder.get("what") else ""
    return f"{what}pid {holder.get('pid')} on {holder.get('host')}{when}"


def _held_message(trial_dir: Path, holder: dict[str, Any] | None, alive: bool | None,
                  file: str = LOCK_FILE, reason: str = TRIAL_REASON) -> str:
    lock = trial_dir / file
    if holder is None:
        return (f"{trial_dir} is being locked by another process ({lock} is still being "
                "written); wait a moment and retry")
    if alive is None:
        return (f"{trial_dir} is in use by {describe(holder)} (another host, cannot be checked "
                f"from here); wait for it, or delete {lock} if that process is gone")
    return (f"{trial_dir} is in use by {describe(holder)}; wait for it to finish or stop it "
            f"({reason})")


def _state(path: Path) -> tuple[str, bytes, dict[str, Any] | None]:
    """('free' | 'held' | 'stale', raw, holder) of a lock file."""
    found = _read(path)
    if found is None:
        return "free", b"", None
    raw, holder = found
    if holder is None:
        try:
            age = time.time() - path.stat().st_mtime
        except FileNotFoundError:
            return "free", b"", None
        return ("stale" if age > UNPARSED_GRACE_S else "held"), raw, None
    alive = _alive(holder)
    return ("stale" if alive is False else "held"), raw, holder


def check(trial_dir: str | os.PathLike, file: str = LOCK_FILE, reason: str = TRIAL_REASON) -> None:
    """Raises LockError if a live process holds `trial_dir` (a stale lock passes: it is taken
    over when the trial starts); reads only."""
    trial_dir = Path(trial_dir)
    state, _, holder = _state(trial_dir / file)
    if state == "held":
        raise LockError(_held_message(trial_dir, holder, _alive(holder) if holder else True,
                                      file, reason))


class TrialLock:
    """`with TrialLock(trial_dir):` holds TRIAL/LOCK for the block (see the module docstring).

    With `file`, `what` and `reason` the same lock guards another directory: a study's workdir
    (STUDY.LOCK) or a launch batch's DIR/<config.name>/ (BATCH.LOCK); `what` names the holder."""

    def __init__(self, trial_dir: str | os.PathLike, warn: Callable[[str], None] | None = None,
                 file: str = LOCK_FILE, what: str | None = None, reason: str = TRIAL_REASON):
        self.trial_dir = Path(trial_dir)
        self.path = self.trial_dir / file
        self.file, self.what, self.reason = file, what, reason
        self.warn = warn
        self.token = uuid.uuid4().hex
        self.held = False

    def _record(self) -> bytes:
        pid = os.getpid()
        return (json.dumps({
            "pid": pid, "host": _host(), "start": process_start(pid), "token": self.token,
            "created_unix": time.time(), **({"what": self.what} if self.what else {}),
        }, sort_keys=True) + "\n").encode()

    def _create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "wb") as f:
            f.write(self._record())
            f.flush()
            os.fsync(f.fileno())
        return True

    def _take_over(self, raw: bytes, holder: dict[str, Any] | None) -> None:
        """Moves the stale lock aside, unless another process replaced it meanwhile."""
        aside = self.path.with_name(f"{self.file}.stale.{os.getpid()}.{self.token[:8]}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:  # another process took it over first
            return
        moved = aside.read_bytes()
        if moved != raw:  # we moved someone's fresh lock: put it back (unless a third made one)
            try:
                os.link(aside, self.path)
            except FileExistsError:
                pass
        elif self.warn is not None:
            who = describe(holder) if holder else "an unreadable lock"
            self.warn(f"{self.trial_dir}: took over the stale lock of {who} (not running)")
        os.unlink(aside)

    def acquire(self) -> None:
        self.trial_dir.mkdir(parents=True, exist_ok=True)
        for _ in range(5):
            if self._create():
                self.held = True
                return
            state, raw, holder = _state(self.path)
            if state == "held":
                raise LockError(_held_message(self.trial_dir, holder, _alive(holder) if holder
                                              else True, self.file, self.reason))
            if state == "stale":
                self._take_over(raw, holder)
        raise LockError(f"{self.path}: could not take the lock (other processes keep taking it)")

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        found = _read(self.path)
        if found is not None and found[1] is not None and found[1].get("token") == self.token:
            os.unlink(self.path)

    def __enter__(self) -> TrialLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
