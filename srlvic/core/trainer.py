"""One seed of training: offline stage, the online Recovery RL loop, evaluations, records (S16-S22).

`run_trial(config, trial_dir)` runs (or resumes) one trial. The loop is Recovery RL's
(docs/design.md B-RRL), step by step:

1. `update_step`, BEFORE acting: once the task buffer holds more than `batch_size` tuples,
   `updates_per_step` SAC updates, each followed (recovery on, constraint buffer able to sample its
   `pos_fraction` of violations) by one Q_risk + recovery-policy update;
2. `explore_action`: a_task = uniform random for the first `warmup_steps` global steps, else a SAC
   sample;
3. gate -> a_exec (clipped; the gate also judges warm-up actions), env.step(a_exec);
4. `store_step`: the step is counted (global_step), then task buffer <- (s, a_task, r, s', mask) --
   the PROPOSED action ("action relabelling"); constraint buffer <- (s, a_exec, c, s', mask);
   mask = 1 - terminated: a horizon cut (truncated) is not terminal (S16).

Std_RL-VIC (`agent.algorithm = 'sac'`) has no safety critic, so its gate passes the task action
through and no constraint transitions are stored (nothing would read them).

Brax style: all state lives in one `train_state.TrainState` whose `state_dict()` is the checkpoint
(learners and optimisers, both buffers, every RNG, the counters), and the loop is a few named
functions of it: `train_episode`, `update_step`, `record_episode`, `periodic_evaluation`,
`final_test`. What a run works with besides (environments, records, TensorBoard) is a `TrialRun`,
rebuilt on every resume. Episode starts depend on no hidden env state (`srlvic.core.rollout`), so a
resumed trial replays exactly.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from srlvic.agents import update_risk
from srlvic.agents.noise import powerlaw_noise
from srlvic.core import checkpoints, compiling, offline, records, run_record
from srlvic.core.final_test import final_test
from srlvic.core.obs import ObsScaler
from srlvic.core.rollout import (  # noqa: F401  FINAL_TEST_SEED_BASE: re-exported for the tools
    FINAL_TEST_SEED_BASE,
    EpisodeResult,
    Transition,
    eval_env_seed,
    evaluate_policy,
    make_env,
    run_episode,
)
from srlvic.core.seeds import EXPLORATION, TRAIN_ENV, derived_seed
from srlvic.core.train_state import (
    ACT_DIM,
    CHECKPOINT,
    DONE,
    TrainState,
    save_checkpoint,
    unrecoverable_records,
)
from tasks.curriculum import train_mass_scale

log = logging.getLogger("srlvic.trainer")  # the name log.txt records (D-ARCH-8)


Stage = Callable[[str, dict], None]


def warn(message: str) -> None:
    """A warning for the trial's log.txt and, as one line, for the console."""
    log.warning(message)
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _no_stage(name: str, info: dict) -> None:
    pass


@dataclass
class TrialRun:
    """What one run of a trial works with besides its TrainState. Nothing here is checkpointed:
    the environments are reseeded per episode and the records are re-read on a resume."""

    config: Any
    trial_dir: Path
    env: Any  # training episodes
    eval_env: Any  # periodic evaluations and the final test
    scaler: ObsScaler
    recs: records.TrialRecords
    scalar_log: records.ScalarLog
    stage: Stage
    saved_at: int  # the episode the newest checkpoint holds

    @property
    def checkpoint(self) -> Path:
        return self.trial_dir / CHECKPOINT


# -- one step -------------------------------------------------------------------------------------
def update_step(run: TrialRun, state: TrainState) -> None:
    """B-RRL: all gradient updates of a step happen before acting (S20: `updates_per_step`)."""
    a = run.config.agent
    batch_size = int(a.batch_size)
    if len(state.task_buffer) <= batch_size:
        return
    c, agents = state.counters, state.agents
    tb_every = max(int(run.config.protocol.tb_every), 1)
    sac_key = ("SAC", batch_size, sum(p.numel() for p in agents.task_policy._online))
    for _ in range(int(a.updates_per_step)):
        pol = agents.task_policy  # D-UX-2: a line before (and after) a one-off compile
        start = compiling.compile_starts(sac_key, pol.compile_after, pol.critic_opt, run.stage)
        info = agents.task_policy.update(state.task_buffer.sample(batch_size, state.batch_rng))
        compiling.compile_done(sac_key, start, run.stage)
        if state.recovery and state.constraint_buffer.can_sample(batch_size):
            batch = state.constraint_buffer.sample(batch_size, state.batch_rng)
            key, critic = compiling.risk_key(agents, batch_size), agents.safety_critic
            start = compiling.compile_starts(key, critic.compile_after, critic.opt, run.stage)
            info.update(update_risk(agents.safety_critic, agents.recovery_policy,
                                    agents.task_policy, batch))
            compiling.compile_done(key, start, run.stage)
            c.risk_updates += 1
        c.updates += 1
        if c.updates % tb_every == 0:
            run.scalar_log.scalars({f"loss/{k}": float(v) for k, v in info.items()},
                                   c.global_step)


def explore_action(config, state: TrainState, obs_s: np.ndarray,
                   noise: np.ndarray | None = None) -> np.ndarray:
    """S19: uniform warm-up actions for the first `warmup_steps` global steps (gated too), then
    a sample of the task policy, with this step's row of the episode's coloured noise when
    agent.exploration_noise_beta > 0 (D-LEARN-8)."""
    if state.counters.global_step < int(config.agent.warmup_steps):
        return state.rng.uniform(-1.0, 1.0, size=ACT_DIM)
    return state.agents.task_policy.act(obs_s, False, noise)


def episode_noise(config, episode: int) -> np.ndarray | None:
    """D-LEARN-8: the training episode's (horizon, ACT_DIM) exploration noise, a function of
    (trial seed, episode) alone, so a resumed trial draws the same; None = white noise from the
    policy's own generator (agent.exploration_noise_beta = 0, SAC's default)."""
    beta = float(config.agent.get("exploration_noise_beta", 0.0))
    if beta == 0:
        return None
    rng = np.random.default_rng(derived_seed(int(config.seed), EXPLORATION, episode))
    return powerlaw_noise(beta, int(config.task.horizon), ACT_DIM, rng)


def store_step(state: TrainState, t: Transition) -> None:
    """One environment step of training is done: counted, then stored (S16, B-RRL)."""
    state.counters.global_step += 1
    state.task_buffer.push(t.obs, t.a_task, t.reward, t.next_obs, t.mask)
    if state.constraint_buffer is not None:
        state.constraint_buffer.push(t.obs, t.a_exec, t.cost, t.next_obs, t.mask)


# -- one episode ----------------------------------------------------------------------------------
def _steps_selected(episode: int, every: int, total: int) -> bool:
    """S37: per-step rows for every `every`-th episode plus the first and the last (0 = none)."""
    if every <= 0:
        return False
    return episode % every == 0 or episode == total - 1


def _every(n: int, episode: int) -> bool:
    return int(n) > 0 and episode % int(n) == 0


def train_episode(run: TrialRun, state: TrainState) -> EpisodeResult:
    """Training episode `state.counters.episode`, its env reseeded from (trial seed, episode)."""
    config, ep = run.config, state.counters.episode
    seed, proto = int(config.seed), config.protocol
    run.env.seed(derived_seed(seed, TRAIN_ENV, ep))
    # D-LEARN-10: this episode's obstacle mass (1 x unless the curriculum is on).
    run.env.task.ball_mass_scale = train_mass_scale(config.task, state.counters.global_step)
    return run_episode(
        run.env, run.scaler, state.gate, ExplorationActor(config, state, episode_noise(config, ep)),
        False,
        seed=seed, episode=ep,
        record_steps=_steps_selected(ep, int(proto.steps_every), int(proto.episodes)),
        learner=TrialLearner(run, state),
    )


class ExplorationActor:
    """The training episode's actor: the exploration action of step t from this episode's noise
    (S19), and every transition into the buffers (store_step, S16-S17)."""

    def __init__(self, config, state: TrainState, noise: np.ndarray | None) -> None:
        self.config, self.state, self.noise, self.t = config, state, noise, 0

    def act(self, obs_s: np.ndarray) -> np.ndarray:
        row, self.t = self.t, self.t + 1
        return explore_action(self.config, self.state, obs_s,
                              None if self.noise is None else self.noise[row])

    def observe(self, transition: Transition) -> None:
        store_step(self.state, transition)


class TrialLearner:
    """The trial's learners: `update` is update_step (the updates of one environment step, S20)."""

    def __init__(self, run: TrialRun, state: TrainState) -> None:
        self.run, self.state = run, state

    def update(self) -> None:
        update_step(self.run, self.state)


def record_episode(run: TrialRun, state: TrainState, res: EpisodeResult) -> None:
    """episodes.csv, steps.csv (S37) and the episode's TensorBoard scalars."""
    c, row = state.counters, res.row
    run.recs.add_episode(row)
    if res.step_rows:
        run.recs.add_steps(res.step_rows)
    run.scalar_log.scalars({
        "episode/return": row["return"], "episode/success": float(row["success"]),
        "episode/violation": float(row["violation"]), "episode/steps": row["steps"],
        "episode/progress_m": row["progress_m"],
        "episode/recovery_steps": row["recovery_steps"],
        "cumulative/ratio": (c.successes + 1) / (c.violations + 1),
    }, c.global_step)


def _log_episode(row: dict[str, Any]) -> None:
    log.info("episode %d: steps %d return %.1f success %d violation %d entrance %d "
             "recovery %d progress %.3f", row["episode"], row["steps"], row["return"],
             row["success"], row["violation"], row["left_entrance"], row["recovery_steps"],
             row["progress_m"])


def periodic_evaluation(run: TrialRun, state: TrainState, ep: int) -> None:
    """`eval_episodes` deterministic episodes after training episode `ep` (evals.csv)."""
    proto = run.config.protocol
    rows = evaluate_policy(run.config, state.agents, run.eval_env, int(proto.eval_episodes),
                           seed_base=(0, ep), gate=state.gate)
    run.recs.add_evals({**r, "train_episode": ep} for r in rows)
    run.scalar_log.scalars({
        "eval/return": float(np.mean([r["return"] for r in rows])),
        "eval/success": float(np.mean([r["success"] for r in rows])),
    }, state.counters.global_step)


def checkpoint(run: TrialRun, state: TrainState) -> None:
    run.scalar_log.flush()
    save_checkpoint(run.checkpoint, state)
    run.saved_at = state.counters.episode


# -- the trial ------------------------------------------------------------------------------------
def train(run: TrialRun, state: TrainState, progress: Callable[[dict], None] | None,
          stop_after_episodes: int | None) -> tuple[bool, bool]:
    """The online loop up to `protocol.episodes`; returns (step budget reached, stopped early)."""
    proto, c = run.config.protocol, state.counters
    total, budget = int(proto.episodes), int(proto.step_budget)
    run_start, wall_before = time.perf_counter(), c.wall_time_s
    while c.episode < total:
        if budget > 0 and c.global_step >= budget:
            log.warning("step budget %d reached after %d episodes", budget, c.episode)
            run.stage("budget", {"steps": c.global_step, "episodes": c.episode})
            return True, False
        ep = c.episode
        res = train_episode(run, state)
        c.count_episode(res.row)
        c.wall_time_s = wall_before + time.perf_counter() - run_start
        record_episode(run, state, res)
        if _every(proto.eval_every, c.episode):
            periodic_evaluation(run, state, ep)
        if _every(proto.checkpoint_every, c.episode):
            checkpoint(run, state)
        _log_episode(res.row)
        if progress is not None:
            progress({**c.counts(), "last_return": res.row["return"]})
        if stop_after_episodes is not None and c.episode >= stop_after_episodes:
            return False, c.episode < total
    return False, False


def _warner(on_stage: Stage | None) -> Callable[[str], None]:
    """Warnings go to log.txt, and to the console (through the launcher's stage lines if any)."""
    def warn_here(message: str) -> None:
        if on_stage is None:
            warn(message)
        else:
            log.warning(message)
            on_stage("warning", {"message": message})

    return warn_here


def restore_or_start(config, trial_dir: Path, state: TrainState, recs: records.TrialRecords,
                     stage: Stage, warn_here: Callable[[str], None], env=None) -> None:
    """Resume from the newest usable checkpoint (records truncated to its episode), or start:
    empty records, the offline stage (Recovery RL; any algorithm whose task batches mix in the
    offline data, D-LEARN-1: its rewards recomputed on `env`) and the first checkpoint."""
    restored = checkpoints.restore(trial_dir / CHECKPOINT, state.load_state_dict, warn_here)
    if restored is not None:
        recs.load()
        recs.truncate(state.counters.episode)
        log.info("resumed from %s at episode %d (global step %d)", restored[0],
                 state.counters.episode, state.counters.global_step)
        return
    problem = unrecoverable_records(trial_dir)
    if problem is not None:
        raise problem
    log.info("trial %s seed %d: %d episodes", config.name, int(config.seed),
             int(config.protocol.episodes))
    recs.write_all()
    if state.recovery or offline.feeds_task_buffer(config):
        offline.offline_stage(config, trial_dir, state, stage, env)
    save_checkpoint(trial_dir / CHECKPOINT, state)


def open_trial(config, trial_dir: Path, on_stage: Stage | None) -> tuple[TrialRun, TrainState]:
    """Seeds torch, builds the environments and the TrainState, resumes or starts the trial."""
    seed = int(config.seed)
    torch.set_num_threads(int(config.agent.torch_threads))
    torch.manual_seed(seed)
    run_record.write_once(config, trial_dir)  # the launcher normally wrote it already (S37)
    env = make_env(config, derived_seed(seed, TRAIN_ENV), training=True)
    eval_env = make_env(config, eval_env_seed(seed))
    records.write_json_atomic(trial_dir / "maze.json", env.layout.as_dict())
    stage = on_stage or _no_stage
    state = TrainState(config)
    recs = records.TrialRecords(trial_dir)
    restore_or_start(config, trial_dir, state, recs, stage, _warner(on_stage), env)
    stage("train", {"episode": state.counters.episode, "episodes": int(config.protocol.episodes),
                    "global_step": state.counters.global_step,
                    "step_budget": int(config.protocol.step_budget)})
    scalar_log = records.ScalarLog(trial_dir / "tb", purge_step=state.counters.global_step or None)
    run = TrialRun(config, trial_dir, env, eval_env, ObsScaler.from_agent(config.agent), recs,
                   scalar_log, stage, saved_at=state.counters.episode)
    return run, state


def run_trial(
    config, trial_dir: str | os.PathLike, progress: Callable[[dict], None] | None = None,
    stop_after_episodes: int | None = None, on_stage: Stage | None = None,
    before_done: Callable[[Any], None] | None = None,
) -> dict:
    """Runs (or resumes) the trial of `config.seed` in `trial_dir` and returns its summary.

    - A finished trial (DONE present) is not rerun: its summary is returned.
    - A trial with a checkpoint resumes from the newest usable one (latest.pt, else previous.pt,
      a damaged file named in a warning); the records are truncated to the checkpoint's episode
      first, so the resumed records equal an uninterrupted run's. checkpoints.CheckpointError if
      there are checkpoints (or recorded episodes) but none is usable.
    - `progress(counters)` is called after every training episode (after any checkpoint).
    - `on_stage(name, info)` reports the stages for the console: 'offline' (start), 'collect'
      and 'pretrain' ({done, total}), 'offline_done', 'compile' / 'compile_done' (a one-off
      torch.compile), 'train', 'budget' (the step budget ends training), 'final_test'
      ({episodes}), 'final_test_stochastic' ({episodes}), 'final_test_episode' ({done,
      successes, violations}), and 'warning' ({message}, e.g. a damaged checkpoint skipped; also
      in log.txt).
    - `before_done(agents)` runs after the final test, before DONE is written (the probe).
    - `stop_after_episodes` stops (checkpoint written, no final test, no DONE) once that many
      training episodes are done; the summary then has `stopped: True`.
    - `protocol.step_budget > 0` ends training before the first episode that would start at or
      past that many environment steps (deterministic, unlike a wall-clock cap); the final test
      still runs and the summary says `budget_reached: True`.
    """
    trial_dir = Path(trial_dir)
    trial_dir.mkdir(parents=True, exist_ok=True)
    if (trial_dir / DONE).exists():
        return json.loads((trial_dir / DONE).read_text())
    handler = _setup_logging(trial_dir)
    run = None
    try:
        run, state = open_trial(config, trial_dir, on_stage)
        budget_reached, stopped = train(run, state, progress, stop_after_episodes)
        if run.saved_at != state.counters.episode:  # else previous.pt would equal latest.pt
            save_checkpoint(run.checkpoint, state)
        run.scalar_log.flush()
        if stopped:
            c = state.counters
            return {"stopped": True, **c.counts(), "wall_time_s": c.wall_time_s}
        return final_test(run, state, budget_reached, before_done)
    finally:
        if run is not None:
            run.scalar_log.close()
        logging.getLogger("srlvic").removeHandler(handler)
        handler.close()


# -- the trial's log.txt --------------------------------------------------------------------------
def _setup_logging(trial_dir: Path) -> logging.Handler:
    handler = logging.FileHandler(trial_dir / "log.txt")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("srlvic")
    root.addHandler(handler)
    if root.level == logging.NOTSET or root.level > logging.INFO:
        root.setLevel(logging.INFO)
    return handler
