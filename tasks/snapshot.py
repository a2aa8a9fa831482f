"""Save and restore the whole simulator state of a MazeEnv within one episode (safety audit).

`take(env)` copies everything one action depends on: the MuJoCo data (mj_copyData: positions,
velocities, warm start, controls, contacts and every derived quantity, so the next mj_step2 starts
from the very same numbers), the impedance controller's state (target, gains, damping, null space,
the previous torque of the rate limit), the task's per-action state (wrench, filtered wrench, F/T
history, position, progress, termination), the contact-wrench reader, the episode counters of
MazeEnv and composer, and every RNG. `restore(env, snap)` writes it back in place, so views into
those arrays stay valid. Restored, the same action gives bit-identical results
(tests/tasks/test_snapshot.py).

What is copied is found generically: every numpy array an object owns (views into MjData are
restored with the data), every plain scalar, and every list, tuple, dict or deque of plain values;
entities, models and other objects are left alone. A snapshot is only valid on the model it was
taken from (gen:* compiles a new model at every reset).
"""

from __future__ import annotations

import collections
import copy
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

_SCALARS = (bool, int, float, str, type(None), np.integer, np.floating, np.bool_)


def _plain(value: Any) -> bool:
    if isinstance(value, _SCALARS):
        return True
    if isinstance(value, np.ndarray):
        return True
    if isinstance(value, (list, tuple, collections.deque)):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    return False


def _capture(obj: Any) -> dict[str, Any]:
    state = {}
    for name, value in vars(obj).items():
        if isinstance(value, np.ndarray):
            if value.base is None:  # an array of its own (views into MjData come with the data)
                state[name] = value.copy()
        elif _plain(value):
            state[name] = copy.deepcopy(value)
    return state


def _write(obj: Any, state: dict[str, Any]) -> None:
    for name, value in state.items():
        if isinstance(value, np.ndarray):
            getattr(obj, name)[...] = value  # in place: views of it stay valid
        else:
            setattr(obj, name, copy.deepcopy(value))


@dataclass
class Snapshot:
    model: Any  # the MjModel it belongs to
    data: mujoco.MjData
    parts: dict[str, dict[str, Any]]
    rngs: dict[str, Any]


def _parts(env) -> dict[str, Any]:
    task = env.task
    return {"env": env, "composer": env.composer_env, "task": task,
            "controller": task.controller, "sensor": task.sensor}


def take(env) -> Snapshot:
    """The current state of `env` (a tasks.env.MazeEnv) after reset or any step."""
    m, d = env.task._m, env.task._d
    data = mujoco.MjData(m)
    mujoco.mj_copyData(data, m, d)
    parts = {name: _capture(obj) for name, obj in _parts(env).items()}
    rngs = {"composer": env.composer_env.random_state.get_state(),
            "noise": env._noise_rng.get_state()}
    return Snapshot(m, data, parts, rngs)


def restore(env, snap: Snapshot) -> None:
    """Puts `env` back into the state of `snap` (taken on the same model)."""
    m, d = env.task._m, env.task._d
    if m is not snap.model:
        raise ValueError("snapshot taken on another model (a new episode of gen:*?)")
    mujoco.mj_copyData(d, m, snap.data)
    for name, obj in _parts(env).items():
        _write(obj, snap.parts[name])
    env.composer_env.random_state.set_state(snap.rngs["composer"])
    env._noise_rng.set_state(snap.rngs["noise"])
