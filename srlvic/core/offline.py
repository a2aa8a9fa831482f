"""Scripted offline data (S21) and pre-training of Q_risk and the recovery policy (S22): the dataset
cache, the pre-training loop and a new trial's offline stage (`offline_stage`).

The dataset is the scripted moves of `tasks.scripted_moves`: no reward, no task demonstration.
Observations are stored raw (environment units); the agent scales them when they enter its buffers,
so a change of observation scale never invalidates a dataset. A dataset is identified by the hash of
its collection config (task + controller + the collection keys of `offline`) and cached under
`offline.dataset_dir`, so every seed and every experiment with the same collection config reuses it.

A task on the generated family (`task.layout=gen:*`) draws a new maze, and so compiles a new model,
at every reset; with one move per reset that is one compile per transition. With
`offline.family_layouts = K > 0` its offline data come instead from K generated layouts drawn from
the dataset's seed, the transitions split equally between them and each model compiled once
(D-GEN-9).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from analysis import confighash
from srlvic.core import records, rollout
from srlvic.core.compiling import compile_done, compile_starts, risk_key
from srlvic.core.obs import ObsScaler
from tasks.demonstrations import demonstrations
from tasks.generate_layout import FAMILY
from tasks.reward import transition_reward
from tasks.scripted_moves import collect, split_counts

log = logging.getLogger("srlvic.offline")  # the name log.txt records (D-ARCH-8)

# The keys of config.offline that change what is collected (pre-training and caching keys do not).
COLLECTION_KEYS = ("transitions", "num_points", "point_noise", "moves_per_reset", "seed")
# Collection keys that only matter on the generated family (kept out of every other hash, so the
# datasets of the named layouts keep their names).
FAMILY_COLLECTION_KEYS = ("family_layouts",)
# Collection keys of the contact and ball starts (D-SAFE-4), in the hash only when either share is
# > 0, so datasets collected before they existed keep their names.
CONTACT_COLLECTION_KEYS = ("ball_starts", "contact_starts", "contact_forces")
# Collection keys of the follower demonstrations (D-LEARN-5), in the hash only when
# demo_episodes > 0; their transitions carry the point index num_points + 2.
DEMO_COLLECTION_KEYS = ("demo_episodes", "demo_dp", "demo_stiffness")

# Task keys that only shape the reward (the scripted data stores no reward: the S7 variants share
# one dataset) or only the training env (D-START-2, D-LEARN-10: the collection never uses them;
# train_start_s, older, stays in the hash so that existing datasets keep their keys).
TASK_KEYS_NOT_COLLECTED = ("reward", "c_pos", "c_progress", "r_col", "r_ent", "r_goal",
                           "demo_start_fraction", "demo_start_actions", "demo_start_k",
                           "demo_start_dp", "train_ball_mass_from", "train_ball_mass_steps")


def _plain(value: Any) -> Any:
    if hasattr(value, "to_dict"):
        value = value.to_dict()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def collection_config(config) -> dict:
    """The part of a resolved config that determines the offline dataset (S21)."""
    # family_layouts = 0 collects as before the key existed (a new maze per reset): same hash.
    pooled = config.task.layout == FAMILY and int(config.offline.family_layouts) > 0
    keys = COLLECTION_KEYS + (FAMILY_COLLECTION_KEYS if pooled else ())
    o = config.offline
    if float(o.get("ball_starts", 0.0)) > 0 or float(o.get("contact_starts", 0.0)) > 0:
        keys += CONTACT_COLLECTION_KEYS
    if int(o.get("demo_episodes", 0)) > 0:
        keys += DEMO_COLLECTION_KEYS
    return {
        "task": {k: v for k, v in _plain(config.task).items() if k not in TASK_KEYS_NOT_COLLECTED},
        "controller": _plain(config.controller),
        "offline": {k: _plain(config.offline[k]) for k in keys},
    }


def family_layouts(config) -> list[str] | None:
    """gen:* with offline.family_layouts = K > 0: the K layouts its offline data may come from
    (gen:<seed>, seeds drawn from offline.seed's own stream); None otherwise (D-GEN-9)."""
    k = int(config.offline.family_layouts)
    if config.task.layout != FAMILY or k == 0:
        return None
    seeds = np.random.default_rng([int(config.offline.seed), 2]).integers(2**31 - 1, size=k)
    return [f"gen:{int(s)}" for s in seeds]


def _collect_on(config, make_env, rng, on_progress, counts=None, env_seed=None):
    env = make_env(config, int(config.offline.seed) if env_seed is None else env_seed)
    try:
        data = collect(env, config.offline, rng, on_progress, counts=counts)
        if int(config.offline.get("demo_episodes", 0)) > 0:  # D-LEARN-5, after the moves
            demos = demonstrations(env, config.offline, rng, int(config.offline.num_points) + 2)
            data = {k: np.concatenate([data[k], demos[k]]) for k in data}
        return data
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()


def _collect(config, make_env, rng, on_progress) -> tuple[dict[str, np.ndarray], list[str] | None]:
    """The scripted data of `config`: on its own layout (gen:*: a new one per reset), or over the
    layouts of `family_layouts` in their order, one environment each (seed offline.seed + its
    index). The transitions are split equally over all (layout, point) pairs, layout by layout,
    so the point indices' totals differ by at most one; layouts left without any are skipped.
    Returns the data and the layouts that supplied it (None: the config's own layout)."""
    layouts = family_layouts(config)
    if layouts is None:
        return _collect_on(config, make_env, rng, on_progress), None
    total, points = int(config.offline.transitions), int(config.offline.num_points)
    pairs = split_counts(total, len(layouts) * points)
    parts, used, offset = [], [], 0
    for index, name in enumerate(layouts):
        counts = pairs[index * points:(index + 1) * points]
        if sum(counts) == 0:
            continue
        cfg = copy.deepcopy(config)
        with cfg.unlocked():
            cfg.task.layout = name
            cfg.offline.transitions = sum(counts)
        progress = None if on_progress is None else (
            lambda done, _n, base=offset: on_progress(base + done, total))
        parts.append(_collect_on(cfg, make_env, rng, progress, counts=counts,
                                 env_seed=int(config.offline.seed) + index))
        used.append(name)
        offset += sum(counts)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, used


def collection_hash(config) -> str:
    """The dataset key: the canonical hash of what the collection depends on, 16 hex digits."""
    return confighash.canonical_sha256(collection_config(config))[:16]


def dataset_paths(dataset_dir: str | os.PathLike, digest: str) -> tuple[Path, Path]:
    d = Path(dataset_dir)
    return d / f"offline_{digest}.npz", d / f"offline_{digest}.json"


def _save_npz(path: Path, data: Mapping[str, np.ndarray]) -> None:
    def write(f):
        buf = io.BytesIO()
        np.savez(buf, **data)
        f.write(buf.getvalue())

    records.write_atomic(path, write)


def load_dataset(path: str | os.PathLike) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


class DatasetError(ValueError):
    """A cached dataset that does not match its sidecar or cannot be read (one line)."""


def content_sha256(data: Mapping[str, np.ndarray]) -> str:
    """sha256 of the arrays (names, dtypes, shapes, bytes): equal for equal data, whatever the
    zip timestamps of the file (two workers may write the same dataset)."""
    h = hashlib.sha256()
    for key in sorted(data):
        arr = np.ascontiguousarray(data[key])
        h.update(f"{key}:{arr.dtype.str}:{arr.shape};".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def verified_dataset(npz: Path, sidecar: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(data, meta) of a cached dataset, checked against its sidecar: the content hash of the
    arrays (`sha256`; sidecars written before it existed have none) and the row count of every
    array (`transitions`). DatasetError naming the file and what to do (D-REL-7)."""
    fix = (f"delete {npz} and {sidecar.name} beside it and relaunch: the dataset is collected "
           "again")
    try:
        meta = json.loads(sidecar.read_text())
        rows = int(meta["transitions"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DatasetError(f"offline dataset sidecar {sidecar} is unreadable "
                           f"({type(e).__name__}); {fix}") from None
    try:
        data = load_dataset(npz)
    except Exception as e:  # zipfile.BadZipFile, EOFError, ValueError, OSError ...
        raise DatasetError(f"offline dataset {npz} is unreadable ({type(e).__name__}: "
                           f"{' '.join(str(e).split())[:80]}); {fix}") from None
    counts = {k: len(v) for k, v in data.items()}
    if "cost" not in data or set(counts.values()) != {rows}:
        raise DatasetError(f"offline dataset {npz} holds {counts.get('cost', 0)} transitions, "
                           f"its sidecar says {rows}; {fix}")
    if "sha256" in meta and content_sha256(data) != meta["sha256"]:
        raise DatasetError(f"offline dataset {npz} does not match the content hash in its "
                           f"sidecar (changed or replaced since it was collected); {fix}")
    return data, meta


def load_or_collect(
    config, dataset_dir: str | os.PathLike, make_env: Callable[[Any, int], Any],
    on_progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, np.ndarray], dict]:
    """The cached dataset for `config`'s collection config, collected (and cached) if missing.

    `make_env(config, seed)` builds the collection environment (`rollout.make_env`).

    Concurrency: two workers that miss the cache at once both collect the (identical, seeded)
    dataset and both rename a complete temp file onto the same name; the last rename wins and no
    reader sees a partial file. The sidecar is written after the npz, and a dataset counts as
    cached only when both exist. `on_progress(done, total)` follows a collection (see `collect`).
    """
    digest = collection_hash(config)
    npz, sidecar = dataset_paths(dataset_dir, digest)
    if npz.exists() and sidecar.exists():
        data, meta = verified_dataset(npz, sidecar)
        log.info("offline dataset %s reused (%d transitions, %d violations)", npz,
                 meta["transitions"], meta["violations"])
        return data, meta
    rng = np.random.default_rng(int(config.offline.seed))
    data, layouts = _collect(config, make_env, rng, on_progress)
    meta = {
        "hash": digest,
        "collection_config": collection_config(config),
        "transitions": int(len(data["cost"])),
        "violations": int(data["cost"].sum()),
        "terminals": int((data["mask"] == 0).sum()),
        "per_point": [
            int((data["point"] == i).sum()) for i in range(int(config.offline.num_points))
        ],
    }
    if layouts is not None:
        meta["layouts"] = layouts
    meta["sha256"] = content_sha256(data)  # checked on every reuse, with the rows (D-REL-7)
    meta.update(start_meta(data, int(config.offline.num_points)))
    _save_npz(npz, data)
    records.write_json_atomic(sidecar, meta)
    log.info("offline dataset %s collected (%d transitions, %d violations)", npz,
             meta["transitions"], meta["violations"])
    return data, meta


def pretrain(
    agents, constraint_buffer, updates: int, batch_size: int, log_every: int,
    rng: np.random.Generator, on_log: Callable[[dict], None] | None = None,
    on_stage: Callable[[str, dict], None] | None = None,
) -> list[dict]:
    """S22: `updates` steps of Q_risk + recovery policy on the constraint buffer (offline data).

    The task policy is random-init and only supplies a' for the Q_risk target (as Recovery RL).
    Returns the loss rows (update, q_risk_loss, recovery_loss) every `log_every` updates and at the
    last one; the `.item()` sync happens only on those.
    """
    from srlvic.agents import update_risk

    rows: list[dict] = []
    key, critic = risk_key(agents, batch_size), agents.safety_critic
    for u in range(1, int(updates) + 1):
        start = None if on_stage is None else compile_starts(key, critic.compile_after,
                                                             critic.opt, on_stage)
        info = update_risk(
            agents.safety_critic, agents.recovery_policy, agents.task_policy,
            constraint_buffer.sample(batch_size, rng),
        )
        compile_done(key, start, on_stage)
        if u % max(int(log_every), 1) == 0 or u == updates:
            row = {
                "update": u,
                "q_risk_loss": float(info["q_risk_loss"]),
                "recovery_loss": float(info["recovery_loss"]),
            }
            rows.append(row)
            if on_log is not None:
                on_log(row)
    return rows


def feeds_task_buffer(config) -> bool:
    """D-LEARN-1: whether the offline transitions also enter the task critic's batches."""
    return float(config.agent.get("offline_task_fraction", 0.0)) > 0.0


def task_rewards(data: Mapping[str, np.ndarray], env) -> np.ndarray:
    """D-LEARN-1: the S7 reward of every offline transition under the reward of `env`'s task
    (task.reward and its terms), recomputed from the recorded tip positions (obs[6:9] ->
    next_obs[6:9]) and violation flags (cost) by `tasks.reward`, the function the env's own reward
    comes from. mask = 0 (the move ended the episode) gates the goal and entrance terms. Recorded
    observations with observation noise (S33) give the reward of the observed states."""
    cfg, layout = env.task.cfg, env.layout
    offset = np.asarray(env.task.perturbation.base_offset, dtype=float)
    obs = np.asarray(data["obs"], dtype=np.float64)
    next_obs = np.asarray(data["next_obs"], dtype=np.float64)
    return np.array([
        transition_reward(cfg, cfg.reward, layout, obs[i, 6:9], next_obs[i, 6:9],
                          bool(data["cost"][i] > 0), terminal=bool(data["mask"][i] == 0),
                          offset=offset)[0]
        for i in range(len(obs))
    ], dtype=np.float32)


def task_transitions(data: Mapping[str, np.ndarray], env, scaler: ObsScaler) -> dict:
    """The offline dataset as task-buffer arrays (scaled obs, action, recomputed reward, mask)."""
    return {"obs": scaler(data["obs"]), "act": data["action"], "rew": task_rewards(data, env),
            "next_obs": scaler(data["next_obs"]), "mask": data["mask"]}


def dataset_dir(config, trial_dir: str | os.PathLike) -> Path:
    """offline.dataset_dir; relative = under the workdir (trial_dir is WORKDIR/name/seed_n)."""
    d = Path(os.path.expanduser(str(config.offline.dataset_dir)))
    return d if d.is_absolute() else Path(trial_dir).parent.parent / d


def offline_stage(
    config, trial_dir: Path, state, on_stage: Callable[[str, dict], None], env=None
) -> None:
    """S21 + S22 for a new trial: load (or collect) the cached dataset into the constraint buffer of
    `state` (a train_state.TrainState), pre-train on it (pretrain.csv), count it in the counters.
    With agent.offline_task_fraction > 0 (D-LEARN-1, Std_RL-VIC too) the dataset also becomes the
    task buffer's offline part, its rewards recomputed on `env` (the training env)."""
    a = config.agent
    recovery = state.constraint_buffer is not None
    updates = int(config.offline.pretrain_updates) if recovery else 0
    if updates > 0 and int(a.batch_size) > int(config.offline.transitions):
        # Checked before the (long) collection; config_checks refuses this config already.
        raise ValueError(
            f"config.agent.batch_size={a.batch_size}: must be <= offline.transitions="
            f"{config.offline.transitions} (the pre-training batches come from the offline data)"
        )
    t0 = time.perf_counter()
    directory = dataset_dir(config, trial_dir)
    npz, sidecar = dataset_paths(directory, collection_hash(config))
    cached = npz.exists() and sidecar.exists()
    total = int(config.offline.transitions)
    on_stage("offline", {"cached": cached, "transitions": total, "path": str(npz)})
    data, meta = load_or_collect(
        config, directory, rollout.make_env,
        on_progress=lambda done, n: on_stage("collect", {"done": done, "total": n}),
    )
    scaler = ObsScaler.from_agent(a)
    if recovery:
        state.constraint_buffer.extend({
            "obs": scaler(data["obs"]), "act": data["action"], "cost": data["cost"],
            "next_obs": scaler(data["next_obs"]), "mask": data["mask"],
        })
    if feeds_task_buffer(config):
        state.task_buffer.set_offline(task_transitions(data, env, scaler))
    state.counters.offline_transitions = int(meta["transitions"])
    state.counters.offline_violations = int(meta["violations"])
    log.info("offline: %d transitions, %d violations (dataset %s)", meta["transitions"],
             meta["violations"], meta["hash"])
    pre_rows = []
    if updates > 0:
        if not state.constraint_buffer.can_sample(int(a.batch_size)):
            raise ValueError(
                f"offline dataset has {meta['transitions']} transitions: too few for batches of "
                f"{a.batch_size}; raise offline.transitions"
            )
        on_stage("pretrain", {"done": 0, "total": updates})
        pre_rows = pretrain(
            state.agents, state.constraint_buffer, updates,
            int(a.batch_size), int(config.offline.log_every), state.batch_rng,
            on_log=lambda row: on_stage("pretrain", {"done": row["update"], "total": updates}),
            on_stage=on_stage,
        )
        log.info("pre-training: %d updates, final q_risk_loss %.4g recovery_loss %.4g",
                 config.offline.pretrain_updates, pre_rows[-1]["q_risk_loss"],
                 pre_rows[-1]["recovery_loss"])
    if recovery:
        records.write_csv_atomic(trial_dir / records.PRETRAIN_CSV, pre_rows,
                                 records.PRETRAIN_COLUMNS)
    state.counters.offline_wall_s = time.perf_counter() - t0  # a part of the trial's time (D-UX-4)
    on_stage("offline_done", {"transitions": int(meta["transitions"]),
                              "violations": int(meta["violations"]), "pretrain_updates": updates,
                              "seconds": state.counters.offline_wall_s})


def start_meta(data: Mapping[str, np.ndarray], num_points: int) -> dict:
    """Counts of the ball and contact starts (D-SAFE-4) and the contact starts' |F(s)| (N)."""
    ball, contact = data["point"] == num_points, data["point"] == num_points + 1
    demo = data["point"] == num_points + 2
    meta = {}
    if demo.any():  # D-LEARN-5
        episodes = int((data["mask"][demo] == 0).sum())
        meta.update(demo_transitions=int(demo.sum()), demo_terminals=episodes,
                    demo_violations=int(data["cost"][demo].sum()))
    if not ball.any() and not contact.any():
        return meta
    f = np.hypot(data["obs"][contact, 0], data["obs"][contact, 1])
    return {**meta, "ball_starts": int(ball.sum()), "contact_starts": int(contact.sum()),
            "contact_start_force_min": float(f.min()) if f.size else None,
            "contact_start_force_median": float(np.median(f)) if f.size else None}
