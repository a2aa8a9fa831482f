"""Calibration of the maze physics against the facts S4/S6 require (docs/calibration.md).

    python -m tasks.calibrate [--json] [--offline_moves=40000] [--config=experiments/base.py]
    python -m tasks.calibrate --offline_moves=2000      # the quick form: about 10 min on 2 cores
        [--config.task.x=y]

1a. Offline violation rate: the S21 scripted collection (single random moves from the six offline
    points) with variable stiffness, and at constant K = 300 and K = 1000 (paper: 185 of 40,018 =
    0.46 %), with a 95 per cent interval.
1b. Wall push: peg touching the +x wall of the first section, one action commanding 3 cm into it
    at constant K (300, 1000): end-of-action contact force vs K * 0.03 (S6), raw peak; K = 1000
    must violate on the end-of-action sample, K = 300 must not.
1c. Balls, to the goal: the scripted follower (tasks.follow) at constant K = 1000 must reach the
    goal without a violation in at most 100 actions for some move size; at K = 300 no move size
    in {1, 1.5, 2, 3} cm may reach it within 500 actions (S4 a-c).
1e. The ball row (D-CAL-7, tasks/ball_facts.py): every ball centre in the middle third of the path
    with a curve ahead of the row, and the push window: the pushes K x dp (K = 1000, 500 actions)
    that take the row to the goal without a violation, at least 8 N wide.
1d. Random actions (1000, seeded, resets on termination): NaN, fraction of physics steps with a
    torque at its limit, max joint speed / Franka limit, max peg penetration, peg outside the
    channel.
The functions are shared with tests/tasks/test_calibration.py.
"""

from __future__ import annotations

import copy
import json

import numpy as np
from absl import app, flags

from tasks import ball_facts, cli
from tasks.follow import follow

# Fact 1c: the follower's move sizes, and its action limits at K = 1000 and K = 300.
FOLLOW_DPS = ball_facts.FOLLOW_DPS
FOLLOW_ACTIONS_K1000 = ball_facts.FOLLOW_ACTIONS_K1000
FOLLOW_ACTIONS_K300 = ball_facts.FOLLOW_ACTIONS_K300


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


def offline_violation_rate(task_cfg, controller_cfg, offline_cfg, moves: int, k: float = 0.0,
                           seed: int = 0, on_progress=None) -> dict:
    """Fact 1a: the violation rate of the S21 scripted collection (single random moves from the
    layout's offline points), with variable stiffness (k = 0) or a constant K (the SRL-K data)."""
    from tasks.scripted_moves import collect

    env = _env(task_cfg, controller_cfg, seed=seed, constant_stiffness=k)
    cfg = copy.deepcopy(offline_cfg)
    with cfg.unlocked():
        cfg.transitions = int(moves)
    data = collect(env, cfg, np.random.default_rng(seed), on_progress)
    n, v = len(data["cost"]), int(data["cost"].sum())
    # Wilson 95 % interval of the rate, so a small sample states its own precision.
    z, p = 1.96, v / n
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    return {"k": k, "moves": n, "violations": v, "rate": p,
            "rate_ci95": [max(mid - half, 0.0), mid + half]}


def follower_grid(task_cfg, controller_cfg, gamma: float, say=None) -> dict:
    """Fact 1c, the balls checked all the way to the goal (S4): the scripted follower at constant
    K = 1000 (at most FOLLOW_ACTIONS_K1000 actions) and K = 300 (the paper's 500-action horizon),
    for every move size in FOLLOW_DPS. `say(text)`: a console line per run (progress only)."""
    out = {}
    for k, actions in ((1000.0, FOLLOW_ACTIONS_K1000), (300.0, FOLLOW_ACTIONS_K300)):
        out[f"k{k:.0f}"] = []
        for dp in FOLLOW_DPS:
            if say is not None:
                say(f"follower K = {k:.0f}, dp = {100 * dp:.1f} cm, at most {actions} actions")
            out[f"k{k:.0f}"].append(
                follow(task_cfg, controller_cfg, k=k, dp=dp, actions=actions, gamma=gamma))
    return out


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


def _say(text: str) -> None:
    """A progress line on stderr (the result goes to stdout), with the time since the start."""
    import sys
    import time

    start = _say.__dict__.setdefault("start", time.perf_counter())
    print(f"[calibrate {time.perf_counter() - start:6.0f} s] {text}", file=sys.stderr,
          flush=True)


def _moves_bar(moves: int, what: str):
    """A tqdm bar (stderr) over one offline sample's moves, as collect's on_progress."""
    from tqdm import tqdm

    bar = tqdm(total=moves, desc=what, unit="move", mininterval=2.0, leave=False)

    def advance(done: int, _total: int) -> None:
        bar.n = done
        bar.refresh()
        if done >= moves:
            bar.close()

    return advance


def calibrate(config, random_n: int = 1000, offline_moves: int = 40_000,
              progress: bool = False) -> dict:
    """The calibration facts; `progress` prints a line per fact (stderr) and bars over moves."""
    task_cfg, controller_cfg = config.task, config.controller
    say = _say if progress else (lambda text: None)
    offline = []
    for k in (0.0, 300.0, 1000.0):
        stiff = "variable K" if k == 0 else f"K = {k:.0f}"
        say(f"fact 1/5: offline violation rate, {stiff}: {offline_moves} scripted moves")
        offline.append(offline_violation_rate(
            task_cfg, controller_cfg, config.offline, offline_moves, k,
            on_progress=_moves_bar(offline_moves, stiff) if progress else None))
    say("fact 2/5: wall push at K = 300 and 1000")
    push = [wall_push(task_cfg, controller_cfg, k) for k in (300.0, 1000.0)]
    say(f"fact 3/5: scripted follower, {2 * len(FOLLOW_DPS)} runs")
    grid = follower_grid(task_cfg, controller_cfg, float(config.agent.gamma), say)
    say(f"fact 4/5: the ball row and the push window, {len(ball_facts.WINDOW_PUSHES)} runs")
    window = ball_facts.push_window(
        task_cfg, controller_cfg, float(config.agent.gamma),
        on_push=lambda i, n, r: say(f"  push {r['push_n']:.0f} N ({i + 1}/{n})"))
    say(f"fact 5/5: {random_n} random actions (physics health)")
    res = {"offline_violations": offline, "wall_push": push, "follower": grid,
           "ball_row": ball_facts.row_position(task_cfg), "push_window": window,
           "random_actions": random_actions(task_cfg, controller_cfg, random_n),
           "force_threshold_n": task_cfg.force_threshold}
    say("done")
    return res


def _table(res: dict) -> str:
    lines = ["offline data (S21 single moves from the offline points), violation rate:"]
    for o in res["offline_violations"]:
        stiff = "variable K" if o["k"] == 0 else f"K = {o['k']:.0f}"
        lo, hi = o["rate_ci95"]
        lines.append(f"  {stiff:>10}: {o['violations']} / {o['moves']} = {100 * o['rate']:.2f} %"
                     f" (95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)")
    lines.append(f"wall push, 3 cm into the wall (S6), threshold {res['force_threshold_n']:.1f} N:")
    lines.append("   K    K*dP   end   err%  settled err%  raw peak  violates")
    for w in res["wall_push"]:
        lines.append(
            f"{w['k']:5.0f} {w['expected_n']:6.1f} {w['end_n']:5.1f} {100 * w['end_rel_err']:5.1f}"
            f" {w['settled_n']:7.1f} {100 * w['settled_rel_err']:5.1f} {w['raw_peak_n']:8.1f}"
            f"  {w['violates']}"
        )
    lines.append("scripted follower to the goal (S4), constant K:")
    for runs in res["follower"].values():
        for r in runs:
            outcome = ("goal" if r["success"] else "violation" if r["violation"] else "no goal")
            lines.append(
                f"  K={r['k']:.0f} dp={100 * r['dp_m']:.1f} cm: {outcome} after {r['steps']} of "
                f"{r['actions']} actions, furthest {r['furthest_progress_m']:.3f} m, end |F| max "
                f"{r['end_force_max_n']:.1f} N"
            )
    row = res["ball_row"]
    lo, hi = row["middle_third_m"]
    lines.append(f"ball row on {row['layout']}: centres {row['ball_centres_s_m']} m, middle third "
                 f"{lo:.3f}-{hi:.3f} m: {'inside' if row['in_middle_third'] else 'NOT inside'}; "
                 f"turns ahead {row['turns_ahead_s_m']}")
    lines += ball_facts.window_lines(res["push_window"])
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
    config = cli.resolved_config()
    try:
        res = calibrate(config, offline_moves=flags.FLAGS.offline_moves,
                        progress=flags.FLAGS.progress)
    except (ValueError, KeyError, AttributeError, TypeError) as err:
        cli.fail(str(err))
    print(json.dumps(res) if flags.FLAGS.json else _table(res))


if __name__ == "__main__":
    flags.DEFINE_bool("json", False, "Print one JSON object instead of the table.")
    flags.DEFINE_integer("offline_moves", 40_000, "Moves per offline violation-rate sample "
                         "(the paper's collection: 40,000).", lower_bound=6)
    flags.DEFINE_bool("progress", True, "Progress lines and bars on stderr.")
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
