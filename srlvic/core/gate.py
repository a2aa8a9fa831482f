"""The action gate (S18): execute the task action unless Q_risk says it is too risky.

`RiskGate.select`: risk = max_k Q_risk_k(w, a_task) on the online critic; recovery iff risk >
eps_risk (strict, as Recovery RL), then a_exec = pi_rec(w) (its mean when deterministic: our
documented difference, Recovery RL samples it even in evaluation). Every executed action is
clipped to [-1, 1] (S14).

Re-check (D-SAFE-3, `agent.gate_recheck`; off = Recovery RL, which never re-checks): the recovery
action is judged by the same critic, and if its risk is above eps_risk too the gate executes the
fallback `agent.gate_fallback` instead:
- 'least_risky': the candidate the critic rates lowest among `agent.gate_candidates` actions: the
  recovery action, the task action, holding still at k_min, and moves of normalised size
  `agent.gate_fallback_step` at k_min in evenly spaced directions (a fixed set: no random draw,
  so the gate has no state of its own and a resume replays exactly). Ties go to the earlier
  candidate in that order.
- 'along_force': a move of size `agent.gate_fallback_step` at k_min along the measured contact
  force (the force the environment exerts on the peg points away from the contact), holding
  still when the measured force is zero.
Relief (D-SAFE-9, `agent.gate_relieve`; off = Recovery RL): in contact (|F_xy| at least 1 N,
the audit's definition), the gate takes out of the action it hands out instead of the task's
(recovery or fallback) the part of its move that points into the measured force:
dP <- dP - min(0, dP . F_hat) F_hat, stiffness unchanged, then scaled back into [-1, 1] if it
left it (scaling keeps the move's zero part into the force; clipping would not). A move along
the wall or away from it passes as it is; one into the wall keeps only its part along the wall.
The recovery policy still chooses; the gate keeps it from pressing. With a retreat r > 0
(`agent.gate_relieve_retreat`) the relieved move also backs off: its part along the force is at
least r (normalised units), so a move that only slides along a contact, or holds, leaves it.
With a tangential bound t (`agent.gate_relieve_tangential`, D-SAFE-10; at TANGENTIAL_OFF or more
no bound) the relieved move's part along the contact is at most t long, so a move that leaves one
wall does not cross the narrow channel into the next surface at full stride. With a force limit
(`agent.gate_relieve_tangential_below`, D-SAFE-13; 0 = every contact) the bound acts only in
contacts lighter than it: a light touch among the balls keeps a short slide, a firm press keeps
D-SAFE-9's full one.
Soft (D-SAFE-12, `agent.gate_soft`; off = Recovery RL): every action the gate hands out instead of
the task's (recovery or fallback, relieved or not) is at k_min in both axes, whatever stiffness the
recovery chose, its move unchanged: a retreat that crosses the channel meets the far wall softly.
`RiskGate.last` names what the last call executed: 'task', 'recovery' or 'fallback'.

`PassThroughGate` (Std_RL-VIC, S24) always executes the task action. Given a safety critic it still
reports that critic's risk for logging; without one the risk is NaN.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch

from srlvic.agents.recovery import IN_CONTACT_N

FALLBACKS = ("least_risky", "along_force")
# D-SAFE-10: a tangential bound at or above sqrt(2), the longest move the [-1, 1] box holds, bounds
# nothing; the default, so the relief is D-SAFE-9's as before.
TANGENTIAL_OFF = 2.0


class GateOptions(NamedTuple):
    """The re-check of D-SAFE-3, the relief of D-SAFE-9 (-10) and the soft gate of D-SAFE-12
    (agent.gate_*); the default is Recovery RL's gate."""

    recheck: bool = False
    fallback: str = "least_risky"
    candidates: int = 16
    step: float = 0.3
    relieve: bool = False  # D-SAFE-9
    retreat: float = 0.0  # D-SAFE-9: the least part of a relieved move along the force
    tangential: float = TANGENTIAL_OFF  # D-SAFE-10: the longest part along the contact
    tangential_below: float = 0.0  # D-SAFE-13: the bound only under this |F| (scaled; 0: always)
    soft: bool = False  # D-SAFE-12: the gate's own actions at k_min
    contact_scaled: float = 0.1  # the contact threshold in scaled units: 1 N / force_scale


def gate_options(agent_cfg) -> GateOptions:
    """GateOptions of `config.agent`; configs written before the keys existed: no re-check."""
    d = GateOptions()
    return GateOptions(
        recheck=bool(agent_cfg.get("gate_recheck", d.recheck)),
        fallback=str(agent_cfg.get("gate_fallback", d.fallback)),
        candidates=int(agent_cfg.get("gate_candidates", d.candidates)),
        step=float(agent_cfg.get("gate_fallback_step", d.step)),
        relieve=bool(agent_cfg.get("gate_relieve", d.relieve)),
        retreat=float(agent_cfg.get("gate_relieve_retreat", d.retreat)),
        tangential=float(agent_cfg.get("gate_relieve_tangential", d.tangential)),
        tangential_below=float(agent_cfg.get("gate_relieve_tangential_below", 0.0))
        / float(agent_cfg.force_scale),
        soft=bool(agent_cfg.get("gate_soft", d.soft)),
        contact_scaled=IN_CONTACT_N / float(agent_cfg.force_scale),
    )


def _risks(safety_critic, wrench: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """max-twin risk of each row of `actions` (n, 4) at one wrench, shape (n,)."""
    with torch.inference_mode():
        a = torch.as_tensor(np.atleast_2d(actions), dtype=torch.float32)
        w = torch.as_tensor(wrench, dtype=torch.float32).unsqueeze(0).expand(len(a), -1)
        return safety_critic.risk(w, a).numpy().astype(np.float64)


def _risk(safety_critic, wrench: np.ndarray, a_task: np.ndarray) -> float:
    return float(_risks(safety_critic, wrench, a_task)[0])


def fixed_candidates(n: int, step: float) -> np.ndarray:
    """The n - 2 fixed candidates of 'least_risky' (after the recovery and the task action):
    hold still at k_min, then n - 3 moves of size `step` at k_min, directions 2 pi j / (n - 3)."""
    rows = [np.array([-1.0, -1.0, 0.0, 0.0])]
    m = max(int(n) - 3, 0)
    for j in range(m):
        angle = 2.0 * math.pi * j / m
        rows.append(np.array([-1.0, -1.0, step * math.cos(angle), step * math.sin(angle)]))
    return np.stack(rows[: max(int(n) - 2, 0)]) if int(n) > 2 else np.zeros((0, 4))


def along_force(force_xy: np.ndarray, step: float) -> np.ndarray:
    """A move of normalised size `step` at k_min along the measured force (0: hold still)."""
    f = np.asarray(force_xy, dtype=np.float64)
    norm = float(np.hypot(f[0], f[1]))
    d = f / norm if norm > 0 else np.zeros(2)
    return np.array([-1.0, -1.0, step * d[0], step * d[1]])


def relieve(action: np.ndarray, force_xy: np.ndarray, contact_scaled: float,
            retreat: float = 0.0, tangential: float = TANGENTIAL_OFF,
            tangential_below: float = 0.0) -> np.ndarray:
    """D-SAFE-9: when |force_xy| >= contact_scaled (scaled units), `action` with the part of its
    move along the unit force raised to at least `retreat` (0: the part against the force taken
    out) and (D-SAFE-10) its part across the force shortened to at most `tangential`, (D-SAFE-13)
    only where |force_xy| < `tangential_below` when that is > 0; else `action` as it is."""
    f = np.asarray(force_xy, dtype=np.float64)
    norm = float(np.hypot(f[0], f[1]))
    if norm < contact_scaled:
        return action
    unit = f / norm
    along = float(action[2] * unit[0] + action[3] * unit[1])
    across = float(action[3] * unit[0] - action[2] * unit[1])  # along the wall: unit turned +90
    bounded = tangential < TANGENTIAL_OFF and abs(across) > tangential and (
        tangential_below <= 0 or norm < tangential_below)
    if along >= retreat and not bounded:
        return action
    out = np.array(action, dtype=np.float64)
    move = out[2:4] + (max(along, retreat) - along) * unit
    if bounded:
        move = move - (across - math.copysign(tangential, across)) * np.array([-unit[1], unit[0]])
    # Scaled, not clipped, back into the box: the move keeps no part into the force (its part
    # along the force shrinks with it when retreat > 0, but stays > 0).
    out[2:4] = move / max(1.0, float(np.max(np.abs(move))))
    return out


class RiskGate:
    def __init__(self, safety_critic, recovery_policy, eps_risk: float,
                 options: GateOptions | None = None):
        self.safety_critic, self.recovery_policy, self.eps_risk = (
            safety_critic,
            recovery_policy,
            eps_risk,
        )
        self.options = options or GateOptions()
        if self.options.fallback not in FALLBACKS:
            raise ValueError(f"gate fallback must be one of {FALLBACKS}, got "
                             f"{self.options.fallback!r}")
        self._fixed = fixed_candidates(self.options.candidates, self.options.step)
        self.last = "task"

    def select(
        self, obs_scaled9: np.ndarray, a_task: np.ndarray, deterministic: bool
    ) -> tuple[np.ndarray, bool, float]:
        """-> (a_exec clipped to [-1, 1], recovered, risk of a_task)."""
        a_task = np.clip(np.asarray(a_task, dtype=np.float64), -1.0, 1.0)
        wrench = np.asarray(obs_scaled9)[: self.safety_critic.risk_dim]
        risk = _risk(self.safety_critic, wrench, a_task)
        if not risk > self.eps_risk:
            self.last = "task"
            return a_task, False, risk
        a_rec = self.recovery_policy.act(wrench, deterministic)
        self.last = "recovery"
        if self.options.recheck:
            a_rec = self._recheck(wrench, a_task, a_rec)
        if self.options.relieve:
            # The scaled wrench's force entries share one scale, so their direction is the force's.
            o = self.options
            a_rec = relieve(a_rec, wrench[:2], o.contact_scaled, o.retreat, o.tangential,
                            o.tangential_below)
        if self.options.soft:  # D-SAFE-12
            a_rec = np.concatenate([[-1.0, -1.0], a_rec[2:]])  # normalised -1 = task.k_min
        return a_rec, True, risk

    def _recheck(self, wrench: np.ndarray, a_task: np.ndarray, a_rec: np.ndarray) -> np.ndarray:
        """D-SAFE-3: the recovery action if the critic passes it, else the fallback."""
        o = self.options
        if o.fallback == "least_risky":
            candidates = np.concatenate([a_rec[None], a_task[None], self._fixed])
            risks = _risks(self.safety_critic, wrench, candidates)
            best = int(np.argmin(risks))  # the first of equal minima
            if risks[0] <= self.eps_risk or best == 0:
                return a_rec
            self.last = "fallback"
            return candidates[best]
        if _risk(self.safety_critic, wrench, a_rec) <= self.eps_risk:
            return a_rec
        self.last = "fallback"
        # The scaled wrench's force entries share one scale, so their direction is the force's.
        return along_force(wrench[:2], o.step)


class PassThroughGate:
    def __init__(self, safety_critic=None):
        self.safety_critic = safety_critic
        self.last = "task"

    def select(
        self, obs_scaled9: np.ndarray, a_task: np.ndarray, deterministic: bool
    ) -> tuple[np.ndarray, bool, float]:
        a_task = np.clip(np.asarray(a_task, dtype=np.float64), -1.0, 1.0)
        if self.safety_critic is None:
            return a_task, False, math.nan
        wrench = np.asarray(obs_scaled9)[: self.safety_critic.risk_dim]
        return a_task, False, _risk(self.safety_critic, wrench, a_task)


def make_gate(agents, eps_risk: float, options: GateOptions | None = None):
    """RiskGate when the agents have a safety critic and a recovery policy, else PassThroughGate."""
    if agents.safety_critic is not None and agents.recovery_policy is not None:
        return RiskGate(agents.safety_critic, agents.recovery_policy, eps_risk, options)
    return PassThroughGate(agents.safety_critic)
