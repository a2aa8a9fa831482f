"""The trial lock (D-REL-12): a flock, exclusive, names its holder, stale locks are taken
over, and the launcher refuses a trial another live process holds (one line, exit 2, before any
work). `_write_lock` writes a record of the launchers before D-REL-12 (no flock, no `flock` key)."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from experiments import srl_vic
from srlvic.run import identity, lock

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(trial, **holder) -> None:
    trial.mkdir(parents=True, exist_ok=True)
    record = {"host": socket.gethostname(), "start": None, "token": "x", "created_unix": 0.0}
    (trial / lock.LOCK_FILE).write_text(json.dumps({**record, **holder}))


def test_lock_is_exclusive_and_released(tmp_path):
    with lock.TrialLock(tmp_path / "trial") as held:
        record = json.loads(held.path.read_text())
        assert record["pid"] == os.getpid() and record["host"] == socket.gethostname()
        with pytest.raises(lock.LockError, match=f"pid {os.getpid()} on "):
            lock.TrialLock(tmp_path / "trial").acquire()
        with pytest.raises(lock.LockError):
            lock.check(tmp_path / "trial")
    assert not (tmp_path / "trial" / lock.LOCK_FILE).exists()
    lock.check(tmp_path / "trial")


@pytest.mark.parametrize("case", ["dead pid", "reused pid", "unreadable", "other host, flock",
                                  "empty"])
def test_stale_lock_is_taken_over(tmp_path, case):
    trial = tmp_path / "trial"
    if case == "dead pid":
        _write_lock(trial, pid=_dead_pid())
    elif case == "reused pid":  # our pid, but a process started at another time held it
        _write_lock(trial, pid=os.getpid(), start="1")
    elif case == "other host, flock":  # a flock holder's record: its flock is gone, so is it
        _write_lock(trial, pid=1, host="elsewhere.example", flock=True)
    else:  # a crash while the record was written (no grace: nobody writes without the flock)
        trial.mkdir()
        (trial / lock.LOCK_FILE).write_text('{"pid": 1' if case == "unreadable" else "")
    lock.check(trial)  # stale: no error
    warnings: list[str] = []
    with lock.TrialLock(trial, warn=warnings.append) as held:
        assert json.loads(held.path.read_text())["token"] == held.token
    if case == "empty":  # nothing to name (or a creator that has not taken the flock yet)
        assert warnings == []
    else:
        assert len(warnings) == 1 and "stale lock" in warnings[0]
    assert os.listdir(trial) == []  # nothing left behind (no LOCK, no LOCK.stale.*)


def test_lock_on_another_host_is_refused(tmp_path):
    _write_lock(tmp_path, pid=1, host="elsewhere.example")
    with pytest.raises(lock.LockError, match="elsewhere.example.*another host"):
        lock.TrialLock(tmp_path).acquire()


@pytest.mark.parametrize("holds", ["flock", "record before D-REL-12"])
def test_launcher_refuses_a_trial_held_by_a_live_process(tmp_path, holds):
    config = srl_vic.get_config("smoke")
    trial = tmp_path / "runs" / config.name / "seed_0"
    identity.prepare_trial(config, str(trial))  # an unfinished trial: the launcher would resume it
    if holds == "flock":
        holder = _holder(trial)
    else:
        holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        if holds != "flock":
            _write_lock(trial, pid=holder.pid, start=lock.process_start(holder.pid))
        before = sorted(os.listdir(trial))
        result = subprocess.run(
            [sys.executable, "-m", "srlvic.launch", f"--config={SMOKE}",
             f"--workdir={tmp_path / 'runs'}"], capture_output=True, text=True, timeout=120,
            cwd=ROOT)
    finally:
        holder.kill()
        holder.wait()
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert f"pid {holder.pid} on {socket.gethostname()}" in lines[0] and str(trial) in lines[0]
    assert sorted(os.listdir(trial)) == before


HOLD = """
import sys
from srlvic.run import lock
held = lock.TrialLock(sys.argv[1], what=sys.argv[2] or None)
held.acquire()
print("held", flush=True)
sys.stdin.read()  # until the test closes stdin (or kills it)
held.release()
"""


def _holder(trial, what: str = "") -> subprocess.Popen:
    """A process holding `trial`'s lock until its stdin closes."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(trial), what], cwd=ROOT, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == "held"
    return proc


CONTEND = """
import os, sys, time
from srlvic.run import lock
trial, go = sys.argv[1], sys.argv[2]
print("ready", flush=True)
while not os.path.exists(go):
    time.sleep(0.001)
held = lock.TrialLock(trial)
try:
    held.acquire()
except lock.LockError as e:
    print("refused", e, flush=True)
else:
    print("acquired", os.getpid(), flush=True)
    sys.stdin.read()
    held.release()
"""


def test_of_processes_contending_exactly_one_acquires(tmp_path):
    trial, go = tmp_path / "trial", tmp_path / "go"
    procs = [subprocess.Popen([sys.executable, "-c", CONTEND, str(trial), str(go)], cwd=ROOT,
                              text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
             for _ in range(4)]
    try:
        assert all(p.stdout.readline().strip() == "ready" for p in procs)
        go.touch()  # all four at once
        outcomes = [p.stdout.readline().strip() for p in procs]
    finally:
        for p in procs:
            p.stdin.close()
            p.wait(timeout=60)
    winners = [p for p, line in zip(procs, outcomes, strict=True) if line.startswith("acquired")]
    assert len(winners) == 1, outcomes
    refused = [line for line in outcomes if not line.startswith("acquired")]
    assert all(line.startswith(f"refused {trial} is in use by pid {winners[0].pid} on ")
               for line in refused), outcomes
    assert all(p.returncode == 0 for p in procs)
    assert not (trial / lock.LOCK_FILE).exists()  # the winner released it


def test_a_killed_holder_is_taken_over_at_once(tmp_path):
    trial = tmp_path / "trial"
    holder = _holder(trial)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=30)
    assert (trial / lock.LOCK_FILE).exists()  # left with the holder's record
    start = time.monotonic()
    lock.check(trial)
    warnings: list[str] = []
    with lock.TrialLock(trial, warn=warnings.append) as held:
        assert time.monotonic() - start < lock.WAIT_S  # no wait: the kernel released it
        assert json.loads(held.path.read_text())["pid"] == os.getpid()
    assert len(warnings) == 1, warnings
    assert f"took over the stale lock of pid {holder.pid} on {socket.gethostname()}" in warnings[0]
    assert not (trial / lock.LOCK_FILE).exists()


def test_the_refusal_names_the_holder(tmp_path):
    trial = tmp_path / "trial"
    holder = _holder(trial, what="study quick")
    try:
        expected = (rf"{re.escape(str(trial))} is in use by study quick, pid {holder.pid} on "
                    rf"{re.escape(socket.gethostname())} since \d{{4}}-\d\d-\d\d \d\d:\d\d:\d\d; "
                    rf"wait for it to finish or stop it \({lock.TRIAL_REASON}\)")
        for attempt in (lambda: lock.TrialLock(trial).acquire(), lambda: lock.check(trial)):
            with pytest.raises(lock.LockError) as refused:
                attempt()
            assert re.fullmatch(expected, str(refused.value)), str(refused.value)
        # The record is only the holder's name: the flock refuses even without it.
        (trial / lock.LOCK_FILE).write_text("")
        with pytest.raises(lock.LockError, match="is still being written"):
            lock.TrialLock(trial).acquire()
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    assert holder.returncode == 0
    assert not (trial / lock.LOCK_FILE).exists()


def test_release_leaves_a_lock_that_replaced_its_file(tmp_path):
    first = lock.TrialLock(tmp_path)
    first.acquire()
    first.path.unlink()  # deleted by hand while held
    with lock.TrialLock(tmp_path) as second:
        first.release()
        assert json.loads(second.path.read_text())["token"] == second.token
    assert not second.path.exists()


def test_a_filesystem_without_flock_is_one_line(tmp_path, monkeypatch):
    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))

    monkeypatch.setattr(lock.fcntl, "flock", no_locks)
    with pytest.raises(lock.LockError, match="does not support flock") as refused:
        lock.TrialLock(tmp_path).acquire()
    assert "\n" not in str(refused.value) and str(tmp_path / lock.LOCK_FILE) in str(refused.value)
