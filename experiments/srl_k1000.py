"""SRL-K1000 (S25): Recovery RL with constant stiffness K = 1000 N/m (Kx = Ky = 1000, no
projection).

The action stays 4-D (S14); the environment holds the stiffness. Variants: `:paper` (default),
`:quick`, `:smoke` (variants.py).
"""

from __future__ import annotations

from experiments import base, variants


def get_config(variant: str | None = None):
    config = base.get_config()
    config.task.constant_stiffness = 1000.0  # S25
    return variants.apply_variant(config, __file__, variant)
