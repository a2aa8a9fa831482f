"""A scripted centreline follower: is the goal reachable inside the horizon without a violation?

    python -m tasks.follow [--config=experiments/base.py] [--config.task.scenario=paper]
        [--k=1000 | --k=0 --kx=1000 --ky=1000] [--dp=0.02] [--actions=500] [--json]

Each action targets the centreline point `lookahead` ahead of the peg's projection, a move capped
at `dp` (the last move stops at the goal). `--k` > 0 holds Kx = Ky = K (the constant-stiffness
option of SRL-K300/K1000, S25); `--k=0` is variable stiffness with the given Kx, Ky, projected
along the move (S12). The episode runs on the real task (any layout and scenario), from the
entrance start without noise, and ends as an RL episode does (violation, goal, entrance) or after
`actions`. It prints steps, success, violation, the furthest progress, the largest end-of-action
force, the longest stall (consecutive actions that gained less than STALL_M of progress: how long
a push must be kept up with nothing to show for it, e.g. where the ball row jams at a curve), and
the return under every reward variant (S7), discounted with agent.gamma and not.
`tasks.calibrate` uses `follow` for the ball facts (S4).
"""

from __future__ import annotations

import copy
import json

import numpy as np
from absl import app, flags

from tasks import cli
from tasks.follower import LOOKAHEAD, follower_move

# An action that gains less progress than this (m) counts towards a stall.
STALL_M = 0.002


def follow(task_cfg, controller_cfg, *, k: float, dp: float, actions: int, gamma: float,
           lookahead: float = LOOKAHEAD, kx: float | None = None, ky: float | None = None,
           seed: int = 0, on_action=None) -> dict:
    """One scripted episode; see the module docstring. Returns a JSON-ready dict."""
    from tasks.env import MazeEnv
    from tasks.maze_task import REWARDS, step_reward

    cfg = copy.deepcopy(task_cfg)
    with cfg.unlocked():
        cfg.constant_stiffness = float(k)
        cfg.horizon = int(actions)
    if not 0 < dp <= cfg.dp_max:
        raise ValueError(f"--dp={dp}: must be in (0, task.dp_max = {cfg.dp_max}] m")
    if k < 0 or (k == 0 and (kx is None or ky is None)):
        raise ValueError("--k: a constant K > 0, or 0 with --kx and --ky for variable stiffness")
    env = MazeEnv(cfg, controller_cfg, seed)
    lay = env.layout
    env.reset(start_xy=lay.point_at(cfg.start_offset))
    a = np.zeros(4)
    if k == 0:
        for i, kv in enumerate((kx, ky)):
            if not cfg.k_min <= kv <= cfg.k_max:
                raise ValueError(f"--k{'xy'[i]}={kv}: must be in [{cfg.k_min}, {cfg.k_max}] N/m")
            a[i] = 2.0 * (kv - cfg.k_min) / (cfg.k_max - cfg.k_min) - 1.0
    returns = {v: 0.0 for v in REWARDS}
    discounted = {v: 0.0 for v in REWARDS}
    prev = lay.progress(env.task.position[:2])
    furthest, f_max, info, steps = prev, 0.0, {}, 0
    stall = longest_stall = 0
    for t in range(int(actions)):
        move = follower_move(lay, env.task.position[:2], dp, lookahead)
        a[2:] = np.clip(move / cfg.dp_max, -1.0, 1.0)
        _, _, terminated, truncated, info = env.step(a)
        steps = t + 1
        if on_action is not None:  # console progress only
            on_action(steps)
        progress = info["progress_m"]
        for v in REWARDS:
            r = step_reward(cfg, v, lay, env.task.position, progress - prev, info["violation"],
                            info["left_entrance"], info["success"])
            returns[v] += r
            discounted[v] += gamma**t * r
        stall = stall + 1 if progress - prev < STALL_M else 0
        longest_stall = max(longest_stall, stall)
        prev = progress
        furthest = max(furthest, progress)
        f_max = max(f_max, info["force_end"])
        if terminated or truncated:
            break
    return {
        "scenario": cfg.scenario,
        "layout": cfg.layout,
        "ball_count": int(cfg.ball_count),
        "k": float(k),
        "kx": kx,
        "ky": ky,
        "dp_m": float(dp),
        "actions": int(actions),
        "steps": steps,
        "success": bool(info.get("success", False)),
        "violation": bool(info.get("violation", False)),
        "progress_m": round(float(prev), 4),
        "furthest_progress_m": round(float(furthest), 4),
        "end_force_max_n": round(float(f_max), 2),
        "longest_stall_actions": int(longest_stall),
        "gamma": float(gamma),
        "return": {v: round(x, 2) for v, x in returns.items()},
        "discounted_return": {v: round(x, 2) for v, x in discounted.items()},
    }


def _line(r: dict) -> str:
    stiff = f"K={r['k']:.0f}" if r["k"] > 0 else f"Kx={r['kx']:.0f} Ky={r['ky']:.0f} (projected)"
    outcome = "goal" if r["success"] else "VIOLATION" if r["violation"] else "no goal"
    rets = ", ".join(
        f"{v} {r['return'][v]:.1f} (disc. {r['discounted_return'][v]:.1f})" for v in r["return"]
    )
    return (
        f"{r['scenario']}/{r['layout']} balls={r['ball_count']} {stiff}"
        f" dp={100 * r['dp_m']:.1f} cm:"
        f" {outcome} after {r['steps']} of {r['actions']} actions, progress {r['progress_m']:.3f} m"
        f" (furthest {r['furthest_progress_m']:.3f}), end |F| max {r['end_force_max_n']:.1f} N,"
        f" longest stall {r['longest_stall_actions']} actions;"
        f" return {rets}"
    )


def main(argv):
    if len(argv) > 1:
        cli.fail(f"unexpected arguments: {argv[1:]}")
    F = flags.FLAGS
    config = cli.resolved_config()
    if F.actions < 1:
        cli.fail(f"--actions={F.actions}: must be >= 1")
    from tqdm import tqdm

    bar = tqdm(total=F.actions, desc="scripted follower", unit="action", leave=False,
               mininterval=2.0, disable=not F.progress)
    try:
        res = follow(config.task, config.controller, k=F.k, dp=F.dp, actions=F.actions,
                     gamma=float(config.agent.gamma), lookahead=F.lookahead, kx=F.kx, ky=F.ky,
                     on_action=lambda _done: bar.update(1))
    except (ValueError, KeyError, AttributeError, TypeError) as err:
        bar.close()
        cli.fail(str(err))
    bar.close()
    print(json.dumps(res) if F.json else _line(res))


if __name__ == "__main__":
    flags.DEFINE_float("k", 1000.0, "Constant stiffness K (N/m); 0 = variable (--kx, --ky).")
    flags.DEFINE_float("kx", None, "Kx (N/m) with --k=0.")
    flags.DEFINE_float("ky", None, "Ky (N/m) with --k=0.")
    flags.DEFINE_float("dp", 0.02, "Largest move per action (m).")
    flags.DEFINE_integer("actions", 500, "Most actions (the paper's horizon: 500).")
    flags.DEFINE_float("lookahead", LOOKAHEAD, "Centreline look-ahead of the target (m).")
    flags.DEFINE_bool("json", False, "Print one JSON object.")
    flags.DEFINE_bool("progress", True, "A progress bar on stderr.")
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
