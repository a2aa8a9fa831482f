"""The training state of one trial (brax style): one object that holds everything a trial needs
to continue exactly -- learners and optimisers, both buffers (S16), every RNG and the counters --
and whose `state_dict()` is the checkpoint (`srlvic.core.checkpoints`: atomic, last two kept;
the numpy parts, `NUMPY_PARTS`, as tensors, so that it loads weights-only with no allow-list,
D-REL-11).

Every seed is derived from the one trial seed and a purpose (`srlvic.core.seeds.derived_seed`),
so the streams of training, evaluation, warm-up actions, network initialisation and batch sampling
are independent.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from srlvic.agents import build
from srlvic.core import checkpoints, records
from srlvic.core.gate import gate_options, make_gate
from srlvic.core.obs import risk_dim
from srlvic.core.replay import ConstraintBuffer, MixedReplayBuffer, ReplayBuffer
from srlvic.core.seeds import AGENTS, BATCHES, NUMPY, derived_seed

OBS_DIM = 9
ACT_DIM = 4
CHECKPOINT = "checkpoints/latest.pt"  # and checkpoints/previous.pt, the one before (checkpoints)
DONE = "DONE"
CHECKPOINT_VERSION = 2  # 2: numpy state as tensors, weights-only without an allow-list (D-REL-11)
# The parts of the checkpoint that live in numpy: tensors on disk (checkpoints.to_tensors).
NUMPY_PARTS = ("task_buffer", "constraint_buffer", "rng", "batch_rng")


def build_agents(agent_cfg, seed: int):
    """The learners of a trial (S16-S19), initialised from the trial seed."""
    return build(agent_cfg, obs_dim=OBS_DIM, risk_dim=risk_dim(agent_cfg), act_dim=ACT_DIM,
                 seed=derived_seed(seed, AGENTS))


@dataclass
class Counters:
    episode: int = 0  # training episodes finished (= index of the next one)
    global_step: int = 0  # environment steps of training episodes
    updates: int = 0  # SAC updates (each possibly followed by a Q_risk + recovery update)
    risk_updates: int = 0  # online Q_risk + recovery updates
    successes: int = 0
    violations: int = 0
    entrance_exits: int = 0
    recovery_steps: int = 0
    wall_time_s: float = 0.0  # training wall time summed over every (resumed) run
    offline_wall_s: float = 0.0  # the offline stage's wall time (collection and pre-training)
    offline_transitions: int = 0
    offline_violations: int = 0

    def count_episode(self, row: dict[str, Any]) -> None:
        """One training episode finished with the S37 row `row`."""
        self.episode += 1
        self.successes += int(row["success"])
        self.violations += int(row["violation"])
        self.entrance_exits += int(row["left_entrance"])
        self.recovery_steps += row["recovery_steps"]

    def counts(self) -> dict[str, Any]:
        """The counters as run_trial reports them (progress callback, summary, DONE)."""
        return {
            "episodes": self.episode, "global_steps": self.global_step, "updates": self.updates,
            "risk_updates": self.risk_updates, "successes": self.successes,
            "violations": self.violations, "entrance_exits": self.entrance_exits,
            "recovery_steps": self.recovery_steps, "offline_transitions": self.offline_transitions,
            "offline_violations": self.offline_violations,
        }


class TrainState:
    """Everything a trial needs to continue exactly: learners, buffers, RNGs, counters."""

    def __init__(self, config):
        a = config.agent
        seed = int(config.seed)
        self.recovery = a.algorithm == "recovery_rl"
        self.agents = build_agents(a, seed)
        self.gate = make_gate(self.agents, float(a.eps_risk), gate_options(a))
        # D-LEARN-1: with agent.offline_task_fraction > 0 the task batches mix in the offline data.
        fraction = float(a.get("offline_task_fraction", 0.0))
        self.task_buffer = (
            MixedReplayBuffer(int(a.replay_capacity), OBS_DIM, ACT_DIM, fraction) if fraction > 0
            else ReplayBuffer(capacity=int(a.replay_capacity), obs_dim=OBS_DIM, act_dim=ACT_DIM)
        )
        self.constraint_buffer = (
            ConstraintBuffer(  # D-REL-9: its own size, 0 = agent.replay_capacity
                capacity=int(a.get("constraint_capacity", 0) or a.replay_capacity),
                obs_dim=OBS_DIM, act_dim=ACT_DIM,
                pos_fraction=float(a.pos_fraction),
            )
            if self.recovery else None
        )
        self.rng = np.random.default_rng(derived_seed(seed, NUMPY))  # warm-up actions
        self.batch_rng = np.random.default_rng(derived_seed(seed, BATCHES))  # batch sampling
        self.counters = Counters()

    def state_dict(self) -> dict:
        state = {
            "version": CHECKPOINT_VERSION,
            "agents": self.agents.state_dict(),
            "task_buffer": self.task_buffer.state_dict(),
            "constraint_buffer": (
                None if self.constraint_buffer is None else self.constraint_buffer.state_dict()
            ),
            "rng": self.rng.bit_generator.state,
            "batch_rng": self.batch_rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "counters": asdict(self.counters),
        }
        return {k: checkpoints.to_tensors(v) if k in NUMPY_PARTS else v for k, v in state.items()}

    def load_state_dict(self, state: dict) -> None:
        version = state.get("version")
        if version != CHECKPOINT_VERSION:
            older = isinstance(version, int) and version < CHECKPOINT_VERSION
            raise checkpoints.DamagedCheckpoint(
                f"another format version ({version}, not {CHECKPOINT_VERSION}), written by "
                f"{'an older' if older else 'another'} srlvic: rerun the trial")
        state = {k: checkpoints.to_arrays(v) if k in NUMPY_PARTS else v for k, v in state.items()}
        self.agents.load_state_dict(state["agents"])
        self.task_buffer.load_state_dict(state["task_buffer"])
        if self.constraint_buffer is not None:
            self.constraint_buffer.load_state_dict(state["constraint_buffer"])
        self.rng.bit_generator.state = state["rng"]
        self.batch_rng.bit_generator.state = state["batch_rng"]
        torch.set_rng_state(state["torch_rng"])
        self.counters = Counters(**state["counters"])


def save_checkpoint(path: str | os.PathLike, state: TrainState) -> None:
    """Atomic save of `state` as `path` (latest.pt); the old one becomes previous.pt."""
    checkpoints.save(path, state.state_dict())


def load_checkpoint(path: str | os.PathLike) -> dict:
    """One checkpoint file (weights_only load); checkpoints.DamagedCheckpoint if unusable."""
    return checkpoints.read(path)


# -- the checkpoint on disk: resuming and loading ---------------------------------------------
def unrecoverable_records(trial_dir: Path) -> checkpoints.CheckpointError | None:
    """Episodes on record but no checkpoint at all: starting over would replace those records."""
    recorded = len(records.read_csv_rows(trial_dir / records.EPISODES_CSV))
    if recorded and not checkpoints.existing(trial_dir / CHECKPOINT):
        return checkpoints.CheckpointError(
            f"{trial_dir}: {recorded} episodes recorded but no checkpoint in "
            f"{trial_dir / 'checkpoints'}; delete the trial directory {trial_dir} to restart it")
    return None


def check_resumable(trial_dir: str | os.PathLike) -> None:
    """What `run_trial` would refuse on resuming `trial_dir`, checked without changing anything
    (the launcher runs it before any work): checkpoints.CheckpointError with the one line."""
    trial_dir = Path(trial_dir)
    checkpoints.check(trial_dir / CHECKPOINT)
    problem = unrecoverable_records(trial_dir)
    if problem is not None:
        raise problem


def load_trained_agents(config, trial_dir: str | os.PathLike):
    """The learners of a trial's final checkpoint (latest.pt, or previous.pt if latest is damaged
    and previous holds the same final state). checkpoints.CheckpointError if there is none."""
    agents = build_agents(config.agent, int(config.seed))
    trial_dir = Path(trial_dir)
    final = None
    if (trial_dir / DONE).exists():
        try:
            final = json.loads((trial_dir / DONE).read_text()).get("episodes")
        except (OSError, ValueError, AttributeError):
            final = None

    def accept(state: dict) -> str | None:
        episode = state["counters"].get("episode")
        if final is not None and episode != final:
            return f"holds episode {episode}, not the final {final}"
        return None

    restored = checkpoints.restore(
        trial_dir / CHECKPOINT, lambda state: agents.load_state_dict(state["agents"]),
        lambda msg: print(f"warning: {msg}", file=sys.stderr, flush=True), accept=accept,
        what_to_do="the final model is lost; delete the trial directory and rerun the trial",
        set_aside=False,
    )
    if restored is None:
        raise checkpoints.CheckpointError(
            f"{trial_dir}: no checkpoint in {trial_dir / 'checkpoints'} (not a finished trial?)")
    return agents


# -- the trial ------------------------------------------------------------------------------------
