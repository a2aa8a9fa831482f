"""The quick study's SRL-VIC and Std_RL-VIC with REDQ's ensemble as the task critic (D-LEARN-13):
ten critic heads, each update's Bellman target the minimum over two of them drawn at random, the
actor on the mean over all ten. The rest as `quick.py` declares it (10 updates per step, LayerNorm
critics, the offline half of each batch, the safety layer's options, the progress reward,
exploring starts): its baselines are `srl_vic-quick` and `std_rl_vic-quick` of the quick study,
seed for seed.

    python -m srlvic.study --study=experiments/studies/redq.py[:smoke] --workdir=DIR
    python -m analysis.ladder --runs=DIR
"""

from __future__ import annotations

from experiments.studies import quick

REDQ = {"agent.critic_heads": 10, "agent.critic_target_heads": 2}


def get_study(variant: str | None = None) -> dict:
    return quick.beside(variant, "redq", "redq", REDQ)
