"""Stopping, orphans, concurrent studies, a full disk and DONE after the probe (D-REL-1..5): real
signals to real launcher processes on `:smoke` trials (200 offline transitions, so the data are
collected in seconds), real files; the orphan tests check that no descendant of a killed launcher
is left running."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ["--config=experiments/srl_vic.py:smoke", "--config.offline.transitions=200"]


def _cmd(workdir: Path, *args: str, module: str = "srlvic.launch") -> list[str]:
    extra = [] if module != "srlvic.launch" else [
        *SMOKE, f"--config.offline.dataset_dir={workdir.parent / 'datasets'}"]
    return [sys.executable, "-m", module, f"--workdir={workdir}", *extra, *args]


def _default_signals() -> None:
    """The launcher as started from a terminal: SIGINT and SIGTERM at their defaults. A test run
    started in the background of a non-interactive shell inherits SIGINT ignored, and a process
    started with SIGINT ignored keeps it so (srlvic.run.interrupt.install, as Python does)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    with open(log, "w") as err:  # a file, not a pipe: the launcher never blocks on it
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT,
                                start_new_session=True, preexec_fn=_default_signals)


def _children() -> dict[int, int]:
    """pid -> parent pid of every process."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            out[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    return out


def _descendants(pid: int) -> set[int]:
    parents, found, todo = _children(), set(), [pid]
    while todo:
        p = todo.pop()
        for child, parent in parents.items():
            if parent == p and child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def _wait_for_episode(proc: subprocess.Popen, trial_dirs, log: Path, timeout: float = 400):
    """Until one of `trial_dirs` has a recorded episode; collects the launcher's descendants."""
    seen: set[int] = set()
    deadline = time.time() + timeout
    while not any(len((d / "episodes.csv").read_text().splitlines()) > 1
                  for d in trial_dirs if (d / "episodes.csv").exists()):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.time() < deadline, "no episode recorded in time"
        seen |= _descendants(proc.pid)
        time.sleep(0.2)
    return seen | _descendants(proc.pid)


def _locks(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*LOCK*"))


def _gone_within(pids: set[int], seconds: float) -> set[int]:
    deadline = time.time() + seconds
    while _alive(pids) and time.time() < deadline:
        time.sleep(0.2)
    return _alive(pids)


@pytest.mark.slow
def test_sigint_to_the_group_stops_a_batch_and_it_resumes(tmp_path):
    """Ctrl-C (SIGINT to the process group): no queued trial starts, the running ones stop with
    their locks released, one line says so, exit 130; the relaunch finishes every seed."""
    workdir, log = tmp_path / "runs", tmp_path / "a.log"
    cmd = _cmd(workdir, "--seeds=0-3", "--workers=2", "--config.protocol.episodes=6",
               "--noprogress")
    proc = _start(cmd, log)
    trials = [workdir / "srl_vic-smoke" / f"seed_{s}" for s in range(4)]
    pids = _wait_for_episode(proc, trials[:2], log)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=90) == 130, log.read_text()[-3000:]
    err = log.read_text()
    assert "Traceback" not in err, err[-3000:]
    last = err.strip().splitlines()[-1]
    assert last == ("stopped by SIGINT: 2 running trial(s) stopped (srl_vic-smoke seed 0, "
                    "srl_vic-smoke seed 1), 2 not started, 0 finished; relaunch the same command "
                    "to resume (finished trials are skipped, stopped ones resume from their last "
                    "checkpoint)"), last
    assert not trials[2].exists() and not trials[3].exists()  # never started
    assert _locks(workdir) == []
    assert _gone_within(pids, 10) == set()
    assert "interrupted by SIGTERM" in (trials[0] / "log.txt").read_text()
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert again.returncode == 0, again.stderr[-3000:]
    assert all((t / "DONE").exists() and (t / "probe.csv").exists() for t in trials)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_single_trial_with_one_line(tmp_path, sig):
    workdir, log = tmp_path / "runs", tmp_path / "a.log"
    proc = _start(_cmd(workdir, "--config.protocol.episodes=20", "--noprogress"), log)
    trial = workdir / "srl_vic-smoke" / "seed_0"
    _wait_for_episode(proc, [trial], log)
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == 128 + sig, log.read_text()[-3000:]
    lines = [ln for ln in log.read_text().splitlines() if ln.strip()]
    name = signal.Signals(sig).name
    assert lines[-1] == (f"[srl_vic-smoke] seed 0: interrupted by {name}, stopped in {trial} "
                         "(LOCK released); relaunch the same command to resume from its last "
                         "checkpoint"), lines
    assert not any("Traceback" in ln for ln in lines)
    assert not (trial / "LOCK").exists() and not (trial / "DONE").exists()
    assert f"WARNING srlvic.launchers: interrupted by {name}" in (trial / "log.txt").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["local", "submitit_local"])
def test_no_worker_outlives_a_killed_launcher(tmp_path, launcher):
    workdir, log = tmp_path / "runs", tmp_path / "a.log"
    proc = _start(_cmd(workdir, "--seeds=0-1", "--workers=2", f"--launcher={launcher}",
                       "--config.protocol.episodes=30", "--noprogress"), log)
    trials = [workdir / "srl_vic-smoke" / f"seed_{s}" for s in range(2)]
    pids = _wait_for_episode(proc, trials, log)
    assert len(_alive(pids)) >= 2, pids  # the workers (and submitit's controllers)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert _gone_within(pids, 30) == set(), [
        Path(f"/proc/{p}/cmdline").read_text() for p in _alive(pids)]
    assert not [p for p in _locks(workdir) if p.name == "LOCK"]  # trial locks released


@pytest.mark.slow
def test_a_second_study_exits_2_naming_the_first_and_sigterm_stops_it(tmp_path):
    study = tmp_path / "s.py"
    study.write_text(
        "def get_study(variant=None):\n"
        "    return {'name': 'two', 'experiments': ['srl_vic'], 'variant': 'smoke',\n"
        "            'seeds': '0-2', 'overrides': {'protocol.episodes': 20,\n"
        "            'offline.transitions': 200}}\n")
    workdir, log = tmp_path / "runs", tmp_path / "a.log"
    cmd = _cmd(workdir, f"--study={study}", "--workers=2", "--noprogress", "--noreport",
               module="srlvic.study")
    first = _start(cmd, log)
    trials = [workdir / "srl_vic-smoke" / f"seed_{s}" for s in range(3)]
    pids = _wait_for_episode(first, trials[:2], log)
    start = time.time()
    second = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
    lines = [ln for ln in second.stderr.splitlines() if ln.strip()]
    assert second.returncode == 2 and len(lines) == 1, second.stderr[-3000:]
    assert lines[0].startswith(f"error: {workdir} is in use by study two, pid {first.pid} on ")
    assert time.time() - start < 60
    first.send_signal(signal.SIGTERM)  # the study process only, not its group
    assert first.wait(timeout=90) == 143, log.read_text()[-3000:]
    last = log.read_text().strip().splitlines()[-1]
    assert last.startswith("[study two] stopped by SIGTERM: 2 running trial(s) stopped "
                           "(srl_vic-smoke seed 0, srl_vic-smoke seed 1), 1 not started"), last
    assert _gone_within(pids, 10) == set() and _locks(workdir) == []


def _unshare_works() -> bool:
    try:
        return subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs "
                               "/tmp"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


@pytest.mark.slow
@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -rm and a tmpfs mount")
def test_a_full_disk_is_one_line_exit_2_and_the_trial_resumes(tmp_path):
    """A 400 kB tmpfs (in a private mount namespace) holds the first checkpoint, not the second:
    one line naming the checkpoint and the space to free, exit 2; with room, the same command
    resumes and finishes."""
    disk = tmp_path / "disk"
    disk.mkdir()
    cmd = " ".join(_cmd(disk / "runs", "--noprogress"))
    script = (f"mount -t tmpfs -o size=400k tmpfs {disk} && {cmd}; echo rc=$?; "
              f"mount -o remount,size=64m {disk} && {cmd}; echo rc=$?; "
              f"ls {disk}/runs/srl_vic-smoke/seed_0")
    out = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True,
                         text=True, cwd=ROOT, timeout=900)
    assert out.stdout.count("rc=") == 2, out.stdout + out.stderr[-3000:]
    first, second = out.stdout.split("rc=")[1:]
    assert first.startswith("2") and second.startswith("0"), out.stdout + out.stderr[-3000:]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    trial = disk / "runs" / "srl_vic-smoke" / "seed_0"
    assert len(errors) == 1 and errors[0].startswith(
        f"error: no space left on device writing {trial}/checkpoints/latest.pt: it needs "), errors
    assert "free at least" in errors[0] and "Traceback" not in out.stderr
    assert "DONE" in second and "probe.csv" in second


@pytest.mark.slow
def test_done_is_written_after_the_probe_and_a_trial_without_probe_resumes(tmp_path):
    """Stopped while its probe runs, a trial has no DONE and resumes to write probe and DONE; a
    finished trial without probe.csv resumes to write it."""
    workdir = tmp_path / "runs"
    cmd = _cmd(workdir, "--config.protocol.probe_actions=300", "--progress")
    trial = workdir / "srl_vic-smoke" / "seed_0"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    try:
        for line in proc.stderr:
            if "safety-critic probe: 300 " in line:  # the stage line, whatever its tail
                os.kill(proc.pid, signal.SIGSTOP)
                break
        else:
            pytest.fail("no probe stage line")
        assert not (trial / "DONE").exists() and not (trial / "probe.csv").exists()
    finally:
        proc.kill()
        proc.wait(timeout=60)
        proc.stderr.close()
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (trial / "DONE").exists() and len((trial / "probe.csv").read_text().splitlines()) == 301
    probe = (trial / "probe.csv").read_text()
    (trial / "probe.csv").unlink()  # as a trial finished before the probe came first
    third = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert third.returncode == 0, third.stderr[-3000:]
    assert f"resuming {trial}" in third.stderr and "safety-critic probe" in third.stderr
    assert (trial / "probe.csv").read_text() == probe
