"""SRL-VIC (S23): Recovery RL (SAC + Q_risk + recovery policy) with variable impedance control.

Everything is `base.py`'s default; variants: `:paper` (default), `:quick`, `:smoke` (variants.py).
"""

from __future__ import annotations

from experiments import base, variants


def get_config(variant: str | None = None):
    config = base.get_config()
    # S23: no overrides; base.py is SRL-VIC.
    return variants.apply_variant(config, __file__, variant)
