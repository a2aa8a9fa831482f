"""The ball-row facts of the calibration (S4, D-CAL-7), shared by `tasks.calibrate` and the tests.

    python -m tasks.ball_facts [--config.task.scenario=paper_straight] [--json]

prints the row's position, the scripted follower at constant K = 1000 (100 actions) and K = 300
(500 actions) for every move size, and the push window (about 5 min on one core).

- Where the row sits: every ball centre inside the middle third of the path, and the turn the
  pushed row has to pass (`row_position`).
- The push window: the scripted follower at constant K = 1000 with move sizes dp = P / K, for a
  list of pushes P = K x dp (N), each at the paper's 500-action horizon. The window is the widest
  run of consecutive pushes that take the row to the goal without a violation (`push_window`).
"""

from __future__ import annotations

import json
import sys

import numpy as np
from absl import app, flags

from tasks import cli
from tasks.follow import follow
from tasks.generate_layout import load_layout

# The follower's move sizes, and its action limits at K = 1000 and K = 300 (calibration fact 1c).
FOLLOW_DPS = (0.01, 0.015, 0.02, 0.03)
FOLLOW_ACTIONS_K1000 = 100
FOLLOW_ACTIONS_K300 = 500
# Pushes (N) of the window scan: K = 1000 with dp = 1.0 ... 2.5 cm.
WINDOW_PUSHES = (10.0, 12.0, 14.0, 15.0, 16.0, 18.0, 20.0, 22.0, 24.0, 25.0)
WINDOW_K = 1000.0
WINDOW_ACTIONS = 500


def row_position(task_cfg) -> dict:
    """The ball centres (arc length, m) of `task_cfg`'s layout, the middle third of its path,
    and the turns between the rear ball and the goal."""
    lay = load_layout(task_cfg.layout, task_cfg.channel_width, task_cfg.wall_thickness,
                      task_cfg.corner_chamfer)
    s0 = lay.ball_start_s if lay.ball_start_s is not None else float(task_cfg.ball_start_s)
    centres = [round(s0 + i * float(task_cfg.ball_spacing), 4)
               for i in range(int(task_cfg.ball_count))]
    lo, hi = lay.length / 3, 2 * lay.length / 3
    ahead = [round(float(t), 4) for t in lay.turn_s if centres and t > centres[-1]]
    return {
        "layout": lay.name,
        "length_m": round(lay.length, 4),
        "middle_third_m": [round(lo, 4), round(hi, 4)],
        "ball_centres_s_m": centres,
        "in_middle_third": bool(centres) and all(lo <= c <= hi for c in centres),
        "turns_ahead_s_m": ahead,
        "passes_a_curve": bool(ahead),
    }


def push_window(task_cfg, controller_cfg, gamma: float, pushes=WINDOW_PUSHES,
                k: float = WINDOW_K, actions: int = WINDOW_ACTIONS, on_push=None) -> dict:
    """Follower runs at constant `k` with dp = P / k for every push P; the window is the widest
    run of consecutive pushes that reach the goal without a violation (module docstring).
    `on_push(i, n, result)` is called after each run (progress display)."""
    runs = []
    for i, p in enumerate(pushes):
        dp = float(p) / k
        if dp > task_cfg.dp_max + 1e-12:
            raise ValueError(f"push {p} N at K = {k:g} needs dp {dp:.4f} m > task.dp_max")
        r = follow(task_cfg, controller_cfg, k=k, dp=dp, actions=actions, gamma=gamma)
        runs.append({"push_n": float(p), "dp_m": round(dp, 5), "steps": r["steps"],
                     "success": r["success"], "violation": r["violation"],
                     "furthest_progress_m": r["furthest_progress_m"],
                     "end_force_max_n": r["end_force_max_n"]})
        if on_push is not None:
            on_push(i, len(pushes), runs[-1])
    ok = np.array([r["success"] and not r["violation"] for r in runs])
    best, best_len, i = (None, None), 0, 0
    while i < len(ok):
        if ok[i]:
            j = i
            while j + 1 < len(ok) and ok[j + 1]:
                j += 1
            if j - i + 1 > best_len:
                best, best_len = (runs[i]["push_n"], runs[j]["push_n"]), j - i + 1
            i = j + 1
        else:
            i += 1
    lo, hi = best
    return {"k": float(k), "actions": int(actions), "runs": runs,
            "window_n": [lo, hi] if lo is not None else None,
            "width_n": float(hi - lo) if lo is not None else 0.0}


def facts(config, on_run=None) -> dict:
    """Every ball-row fact of `config` (module docstring); `on_run(label)` after each run."""
    task, ctrl, gamma = config.task, config.controller, float(config.agent.gamma)
    out = {"scenario": task.scenario, "row": row_position(task), "follower": []}
    for k, actions in ((1000.0, FOLLOW_ACTIONS_K1000), (300.0, FOLLOW_ACTIONS_K300)):
        for dp in FOLLOW_DPS:
            r = follow(task, ctrl, k=k, dp=dp, actions=actions, gamma=gamma)
            out["follower"].append({key: r[key] for key in (
                "k", "dp_m", "actions", "steps", "success", "violation",
                "furthest_progress_m", "end_force_max_n")})
            if on_run is not None:
                on_run(f"follower K={k:.0f} dp={100 * dp:.1f} cm")
    out["push_window"] = push_window(
        task, ctrl, gamma,
        on_push=None if on_run is None else lambda i, n, r: on_run(f"push {r['push_n']:.0f} N"))
    return out


def table(res: dict) -> str:
    row = res["row"]
    lo, hi = row["middle_third_m"]
    lines = [f"scenario {res['scenario']}, layout {row['layout']}: ball centres "
             f"{row['ball_centres_s_m']} m; middle third {lo:.3f}-{hi:.3f} m "
             f"({'inside' if row['in_middle_third'] else 'not inside'}); turns ahead of the "
             f"row {row['turns_ahead_s_m']}",
             "follower   K  dp(cm)  actions  outcome     steps  furthest(m)  end|F|max(N)"]
    for r in res["follower"]:
        outcome = "goal" if r["success"] else "violation" if r["violation"] else "no goal"
        lines.append(f"        {r['k']:5.0f} {100 * r['dp_m']:6.1f} {r['actions']:8d}  "
                     f"{outcome:10s} {r['steps']:5d} {r['furthest_progress_m']:11.3f} "
                     f"{r['end_force_max_n']:12.1f}")
    return "\n".join(lines + window_lines(res["push_window"]))


def window_lines(w: dict) -> list[str]:
    """The push window's table lines (`push_window`'s result), shared with tasks.calibrate."""
    lines = [f"push window, K = {w['k']:.0f}, dp = push / K, {w['actions']} actions:"]
    for p in w["runs"]:
        outcome = "goal" if p["success"] else "violation" if p["violation"] else "no goal"
        lines.append(f"  {p['push_n']:4.1f} N: {outcome} after {p['steps']} actions, furthest "
                     f"{p['furthest_progress_m']:.3f} m, end |F| max {p['end_force_max_n']:.1f} N")
    span = "none" if w["window_n"] is None else f"{w['window_n'][0]:.0f}-{w['window_n'][1]:.0f} N"
    lines.append(f"  window {span}, width {w['width_n']:.0f} N")
    return lines


def main(argv):
    if len(argv) > 1:
        cli.fail(f"unexpected arguments: {argv[1:]}")
    config = cli.resolved_config()
    total = 2 * 4 + len(WINDOW_PUSHES)
    done = [0]

    def on_run(label):
        done[0] += 1
        print(f"[{done[0]}/{total}] {label}", file=sys.stderr, flush=True)

    try:
        res = facts(config, on_run)
    except (ValueError, KeyError, AttributeError, TypeError) as err:
        cli.fail(str(err))
    print(json.dumps(res) if flags.FLAGS.json else table(res))


if __name__ == "__main__":
    flags.DEFINE_bool("json", False, "Print one JSON object instead of the table.")
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
