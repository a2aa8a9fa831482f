"""Checkpoints (issue 11): atomic writes, the last two kept, damaged files named and skipped,
weights-only loading. Real TrainState of the smoke config (torch only, no environment)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from experiments import srl_vic
from srlvic.core import checkpoints, train_state


def _state(episode: int) -> train_state.TrainState:
    state = train_state.TrainState(srl_vic.get_config("smoke"))
    rng = np.random.default_rng(episode)
    for _ in range(5):  # the buffers hold numpy arrays: the weights-only allow-list must cover them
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
    # A round trip restores the buffers exactly (weights_only=True with the numpy allow-list).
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
