"""controller.implementation 'fast' (raw MuJoCo inner loop) == 'reference' (composer
before_substep), in closed loop: same trajectories, forces and rewards. Both run the same law in
the same mj_step1 -> law -> mj_step2 order, so the stated tolerance is 1e-9 (observed: bitwise)."""

import copy

import numpy as np
import pytest

from tasks import calibrate
from tasks.env import MazeEnv

TOL = 1e-9


def _run(config, impl, signal, seed=3, n=25):
    cfg = copy.deepcopy(config)
    cfg.controller.implementation = impl
    cfg.task.violation_signal = signal
    env = MazeEnv(cfg.task, cfg.controller, seed)
    rng = np.random.RandomState(11)
    rows = [env.reset()]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 4))
        rows.append(np.concatenate([obs, [r, info["force_norm"], info["violation"]]]))
        if term or trunc:
            rows.append(env.reset())
    rows.append(env.physics.data.qpos.copy())
    return rows


@pytest.mark.parametrize("signal", ["end", "step_max"])
def test_fast_equals_reference_closed_loop(config, signal):
    fast = _run(config, "fast", signal)
    ref = _run(config, "reference", signal)
    assert len(fast) == len(ref)
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


def test_fast_equals_reference_steady_wall_force(config):
    out = {}
    for impl in ("fast", "reference"):
        cfg = copy.deepcopy(config)
        cfg.controller.implementation = impl
        out[impl] = calibrate.wall_push(cfg.task, cfg.controller, 1000.0)
    for key in ("end_n", "settled_n", "raw_peak_n"):
        assert out["fast"][key] == pytest.approx(out["reference"][key], abs=TOL)
