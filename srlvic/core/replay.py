"""Replay buffers in preallocated float32 numpy rings (S16, S19).

- `ReplayBuffer`: the task buffer (obs, act, rew, next_obs, mask), uniform sampling with
  replacement.
- `MixedReplayBuffer`: the task buffer with a fixed offline part (`agent.offline_task_fraction`,
  D-LEARN-1): every batch holds exactly int(batch * offline_fraction) offline transitions, the
  rest online ones, each part drawn uniformly with replacement (RLPD's symmetric sampling at 0.5).
- `ConstraintBuffer`: the safety buffer (obs, act, cost, next_obs, mask) with full 9-D observations
  (S16: a' comes from the task policy on s'). It keeps the violating (cost > 0) and safe slot
  indices incrementally, so a batch holds exactly int(batch * pos_fraction) violating transitions,
  drawn without replacement (with replacement where fewer are stored), and the rest safe ones.
  pos_fraction <= 0 would mean uniform sampling (Recovery RL's -1); the config rules require
  pos_fraction in (0, 1) (S16), so only direct users of the class reach that branch.

mask = 1 - terminal (a time-limit cut is not terminal). `sample` needs an explicit
`np.random.Generator`, so batch order is part of the trainer's seeded state. `state_dict` keeps only
the filled part of each array.
"""

from __future__ import annotations

import numpy as np
import torch


class _Ring:
    """Fixed-capacity columns; subclasses name them in FIELDS with their widths."""

    FIELDS: tuple[str, ...] = ()

    def __init__(self, capacity: int, widths: dict[str, int | None]):  # None: a scalar column
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.capacity = int(capacity)
        self._widths = widths
        self._data = {
            k: np.zeros((self.capacity,) if w is None else (self.capacity, w), dtype=np.float32)
            for k, w in widths.items()
        }
        self.ptr = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def _write(self, slot: int, values: dict) -> None:
        for k, arr in self._data.items():
            arr[slot] = values[k]

    def push(self, *values) -> None:
        slot = self.ptr
        self._before_overwrite(slot)
        self._write(slot, dict(zip(self.FIELDS, values, strict=True)))
        self._after_write(slot)
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def extend(self, arrays: dict[str, np.ndarray]) -> None:
        """Bulk append (offline data); a chunk that would wrap the ring is pushed row by row."""
        n = len(arrays[self.FIELDS[0]])
        if self.ptr + n <= self.capacity and self.size == self.ptr:  # not wrapped: one slice copy
            sl = slice(self.ptr, self.ptr + n)
            for k, arr in self._data.items():
                arr[sl] = np.asarray(arrays[k], dtype=np.float32).reshape(arr[sl].shape)
            self._after_extend(self.ptr, self.ptr + n)
            self.ptr = (self.ptr + n) % self.capacity
            self.size += n
        else:
            for i in range(n):
                self.push(*(arrays[k][i] for k in self.FIELDS))

    def _batch(self, idx: np.ndarray) -> dict[str, torch.Tensor]:
        return {k: torch.from_numpy(arr[idx]) for k, arr in self._data.items()}

    # Hooks for the constraint buffer's index bookkeeping.
    def _before_overwrite(self, slot: int) -> None:
        pass

    def _after_write(self, slot: int) -> None:
        pass

    def _after_extend(self, start: int, stop: int) -> None:
        pass

    def state_dict(self) -> dict:
        return {
            "capacity": self.capacity,
            "ptr": self.ptr,
            "size": self.size,
            **{k: arr[: self.size].copy() for k, arr in self._data.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"buffer capacity {self.capacity} != saved {state['capacity']}")
        self.size, self.ptr = int(state["size"]), int(state["ptr"])
        for k, arr in self._data.items():
            arr[: self.size] = state[k]
        self._rebuild_index()

    def _rebuild_index(self) -> None:
        pass


class ReplayBuffer(_Ring):
    """S19 task buffer: (obs, act, rew, next_obs, mask)."""

    FIELDS = ("obs", "act", "rew", "next_obs", "mask")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        super().__init__(
            capacity,
            {"obs": obs_dim, "act": act_dim, "rew": None, "next_obs": obs_dim, "mask": None},
        )

    def can_sample(self, batch_size: int) -> bool:
        return self.size >= batch_size

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        return self._batch(rng.integers(0, self.size, size=batch_size))


class MixedReplayBuffer(ReplayBuffer):
    """D-LEARN-1 task buffer: the online ring plus the scripted offline transitions (with rewards
    recomputed under the trial's reward, `srlvic.core.offline.task_transitions`), mixed in an exact
    proportion per batch. `len()` and `can_sample` count the online part only, so the updates
    start at the same step as without offline data."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, offline_fraction: float):
        super().__init__(capacity, obs_dim, act_dim)
        if not 0.0 < offline_fraction < 1.0:
            raise ValueError(f"offline_fraction must be in (0, 1), got {offline_fraction}")
        self.offline_fraction = float(offline_fraction)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.offline: ReplayBuffer | None = None  # set once by set_offline

    def set_offline(self, arrays: dict[str, np.ndarray]) -> None:
        """The offline part (obs, act, rew, next_obs, mask arrays), stored once per trial."""
        self.offline = ReplayBuffer(len(arrays["rew"]), self.obs_dim, self.act_dim)
        self.offline.extend(arrays)

    def split(self, batch_size: int) -> tuple[int, int]:
        """(offline, online) transitions of a batch of `batch_size`."""
        n_off = int(batch_size * self.offline_fraction)
        return n_off, batch_size - n_off

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """The first split(batch_size)[0] rows are offline, the rest online."""
        if self.offline is None:
            raise ValueError("MixedReplayBuffer: no offline transitions (set_offline first)")
        n_off, n_on = self.split(batch_size)
        off = rng.integers(0, self.offline.size, size=n_off)
        on = rng.integers(0, self.size, size=n_on)
        return {k: torch.from_numpy(np.concatenate([self.offline._data[k][off], arr[on]]))
                for k, arr in self._data.items()}

    def state_dict(self) -> dict:
        offline = None if self.offline is None else self.offline.state_dict()
        return {**super().state_dict(), "offline": offline}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if state.get("offline") is not None:
            self.set_offline(state["offline"])


class ConstraintBuffer(_Ring):
    """S16 safety buffer: (obs9, act, cost, next_obs9, mask), pos_fraction batches."""

    FIELDS = ("obs", "act", "cost", "next_obs", "mask")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, pos_fraction: float):
        super().__init__(
            capacity,
            {"obs": obs_dim, "act": act_dim, "cost": None, "next_obs": obs_dim, "mask": None},
        )
        if pos_fraction >= 1.0:
            raise ValueError(f"pos_fraction must be < 1, got {pos_fraction}")
        self.pos_fraction = pos_fraction
        # Two index sets (violating = 0, safe = 1) as dense arrays with swap-remove:
        # _members[s][:n[s]]
        # lists the slots of set s, _where[slot] is the slot's position in its set.
        self._members = np.zeros((2, self.capacity), dtype=np.int64)
        self._count = [0, 0]
        self._set_of = np.full(self.capacity, -1, dtype=np.int8)
        self._where = np.zeros(self.capacity, dtype=np.int64)

    @property
    def num_violations(self) -> int:
        return self._count[0]

    def _add(self, slot: int) -> None:
        s = 0 if self._data["cost"][slot] > 0 else 1
        self._members[s, self._count[s]] = slot
        self._where[slot] = self._count[s]
        self._set_of[slot] = s
        self._count[s] += 1

    def _before_overwrite(self, slot: int) -> None:
        s = self._set_of[slot]
        if s < 0:
            return
        last = self._members[s, self._count[s] - 1]
        pos = self._where[slot]
        self._members[s, pos] = last
        self._where[last] = pos
        self._count[s] -= 1
        self._set_of[slot] = -1

    def _after_write(self, slot: int) -> None:
        self._add(slot)

    def _after_extend(self, start: int, stop: int) -> None:
        slots = np.arange(start, stop)
        violating = self._data["cost"][start:stop] > 0
        for s, chosen in ((0, slots[violating]), (1, slots[~violating])):
            n = self._count[s]
            self._members[s, n : n + len(chosen)] = chosen
            self._where[chosen] = np.arange(n, n + len(chosen))
            self._set_of[chosen] = s
            self._count[s] = n + len(chosen)

    def _rebuild_index(self) -> None:
        self._count = [0, 0]
        self._set_of[:] = -1
        self._after_extend(0, self.size)

    def _split(self, batch_size: int) -> tuple[int, int]:
        n_pos = int(batch_size * self.pos_fraction) if self.pos_fraction > 0 else 0
        return n_pos, batch_size - n_pos

    def can_sample(self, batch_size: int) -> bool:
        return self.size >= batch_size

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """A batch with exactly int(batch_size * pos_fraction) violating transitions (S16).

        Drawn without replacement when each set is large enough (Recovery RL's sampling). Where
        the stored violations are fewer than the share (e.g. the K = 300 offline data, which the
        S6 calibration makes nearly violation-free), they are drawn WITH replacement instead of
        refusing to train, as Recovery RL would; with no violation at all (or no safe transition)
        the batch is uniform. A deliberate, documented difference (docs/decisions.md).
        """
        if not self.can_sample(batch_size):
            raise ValueError(
                f"cannot draw a batch of {batch_size}: only {self.size} transitions stored"
            )
        n_viol, n_ok = self._count
        if self.pos_fraction <= 0 or n_viol == 0 or n_ok == 0:
            return self._batch(rng.choice(self.size, size=batch_size, replace=False))
        n_pos, n_safe = self._split(batch_size)
        pos = self._members[0, rng.choice(n_viol, size=n_pos, replace=n_viol < n_pos)]
        safe = self._members[1, rng.choice(n_ok, size=n_safe, replace=n_ok < n_safe)]
        return self._batch(np.concatenate([pos, safe]))
