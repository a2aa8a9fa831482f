"""MazeEnv: the RL-facing, gym-style wrapper of the composer maze task (WORKSPACE.md contract).

    env = MazeEnv(task_cfg, controller_cfg, seed, training=False)
    obs = env.reset(start_xy=None)                       # (9,) [Fx Fy Fz Tx Ty Tz Px Py Pz]
    obs, reward, terminated, truncated, info = env.step(action)   # action (4,) in [-1, 1]

- obs: contact wrench on the peg (maze axes, about the F/T site, force the environment exerts on
  the peg, S2) and the peg tip position in the maze frame (m); raw units, optional OU noise (S33).
- action: normalised [Kx, Ky, dPx, dPy] (S14); wrong shape, NaN/inf or outside [-1, 1] raises
  ValueError naming the problem, before anything reaches MuJoCo.
- terminated: violation, goal or entrance (S5); truncated: the horizon was reached (not terminal).
- Same seed -> same trajectory (one seeded RandomState drives the composer environment).
"""

from __future__ import annotations

import warnings

import numpy as np
from dm_control import composer

from tasks.follower import LOOKAHEAD, follower_move
from tasks.maze_task import MazeTask

# Importing dm_control.composer runs warnings.simplefilter('always', DeprecationWarning) for the
# whole process, so every library's deprecation warnings (torch's, 14 per trial worker)
# print in every run. Take that one filter back out: Python's defaults and the user's -W apply.
_COMPOSER_FILTER = ("always", None, DeprecationWarning, None, 0)
warnings.filters[:] = [f for f in warnings.filters if f != _COMPOSER_FILTER]

OBS_DIM = 9
ACTION_DIM = 4


def validate_action(action) -> np.ndarray:
    """Return the action as a float64 (4,) array or raise ValueError naming the problem (S14)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"action must be a numeric array of shape (4,), got {action!r}") from err
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action must have shape (4,) = [Kx, Ky, dPx, dPy], got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action contains NaN or inf: {a.tolist()}")
    if np.any(np.abs(a) > 1.0):
        bad = [i for i in range(ACTION_DIM) if abs(a[i]) > 1.0]
        raise ValueError(
            f"action outside [-1, 1] at index {bad} ([Kx, Ky, dPx, dPy]): {a.tolist()}"
        )
    return a


class MazeEnv:
    """Blind maze environment (S1-S15)."""

    observation_dim = OBS_DIM
    action_dim = ACTION_DIM

    def __init__(self, task_cfg, controller_cfg, seed: int, training: bool = False):
        self.task_cfg, self.controller_cfg = task_cfg, controller_cfg
        self.task = MazeTask(task_cfg, controller_cfg, training=training)
        self.horizon = int(task_cfg.horizon)
        self._env = composer.Environment(
            self.task,
            random_state=np.random.RandomState(seed),
            # gen:* draws a new layout per episode: its walls need a fresh model (D-GEN-4).
            recompile_mjcf_every_episode=self.task.family,
            strip_singleton_obs_buffer_dim=True,
        )
        self._noise_rng = np.random.RandomState(seed + 7919)
        self._noise = np.zeros(OBS_DIM)
        n = task_cfg.obs_noise
        self._noise_sigma = np.array([n.sigma_force] * 6 + [n.sigma_position] * 3)
        self._steps = 0
        self._done = True
        self.training = bool(training)
        self.lead_in = 0  # D-START-2: scripted actions before this episode's first RL action

    def seed(self, seed: int) -> None:
        """Reseeds every RNG of the environment, as the constructor does: the next reset's start
        noise (and all later draws) then depend on `seed` alone (resume = exact replay)."""
        self._env.random_state.seed(seed)
        self._noise_rng.seed(seed + 7919)

    @property
    def layout(self):
        """This episode's layout (gen:* draws a new one at every reset)."""
        return self.task.layout

    @property
    def physics(self):
        return self._env.physics

    @property
    def composer_env(self) -> composer.Environment:
        return self._env

    def _obs(self) -> np.ndarray:
        obs = np.concatenate([self.task.wrench, self.task.position])
        n = self.task_cfg.obs_noise
        if n.enabled:  # S33: Ornstein-Uhlenbeck noise, discretised per action
            self._noise += -n.theta * self._noise + self._noise_sigma * self._noise_rng.randn(
                OBS_DIM
            )
            obs = obs + self._noise
        return obs

    def reset(self, start_xy=None) -> np.ndarray:
        """New episode; start_xy (maze frame, m) overrides the noisy entrance start
        (S5, S21, S30). It may also be a callable(layout) -> xy, evaluated on the episode's own
        layout once it is drawn (gen:*: the offline points of each episode's maze)."""
        if callable(start_xy):
            self.task.start_xy_override = start_xy
        elif start_xy is not None:
            xy = np.asarray(start_xy, dtype=np.float64)
            if xy.shape != (2,) or not np.all(np.isfinite(xy)):
                raise ValueError(f"start_xy must be a finite (2,) array, got {start_xy!r}")
            self.task.start_xy_override = xy
        lead = self._draw_lead_in() if start_xy is None else 0
        self.task.lead_in_start = lead > 0
        try:
            self._env.reset()
        finally:
            self.task.start_xy_override = None
            self.task.lead_in_start = False
        self.lead_in = lead and self._lead_in(lead)
        self._steps = 0
        self._done = False
        self._noise[:] = 0.0
        return self._obs()

    def _draw_lead_in(self) -> int:
        """D-START-2: the length of this training episode's scripted lead-in (0 = none), drawn
        from the episode's seeded stream; nothing is drawn while task.demo_start_fraction is 0."""
        cfg = self.task_cfg
        if not self.training or cfg.demo_start_fraction <= 0:
            return 0
        rs = self._env.random_state
        if rs.uniform() >= cfg.demo_start_fraction:
            return 0
        return int(rs.randint(1, int(cfg.demo_start_actions) + 1))

    def _lead_in(self, actions: int) -> int:
        """Runs `actions` moves of the centreline follower (tasks.follower) from the entrance, at
        the normalised stiffness task.demo_start_k and moves of task.demo_start_dp: the episode then
        starts where the follower got to, the balls where it pushed them. A lead-in that ends the
        episode (violation, goal, entrance) is dropped for a plain start. Returns the actions run.
        """
        cfg = self.task_cfg
        k, dp = float(cfg.demo_start_k), float(cfg.demo_start_dp)
        for _ in range(actions):
            move = follower_move(self.layout, self.task.position[:2], dp, LOOKAHEAD)
            self._env.step(np.array([k, k, *np.clip(move / cfg.dp_max, -1.0, 1.0)]))
            if self.task.should_terminate_episode(None):
                self._env.reset()
                return 0
        return actions

    def step(self, action):
        a = validate_action(action)
        if self._done:
            raise RuntimeError("episode is over (or never started): call reset() first")
        self._env.step(a)
        self._steps += 1
        terminated = bool(self.task.should_terminate_episode(None))
        truncated = (not terminated) and self._steps >= self.horizon
        self._done = terminated or truncated
        info = dict(self.task.info)
        info["steps"] = self._steps
        return self._obs(), float(self.task.get_reward(None)), terminated, truncated, info
