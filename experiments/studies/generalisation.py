"""The generalisation study (D-GEN-8): SRL-VIC on the `quick` protocol, 3 seeds, in
three cohorts, all with the progress reward (the ladder's variant, D-REWARD):

- `srl_vic-quick`: trained on shape_1 (the `paper` scenario), the policies the matrix starts from;
- `srl_vic-quick-gen`: trained on the generated family, a new maze every episode (`gen:*`);
- `srl_vic-quick-ou`: trained on shape_1 with OU observation noise (S33), the retrained policies
  of the sim-to-sim transfer test.

    python -m srlvic.study --study=experiments/studies/generalisation.py[:smoke] --workdir=DIR

The matrices and the transfer test then run on the finished trials (`srlvic.generalise`,
`srlvic.transfer`; `docs/generalisation.md`).
"""

from __future__ import annotations

from experiments.variants import EARLIER_QUICK

COHORTS = (
    "srl_vic",
    {"experiment": "srl_vic", "suffix": "gen", "overrides": {"task.layout": "gen:*"}},
    {"experiment": "srl_vic", "suffix": "ou", "overrides": {"task.obs_noise.enabled": True}},
)


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "generalisation",
        "experiments": COHORTS,
        "variant": "quick",
        "seeds": "0-2",
        "overrides": {**EARLIER_QUICK, "task.reward": "progress"},
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="generalisation-smoke", variant="smoke", seeds="0",
                     overrides={"task.reward": "progress"})
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    return study
