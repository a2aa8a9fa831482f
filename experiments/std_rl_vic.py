"""Std_RL-VIC (S24): the same SAC with variable impedance control, no safety critic, no recovery.

Variants: `:paper` (default), `:quick`, `:smoke` (variants.py).
"""

from __future__ import annotations

from experiments import base, variants


def get_config(variant: str | None = None):
    config = base.get_config()
    config.agent.algorithm = "sac"  # S24
    return variants.apply_variant(config, __file__, variant)
