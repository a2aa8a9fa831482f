import numpy as np
import pytest

from srlvic.core.replay import ConstraintBuffer, MixedReplayBuffer, ReplayBuffer


def _fill(buf, n, cost_every=None, start=0):
    for i in range(start, start + n):
        obs = np.full(9, i, dtype=np.float32)
        third = float(i % cost_every == 0) if cost_every else float(i)
        buf.push(obs, np.full(4, 0.5), third, obs + 1, 1.0)


def test_replay_sample_shapes_and_ring():
    buf = ReplayBuffer(10, 9, 4)
    _fill(buf, 15)
    assert len(buf) == 10 and buf.ptr == 5
    batch = buf.sample(32, np.random.default_rng(0))
    assert batch["obs"].shape == (32, 9) and batch["act"].shape == (32, 4)
    assert batch["rew"].shape == (32,) and batch["mask"].shape == (32,)
    assert set(batch["obs"][:, 0].int().tolist()) <= set(range(5, 15))  # oldest overwritten
    np.testing.assert_array_equal(batch["next_obs"].numpy(), batch["obs"].numpy() + 1)


def _ids(batch):
    return batch["obs"][:, 0].int().numpy()


def test_constraint_batch_has_exact_violating_fraction_without_replacement():
    buf = ConstraintBuffer(1000, 9, 4, pos_fraction=0.3)
    _fill(buf, 1000, cost_every=10)  # 100 violations
    assert buf.num_violations == 100
    rng = np.random.default_rng(0)
    for _ in range(5):
        b = buf.sample(256, rng)
        assert int(b["cost"].sum()) == int(256 * 0.3) == 76
        assert len(set(_ids(b))) == 256
        assert np.all((_ids(b)[b["cost"].numpy() > 0] % 10) == 0)


def test_constraint_oversamples_scarce_violations_and_errors_when_too_small():
    buf = ConstraintBuffer(1000, 9, 4, pos_fraction=0.3)
    _fill(buf, 500, cost_every=10)  # 50 violations < 76 needed: drawn with replacement
    assert buf.can_sample(256) and not buf.can_sample(501)
    b = buf.sample(256, np.random.default_rng(0))
    assert int(b["cost"].sum()) == 76
    pos_ids = _ids(b)[b["cost"].numpy() > 0]
    assert len(set(pos_ids)) < 76 and np.all(pos_ids % 10 == 0)
    with pytest.raises(ValueError, match="only 500"):
        buf.sample(501, np.random.default_rng(0))


def test_constraint_without_violations_samples_uniformly():
    buf = ConstraintBuffer(1000, 9, 4, pos_fraction=0.3)
    _fill(buf, 300, cost_every=10_000)  # id 0 is the only violation
    buf2 = ConstraintBuffer(1000, 9, 4, pos_fraction=0.3)
    _fill(buf2, 300, cost_every=10_000, start=1)  # no violation at all
    assert buf2.num_violations == 0
    b = buf2.sample(256, np.random.default_rng(0))
    assert int(b["cost"].sum()) == 0 and len(set(_ids(b))) == 256
    b1 = buf.sample(256, np.random.default_rng(0))
    assert int(b1["cost"].sum()) == 76 and set(_ids(b1)[b1["cost"].numpy() > 0]) == {0}


def test_overwrite_keeps_violation_index_consistent():
    buf = ConstraintBuffer(50, 9, 4, pos_fraction=0.5)
    _fill(buf, 50, cost_every=2)
    _fill(buf, 30, cost_every=1000, start=50)  # overwrite 30 slots with safe rows (id 50..79)
    assert buf.num_violations == 10  # ids 30, 32, ..., 48 remain
    b = buf.sample(20, np.random.default_rng(1))
    pos_ids = _ids(b)[b["cost"].numpy() > 0]
    assert len(pos_ids) == 10 and set(pos_ids) == set(range(30, 50, 2))


def test_extend_equals_push_and_state_dict_round_trip():
    rows = 40
    rng = np.random.default_rng(0)
    arrays = {
        "obs": rng.normal(size=(rows, 9)),
        "act": rng.uniform(-1, 1, (rows, 4)),
        "cost": (rng.random(rows) < 0.3).astype(float),
        "next_obs": rng.normal(size=(rows, 9)),
        "mask": np.ones(rows),
    }
    a, b = ConstraintBuffer(100, 9, 4, 0.3), ConstraintBuffer(100, 9, 4, 0.3)
    a.extend(arrays)
    for i in range(rows):
        b.push(*(arrays[k][i] for k in ConstraintBuffer.FIELDS))
    assert a.num_violations == b.num_violations == int(arrays["cost"].sum())
    state = a.state_dict()
    assert state["obs"].shape == (rows, 9)  # only the filled part
    c = ConstraintBuffer(100, 9, 4, 0.3)
    c.load_state_dict(state)
    for buf in (b, c):
        batch = buf.sample(20, np.random.default_rng(3))
        ref = a.sample(20, np.random.default_rng(3))
        for k in ref:
            np.testing.assert_array_equal(batch[k].numpy(), ref[k].numpy())
    r = ReplayBuffer(100, 9, 4)
    r.extend(
        {
            "obs": arrays["obs"],
            "act": arrays["act"],
            "rew": arrays["cost"],
            "next_obs": arrays["next_obs"],
            "mask": arrays["mask"],
        }
    )
    r2 = ReplayBuffer(100, 9, 4)
    r2.load_state_dict(r.state_dict())
    assert len(r2) == rows and r2.ptr == rows
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(50, 9, 4).load_state_dict(r.state_dict())


def test_uniform_when_pos_fraction_not_positive():
    buf = ConstraintBuffer(100, 9, 4, pos_fraction=-1)
    _fill(buf, 100, cost_every=1000)  # only id 0 violates
    assert buf.can_sample(64) and len(set(_ids(buf.sample(64, np.random.default_rng(0))))) == 64


def _offline_rows(n):
    """n offline transitions, told apart from the online ones by a negative obs[0] and reward."""
    obs = -np.arange(1, n + 1, dtype=np.float32)[:, None] * np.ones(9, dtype=np.float32)
    return {"obs": obs, "act": np.zeros((n, 4)), "rew": -np.arange(1, n + 1, dtype=np.float32),
            "next_obs": obs - 1, "mask": np.ones(n)}


@pytest.mark.parametrize("fraction", [0.5, 0.3, 0.75, 0.01])
def test_mixed_batches_hold_the_exact_offline_share(fraction):
    """D-LEARN-1: int(batch * fraction) offline rows first, the rest online, in every batch;
    len() counts the online part only (updates start as without offline data)."""
    buf = MixedReplayBuffer(100, 9, 4, offline_fraction=fraction)
    buf.set_offline(_offline_rows(40))
    _fill(buf, 30)
    assert len(buf) == 30 and buf.offline.size == 40
    rng = np.random.default_rng(0)
    for batch_size in (8, 64, 256, 257):
        n_off = int(batch_size * fraction)
        b = buf.sample(batch_size, rng)
        ids = _ids(b)
        assert (ids < 0).sum() == n_off and (ids[:n_off] < 0).all() and (ids[n_off:] >= 0).all()
        assert set(-ids[:n_off]) <= set(range(1, 41)) and set(ids[n_off:]) <= set(range(30))
        np.testing.assert_array_equal(b["rew"][:n_off].numpy(), ids[:n_off])  # rows intact
        assert {k: v.shape[0] for k, v in b.items()} == dict.fromkeys(b, batch_size)
    # Over many batches every offline and every online row is drawn (uniform over each part).
    seen = np.concatenate([_ids(buf.sample(256, rng)) for _ in range(50)])
    if fraction >= 0.3:
        assert set(seen) == set(range(-40, 0)) | set(range(30))


def test_mixed_buffer_state_round_trip_and_refusals():
    buf = MixedReplayBuffer(50, 9, 4, offline_fraction=0.5)
    with pytest.raises(ValueError, match="set_offline"):
        _fill(buf, 5) or buf.sample(4, np.random.default_rng(0))
    buf.set_offline(_offline_rows(12))
    _fill(buf, 20, start=5)
    state = buf.state_dict()
    twin = MixedReplayBuffer(50, 9, 4, offline_fraction=0.5)
    twin.load_state_dict(state)
    a, b = buf.sample(32, np.random.default_rng(7)), twin.sample(32, np.random.default_rng(7))
    for k in a:
        np.testing.assert_array_equal(a[k].numpy(), b[k].numpy())
    for bad in (0.0, 1.0):
        with pytest.raises(ValueError, match="offline_fraction"):
            MixedReplayBuffer(10, 9, 4, offline_fraction=bad)
