"""Fixed observation scaling (S19): obs / constant, never running statistics.

obs9 = [Fx, Fy, Fz, Tx, Ty, Tz, Px, Py, Pz] (N, Nm, m) -> divided by
[force_scale x3, torque_scale x3, position_scale x3]. The safety critic and recovery policy read the
first six scaled entries (the wrench, S15), or with `agent.risk_obs = 'wrench_position'` all nine
(D-SAFE-11): `risk_dim`.
"""

from __future__ import annotations

import numpy as np

from tasks.choices import RISK_OBS  # D-SAFE-11: agent.risk_obs -> the leading entries read


def risk_dim(agent_cfg) -> int:
    """The input width of Q_risk and the recovery policy (the leading entries of the scaled
    observation); configs written before agent.risk_obs existed read the wrench."""
    return RISK_OBS[agent_cfg.get("risk_obs", "wrench")]


class ObsScaler:
    """obs9 / scale, scale = [force x3, torque x3, position x3] (S19); the one definition, also
    used by the exported policy (`srlvic.export`)."""

    def __init__(self, force_scale: float, torque_scale: float, position_scale: float):
        scales = (force_scale, torque_scale, position_scale)
        if min(scales) <= 0:
            raise ValueError(f"observation scales must be > 0, got {scales}")
        self.scale = np.repeat(np.asarray(scales, dtype=np.float64), 3)

    @classmethod
    def from_agent(cls, agent_cfg) -> ObsScaler:
        """The scaler of an agent config section (force_scale, torque_scale, position_scale)."""
        return cls(agent_cfg.force_scale, agent_cfg.torque_scale, agent_cfg.position_scale)

    def __call__(self, obs9: np.ndarray) -> np.ndarray:
        """Scaled observation(s), float32, same shape as obs9 (..., 9)."""
        obs9 = np.asarray(obs9, dtype=np.float64)
        if obs9.shape[-1] != 9:
            raise ValueError(f"expected (..., 9) observations, got shape {obs9.shape}")
        return (obs9 / self.scale).astype(np.float32)
