"""The quick study: the paper's four experiments x 3 seeds on the `quick` protocol (S26) and its
learner set (D-LEARN-11), on the `paper` scenario, with the task's training choices of the ladder:
the progress reward at c_progress = 3000 per metre (D-LEARN-11) and exploring starts up to 0.25 m
for training episodes (D-START-1; evaluations and the final test start at the entrance).

    python -m srlvic.study --study=experiments/studies/quick.py[:smoke] --workdir=DIR
    python -m srlvic.evaluate --run=DIR/srl_vic-quick/seed_<n> --episodes=100   # F5 (D-STUDY-2)
    python -m analysis.findings --runs=DIR

Variants: `:quick` (default), `:five` (SRL-VIC and Std_RL-VIC at seeds 0-4: the same trials as
`:quick` for seeds 0-2 plus two more seeds, so a workdir that holds the quick study runs only the
new ones; D-STUDY-4) and `:smoke` (every experiment at smoke scale, one seed; tests).
The paper's own reward is the same study with one more shared override, from the command line:
`--set=task.reward=paper` (see `srlvic.study`).
"""

from __future__ import annotations

EXPERIMENTS = ("srl_vic", "std_rl_vic", "srl_k300", "srl_k1000")
TASK = {"task.reward": "progress", "task.c_progress": 3000.0, "task.train_start_s": 0.25}


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "quick",
        # Experiment files under experiments/ (stems), each with the protocol variant below.
        "experiments": EXPERIMENTS,
        "variant": "quick",
        "seeds": "0-2",
        # Config overrides shared by every trial (dotted paths), applied after the variant.
        "overrides": dict(TASK),
        # Optional grid: dotted path -> values; every grid point is its own trial name,
        # e.g. {"agent.eps_risk": (0.5, 0.6, 0.7)} (applies to the Recovery RL experiments only).
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="quick-smoke", variant="smoke", seeds="0")
    elif variant == "five":
        study.update(name="quick-five", experiments=EXPERIMENTS[:2], seeds="0-4")
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, five, smoke)")
    return study


def srl_vic_beside(variant: str | None, name: str, suffix: str, overrides: dict) -> dict:
    """A study of SRL-VIC alone with `overrides` on top of this study's set, its trials named
    `srl_vic-<variant>-<suffix>`: an option measured against the quick study's `srl_vic-quick`,
    seed for seed (relief_tangential.py, relief_light.py, risk_position.py, gate_soft.py)."""
    return beside(variant, name, suffix, overrides, EXPERIMENTS[:1])


def beside(variant: str | None, name: str, suffix: str, overrides: dict,
           experiments: tuple[str, ...] = EXPERIMENTS[:2]) -> dict:
    """This study's `experiments` (SRL-VIC and Std_RL-VIC unless given) with `overrides` on top
    of its set, the study named `name` and its trials `<stem>-<variant>-<suffix>`: a lever
    measured against the quick study's trials, seed for seed (crossq.py, redq.py)."""
    study = get_study(variant)
    study["name"] = study["name"].replace("quick", name, 1)
    study["experiments"] = tuple({"experiment": e, "suffix": suffix, "overrides": overrides}
                                 for e in experiments)
    return study
