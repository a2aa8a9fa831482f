"""The lock of a running trial directory: one process works on a trial at a time (S36, D-REL-12).

`TRIAL/LOCK` is held with the kernel's `flock(LOCK_EX | LOCK_NB)` on the file, kept open for the
lock's lifetime: of two launchers exactly one gets it, and a holder that dies (kill -9 included)
loses it with its last open file, so the next launcher takes it over at once (with one warning
naming the holder whose file was left). The holder writes JSON {pid, host, start, token,
created_unix, flock} into the file, read only to name it: a launcher refused by the flock gets one
line naming the holder. The flock decides, on this host and across hosts alike: on NFS, Linux
emulates flock with whole-file locks through the NFS lock manager (NFSv4's own locking, or
lockd/NLM for NFSv3), so a process on another host is refused too; a mount with `nolock` or
`local_lock=flock|all` keeps each client's locks to itself, and a workdir on it must not be used
from two hosts at once. A filesystem without flock (ENOLCK, ENOSYS, EOPNOTSUPP) is one error line.
A record without `flock` was written by a launcher from before D-REL-12 (O_CREAT | O_EXCL, no
flock): while its process may still run (on this host: its pid with the recorded start time; on
another host: cannot be checked) it is refused as it was then. On release the holder deletes the
file while it still holds the flock (after checking that the path is still its own file), so
after a clean exit no LOCK is left. `srlvic.run.launchers.run_one` holds it around the whole
trial, so the inline, pool and submitit paths all take it.
"""

from __future__ import annotations

import fcntl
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
# A flock found held is tried again for this long before the refusal: `check` holds a shared one
# for an instant, and a holder writes its record just after taking the lock.
WAIT_S = 0.2
_RETRY_S = 0.02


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


def _parse(raw: bytes) -> dict[str, Any] | None:
    try:
        holder = json.loads(raw)
    except ValueError:
        return None
    return holder if isinstance(holder, dict) and "pid" in holder else None


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        return b""


def _legacy_alive(holder: dict[str, Any]) -> bool | None:
    """For a record from before D-REL-12 (no flock): True / False whether its process still runs;
    None when it is on another host."""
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


def _held_message(trial_dir: Path, holder: dict[str, Any] | None, file: str = LOCK_FILE,
                  reason: str = TRIAL_REASON, legacy_other_host: bool = False) -> str:
    lock = trial_dir / file
    if holder is None:
        return (f"{trial_dir} is being locked by another process ({lock} is still being "
                "written); wait a moment and retry")
    if legacy_other_host:
        return (f"{trial_dir} is in use by {describe(holder)} (another host, cannot be checked "
                f"from here); wait for it, or delete {lock} if that process is gone")
    return (f"{trial_dir} is in use by {describe(holder)}; wait for it to finish or stop it "
            f"({reason})")


def _refuse_legacy(trial_dir: Path, holder: dict[str, Any] | None, file: str,
                   reason: str) -> None:
    """With the flock free: raises LockError if the file holds a record from before D-REL-12 (no
    `flock`) whose process may still run; otherwise the flock decides."""
    if holder is None or holder.get("flock"):
        return
    alive = _legacy_alive(holder)
    if alive is not False:
        raise LockError(_held_message(trial_dir, holder, file, reason,
                                      legacy_other_host=alive is None))


def _flock(fd: int, op: int, path: Path) -> bool:
    """Takes the flock `op` without waiting: True if taken, False if another process holds it."""
    try:
        fcntl.flock(fd, op | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as e:  # ENOLCK, ENOSYS, EOPNOTSUPP, ...
        raise LockError(f"{path}: cannot lock it ({e.strerror}): its filesystem does not support "
                        "flock (an NFS mount without a lock manager, Lustre without -o flock); put "
                        "the workdir on one that does") from None
    return True


def _same_file(fd: int, path: Path) -> bool:
    """Whether `path` is still the file open as `fd` (a releasing holder deletes it)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


def _open_locked(path: Path, flags: int, op: int) -> int | None:
    """`path` opened with `flags`, holding the flock `op`; None if another process still holds it
    after WAIT_S (or, without O_CREAT, if there is no file)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        try:
            fd = os.open(path, flags, 0o644)
        except FileNotFoundError:
            if flags & os.O_CREAT:
                raise
            return None
        try:
            taken = _flock(fd, op, path)
            if taken and _same_file(fd, path):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)
        if taken:  # the file a holder deleted on release: open the path again
            continue
        if time.monotonic() >= deadline:
            return None
        time.sleep(_RETRY_S)


def _read_fd(fd: int) -> bytes:
    size = os.fstat(fd).st_size
    return os.pread(fd, size, 0) if size else b""


def check(trial_dir: str | os.PathLike, file: str = LOCK_FILE, reason: str = TRIAL_REASON) -> None:
    """Raises LockError if another process holds `trial_dir` (a stale lock passes: it is taken
    over when the trial starts); writes nothing (a shared flock for an instant)."""
    trial_dir = Path(trial_dir)
    path = trial_dir / file
    fd = _open_locked(path, os.O_RDONLY, fcntl.LOCK_SH)
    if fd is None:
        if path.exists():
            raise LockError(_held_message(trial_dir, _parse(_read(path)), file, reason))
        return
    try:
        raw = _read_fd(fd)
    finally:
        os.close(fd)
    _refuse_legacy(trial_dir, _parse(raw), file, reason)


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
        self.fd: int | None = None  # the open lock file while held

    @property
    def held(self) -> bool:
        return self.fd is not None

    def _record(self) -> bytes:
        pid = os.getpid()
        return (json.dumps({
            "pid": pid, "host": _host(), "start": process_start(pid), "token": self.token,
            "created_unix": time.time(), "flock": True,
            **({"what": self.what} if self.what else {}),
        }, sort_keys=True) + "\n").encode()

    def acquire(self) -> None:
        if self.fd is not None:
            return
        self.trial_dir.mkdir(parents=True, exist_ok=True)
        fd = _open_locked(self.path, os.O_RDWR | os.O_CREAT, fcntl.LOCK_EX)
        if fd is None:
            raise LockError(_held_message(self.trial_dir, _parse(_read(self.path)), self.file,
                                          self.reason))
        try:
            left = _read_fd(fd)  # a holder's record left by its crash (empty: none, or unwritten)
            holder = _parse(left)
            _refuse_legacy(self.trial_dir, holder, self.file, self.reason)
            record = self._record()
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd
        if left.strip() and self.warn is not None:
            who = describe(holder) if holder else "an unreadable lock"
            self.warn(f"{self.trial_dir}: took over the stale lock of {who} (not running)")

    def release(self) -> None:
        """Deletes the lock file (if the path is still this lock's own) and drops the flock."""
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        try:
            if _same_file(fd, self.path):
                os.unlink(self.path)
        finally:
            os.close(fd)

    def __enter__(self) -> TrialLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
