"""Generalisation matrix of a trained policy (S34, paper Tables / Fig. 12; D-GEN-6):

    python -m srlvic.generalise --run=TRIAL --out=DIR [--episodes=N] [--generated=N] [--overwrite]

One factor at a time away from the trial's own task: the layout (shape_1, shape_2, shape_3,
complex and `--generated` generated layouts gen:<HELD_OUT_SEED + i> that no training stream
draws), the flange diameter (1-4 cm, task.peg_radius), the obstacles (ball count, ball mass, and
the non-spherical kinds of task.obstacle) and the OU observation noise (task.obs_noise.enabled,
S33). Each condition runs `srlvic.core.trainer.evaluate_policy` (deterministic, gate on) with the
trial's final checkpoint for N episodes (default 10); every condition draws the same start seeds,
so conditions differ only in the task. Writes DIR/generalisation.csv (one row per episode, the
condition columns first) and DIR/generalisation.png (heat map of success and violation rates,
analysis/generalisation.py); an existing matrix is kept unless --overwrite. Every condition's
config is validated before any episode runs.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from typing import Any

from srlvic.core import records
from srlvic.run import config_checks
from srlvic.run.cli import LaunchError, check_writable_dir, require, run_app, run_tool
from srlvic.run.identity import load_trial_config
from srlvic.tools.evaluate import load_trial, refuse_existing
from tasks import choices

CSV, FIGURE = "generalisation.csv", "generalisation.png"
NAMED_LAYOUTS = ("shape_1", "shape_2", "shape_3", "complex")
# gen:* streams draw 31-bit seeds; the held-out layouts sit at fixed seeds from here (the chance
# that a 250-episode stream drew one of them is below 1e-6).
HELD_OUT_SEED = 1_000_000
PEG_RADII = (0.005, 0.01, 0.015, 0.02)  # flange diameters 1, 2, 3, 4 cm
BALL_COUNTS = (0, 1, 3)
BALL_MASSES = (0.75, 1.5, 2.25)  # half, the trained 1.5 kg (D-CAL-6), 1.5x
# Common start seeds of every condition (srlvic.core.trainer.evaluate_policy seed_base).
SEED_BASE = (2,)
CONDITION_COLUMNS = ("condition", "factor", "value", "layout", "peg_radius", "obstacle",
                     "ball_count", "ball_mass", "obs_noise")
# The condition names the layout; the episode rows name it too (the same value, kept once).
COLUMNS = CONDITION_COLUMNS + tuple(c for c in records.EVALUATION_COLUMNS
                                    if c not in CONDITION_COLUMNS)


def conditions(generated: int) -> list[tuple[str, Any, dict[str, Any]]]:
    """(factor, value, task overrides) of every cell, one factor at a time."""
    out: list[tuple[str, Any, dict[str, Any]]] = []
    layouts = list(NAMED_LAYOUTS) + [f"gen:{HELD_OUT_SEED + i}" for i in range(generated)]
    out += [("layout", name, {"layout": name}) for name in layouts]
    out += [("flange_cm", round(200 * r, 1), {"peg_radius": r}) for r in PEG_RADII]
    out += [("ball_count", n, {"ball_count": n}) for n in BALL_COUNTS]
    out += [("ball_mass", m, {"ball_mass": m}) for m in BALL_MASSES]
    out += [("obstacle", k, {"obstacle": k}) for k in choices.OBSTACLES]
    out += [("obs_noise", on, {"obs_noise.enabled": on}) for on in (False, True)]
    return out


def condition_config(config, overrides: dict[str, Any]):
    """The trial's config with task overrides (dotted below task), validated (LaunchError)."""
    cfg = copy.deepcopy(config)
    with cfg.unlocked():
        for key, value in overrides.items():
            node, *path = ["task", *key.split(".")]
            target = cfg[node]
            for part in path[:-1]:
                target = target[part]
            target[path[-1]] = value
    try:
        config_checks.validate(cfg)
    except config_checks.ConfigError as e:
        raise LaunchError(f"condition {overrides}: {e}") from None
    return cfg


def condition_columns(name: str, factor: str, value: Any, cfg) -> dict[str, Any]:
    t = cfg.task
    return {"condition": name, "factor": factor, "value": value, "layout": t.layout,
            "peg_radius": float(t.peg_radius), "obstacle": t.obstacle,
            "ball_count": int(t.ball_count), "ball_mass": float(t.ball_mass),
            "obs_noise": bool(t.obs_noise.enabled)}


def run_cells(config, agents, cells: list[tuple[str, Any, Any]], episodes: int,
              extra: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Episode rows of every (factor, value, validated config) cell, condition columns first."""
    from srlvic.core import trainer

    rows: list[dict[str, Any]] = []
    for factor, value, cfg in cells:
        env = trainer.make_env(cfg, trainer.eval_env_seed(int(cfg.seed)))
        name = f"{factor}={value}"
        for row in trainer.evaluate_policy(cfg, agents, env, episodes, seed_base=SEED_BASE):
            rows.append({**(extra or {}), **condition_columns(name, factor, value, cfg), **row})
    return rows


def prepare_out(out: str, names: Sequence[str], overwrite: bool) -> list[str]:
    """Checks --out (writable, no existing record unless overwrite); returns the output paths."""
    check_writable_dir(out, "--out")
    paths = [os.path.join(out, n) for n in names]
    for path in paths:
        refuse_existing(path, overwrite)
    return paths


def generalise_run(run: str, out: str, episodes: int, generated: int,
                   overwrite: bool = False) -> tuple[str, list[dict[str, Any]]]:
    """Validates everything, runs the matrix and writes the CSV and the heat map."""
    config = load_trial_config(run)
    cells = [(f, v, condition_config(config, o)) for f, v, o in conditions(generated)]
    csv_path, png_path = prepare_out(out, (CSV, FIGURE), overwrite)
    _, agents = load_trial(run)
    os.makedirs(out, exist_ok=True)
    rows = run_cells(config, agents, cells, episodes,
                     extra={"trial": os.path.abspath(run), "seed": int(config.seed)})
    records.write_csv_atomic(csv_path, rows, ("trial",) + COLUMNS)
    from analysis import generalisation

    generalisation.heatmap(csv_path, png_path, title=f"{config.name} seed {config.seed}")
    return csv_path, rows


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_string("out", None, "Directory for generalisation.csv and generalisation.png.")
    flags.DEFINE_integer("episodes", 10, "Test episodes per condition.", lower_bound=1)
    flags.DEFINE_integer("generated", 4, "Held-out generated layouts (gen:<1000000 + i>).",
                         lower_bound=0)
    flags.DEFINE_boolean("overwrite", False, "Replace an existing matrix in --out.")
    require("run", "a trial directory")
    require("out", "a directory")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    F = flags.FLAGS

    def work() -> str:
        path, rows = generalise_run(F.run, F.out, F.episodes, F.generated, F.overwrite)
        succ = sum(bool(r["success"]) for r in rows)
        viol = sum(bool(r["violation"]) for r in rows)
        cells = len({r["condition"] for r in rows})
        return (f"{path}: {cells} conditions x {F.episodes} episodes, {succ} successes, "
                f"{viol} violations")

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
