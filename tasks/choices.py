"""The allowed values of the task's and the controller's categorical settings, the slices of the
task's observation the safety critic may read (agent.risk_obs) and the task critics
(agent.critic), defined once (D-ARCH-11).

`srlvic.run.config_checks` validates a whole experiment config against these before a trial
starts; the modules that dispatch on a value (`tasks.maze_task`, `tasks.obstacles`,
`tasks.reward`) import them from here, and keep a one-line guard for callers that build the
environment without the launcher (`tasks.cli`, a notebook). Nothing here imports anything, so
validation stays as cheap as reading a config.
"""

from __future__ import annotations

OBSTACLES = ("ball", "box", "bolts")  # task.obstacle (D-GEN-5)
CONDIMS = (1, 3, 4, 6)  # task.ball_condim, task.floor_condim (MuJoCo's contact dimensions)
VIOLATION_SIGNALS = ("end", "window_mean", "step_max")  # task.violation_signal (S6)
REWARDS = ("paper", "progress")  # task.reward (S7)
FRICTION_CONES = ("pyramidal", "elliptic")  # task.friction_cone
DAMPINGS = ("literal", "inertia")  # controller.damping (S9)
IMPLEMENTATIONS = ("reference", "fast")  # controller.implementation (S13: the fast path)
# agent.risk_obs (D-SAFE-11): how many leading entries of the task's observation [F, T, P] the
# safety critic and the recovery policy read: the wrench (S15) or the wrench and the position.
RISK_OBS = {"wrench": 6, "wrench_position": 9}
# agent.critic (D-LEARN-12): SAC's twin critics with a Polyak target, or CrossQ's (agents/sac.py).
CRITICS = ("target", "crossq")
