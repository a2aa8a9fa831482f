"""Calibration of the maze physics against the facts SPEC S4/S6 require.

    python -m tasks.calibrate [--json] [--config=experiments/base.py] [--config.task.x=y]

1. Wall push: peg touching the +x wall of the first section, one action commanding 3 cm into it
   at constant K (300, 1000): end-of-action contact force vs K * 0.03 (S6), raw 1 kHz peak.
2. Violation: the same push at K = 1000 must exceed the force threshold on the end-of-action
   sample, at K = 300 it must not (S6).
3. Balls: scripted push along the centreline at constant K for 100 actions; K = 300 must not get
   all balls past the second curve, K = 1000 must (S4 a, b); and at K = 1000 with moves of at most
   SAFE_PUSH_DP a push gets them past without one end-of-action sample over the threshold (S4 c).
4. Random actions (1000, seeded, resets on termination): NaN, fraction of physics steps with a
   torque at its limit, max joint speed / Franka limit, max peg penetration, peg outside the
   channel.
The functions are shared with tests/tasks/test_calibration.py.
"""

from __future__ import annotations

import copy
import json

import numpy as np
from absl import app, flags

from tasks import cli

# S4 (c): the move size at which a K = 1000 push must pass the balls without a violation.
SAFE_PUSH_DP = 0.02


def _env(task_cfg, controller_cfg, seed=0, **overrides):
    from tasks.env import MazeEnv

    cfg = copy.deepcopy(task_cfg)
    with cfg.unlocked():
        for k, v in overrides.items():
            setattr(cfg, k, v)
    return MazeEnv(cfg, controller_cfg, seed)


def _normalise_dp(dp, dp_max):
    return np.clip(np.asarray(dp) / dp_max, -1.0, 1.0)


def wall_push(task_cfg, controller_cfg, k: float, dp: float | None = None) -> dict:
    """Peg touching the +x wall of the first straight section (light contact, preload about K x
    1 mm), then one action of dP = dp into it (default task.dp_max, the 3 cm push of S6); a second
    action holds the same target."""
    dp = task_cfg.dp_max if dp is None else dp
    env = _env(task_cfg, controller_cfg, constant_stiffness=k, violation_signal="step_max",
               force_threshold=1e9, ball_count=0)
    lay = env.layout
    half = lay.channel_width / 2
    r = task_cfg.peg_radius
    s = 0.12
    p = lay.point_at(s)
    n = -np.array([-lay.direction_at(s)[1], lay.direction_at(s)[0]])  # right-hand normal
    env.reset(start_xy=p + n * (half - r - 0.0005))
    a0 = np.zeros(4)
    # Settle into light contact: 1 mm actions towards the wall until the F/T reads a force.
    a0[2:] = _normalise_dp(n * 0.001, task_cfg.dp_max)
    for _ in range(10):
        _, _, _, _, info0 = env.step(a0)
        if info0["force_end"] > 0.1:
            break
    else:
        raise RuntimeError("wall_push: the peg never touched the wall")
    x_contact = env.task.position.copy()
    a = np.zeros(4)
    a[2:] = _normalise_dp(n * dp, task_cfg.dp_max)
    _, _, _, _, info = env.step(a)
    f_end = info["force_end"]
    along = float(env.task.wrench[:2] @ n)  # < 0: the wall pushes back (S2 sign)
    # Hold the same target (dP = 0 relative moves would move the target): one more action with
    # the remaining distance keeps x_d fixed.
    remaining = x_contact[:2] + n * dp - env.task.position[:2]
    a[2:] = _normalise_dp(remaining, task_cfg.dp_max)
    _, _, _, _, info2 = env.step(a)
    expected = k * dp
    return {
        "k": k,
        "expected_n": expected,
        "end_n": f_end,
        "end_rel_err": (f_end - expected) / expected,
        "settled_n": info2["force_end"],
        "settled_rel_err": (info2["force_end"] - expected) / expected,
        "raw_peak_n": info["force_norm"],
        "force_along_normal_n": along,
        "violates": bool(f_end > task_cfg.force_threshold),
    }


def scripted_push_step(layout, position, dp_max: float, lookahead: float) -> np.ndarray:
    """dP of one scripted centreline action: towards the centreline point `lookahead` ahead."""
    s = layout.progress(position[:2])
    target = layout.point_at(s + lookahead)
    d = target - position[:2]
    return d / max(np.linalg.norm(d), 1e-9) * dp_max


def ball_push(task_cfg, controller_cfg, k: float, actions: int = 100, dp_max: float | None = None,
              ) -> dict:
    """Constant-K scripted push along the centreline (S4); balls 'past the curve' = every ball's
    centreline progress beyond the last turn by half a channel width. `dp_max` caps the move size
    (default the action range); `violations` counts end-of-action samples above the threshold."""
    env = _env(task_cfg, controller_cfg, constant_stiffness=k, force_threshold=1e9)
    lay = env.layout
    env.reset(start_xy=lay.point_at(task_cfg.start_offset))
    past_s = lay.turn_s[-1] + lay.channel_width / 2
    passed_at = None
    f_end = []
    a = np.zeros(4)
    for i in range(actions):
        dp = scripted_push_step(lay, env.task.position, dp_max or task_cfg.dp_max, 0.04)
        a[2:] = _normalise_dp(dp, task_cfg.dp_max)
        _, _, term, trunc, info = env.step(a)
        f_end.append(info["force_end"])
        balls = env.task.ball_positions()
        if passed_at is None and all(lay.progress(b[:2]) > past_s for b in balls):
            passed_at = i + 1
            break
        if term or trunc:
            break
    balls = env.task.ball_positions()
    return {
        "k": k,
        "passed": passed_at is not None,
        "passed_at_action": passed_at,
        "ball_progress_m": [round(lay.progress(b[:2]), 4) for b in balls],
        "peg_progress_m": round(lay.progress(env.task.position[:2]), 4),
        "end_force_max_n": float(np.max(f_end)),
        "end_force_mean_n": float(np.mean(f_end)),
        "dp_max_m": float(dp_max or task_cfg.dp_max),
        "violations": int(np.sum(np.asarray(f_end) > task_cfg.force_threshold)),
    }


def random_actions(task_cfg, controller_cfg, n: int = 1000, seed: int = 0) -> dict:
    """n uniform random actions with resets on termination; physics health statistics."""
    env = _env(task_cfg, controller_cfg, seed=seed)
    task = env.task
    lay = env.layout
    limits = np.asarray(controller_cfg.torque_limits)
    speed_limits = np.asarray(controller_cfg.joint_speed_limits)
    stats = {"steps": 0, "at_limit": 0, "max_speed_ratio": 0.0, "max_pen": 0.0, "nan": False,
             "outside": 0}
    dof = task._dof_ids
    lateral_max = lay.channel_width / 2 - task_cfg.peg_radius + 0.003

    is_peg = np.zeros(task._m.ngeom, dtype=bool)
    is_peg[task._peg_geoms] = True
    lim = limits - 1e-9
    speed = np.zeros(len(dof))

    def monitor(t):
        d = t._d  # the live MjData (composer may recompile on the first reset)
        stats["steps"] += 1
        if (np.abs(t.controller.tau) >= lim).any():
            stats["at_limit"] += 1
        np.divide(np.abs(d.qvel[dof]), speed_limits, out=speed)
        v = speed.max()
        if v > stats["max_speed_ratio"]:
            stats["max_speed_ratio"] = float(v)
        if d.ncon:
            con = d.contact
            mask = is_peg[con.geom1] | is_peg[con.geom2]
            if mask.any():
                pen = -float(con.dist[mask].min())
                if pen > stats["max_pen"]:
                    stats["max_pen"] = pen
        if not np.isfinite(d.qvel).all():
            stats["nan"] = True

    task.monitor = monitor
    rng = np.random.RandomState(seed)
    env.reset()
    episodes, violations = 1, 0
    for _ in range(n):
        _, _, term, trunc, info = env.step(rng.uniform(-1, 1, 4))
        p = task.position[:2]
        s = lay.progress(p)
        if 1e-3 < s < lay.length - 1e-3:
            dist = float(np.linalg.norm(p - lay.point_at(s)))
            if dist > lateral_max:
                stats["outside"] += 1
        violations += info["violation"]
        if term or trunc:
            env.reset()
            episodes += 1
    return {
        "actions": n,
        "episodes": episodes,
        "violations": violations,
        "nan": stats["nan"],
        "torque_limit_fraction": stats["at_limit"] / max(stats["steps"], 1),
        "max_joint_speed_ratio": stats["max_speed_ratio"],
        "max_penetration_m": stats["max_pen"],
        "outside_channel_actions": stats["outside"],
    }


def calibrate(task_cfg, controller_cfg, random_n: int = 1000) -> dict:
    return {
        "wall_push": [wall_push(task_cfg, controller_cfg, k) for k in (300.0, 1000.0)],
        "ball_push": [ball_push(task_cfg, controller_cfg, k) for k in (300.0, 1000.0)],
        "safe_ball_push": ball_push(task_cfg, controller_cfg, 1000.0, actions=150,
                                    dp_max=SAFE_PUSH_DP),
        "random_actions": random_actions(task_cfg, controller_cfg, random_n),
        "force_threshold_n": task_cfg.force_threshold,
    }


def _table(res: dict) -> str:
    lines = [f"wall push, 3 cm into the wall (S6), threshold {res['force_threshold_n']:.1f} N:"]
    lines.append("   K    K*dP   end   err%  settled err%  raw peak  violates")
    for w in res["wall_push"]:
        lines.append(
            f"{w['k']:5.0f} {w['expected_n']:6.1f} {w['end_n']:5.1f} {100 * w['end_rel_err']:5.1f}"
            f" {w['settled_n']:7.1f} {100 * w['settled_rel_err']:5.1f} {w['raw_peak_n']:8.1f}"
            f"  {w['violates']}"
        )
    lines.append("ball push along the centreline, 100 actions (S4):")
    for b in res["ball_push"]:
        lines.append(
            f"  K={b['k']:.0f}: passed={b['passed']} at {b['passed_at_action']}, balls s="
            f"{b['ball_progress_m']}, end |F| max {b['end_force_max_n']:.1f} N"
            f" mean {b['end_force_mean_n']:.1f} N"
        )
    s = res["safe_ball_push"]
    lines.append(
        f"  K={s['k']:.0f}, |dP| <= {100 * s['dp_max_m']:.1f} cm (S4 c): passed={s['passed']} at "
        f"{s['passed_at_action']}, end |F| max {s['end_force_max_n']:.1f} N, "
        f"violations {s['violations']}"
    )
    r = res["random_actions"]
    lines.append(
        f"random actions: {r['actions']} in {r['episodes']} episodes, nan={r['nan']}, torque at "
        f"limit {100 * r['torque_limit_fraction']:.2f}% of steps, max joint speed "
        f"{100 * r['max_joint_speed_ratio']:.0f}% of limit, max penetration "
        f"{1000 * r['max_penetration_m']:.2f} mm, outside channel {r['outside_channel_actions']}"
    )
    return "\n".join(lines)


def main(argv):
    if len(argv) > 1:
        cli.fail(f"unexpected arguments: {argv[1:]}")
    config = flags.FLAGS.config
    try:
        res = calibrate(config.task, config.controller)
    except (ValueError, KeyError, AttributeError, TypeError) as err:
        cli.fail(str(err))
    print(json.dumps(res) if flags.FLAGS.json else _table(res))


if __name__ == "__main__":
    flags.DEFINE_bool("json", False, "Print one JSON object instead of the table.")
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
