"""Safety-critic probe (S30, paper Fig. 9): `python -m srlvic.probe --run=TRIAL_DIR [--overwrite]`.

`protocol.probe_actions` single random actions, each from a reset to a random start point (one of
the layout's offline points plus uniform `protocol.probe_noise`), with a random direction, move size
and stiffness (the scripted move of S21). For each: the trained critic's risk of that action on the
start observation's wrench (max over the twin heads, as the gate judges it) and what the action then
did (|F| at the end of the action, violation). Writes probe.csv:
probe, start_x, start_y, kx, ky, dpx, dpy, k_norm, dp_norm, risk, force_norm, violation
(m, N/m, N; kx, ky are the commanded stiffness before the projection of S12). The launcher writes
probe.csv after training; run on such a trial, the command shows that probe, `--out=FILE`
writes a new one beside it and `--overwrite` replaces it.
"""
# For developers: the probe itself (rows, probe.csv) is srlvic.core.probe, part of a trial; this
# module is the command on a finished trial.

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from srlvic.core.probe import PROBE_CSV, probe_critic
from srlvic.run.cli import LaunchError, refuse_existing, require, run_app, run_tool
from srlvic.run.identity import load_trial


def probe_run(
    run: str, n: int | None = None, overwrite: bool = False, out: str | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> tuple[str, list[dict[str, Any]]]:
    """Probes a finished trial's safety critic and writes probe.csv (or `out`, a file name in
    the trial directory or a path); returns (path, rows)."""
    path = os.path.join(run, out or PROBE_CSV)
    refuse_existing(path, overwrite)
    config, agents = load_trial(run)
    if agents.safety_critic is None:
        raise LaunchError(
            f"--run={run}: config.agent.algorithm={config.agent.algorithm!r} "
            "has no safety critic to probe"
        )
    return probe_critic(run, config, agents.safety_critic, n, path, on_progress)


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_integer(
        "actions", None, "Probe actions (default: the trial's protocol.probe_actions).",
        lower_bound=1)
    flags.DEFINE_string("out", None, "Write a new probe to this file (a name in the trial "
                        "directory, e.g. probe_1000.csv, or a path) instead of probe.csv.")
    flags.DEFINE_boolean("overwrite", False, "Replace an existing probe.csv (or --out file).")
    require("run", "a trial directory")


def probe_summary(path: str, rows: Sequence[Mapping[str, Any]]) -> str:
    """One line: actions, violations, and how the critic's risk separates them (D-UX-5)."""
    hit = [str(r["violation"]) in ("True", "1", "true") for r in rows]
    viol = [float(r["risk"]) for r, h in zip(rows, hit, strict=True) if h]
    safe = [float(r["risk"]) for r, h in zip(rows, hit, strict=True) if not h]

    def mean(xs: list[float]) -> str:
        return f"{np.mean(xs):.2f}" if xs else "-"

    return (f"{path}: {len(rows)} probe actions, {len(viol)} violations; mean risk "
            f"{mean(viol)} on the violating actions, {mean(safe)} on the others")


def main(argv: Sequence[str]) -> None:
    import csv

    from absl import flags

    FLAGS = flags.FLAGS

    def work() -> str:
        path = os.path.join(FLAGS.run or "", FLAGS.out or PROBE_CSV)
        if not FLAGS.out and not FLAGS.overwrite and os.path.isfile(path):
            # The launcher probes every finished Recovery RL trial: show that probe (D-UX-5).
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
            return (probe_summary(path, rows) + " (the trial's own probe; --out=FILE writes "
                    "a new one, --overwrite replaces it)")
        from tqdm import tqdm

        bars = []  # made at the first action: an error before it stays one line

        def advance(done: int) -> None:
            if not bars:
                bars.append(tqdm(total=FLAGS.actions, desc="probe actions", unit="act",
                                 leave=False, mininterval=1.0))
            bars[0].update(1)

        try:
            path, rows = probe_run(FLAGS.run, FLAGS.actions, FLAGS.overwrite, FLAGS.out,
                                   on_progress=advance)
        finally:
            for bar in bars:
                bar.close()
        return probe_summary(path, rows)

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
