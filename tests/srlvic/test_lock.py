"""The trial lock (issue 11): exclusive, names its holder, stale locks are taken over, and the
launcher refuses a trial another live process holds (one line, exit 2, before any work)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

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


@pytest.mark.parametrize("case", ["dead pid", "reused pid", "unreadable"])
def test_stale_lock_is_taken_over(tmp_path, case):
    trial = tmp_path / "trial"
    if case == "dead pid":
        _write_lock(trial, pid=_dead_pid())
    elif case == "reused pid":  # our pid, but a process started at another time held it
        _write_lock(trial, pid=os.getpid(), start="1")
    else:
        trial.mkdir()
        (trial / lock.LOCK_FILE).write_text("")
        os.utime(trial / lock.LOCK_FILE, (0, 0))  # long past the grace of a lock being written
    lock.check(trial)  # stale: no error
    warnings: list[str] = []
    with lock.TrialLock(trial, warn=warnings.append) as held:
        assert json.loads(held.path.read_text())["token"] == held.token
    assert len(warnings) == 1 and "stale lock" in warnings[0]
    assert os.listdir(trial) == []  # nothing left behind (no LOCK, no LOCK.stale.*)


def test_lock_on_another_host_is_refused(tmp_path):
    _write_lock(tmp_path, pid=1, host="elsewhere.example")
    with pytest.raises(lock.LockError, match="elsewhere.example.*another host"):
        lock.TrialLock(tmp_path).acquire()


def test_launcher_refuses_a_trial_held_by_a_live_process(tmp_path):
    config = srl_vic.get_config("smoke")
    trial = tmp_path / "runs" / config.name / "seed_0"
    identity.prepare_trial(config, str(trial))  # an unfinished trial: the launcher would resume it
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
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
