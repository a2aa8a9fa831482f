"""Checkpoints: atomic writes, the last two kept, damaged files named and skipped,
weights-only loading with no allow-list (D-REL-11). Real TrainState of the smoke config (torch
only, no environment)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from experiments import srl_vic
from srlvic.core import checkpoints, train_state


def _config(offline_fraction: float = 0.0):
    config = srl_vic.get_config("smoke")
    config.agent.offline_task_fraction = offline_fraction  # > 0: a MixedReplayBuffer (D-LEARN-1)
    return config


def _state(episode: int, offline_fraction: float = 0.0) -> train_state.TrainState:
    state = train_state.TrainState(_config(offline_fraction))
    rng = np.random.default_rng(episode)
    if offline_fraction:
        state.task_buffer.set_offline({
            "obs": rng.normal(size=(3, 9)), "act": rng.uniform(-1, 1, (3, 4)),
            "rew": rng.normal(size=3), "next_obs": rng.normal(size=(3, 9)), "mask": np.ones(3)})
    for _ in range(5):  # the buffers hold numpy arrays: the checkpoint must hold them as tensors
        state.task_buffer.push(rng.normal(size=9), rng.uniform(-1, 1, 4), -1.0, rng.normal(size=9),
                               1.0)
        state.constraint_buffer.push(rng.normal(size=9), rng.uniform(-1, 1, 4), 1.0,
                                     rng.normal(size=9), 0.0)
    state.counters.episode = episode
    return state


def _damage(path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(b"\x00garbage" * 100)


def test_save_keeps_the_last_two_and_leaves_no_temp_file(tmp_path):
    latest = tmp_path / "checkpoints" / "latest.pt"
    for episode in (1, 2, 3):
        train_state.save_checkpoint(latest, _state(episode))
    assert sorted(os.listdir(latest.parent)) == ["latest.pt", "previous.pt"]
    assert train_state.load_checkpoint(latest)["counters"]["episode"] == 3
    assert train_state.load_checkpoint(latest.with_name("previous.pt"))["counters"]["episode"] == 2
    # A round trip restores the buffers exactly (weights_only=True, no allow-list).
    fresh = train_state.TrainState(srl_vic.get_config("smoke"))
    fresh.load_state_dict(train_state.load_checkpoint(latest))
    np.testing.assert_array_equal(fresh.task_buffer.state_dict()["obs"],
                                  _state(3).task_buffer.state_dict()["obs"])


@pytest.mark.parametrize("how", ["truncated", "empty", "garbage"])
def test_damaged_latest_falls_back_to_previous(tmp_path, how):
    latest = tmp_path / "checkpoints" / "latest.pt"
    train_state.save_checkpoint(latest, _state(4))
    train_state.save_checkpoint(latest, _state(6))
    _damage(latest, how)
    with pytest.raises(checkpoints.DamagedCheckpoint):
        checkpoints.read(latest)
    warnings: list[str] = []
    state = train_state.TrainState(srl_vic.get_config("smoke"))
    path, _ = checkpoints.restore(latest, state.load_state_dict, warnings.append)
    assert path.name == "previous.pt" and state.counters.episode == 4
    assert len(warnings) == 1 and "latest.pt" in warnings[0] and "\n" not in warnings[0]
    # The damaged file is out of the rotation: the next save keeps the good previous.pt.
    assert (latest.parent / "latest.pt.damaged").exists() and not latest.exists()
    train_state.save_checkpoint(latest, _state(5))
    assert train_state.load_checkpoint(latest.with_name("previous.pt"))["counters"]["episode"] == 4


def test_no_usable_checkpoint_says_what_to_do(tmp_path):
    latest = tmp_path / "trial" / "checkpoints" / "latest.pt"
    train_state.save_checkpoint(latest, _state(1))
    train_state.save_checkpoint(latest, _state(2))
    _damage(latest, "truncated")
    _damage(latest.with_name("previous.pt"), "empty")
    warnings: list[str] = []
    with pytest.raises(checkpoints.CheckpointError) as err:
        checkpoints.restore(latest, lambda s: None, warnings.append)
    text = str(err.value)
    assert "\n" not in text and "latest.pt" in text and "previous.pt: empty file" in text
    assert "delete the trial directory" in text and not warnings
    with pytest.raises(checkpoints.CheckpointError):
        checkpoints.check(latest)
    assert checkpoints.restore(tmp_path / "none" / "latest.pt", lambda s: None, print) is None


class _Code:
    """An object whose unpickling would call a function: weights_only must refuse it."""

    def __reduce__(self):
        return (os.getcwd, ())


def test_loading_is_weights_only(tmp_path):
    path = tmp_path / "latest.pt"
    torch.save({"version": 1, "agents": {}, "counters": {}, "x": _Code()}, path)
    with pytest.raises(checkpoints.DamagedCheckpoint, match="run code"):
        checkpoints.read(path)
    # numpy arrays beside it do not make it an old-format checkpoint.
    torch.save({"version": 1, "agents": {}, "counters": {}, "a": np.zeros(2), "x": _Code()}, path)
    with pytest.raises(checkpoints.DamagedCheckpoint, match="run code"):
        checkpoints.read(path)


def _walk(tree, where="state"):
    """(path, type name) of every leaf that is neither a tensor nor a plain value."""
    if isinstance(tree, dict):
        return [bad for k, v in tree.items() for bad in _walk(v, f"{where}[{k!r}]")]
    if isinstance(tree, (list, tuple)):
        return [bad for i, v in enumerate(tree) for bad in _walk(v, f"{where}[{i}]")]
    if isinstance(tree, (torch.Tensor, str, bool, int, float, type(None))) and not isinstance(
            tree, np.generic):
        return []
    return [(where, type(tree).__name__)]


def test_a_checkpoint_needs_no_allow_list_and_holds_no_numpy(tmp_path):
    """Every part of the state (both buffers, the offline part, the RNGs, the learners) is written
    as tensors and plain values: weights_only loads it without any allow-list, and the round trip
    is exact (dtypes, values, the RNG streams)."""
    assert not any("numpy" in str(g) for g in torch.serialization.get_safe_globals())
    latest = tmp_path / "checkpoints" / "latest.pt"
    saved = _state(7, offline_fraction=0.5)
    train_state.save_checkpoint(latest, saved)
    assert torch.serialization.get_unsafe_globals_in_checkpoint(latest) == []
    raw = torch.load(latest, map_location="cpu", weights_only=True)  # no safe_globals context
    assert _walk(raw) == []
    assert isinstance(raw["task_buffer"]["offline"]["obs"], torch.Tensor)
    assert raw["constraint_buffer"]["cost"].dtype == torch.float32

    fresh = train_state.TrainState(_config(offline_fraction=0.5))
    fresh.load_state_dict(train_state.load_checkpoint(latest))
    for name in ("task_buffer", "constraint_buffer"):
        a, b = getattr(fresh, name).state_dict(), getattr(saved, name).state_dict()
        for k in ("obs", "act", "next_obs", "mask"):
            assert a[k].dtype == b[k].dtype == np.float32 and isinstance(a[k], np.ndarray)
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(fresh.task_buffer.offline.state_dict()["obs"],
                                  saved.task_buffer.offline.state_dict()["obs"])
    assert fresh.rng.bit_generator.state == saved.rng.bit_generator.state
    assert fresh.batch_rng.bit_generator.state == saved.batch_rng.bit_generator.state
    batch = fresh.constraint_buffer.sample(4, fresh.batch_rng)
    again = saved.constraint_buffer.sample(4, saved.batch_rng)
    assert all(torch.equal(batch[k], again[k]) for k in batch)


def test_numpy_state_round_trips_as_tensors(tmp_path):
    """to_tensors / to_arrays keep dtype and exact values, bool and integer arrays and an RNG
    state that holds an array (MT19937's key) included."""
    mt = np.random.Generator(np.random.MT19937(5))
    mt.random(3)
    tree = {"b": np.array([True, False]), "i8": np.arange(-3, 3, dtype=np.int8),
            "u32": np.array([0, 2**32 - 1], dtype=np.uint32), "i64": np.array([-2**62, 2**62]),
            "f64": np.array([np.pi, -0.0, np.inf]), "empty": np.zeros((0, 9), np.float32),
            "view": np.arange(12.0).reshape(3, 4)[:, ::2], "scalar": np.int64(4),
            "mt": mt.bit_generator.state, "pair": (np.ones(2, np.float16), 3)}
    path = tmp_path / "latest.pt"
    torch.save({"version": 2, "agents": {}, "counters": {}, "x": checkpoints.to_tensors(tree)},
               path)
    assert torch.serialization.get_unsafe_globals_in_checkpoint(path) == []
    back = checkpoints.to_arrays(checkpoints.read(path)["x"])
    for k in ("b", "i8", "u32", "i64", "f64", "empty", "view"):
        assert isinstance(back[k], np.ndarray) and back[k].dtype == tree[k].dtype, k
        np.testing.assert_array_equal(back[k], tree[k])
    assert back["scalar"] == 4 and isinstance(back["pair"], tuple)
    assert back["pair"][0].dtype == np.float16 and back["pair"][1] == 3
    again = np.random.Generator(np.random.MT19937(0))
    again.bit_generator.state = back["mt"]
    np.testing.assert_array_equal(again.random(5), mt.random(5))


def test_an_old_format_checkpoint_is_another_format_version(tmp_path):
    """A checkpoint of the format before D-REL-11 (numpy arrays pickled inside) is damaged with a
    one-line reason, and so is one whose version is not this srlvic's."""
    latest = tmp_path / "trial" / "checkpoints" / "latest.pt"
    latest.parent.mkdir(parents=True)
    for state in (train_state.TrainState(srl_vic.get_config("smoke")), _state(3)):  # empty, not
        # The old format: the buffers' own state dicts (numpy arrays; an empty one pickles bytes).
        old = {**state.state_dict(), "version": 1, "task_buffer": state.task_buffer.state_dict(),
               "constraint_buffer": state.constraint_buffer.state_dict()}
        torch.save(old, latest)
        with pytest.raises(checkpoints.DamagedCheckpoint) as err:
            checkpoints.read(latest)
        assert str(err.value) == checkpoints.OLD_FORMAT
        assert "older srlvic" in str(err.value) and "rerun the trial" in str(err.value)
        with pytest.raises(checkpoints.CheckpointError) as err:
            checkpoints.check(latest)
        text = str(err.value)
        assert "\n" not in text and "latest.pt: another format version (numpy" in text

    state = _state(2).state_dict()
    torch.save({**state, "version": 1}, latest)
    fresh = train_state.TrainState(srl_vic.get_config("smoke"))
    with pytest.raises(checkpoints.CheckpointError) as err:
        checkpoints.restore(latest, fresh.load_state_dict, print)
    text = str(err.value)
    assert "\n" not in text and "another format version (1, not 2)" in text
    assert "older srlvic: rerun the trial" in text
