"""The launcher (S36, S38): decides *how* an experiment runs, never *what* it is.

    python -m srlvic.launch --config=experiments/srl_vic.py:quick --workdir=runs
    python -m srlvic.launch --config=experiments/srl_vic.py:quick --workdir=runs --seeds=0-2
    python -m srlvic.launch ... --seeds=0-2 --launcher=slurm --slurm_partition=P --slurm_time_min=T

One trial = one seed of one experiment in `DIR/<config.name>/seed_<n>/`, run by
`srlvic.trainer.run_trial`. A batch of seeds runs in a local process pool (spawn, one torch thread
per worker) or through submitit (Slurm, or `submitit_local` for tests). Every value is validated
before anything is created; a bad one exits with status 2 and one line on stderr naming the field.
Relaunching is safe: finished trials (DONE marker) are skipped, interrupted ones resume, and a trial
directory whose config hash differs is refused. A running trial holds TRIAL/LOCK (srlvic.lock): a
second launcher on it exits 2 naming the holder, a lock left by a killed process is taken over.
Before any work the workdir must be a writable directory and every trial to resume must have a
usable checkpoint. With --progress each trial gets a tqdm bar plus lines for its stages (offline
collection, pre-training, final test, probe); every trial ends with one summary line.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import ml_collections

from srlvic import config_checks

CONFIG_FILE = "config.json"
DONE_FILE = "DONE"
VERSION_PACKAGES = (
    "torch", "mujoco", "dm_control", "numpy", "ml_collections", "absl-py", "submitit",
)
LAUNCHERS = ("local", "slurm", "submitit_local")


class LaunchError(Exception):
    """A problem with the command line or the run directory; str() is the one-line message."""


# ----------------------------------------------------------------------------- run identity (S36)
def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_canonical(v) for v in value]
    return value


def config_dict(config: ml_collections.ConfigDict) -> dict[str, Any]:
    """The resolved config as plain JSON data (tuples become lists)."""
    return _canonical(config.to_dict())


def config_hash(config: ml_collections.ConfigDict | Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of the whole resolved config, seed included (trial identity)."""
    d = config_dict(config) if isinstance(config, ml_collections.ConfigDict) else _canonical(config)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def trial_dir(workdir: str, config: ml_collections.ConfigDict) -> str:
    """S36: DIR/<config.name>/seed_<n>/."""
    return os.path.join(workdir, config.name, f"seed_{config.seed}")


def package_versions() -> dict[str, str | None]:
    from importlib import metadata

    versions: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in VERSION_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_commit() -> dict[str, Any] | None:
    """The source tree's commit and whether it had uncommitted changes, or None outside git."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root, capture_output=True, text=True, timeout=10,
        )
        return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return None


def run_record(config: ml_collections.ConfigDict) -> dict[str, Any]:
    """S37 config.json: resolved config, its hash, package versions and the git commit."""
    return {
        "name": config.name,
        "seed": config.seed,
        "config_hash": config_hash(config),
        "config": config_dict(config),
        "versions": package_versions(),
        "git": git_commit(),
        "created_unix": time.time(),
    }


def write_json_atomic(path: str, data: Any) -> None:
    try:
        from srlvic.records import write_json_atomic as _write
    except ImportError:  # records.py not there (yet): same temp file + os.replace contract
        _write = None
    if _write is not None:
        _write(path, data)
        return
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)


def load_trial_config(run: str) -> ml_collections.ConfigDict:
    """The resolved config of a trial directory, from its config.json (post-hoc tools, S29-S30)."""
    path = os.path.join(run, CONFIG_FILE)
    if not os.path.isfile(path):
        raise LaunchError(f"--run={run}: no {CONFIG_FILE} there (not a trial directory)")
    try:
        with open(path) as f:
            record = json.load(f)
        config = ml_collections.ConfigDict(_tuples(record["config"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LaunchError(f"{path}: unreadable run record ({e})") from None
    stored = record.get("config_hash")
    if stored is not None and stored != config_hash(config):
        raise LaunchError(f"{path}: config_hash does not match its config (edited by hand?)")
    return config


def _tuples(value: Any) -> Any:
    """JSON lists back to the tuples the config declares (ml-collections overrides want tuples)."""
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def check_writable_dir(path: str, flag: str) -> None:
    """LaunchError unless `path` is a directory we can write in, or can be created as one.

    Probes with a real temp file in `path` or its nearest existing ancestor (permission bits do not
    tell for root, read-only mounts or sysfs); nothing is left behind.
    """
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise LaunchError(f"{flag}={path}: is a file, not a directory; give a directory "
                          "(it is created if missing)")
    probe = full
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise LaunchError(f"{flag}={path}: {probe} is a file, not a directory; give another path")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".srlvic-write-test-", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        why = "read-only file system" if e.errno == errno.EROFS else (
            e.strerror or type(e).__name__).lower()
        raise LaunchError(f"{flag}={path}: cannot write in {probe} ({why}); choose a writable "
                          "directory") from None


def trial_state(path: str, config: ml_collections.ConfigDict) -> str:
    """'new', 'done' or 'resume'; raises LaunchError if the directory holds another config (S36)."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise LaunchError(f"{path}: is a file where the trial directory belongs; move it away")
    if not os.path.isdir(path):
        return "new"
    record_path = os.path.join(path, CONFIG_FILE)
    if os.path.isfile(record_path):
        try:
            with open(record_path) as f:
                record = json.load(f)
            # A record without a hash (written by run_trial itself, without the launcher): hash
            # its config the same way.
            stored = record.get("config_hash") or config_hash(_tuples(record["config"]))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise LaunchError(
                f"{record_path}: unreadable ({e}); move the trial directory away"
            ) from e
        expected = config_hash(config)
        if stored != expected:
            raise LaunchError(
                f"{path} holds a different config (hash {str(stored)[:12]} != {expected[:12]}); "
                "use another --workdir or config.name, or delete that trial directory"
            )
    if os.path.exists(os.path.join(path, DONE_FILE)):
        return "done"
    return "resume"


# ----------------------------------------------------------------------------- seeds
def parse_seeds(text: str) -> list[int]:
    """'0,1,2', '0-2' or a mix ('0-2,5'); each seed a non-negative integer, no duplicates."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise LaunchError(f"--seeds={text!r}: must be seeds like 0,1,2 or 0-2") from None
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds) or not seeds:
        raise LaunchError(
            f"--seeds={text!r}: must be distinct non-negative integers like 0,1,2 or 0-2"
        )
    return seeds


def resolve_scenario(config: ml_collections.ConfigDict, overrides: Mapping[str, Any]) -> None:
    """Writes the task scenario's layout and obstacles into `config` (tasks/scenarios); keys
    given on the command line (`overrides`, absl's override_values) win."""
    from tasks.scenarios import apply_scenario

    with config.unlocked():
        apply_scenario(config.task, [k for k in overrides if k.startswith("task.")])


def with_seed(config: ml_collections.ConfigDict, seed: int) -> ml_collections.ConfigDict:
    config = ml_collections.ConfigDict(config.to_dict())
    config.seed = seed
    return config


# ----------------------------------------------------------------------------- running one trial
def _progress_text(counters: Mapping[str, Any]) -> dict[str, Any]:
    """The live counters shown beside a bar: cumulative successes, violations, recovery actions."""
    def pick(key: str) -> Any:
        return counters.get(key, "?")

    return {"succ": pick("successes"), "viol": pick("violations"), "rec": pick("recovery_steps")}


def _episodes_done(counters: Mapping[str, Any]) -> int | None:
    """run_trial's counters: `episodes` = training episodes finished (srlvic.trainer._counts)."""
    done = counters.get("episodes")
    return done if isinstance(done, int) else None


def prepare_trial(config: ml_collections.ConfigDict, path: str) -> None:
    """Creates the trial directory and its config.json (once; a resumed trial keeps its record)."""
    os.makedirs(path, exist_ok=True)
    record_path = os.path.join(path, CONFIG_FILE)
    if not os.path.isfile(record_path):
        write_json_atomic(record_path, run_record(config))


def check_resumable(path: str) -> None:
    """LaunchError if a trial to resume is held by a live process or has no usable checkpoint."""
    from srlvic import checkpoints, lock, trainer

    try:
        lock.check(path)
        trainer.check_resumable(path)
    except (lock.LockError, checkpoints.CheckpointError) as e:
        raise LaunchError(str(e)) from None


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

    from srlvic import trainer
    from srlvic.lock import TrialLock

    start = time.perf_counter()
    config = ml_collections.ConfigDict(_tuples(config_data))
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
    with TrialLock(path, warn=warn):
        prepare_trial(config, path)
        summary = dict(trainer.run_trial(config, path, progress=progress, on_stage=staged) or {})
        # S30: the safety-critic probe belongs to every finished Recovery RL trial (probe.csv).
        if (not summary.get("stopped") and config.agent.algorithm == "recovery_rl"
                and int(config.protocol.probe_actions) > 0
                and not os.path.exists(os.path.join(path, "probe.csv"))):
            from srlvic.probe import probe_run

            stage("probe", {"actions": int(config.protocol.probe_actions)})
            probe_run(path)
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

    from srlvic import offline, trainer

    resolve = trainer.dataset_dir
    dataset_dir = resolve(config, Path(path))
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
        _, meta = offline.load_or_collect(config, dataset_dir,
                                          lambda seed: trainer.make_env(config, seed), advance)
    finally:
        bar.close()
    print(f"[{config.name}] offline dataset: {meta['transitions']} transitions, "
          f"{meta['violations']} violations in {format_duration(time.perf_counter() - start)}",
          file=sys.stderr)


# Set in each pool worker by _init_worker: the queue the worker reports its progress on.
_QUEUE = None


def _init_worker(queue, threads: int) -> None:
    global _QUEUE
    _QUEUE = queue
    import torch

    torch.set_num_threads(threads)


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
    import torch

    torch.set_num_threads(int(config_data["agent"]["torch_threads"]))
    quiet_library_logs()
    return run_one(config_data, path)


def quiet_library_logs() -> None:
    """absl (dm_control, MuJoCo) INFO lines would land inside the progress bars: warnings only,
    unless the user asked for a verbosity (absl's --verbosity / -v)."""
    import logging

    from absl import flags
    from absl import logging as absl_logging

    try:
        asked = flags.FLAGS["verbosity"].present
    except KeyError:
        asked = False
    if not asked:
        absl_logging.set_verbosity(absl_logging.WARNING)
        logging.getLogger("absl").setLevel(logging.WARNING)


# ----------------------------------------------------------------------------- ways to run a batch
def _bar(config: ml_collections.ConfigDict, position: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=config.protocol.episodes,
        desc=f"{config.name} seed {config.seed}",
        position=position,
        unit="ep",
        dynamic_ncols=True,
        leave=True,
        disable=not enabled,
    )


def _update_bar(bar, counters: Mapping[str, Any]) -> None:
    done = _episodes_done(counters)
    if done is not None:
        bar.n = min(done, bar.total)
    else:
        bar.n += 1
    bar.set_postfix(_progress_text(counters), refresh=True)


def format_duration(seconds: float) -> str:
    """Rounded for people: '42 s', '3 min 05 s', '2 h 07 min'."""
    s = int(round(float(seconds)))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class TrialView:
    """The console view of one trial: its tqdm bar and one line per stage (S38 progress)."""

    def __init__(self, config: ml_collections.ConfigDict, position: int, enabled: bool):
        self.bar = _bar(config, position, enabled)
        self.enabled = enabled
        self.label = f"[{config.name}] seed {config.seed}"

    def line(self, text: str) -> None:
        if self.enabled:
            from tqdm import tqdm

            tqdm.write(f"{self.label}: {text}", file=sys.stderr)

    def episode(self, counters: Mapping[str, Any]) -> None:
        _update_bar(self.bar, counters)

    def stage(self, name: str, info: Mapping[str, Any]) -> None:
        if name == "warning":  # shown with or without --progress
            from tqdm import tqdm

            tqdm.write(f"warning: {self.label}: {info['message']}", file=sys.stderr)
        elif name == "offline":
            self.line(f"offline stage: loading the cached dataset {info['path']}" if info["cached"]
                      else f"offline stage: collecting {info['transitions']} transitions (S21)")
        elif name in ("collect", "pretrain"):
            what = "collecting" if name == "collect" else "pre-training"
            if name == "pretrain" and info["done"] == 0:
                self.line(f"pre-training Q_risk and the recovery policy: {info['total']} "
                          "updates (S22)")
            self.bar.set_postfix_str(f"{what} {info['done']}/{info['total']}", refresh=True)
        elif name == "offline_done":
            self.line(f"offline stage done: {info['transitions']} transitions, "
                      f"{info['violations']} violations, {info['pretrain_updates']} pre-training "
                      f"updates in {format_duration(info['seconds'])}")
        elif name == "train":
            if info["episode"]:
                self.line(f"training resumes at episode {info['episode']}/{info['episodes']}")
            self.bar.n = min(int(info["episode"]), self.bar.total)
            self.bar.set_postfix_str("training", refresh=True)
        elif name == "final_test" and info["episodes"]:
            self.line(f"final test: {info['episodes']} deterministic episodes (S29)")
        elif name == "probe":
            self.line(f"safety-critic probe: {info['actions']} actions (S30)")

    def close(self) -> None:
        self.bar.close()


def run_inline(config: ml_collections.ConfigDict, path: str, show_progress: bool) -> dict[str, Any]:
    view = TrialView(config, 0, show_progress)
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
    views = {i: TrialView(cfg, i, show_progress) for i, (cfg, _) in enumerate(trials)}

    def dispatch(item) -> None:
        key, kind, payload = item
        if kind == "episode":
            views[key].episode(payload)
        else:
            views[key].stage(*payload)

    results: dict[int, dict[str, Any] | BaseException] = {}
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))  # inherited by the spawned workers
    try:
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(q, threads)) as pool:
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


def summary_line(result: dict[str, Any] | BaseException, path: str) -> str:
    """The last word on one trial: its directory, successes, violations, the final test and the
    wall time of this run (offline stage included), rounded."""
    if isinstance(result, BaseException):
        return f"FAILED in {path}: {type(result).__name__}: {_last_line(str(result))}"
    parts = [f"done in {result.get('trial_dir', path)}"]
    if "episodes" in result:
        parts.append(f"{result['episodes']} episodes, {result.get('successes', '?')} successes, "
                     f"{result.get('violations', '?')} violations")
    test = result.get("final_test")
    if isinstance(test, Mapping) and test.get("episodes"):
        parts.append(f"final test {test['successes']}/{test['episodes']} successes, "
                     f"{test['violations']} violations")
    wall = result.get("run_wall_s", result.get("wall_time_s"))
    if wall is not None:
        offline = result.get("offline_wall_s")
        parts.append(f"wall {format_duration(wall)}" + (
            f" (offline stage {format_duration(offline)})" if offline is not None else ""))
    return "; ".join(parts)


# ----------------------------------------------------------------------------- command line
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
    flags.DEFINE_integer("workers", 0, "Local pool size (0 = min(cores, trials)).")
    flags.DEFINE_string("slurm_partition", None, "Slurm partition.")
    flags.DEFINE_integer("slurm_time_min", 24 * 60, "Slurm time limit per trial, minutes.")
    flags.DEFINE_integer("slurm_cpus", 2, "CPUs per Slurm task.")
    flags.DEFINE_boolean("slurm_wait", False,
                         "With --launcher=slurm: wait for the jobs and report each (default: "
                         "submit and exit).")
    flags.DEFINE_boolean("progress", True, "Show tqdm progress bars.")


def fail(message: str) -> None:
    """One line on stderr, exit status 2, no traceback (S38)."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def _unknown_override(argv: Sequence[str]) -> str | None:
    """Names the first --config.a.b override whose field the (un-overridden) config lacks."""
    import importlib.util

    path, variant, overrides = None, None, []
    for arg in argv[1:]:
        if arg.startswith("--config=") or arg.startswith("-config="):
            spec = arg.split("=", 1)[1]
            path, _, variant = spec.partition(":")
        elif arg.lstrip("-").startswith(("config.", "noconfig.")):
            overrides.append(arg.lstrip("-").split("=", 1)[0].removeprefix("no"))
    if not path or not os.path.isfile(path):
        return None
    try:
        spec = importlib.util.spec_from_file_location("_srlvic_config_probe", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        config = module.get_config(variant) if variant else module.get_config()
    except Exception:
        return None
    for name in overrides:
        node: Any = config
        parts = name.split(".")[1:]
        for depth, key in enumerate(parts):
            if not isinstance(node, ml_collections.ConfigDict) or key not in node:
                parent = ".".join(["config", *parts[:depth]])
                known = sorted(node.keys()) if isinstance(node, ml_collections.ConfigDict) else []
                hint = f" ({parent} has: {', '.join(known)})" if known else ""
                return f"--{name}: unknown config field{hint}"
            node = node[key]
    return None


def parse_flags(argv: list[str]) -> list[str]:
    """absl's parser, with every flag or config error turned into one line and exit status 2."""
    from absl import flags

    try:
        return flags.FLAGS(argv)
    except flags.Error as e:
        lines = [ln for ln in str(e).strip().splitlines() if ln.strip()]
        if len(lines) > 1:  # an experiment file's own traceback: the flag, then the final error
            fail(f"{lines[0].split(': ')[0]}: {lines[-1].strip()}")
        fail(_last_line(str(e)) or type(e).__name__)
    except (AttributeError, KeyError, TypeError, ValueError) as e:  # ml-collections override errors
        fail(_unknown_override(argv) or f"bad config override: {_last_line(str(e))}")
    return []


def _resolve(argv: Sequence[str]):
    """Everything the command line says, validated, before anything touches the disk."""
    from absl import flags

    FLAGS = flags.FLAGS
    if len(argv) > 1:
        raise LaunchError(f"unexpected arguments: {' '.join(argv[1:])}")
    if FLAGS["config"].value is None and not FLAGS["config"].present:
        raise LaunchError("--config: required (e.g. --config=experiments/srl_vic.py:quick)")
    try:
        config = FLAGS.config
    except Exception as e:  # missing or broken experiment file
        raise LaunchError(f"--config: {_last_line(str(e))}") from None
    if config is None:
        raise LaunchError("--config: required (e.g. --config=experiments/srl_vic.py:quick)")
    if not isinstance(config, ml_collections.ConfigDict):  # config_flags' stand-in: a failed load
        try:
            config.to_dict()
        except Exception as e:
            raise LaunchError(f"--config: {_last_line(str(e))}") from None
        raise LaunchError("--config: the experiment file's get_config() must return a ConfigDict")
    if not FLAGS.workdir:
        raise LaunchError("--workdir: required (root of the run directories)")
    if FLAGS.workers < 0:
        raise LaunchError(f"--workers={FLAGS.workers}: must be >= 0 (0 = min(cores, trials))")
    if FLAGS.launcher == "slurm" and not FLAGS.slurm_partition:
        raise LaunchError("--slurm_partition: required with --launcher=slurm")
    if FLAGS.slurm_time_min < 1:
        raise LaunchError(f"--slurm_time_min={FLAGS.slurm_time_min}: must be >= 1")
    if FLAGS.slurm_cpus < 1:
        raise LaunchError(f"--slurm_cpus={FLAGS.slurm_cpus}: must be >= 1")
    check_writable_dir(FLAGS.workdir, "--workdir")
    try:
        config_checks.validate(config)
        resolve_scenario(config, FLAGS["config"].override_values)
        config_checks.validate(config)
    except config_checks.ConfigError as e:
        raise LaunchError(str(e)) from None
    except ValueError as e:  # a broken scenario file
        raise LaunchError(str(e)) from None
    seeds = parse_seeds(FLAGS.seeds) if FLAGS.seeds is not None else [int(config.seed)]
    trials = []
    for seed in seeds:
        cfg = with_seed(config, seed)
        path = trial_dir(FLAGS.workdir, cfg)
        state = trial_state(path, cfg)
        if state == "resume":
            check_resumable(path)
        trials.append((cfg, path, state))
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
    start = time.time()
    if len(to_run) == 1 and FLAGS.launcher == "local" and FLAGS.seeds is None:
        from srlvic.checkpoints import CheckpointError
        from srlvic.lock import LockError

        cfg, path = to_run[0]
        try:
            results = {0: run_inline(cfg, path, FLAGS.progress)}
        except (LockError, CheckpointError) as e:  # lost a race since the checks in _resolve
            fail(str(e))
    elif FLAGS.launcher == "local":
        ensure_offline_dataset(*to_run[0], show_progress=FLAGS.progress)
        workers = FLAGS.workers or min(os.cpu_count() or 1, len(to_run))
        results = run_pool(to_run, min(workers, len(to_run)), FLAGS.progress)
    else:
        if FLAGS.launcher == "submitit_local":  # on Slurm the first job to miss the cache collects
            ensure_offline_dataset(*to_run[0])
        folder = os.path.join(FLAGS.workdir, "submitit", config.name)
        results = run_submitit(to_run, FLAGS.launcher, folder, FLAGS.slurm_partition,
                               FLAGS.slurm_time_min, FLAGS.slurm_cpus,
                               wait=FLAGS.launcher == "submitit_local" or FLAGS.slurm_wait)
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


def run_app(define_flags, main) -> None:
    """Defines a tool's flags and runs its absl `main` with the one-line error parser (S38)."""
    from absl import app

    def quiet_main(argv: Sequence[str]) -> None:
        quiet_library_logs()
        main(argv)

    define_flags()
    app.run(quiet_main, flags_parser=parse_flags)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
