"""Scripted offline data (S21), its cache, and pre-training (S22), on the real MazeEnv."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from experiments import base
from srlvic.core import offline
from tasks import scripted_moves


def _config(transitions: int = 12):
    config = base.get_config()
    config.task.horizon = 20
    config.offline.transitions = transitions
    return config


def test_collection_hash_keys():
    c = _config()
    h = offline.collection_hash(c)
    assert h == offline.collection_hash(_config())
    other = _config()
    other.offline.pretrain_updates = 7  # pre-training does not change the data
    other.offline.dataset_dir = "/elsewhere"
    other.agent.hidden = 8
    other.seed = 5  # trial seed: one dataset serves every seed
    other.task.reward = "progress"  # reward variants (S7) share the data
    other.task.r_col = -1.0
    other.offline.family_layouts = 3  # only the generated family draws layouts for its data
    other.task.train_ball_mass_from = 0.5  # D-LEARN-10 weighs the training env's obstacles only
    other.task.train_ball_mass_steps = 2000
    assert offline.collection_hash(other) == h
    for mutate in (
        lambda x: setattr(x.offline, "transitions", 13),
        lambda x: setattr(x.offline, "seed", 1),
        lambda x: setattr(x.task, "constant_stiffness", 300.0),
        lambda x: setattr(x.controller, "zeta", 0.5),
    ):
        changed = _config()
        mutate(changed)
        assert offline.collection_hash(changed) != h


def _make_env(config):
    from tasks.env import MazeEnv

    return lambda cfg, seed: MazeEnv(cfg.task, cfg.controller, seed=seed)


@pytest.mark.slow
def test_collect_cache_and_pretrain(tmp_path):
    config = _config(transitions=12)
    data, meta = offline.load_or_collect(config, tmp_path, _make_env(config))
    n = config.offline.transitions
    assert data["obs"].shape == (n, 9) and data["next_obs"].shape == (n, 9)
    assert data["action"].shape == (n, 4) and np.all(np.abs(data["action"]) <= 1.0)
    assert meta["transitions"] == n and meta["violations"] == int(data["cost"].sum())
    assert meta["per_point"] == scripted_moves.split_counts(n, 6)
    assert set(np.unique(data["cost"])) <= {0.0, 1.0}
    assert np.all(data["mask"][data["cost"] == 1.0] == 0.0)  # a violation is terminal (S16)
    # Each start (one move per reset) is its offline point plus uniform noise of at most
    # point_noise per axis, up to the IK's settling error (< 1 mm).
    assert config.offline.moves_per_reset == 1
    points = np.asarray(_make_env(config)(config, 0).layout.offline_points(6))
    dist = np.linalg.norm(data["obs"][:, 6:8] - points[data["point"]], axis=1)
    assert dist.max() < config.offline.point_noise * np.sqrt(2) + 1e-3, dist
    # Cached: no temp files, both files present, the same data reused without any environment.
    names = sorted(os.listdir(tmp_path))
    assert len(names) == 2 and all(p.startswith("offline_") for p in names), names
    sidecar = json.loads((tmp_path / f"offline_{meta['hash']}.json").read_text())
    assert sidecar["collection_config"]["offline"]["transitions"] == n

    def no_env(cfg, seed):
        raise AssertionError("cache miss")

    again, _ = offline.load_or_collect(config, tmp_path, no_env)
    for k in scripted_moves.DATASET_FIELDS:
        np.testing.assert_array_equal(again[k], data[k])
    # Same collection config, fresh directory: the identical dataset (own seed).
    (tmp_path / "b").mkdir()
    fresh, _ = offline.load_or_collect(config, tmp_path / "b", _make_env(config))
    np.testing.assert_array_equal(fresh["obs"], data["obs"])

    # S22: pre-training on the real learners and ConstraintBuffer (uniform batches: the tiny
    # dataset need not hold violations).
    from srlvic import agents as agents_mod
    from srlvic.core.obs import ObsScaler
    from srlvic.core.replay import ConstraintBuffer

    config.agent.hidden = config.agent.risk_hidden = 16
    config.agent.recovery_hidden = 16
    ag = agents_mod.build(config.agent, obs_dim=9, risk_dim=6, act_dim=4, seed=0)
    twin = agents_mod.build(config.agent, obs_dim=9, risk_dim=6, act_dim=4, seed=0)
    scaler = ObsScaler(config.agent.force_scale, config.agent.torque_scale,
                       config.agent.position_scale)
    buf = ConstraintBuffer(capacity=100, obs_dim=9, act_dim=4, pos_fraction=0.0)
    buf.extend({"obs": scaler(data["obs"]), "act": data["action"], "cost": data["cost"],
                "next_obs": scaler(data["next_obs"]), "mask": data["mask"]})
    before = [p.detach().clone() for p in ag.safety_critic.q_risk.parameters()]
    rows = offline.pretrain(ag, buf, updates=25, batch_size=8, log_every=10,
                            rng=np.random.default_rng(0))
    assert [r["update"] for r in rows] == [10, 20, 25]
    assert all(np.isfinite(r["q_risk_loss"]) and np.isfinite(r["recovery_loss"]) for r in rows)
    after = list(ag.safety_critic.q_risk.parameters())
    assert any(not np.allclose(b.numpy(), a.detach().numpy())
               for b, a in zip(before, after, strict=True))
    # Pre-training is exactly 25 Recovery RL steps on the sampled batches, each a Q_risk step
    # (a' from the task policy) and then a recovery step through the updated Q_risk, written
    # here from the learners' own steps rather than through `update_risk`.
    rng = np.random.default_rng(0)
    logged = {}
    for u in range(1, 26):
        batch = buf.sample(8, rng)
        info = twin.safety_critic.update(batch, twin.task_policy)
        info.update(twin.recovery_policy.update(batch, twin.safety_critic))
        logged[u] = (float(info["q_risk_loss"]), float(info["recovery_loss"]))
    assert [(r["q_risk_loss"], r["recovery_loss"]) for r in rows] == [logged[10], logged[20],
                                                                     logged[25]]
    for mine, ref in ((ag.safety_critic.q_risk, twin.safety_critic.q_risk),
                      (ag.safety_critic.q_risk_target, twin.safety_critic.q_risk_target),
                      (ag.recovery_policy.policy, twin.recovery_policy.policy)):
        for a, b in zip(mine.parameters(), ref.parameters(), strict=True):
            np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())


def test_family_collection_keys():
    """gen:* data come from offline.family_layouts seeded layouts (D-GEN-9): the count is part of
    its hash, the layouts depend on the dataset seed only, and 0 keeps a new layout per reset."""
    gen = _config()
    gen.task.layout = "gen:*"
    h = offline.collection_hash(gen)
    layouts = offline.family_layouts(gen)
    assert len(layouts) == gen.offline.family_layouts and len(set(layouts)) == len(layouts)
    assert all(name.startswith("gen:") and name != "gen:*" for name in layouts)
    again = _config()
    again.task.layout = "gen:*"
    again.seed = 3
    assert offline.family_layouts(again) == layouts
    again.offline.family_layouts = 3
    assert offline.collection_hash(again) != h and offline.family_layouts(again) == layouts[:3]
    again.offline.family_layouts = 0
    assert offline.family_layouts(again) is None
    per_reset = _config()  # the draw per reset collects as before the key existed: same name
    per_reset.task.layout = "gen:*"
    per_reset.offline.family_layouts = 7
    assert offline.collection_hash(again) != offline.collection_hash(per_reset)
    assert "family_layouts" not in offline.collection_config(again)["offline"]
    assert offline.family_layouts(_config()) is None  # a named layout: its own maze only


@pytest.mark.slow
def test_family_collection_splits_over_its_layouts(tmp_path):
    config = _config(transitions=8)
    config.task.layout = "gen:*"
    config.offline.family_layouts = 3
    built = []

    def make_env(cfg, seed):
        built.append((cfg.task.layout, seed))
        return _make_env(cfg)(cfg, seed)

    data, meta = offline.load_or_collect(config, tmp_path, make_env)
    layouts = offline.family_layouts(config)
    # 8 transitions over 3 x 6 (layout, point) pairs: layout 0 gets points 0-5, layout 1 points
    # 0-1, layout 2 none (skipped); each environment has a seed of its own.
    assert built == [(layouts[0], 0), (layouts[1], 1)] and meta["layouts"] == layouts[:2]
    assert meta["transitions"] == 8 and data["obs"].shape == (8, 9)
    assert meta["per_point"] == [2, 2, 1, 1, 1, 1]
    from tasks.env import MazeEnv

    for rows, name in ((slice(0, 6), layouts[0]), (slice(6, 8), layouts[1])):
        cfg = _config()
        cfg.task.layout = name
        points = np.asarray(MazeEnv(cfg.task, cfg.controller, seed=0).layout.offline_points(6))
        dist = np.linalg.norm(data["obs"][rows, 6:8] - points[data["point"][rows]], axis=1)
        assert dist.max() < config.offline.point_noise * np.sqrt(2) + 1e-3, (name, dist)


def test_contact_start_keys_in_the_hash_only_when_used():
    """D-SAFE-4: with both shares 0 the dataset keeps its name (and the S21 collection); any
    contact or ball start puts the three keys into the collection config and the hash."""
    base_hash = offline.collection_hash(_config())
    old = _config()  # a config written before the keys existed
    for k in offline.CONTACT_COLLECTION_KEYS:
        del old.offline[k]
    assert offline.collection_hash(old) == base_hash
    unused = _config()
    unused.offline.contact_forces = (3.0,)  # no contact start: the forces change nothing
    assert offline.collection_hash(unused) == base_hash
    assert "contact_starts" not in offline.collection_config(unused)["offline"]
    hashes = {base_hash}
    for mutate in (lambda o: setattr(o, "contact_starts", 0.2),
                   lambda o: setattr(o, "ball_starts", 0.1),
                   lambda o: (setattr(o, "contact_starts", 0.2),
                              setattr(o, "contact_forces", (5.0, 10.0)))):
        c = _config()
        mutate(c.offline)
        assert set(offline.CONTACT_COLLECTION_KEYS) <= set(offline.collection_config(c)["offline"])
        hashes.add(offline.collection_hash(c))
    assert len(hashes) == 4


def test_start_meta_counts_the_contact_starts():
    point = np.array([0, 1, 6, 7, 7], dtype=np.int16)
    obs = np.zeros((5, 9), dtype=np.float32)
    obs[3, :2], obs[4, :2] = (3.0, 4.0), (0.0, 10.0)
    meta = offline.start_meta({"point": point, "obs": obs}, 6)
    assert meta == {"ball_starts": 1, "contact_starts": 2, "contact_start_force_min": 5.0,
                    "contact_start_force_median": 7.5}
    assert offline.start_meta({"point": point[:2], "obs": obs[:2]}, 6) == {}
