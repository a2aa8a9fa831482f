"""The quick study: the paper's four experiments x 3 seeds on the `quick` protocol (S26).

    python -m srlvic.study --study=experiments/studies/quick.py[:smoke] --workdir=DIR

Variants: `:quick` (default) and `:smoke` (every experiment at smoke scale, one seed; tests).
The ladder's reward variant is the same study with one more shared override, from the command
line: `--set=task.reward=progress` (see `srlvic.study`).
"""

from __future__ import annotations

EXPERIMENTS = ("srl_vic", "std_rl_vic", "srl_k300", "srl_k1000")


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "quick",
        # Experiment files under experiments/ (stems), each with the protocol variant below.
        "experiments": EXPERIMENTS,
        "variant": "quick",
        "seeds": "0-2",
        # Config overrides shared by every trial (dotted paths), applied after the variant.
        "overrides": {"task.reward": "paper"},
        # Optional grid: dotted path -> values; every grid point is its own trial name,
        # e.g. {"agent.eps_risk": (0.5, 0.6, 0.7)} (applies to the Recovery RL experiments only).
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="quick-smoke", variant="smoke", seeds="0")
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    return study
