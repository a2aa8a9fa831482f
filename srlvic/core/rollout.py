"""Episodes (S5, S18, S29, S37): one rollout of a policy through the gate, shared by training, the
periodic evaluations, the final test and `srlvic.evaluate`.

Episode starts depend on no hidden env state: every episode reseeds its environment first (from the
trial seed and the episode's purpose path), so a resumed trial and a post-hoc test replay exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from srlvic.core.gate import gate_options, make_gate
from srlvic.core.obs import ObsScaler
from srlvic.core.records import ball_columns
from srlvic.core.seeds import EVAL_ENV, derived_seed

# seed_base of the final test (S29) and of `python -m srlvic.evaluate`: both draw the same starts.
FINAL_TEST_SEED_BASE = (1,)
# Purpose suffix of a stochastic test episode's policy-noise seeds (D-LEARN-4).
POLICY_NOISE = 1


def make_env(config, seed: int, training: bool = False):
    """The MazeEnv of `config` (task + controller sections) with `seed`; `training` enables the
    training-only start distribution (task.train_start_s, D-START-1)."""
    from tasks.env import MazeEnv

    return MazeEnv(config.task, config.controller, seed=seed, training=training)


def eval_env_seed(seed: int) -> int:
    """The seed of a trial's evaluation env (its starts are reseeded per episode anyway)."""
    return derived_seed(seed, EVAL_ENV)


class Transition(NamedTuple):
    """One environment step as the learners store it (scaled observations)."""

    obs: np.ndarray
    a_task: np.ndarray
    a_exec: np.ndarray
    reward: float
    cost: float  # 1.0 iff the step violated the force threshold (S6)
    next_obs: np.ndarray
    mask: float  # 1 - terminated: a horizon cut is not terminal (S16)


@dataclass
class EpisodeResult:
    row: dict[str, Any]
    step_rows: list[dict[str, Any]]


class Actor(Protocol):
    """What acts in an episode (acme's actor): the task action for a scaled observation, and each
    step's transition once the environment has answered."""

    def act(self, obs_s: np.ndarray) -> np.ndarray: ...

    def observe(self, transition: Transition) -> None: ...


class Learner(Protocol):
    """What learns while an episode runs: its updates before each action (S20)."""

    def update(self) -> None: ...


class PolicyActor:
    """A trained policy that acts and stores nothing (evaluations, final test, tools); `before_act`
    runs before each action (srlvic.video snapshots the state there)."""

    def __init__(self, policy, deterministic: bool,
                 before_act: Callable[[], None] | None = None) -> None:
        self.policy, self.deterministic, self.before_act = policy, deterministic, before_act

    def act(self, obs_s: np.ndarray) -> np.ndarray:
        if self.before_act is not None:
            self.before_act()
        return self.policy.act(obs_s, self.deterministic)

    def observe(self, transition: Transition) -> None:
        pass


def _step_row(episode: int, step: int, obs: np.ndarray, info: dict, risk: float, recovered: bool,
              reward: float) -> dict[str, Any]:
    fx, fy, fz, tx, ty, tz, px, py, pz = (float(v) for v in obs)
    return {
        "episode": episode, "step": step, "px": px, "py": py, "pz": pz,
        "fx": fx, "fy": fy, "fz": fz, "tx": tx, "ty": ty, "tz": tz,
        "kx_star": float(info["kx_star"]), "ky_star": float(info["ky_star"]),
        "dpx": float(info["dpx"]), "dpy": float(info["dpy"]),
        "risk": float(risk), "recovery": bool(recovered), "reward": float(reward),
        **ball_columns(info.get("balls_xy", ())),
    }


def run_episode(
    env, scaler: ObsScaler, gate, actor: Actor, deterministic: bool, *,
    seed: int, episode: int, record_steps: bool, learner: Learner | None = None,
) -> EpisodeResult:
    """One episode: (learner.update) -> a_task = actor.act(s_scaled) -> gate -> env.step ->
    actor.observe(transition).

    The per-episode row follows S37; steps.csv rows record the observation AFTER each action
    (step = 1..T) with that action's K*, dP, risk and gate decision.
    """
    t0 = time.perf_counter()
    obs = env.reset()
    obs_s = scaler(obs)
    ret, steps, recovery_steps = 0.0, 0, 0
    progress = float(env.layout.progress(obs[6:8]))
    start_m = float(env.layout.progress(env.task.position[:2]))
    info: dict = {"success": False, "violation": False, "left_entrance": False, "sim_time_s": 0.0}
    step_rows: list[dict] = []
    while True:
        if learner is not None:
            learner.update()
        a_task = actor.act(obs_s)
        a_exec, recovered, risk = gate.select(obs_s, a_task, deterministic)
        next_obs, reward, terminated, truncated, info = env.step(a_exec)
        next_obs_s = scaler(next_obs)
        steps += 1
        ret += float(reward)
        recovery_steps += int(recovered)
        progress = max(progress, float(info["progress_m"]))
        actor.observe(Transition(obs_s, a_task, a_exec, float(reward),
                                 float(bool(info["violation"])), next_obs_s,
                                 0.0 if terminated else 1.0))
        if record_steps:
            step_rows.append(_step_row(episode, steps, next_obs, info, risk, recovered, reward))
        obs, obs_s = next_obs, next_obs_s
        if terminated or truncated:
            break
    row = {
        "seed": seed, "episode": episode, "steps": steps, "return": ret,
        "success": bool(info["success"]), "violation": bool(info["violation"]),
        "left_entrance": bool(info["left_entrance"]), "recovery_steps": recovery_steps,
        "progress_m": progress, "sim_time_s": float(info["sim_time_s"]),
        "wall_time_s": time.perf_counter() - t0, "layout": env.layout.name,
        "start_m": start_m, "lead_in": int(env.lead_in),
    }
    return EpisodeResult(row, step_rows)


def _policy_generators(agents) -> list:
    """The sampling generators of the policies that act: task policy, recovery policy."""
    return [p.generator for p in (agents.task_policy, agents.recovery_policy) if p is not None]


def evaluate_policy(
    config, agents, env, episodes: int, *, seed_base: tuple[int, ...] = (), gate=None,
    steps_out: list[dict[str, Any]] | None = None,
    before_step: Callable[[], None] | None = None, deterministic: bool = True,
    on_episode: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Deterministic test episodes (S18, S29): task mean action, recovery mean action, gate on,
    nothing stored, no training counter touched. Episode i reseeds `env` from
    (config.seed, *seed_base, i), so the same call gives the same episodes.

    `deterministic=False` (D-LEARN-4): the policies that trained, sampled as in training (task
    policy and recovery policy), same starts as the deterministic episodes of the same seed_base.
    Their noise comes from the learners' own generators, reseeded per episode from
    (config.seed, *seed_base, i, POLICY_NOISE) and restored afterwards, so the test is
    reproducible and leaves the learners' state as it found it.

    Returns the S37 rows (episode = 0..episodes-1); given `steps_out`, the steps.csv rows of every
    episode are appended to it; `before_step()` runs before each action (srlvic.video records
    the state there). Used for the periodic evaluations, the final test and
    `python -m srlvic.evaluate` (any env built by `make_env`, e.g. another layout).
    """
    a = config.agent
    scaler = ObsScaler.from_agent(a)
    gate = gate if gate is not None else make_gate(agents, float(a.eps_risk), gate_options(a))
    actor, seed = PolicyActor(agents.task_policy, deterministic, before_step), int(config.seed)
    generators = [] if deterministic else _policy_generators(agents)
    saved = [g.get_state() for g in generators]
    rows = []
    try:
        for i in range(int(episodes)):
            env.seed(derived_seed(seed, EVAL_ENV, *seed_base, i))
            for j, g in enumerate(generators):
                g.manual_seed(derived_seed(seed, EVAL_ENV, *seed_base, i, POLICY_NOISE, j))
            res = run_episode(env, scaler, gate, actor, deterministic, seed=seed, episode=i,
                              record_steps=steps_out is not None)
            rows.append(res.row)
            if on_episode is not None:  # the console's progress (final test)
                on_episode(res.row)
            if steps_out is not None:
                steps_out.extend(res.step_rows)
    finally:
        for g, state in zip(generators, saved, strict=True):
            g.set_state(state)
    return rows
