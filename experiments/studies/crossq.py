"""The quick study's SRL-VIC and Std_RL-VIC with CrossQ's critic (D-LEARN-12) at one update per
environment step: BatchNorm in the task critic instead of LayerNorm, no target network, (s, a) and
(s', a') in one forward pass, the actor every third critic step, Adam's beta1 0.5, and the paper's
width 256 for the task policy and its critic (the safety learners keep the quick width). The rest
as `quick.py` declares it (the offline half of each batch, the safety layer's options, the progress
reward, exploring starts). Ten times fewer updates than `quick`'s 10 per step: its baselines are
`srl_vic-quick` and `std_rl_vic-quick` of the quick study, seed for seed.

    python -m srlvic.study --study=experiments/studies/crossq.py[:smoke] --workdir=DIR
    python -m analysis.ladder --runs=DIR
"""

from __future__ import annotations

from experiments.studies import quick

CROSSQ = {
    "agent.critic": "crossq",
    "agent.critic_layernorm": False,
    "agent.policy_delay": 3,
    "agent.adam_beta1": 0.5,
    "agent.updates_per_step": 1,
    "agent.hidden": 256,
}


def get_study(variant: str | None = None) -> dict:
    return quick.beside(variant, "crossq", "crossq", CROSSQ)
