"""SRL-VIC of the quick study with a critic that also reads the peg's position (D-SAFE-11):
Q_risk and the recovery policy take the whole scaled observation, the wrench and the position
(`agent.risk_obs='wrench_position'`), so the critic can learn where the walls and balls of the
fixed maze are before the peg touches them; the rest as `quick.py` declares it (the learner set of
D-LEARN-11 with the 9 mm retreat of D-SAFE-9, the progress reward, exploring starts). Its baseline
is `srl_vic-quick` of the quick study, seed for seed.

    python -m srlvic.study --study=experiments/studies/risk_position.py[:smoke] --workdir=DIR
    python -m srlvic.safety_audit --run=DIR/srl_vic-quick-position/seed_<n>   # per trial
"""

from __future__ import annotations

from experiments.studies import quick

POSITION = {"agent.risk_obs": "wrench_position"}


def get_study(variant: str | None = None) -> dict:
    return quick.srl_vic_beside(variant, "risk_position", "position", POSITION)
