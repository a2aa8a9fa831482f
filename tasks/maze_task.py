"""The blind maze task (S5-S7, S13-S15) as a dm_control composer Task.

Entities: `MazeArena` (root), `Panda` with the `Peg` attached at its flange, three `Ball`s.
One environment step = one RL action (S13): `before_step` de-normalises the action (S14), projects
the stiffness (S12, skipped for the constant-stiffness option S25) and sets x_d = x + [dPx, dPy, 0]
with the height and vertical orientation fixed; the impedance law (tasks.control) then runs every
1 ms physics step for the action period. Two implementations (config `controller.implementation`):
- 'reference': the law runs in `before_substep`, composer steps physics `n_substeps` times;
- 'fast': composer steps physics once per action; `before_step` advances the first n-1 physics
  steps in a tight raw-MuJoCo loop (mj_step2 -> mj_step1 -> law, the same ordering dm_control's
  legacy step uses), the last one goes through `before_substep` as in 'reference'. Same equations,
  same order: tests/tasks/test_fast_path.py checks the trajectories agree.
`after_step` evaluates the end-of-action F/T sample, violation (S6), goal, entrance (S5) and reward
(S7); the observables `wrench` (6) and `position` (3) read those cached values.
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable

from tasks import generate_layout, ik, obstacles, perturbations
from tasks.choices import IMPLEMENTATIONS, REWARDS, VIOLATION_SIGNALS
from tasks.control import ImpedanceController, denormalise_action, stiffness_projection
from tasks.curriculum import ObstacleMass
from tasks.maze import MazeArena
from tasks.panda import HOME_QPOS, Panda
from tasks.peg import ContactWrench, Peg
from tasks.reward import judge_position, step_reward


class MazeTask(composer.Task):
    """Peg pushing through a blind maze with heavy balls (S1-S7)."""

    def __init__(self, task_cfg, controller_cfg, training: bool = False):
        self.training = bool(training)  # D-START-1: training starts may use task.train_start_s
        self.ball_mass_scale = 1.0  # D-LEARN-10: set by the trainer before a training reset
        # S33 / D-GEN-7: a named perturbation set (tasks/perturbations; 'none' = as trained).
        self.perturbation = perturbations.load(task_cfg.perturbation, tuple(task_cfg.keys()))
        task_cfg = self.perturbation.configure(task_cfg)
        self.cfg, self.ctrl_cfg = task_cfg, controller_cfg
        self._offset = np.asarray(self.perturbation.base_offset, dtype=float)
        self._ft_history = collections.deque(maxlen=self.perturbation.ft_delay_steps + 1)
        if task_cfg.violation_signal not in VIOLATION_SIGNALS:
            raise ValueError(f"task.violation_signal must be one of {VIOLATION_SIGNALS}")
        if task_cfg.reward not in REWARDS:
            raise ValueError(f"task.reward must be one of {REWARDS}")
        if controller_cfg.implementation not in IMPLEMENTATIONS:
            raise ValueError(f"controller.implementation must be one of {IMPLEMENTATIONS}")
        # gen:* (D-GEN-4): a new generated layout every episode, drawn from the episode's seeded
        # stream in initialize_episode_mjcf; the model is rebuilt around it (MazeEnv recompiles).
        self.family = task_cfg.layout == generate_layout.FAMILY
        self.layout = self._load(generate_layout.FIRST_OF_FAMILY if self.family
                                 else task_cfg.layout)
        self._arena = MazeArena(self.layout, task_cfg.maze_origin, task_cfg.table_height,
                                task_cfg.wall_height, task_cfg.physics_timestep,
                                task_cfg.peg_friction, task_cfg.floor_friction,
                                task_cfg.floor_condim, task_cfg.floor_priority)
        if np.any(self._offset):  # the maze sits where the robot does not expect it
            self._arena.set_offset(self._offset)
        root = self._arena.mjcf_model
        # Friction model (docs/calibration.md): cone, impratio and noslip iterations. MuJoCo's soft
        # friction lets a pushed ball creep below its Coulomb limit; noslip removes that creep.
        root.option.cone = task_cfg.friction_cone
        root.option.impratio = float(task_cfg.impratio)
        root.option.noslip_iterations = int(task_cfg.noslip_iterations)
        self.panda = Panda(controller_cfg.armature, controller_cfg.torque_limits)
        self.peg = Peg(task_cfg.peg_radius, task_cfg.peg_length, task_cfg.peg_mass,
                       task_cfg.peg_friction)
        self.panda.attach(self.peg)
        self._arena.attach(self.panda)
        # S4 / S34: the obstacles of task.obstacle ('ball', 'box', 'bolts'; tasks/obstacles.py).
        self._placements = obstacles.build(task_cfg)
        self.balls = [p.entity for p in self._placements]
        self._ball_frames = [self._arena.add_free_entity(b) for b in self.balls]
        self.n_substeps = int(round(task_cfg.action_period / task_cfg.physics_timestep))
        if abs(self.n_substeps * task_cfg.physics_timestep - task_cfg.action_period) > 1e-9:
            raise ValueError("task.action_period must be a multiple of task.physics_timestep")
        self.fast = controller_cfg.implementation == "fast"
        self.action_period = float(task_cfg.action_period)
        # 'fast': composer sees one physics step per action (control_timestep = physics timestep);
        # the other n_substeps - 1 run in `before_step`. `action_period` is the real RL period.
        self.set_timesteps(
            task_cfg.physics_timestep if self.fast else task_cfg.action_period,
            task_cfg.physics_timestep,
        )
        self.start_xy_override = None
        self.lead_in_start = False  # D-START-2: MazeEnv runs a lead-in from the entrance
        # Optional callable(task) after every physics step (calibration, tests); None in training.
        self.monitor = None
        # Cached per-action results (read by observables, reward, termination, MazeEnv info).
        self.wrench = np.zeros(6)
        # S2 sensor bandwidth: first-order low-pass of the contact wrench at ft_cutoff_hz, run at
        # physics rate (0 = the unfiltered contact solution sampled at the end of the action).
        self.ft_filtered = float(task_cfg.ft_cutoff_hz) > 0
        if self.ft_filtered:
            tau_f = 1.0 / (2.0 * np.pi * float(task_cfg.ft_cutoff_hz))
            self._ft_alpha = task_cfg.physics_timestep / (tau_f + task_cfg.physics_timestep)
        self._wrench_f = np.zeros(6)
        self.position = np.zeros(3)
        self.info: dict = {}
        self._reward = 0.0
        self._terminated = False
        self._obs = {
            "wrench": observable.Generic(lambda physics: self.wrench.copy()),
            "position": observable.Generic(lambda physics: self.position.copy()),
        }
        for obs in self._obs.values():
            obs.enabled = True

    def _load(self, name: str):
        c = self.cfg
        return generate_layout.load_layout(name, c.channel_width, c.wall_thickness,
                                           c.corner_chamfer)

    # ---- composer plumbing ---------------------------------------------------------------------
    def initialize_episode_mjcf(self, random_state):
        """gen:*: this episode's layout, gen:<drawn seed>, and its walls (model rebuilt after)."""
        if self.family:
            self.layout = self._load(f"gen:{int(random_state.randint(2**31 - 1))}")
            self._arena.set_layout(self.layout)

    @property
    def root_entity(self):
        return self._arena

    @property
    def task_observables(self):
        return self._obs

    def after_compile(self, physics, random_state):
        m, d = physics.model.ptr, physics.data.ptr
        self._m, self._d = m, d
        bind = physics.bind
        self._joint_ids = np.array(bind(self.panda.joints).element_id)
        self._qpos_ids = np.array(m.jnt_qposadr[self._joint_ids])
        self._dof_ids = np.array(m.jnt_dofadr[self._joint_ids])
        self._act_ids = np.array(bind(self.panda.actuators).element_id)
        if not np.array_equal(self._act_ids, np.arange(self._act_ids[0], self._act_ids[0] + 7)):
            raise RuntimeError("panda actuators must be contiguous")
        self._ctrl = d.ctrl[self._act_ids[0]: self._act_ids[0] + 7]
        self._tip_id = bind(self.peg.tip_site).element_id
        self._ft_id = bind(self.peg.ft_site).element_id
        self._peg_geoms = [int(g) for g in bind(self.peg.geoms).element_id]
        self._ball_qpos, self._ball_dof = [], []
        for frame in self._ball_frames:
            jid = m.body_jntadr[physics.bind(frame).element_id]
            self._ball_qpos.append(int(m.jnt_qposadr[jid]))
            self._ball_dof.append(int(m.jnt_dofadr[jid]))
        self.sensor = ContactWrench(m, d, self._peg_geoms, self._ft_id)
        self.perturbation.apply_model(physics, self._arena.walls, self.balls)
        self._obstacle_mass = ObstacleMass(m, [physics.bind(f).element_id
                                               for f in self._ball_frames])  # D-LEARN-10
        c = self.ctrl_cfg
        self.controller = ImpedanceController(
            m, d, self._tip_id, self._dof_ids, c.kz, c.rot_factor, c.zeta, c.damping, c.rz_damping,
            c.nullspace_stiffness, c.torque_limits, c.torque_rate_limit,
            self.cfg.physics_timestep,
        )
        self._tip_xpos = d.site_xpos[self._tip_id]
        # Target orientation (S9): the home pose's tip orientation, peg pointing straight down.
        d.qpos[self._qpos_ids] = HOME_QPOS
        mujoco.mj_kinematics(m, d)
        self.quat_d = np.zeros(4)
        mujoco.mju_mat2Quat(self.quat_d, d.site_xmat[self._tip_id])
        self.tip_z = self._arena.origin[2] + self.cfg.tip_height

    # ---- episode -------------------------------------------------------------------------------
    def start_xy(self, random_state) -> np.ndarray:
        """S5: start_offset inside the entrance, uniform noise up to start_noise per axis."""
        if callable(self.start_xy_override):  # a point of this episode's layout (MazeEnv.reset)
            return np.asarray(self.start_xy_override(self.layout), dtype=float)[:2]
        if self.start_xy_override is not None:
            return np.asarray(self.start_xy_override, dtype=float)[:2]
        lay = self.layout
        xy = lay.entrance + self.cfg.start_offset * lay.entrance_dir
        if self.training and self.cfg.train_start_s > 0 and not self.lead_in_start:
            xy = self._exploring_start(random_state, xy)
        return xy + random_state.uniform(-self.cfg.start_noise, self.cfg.start_noise, size=2)

    def _exploring_start(self, random_state, entrance_xy: np.ndarray) -> np.ndarray:
        """D-START-1: a centreline point at arc length ~ U(start_offset, train_start_s), off the
        ball row (a peg start must clear every ball by 1 cm); the entrance after 100 misses."""
        cfg, lay = self.cfg, self.layout
        s0 = lay.ball_start_s if lay.ball_start_s is not None else cfg.ball_start_s
        clear = cfg.ball_radius + cfg.peg_radius + 0.01
        lo, hi = s0 - clear, s0 + (cfg.ball_count - 1) * cfg.ball_spacing + clear
        top = min(float(cfg.train_start_s), lay.length - cfg.goal_tolerance - 0.01)
        for _ in range(100):
            s = random_state.uniform(cfg.start_offset, max(top, cfg.start_offset))
            if cfg.ball_count == 0 or not lo < s < hi:
                return lay.point_at(s)
        return entrance_xy

    def initialize_episode(self, physics, random_state):
        m, d = self._m, self._d
        # D-LEARN-10: training episodes weigh ball_mass_scale x the obstacles' mass, others 1 x.
        self._obstacle_mass.apply(m, self.ball_mass_scale if self.training else 1.0)
        xy = self.start_xy(random_state)
        target = self._arena.to_world([xy[0], xy[1], self.cfg.tip_height])
        q, _ = ik.solve_site_pose(m, d, self._tip_id, self._qpos_ids, self._dof_ids, target,
                                  self.quat_d, HOME_QPOS)
        d.qpos[:] = m.qpos0
        d.qpos[self._qpos_ids] = q
        d.qvel[:] = 0.0
        d.act[:] = 0.0
        d.ctrl[:] = 0.0
        lay = self.layout
        # S4: the layout's own ball start where it has one (generated layouts), else the config's.
        s0 = lay.ball_start_s if lay.ball_start_s is not None else self.cfg.ball_start_s
        for place, adr in zip(self._placements, self._ball_qpos, strict=True):
            xy, quat = obstacles.pose(lay, s0 + place.slot * self.cfg.ball_spacing, place)
            d.qpos[adr: adr + 3] = self._arena.to_world([*(xy + self._offset), place.height])
            d.qpos[adr + 3: adr + 7] = quat
        mujoco.mj_forward(m, d)
        self.controller.reset(target, self.quat_d, q, d.qfrc_bias[self._dof_ids])
        self.controller.set_gains(self.cfg.k_min, self.cfg.k_min)
        self.controller.update_nullspace()
        self._ctrl[:] = self.controller.tau
        self.wrench[:] = self.sensor.compute()
        self._wrench_f[:] = self.wrench
        self._ft_history.clear()
        self._ft_history.append(self.wrench.copy())
        if self.perturbation.changes_sensing:
            self.perturbation.sense(self.wrench, random_state)
        self.position[:] = self._tip_xpos - self._arena.origin
        self._prev_progress = lay.progress(self.position[:2] - self._offset)
        self._sub_fmax = 0.0
        self._sub_fsum = 0.0
        self._sub_n = 0
        self._terminated = False
        self._reward = 0.0
        self.info = {}

    # ---- one action ------------------------------------------------------------------------------
    def before_step(self, physics, action, random_state):
        cfg = self.cfg
        kx, ky, dpx, dpy = denormalise_action(action, cfg.k_min, cfg.k_max, cfg.dp_max,
                                              cfg.constant_stiffness)
        if cfg.constant_stiffness > 0:
            kx_s, ky_s = kx, ky  # S25: the constant K, no projection
        else:
            kx_s, ky_s = stiffness_projection(kx, ky, dpx, dpy)
        x = self._tip_xpos
        x_d = np.array([x[0] + dpx, x[1] + dpy, self.tip_z])
        self.controller.set_target(x_d, kx_s, ky_s)
        self._action_info = {"kx_star": kx_s, "ky_star": ky_s, "dpx": dpx, "dpy": dpy}
        self._sub_fmax = 0.0
        self._sub_fsum = 0.0
        self._sub_n = 0
        if self.fast:
            self._raw_substeps(self.n_substeps - 1)

    def _raw_substeps(self, n: int) -> None:
        """n physics steps, state after mj_step1 on entry and exit (fast path)."""
        m, d = self._m, self._d
        ctrl, law = self._ctrl, self.controller.compute
        per_step = (self.cfg.violation_signal != "end" or self.monitor is not None
                    or self.ft_filtered or self.perturbation.ft_delay_steps > 0)
        for _ in range(n):
            ctrl[:] = law()
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
            if per_step:
                self.after_substep(None, None)

    def read_wrench(self) -> np.ndarray:
        """Contact wrench for the current state (S2). After mj_step1 the contact list is new but
        the constraint forces are not yet solved, so finish the forward pass first (actuation,
        acceleration, constraint; no sensors). It writes only quantities mj_step2 recomputes, so
        the trajectory is unchanged."""
        if not self.sensor.in_contact():  # exact: the wrench sums peg contacts only
            self.sensor.wrench[:] = 0.0
            return self.sensor.wrench
        mujoco.mj_forwardSkip(self._m, self._d, mujoco.mjtStage.mjSTAGE_VEL, 1)
        return self.sensor.compute()

    def _sense(self) -> np.ndarray:
        """The F/T reading after this physics step: the contact wrench, low-passed when the
        sensor has a finite bandwidth (S2, task.ft_cutoff_hz)."""
        w = self.read_wrench()
        if self.ft_filtered:
            self._wrench_f += self._ft_alpha * (w - self._wrench_f)
            w = self._wrench_f
        if self.perturbation.ft_delay_steps:  # a sensor that lags the physics (D-GEN-7)
            self._ft_history.append(w.copy())
        return w

    def _record_substep(self) -> None:
        f = float(np.linalg.norm(self._sense()[:3]))
        self._sub_fmax = max(self._sub_fmax, f)
        self._sub_fsum += f
        self._sub_n += 1

    def before_substep(self, physics, action, random_state):
        self._ctrl[:] = self.controller.compute()

    def after_substep(self, physics, random_state):
        if self.cfg.violation_signal != "end":
            self._record_substep()
        elif self.ft_filtered or self.perturbation.ft_delay_steps:
            self._sense()
        if self.monitor is not None:
            self.monitor(self)

    def after_step(self, physics, random_state):
        cfg, lay = self.cfg, self.layout
        if self.perturbation.ft_delay_steps:
            self.wrench[:] = self._ft_history[0]  # the sample ft_delay_steps physics steps ago
        else:
            self.wrench[:] = self._wrench_f if self.ft_filtered else self.read_wrench()
        if self.perturbation.changes_sensing:
            self.perturbation.sense(self.wrench, random_state)
        self.position[:] = self._tip_xpos - self._arena.origin
        f_end = float(np.linalg.norm(self.wrench[:3]))
        if cfg.violation_signal == "end":
            force = f_end
        elif cfg.violation_signal == "window_mean":
            force = self._sub_fsum / max(self._sub_n, 1)
        else:
            force = self._sub_fmax
        violation = force > cfg.force_threshold
        success, left, progress = judge_position(cfg, lay, self.position, self._offset)
        reward = step_reward(cfg, cfg.reward, lay, self.position, progress - self._prev_progress,
                             violation, left, success)
        self._prev_progress = progress
        self._reward = float(reward)
        self._terminated = bool(violation or left or success)
        self.info = {
            "success": bool(success),
            "violation": bool(violation),
            "left_entrance": bool(left),
            "progress_m": progress,
            **self._action_info,
            "force_norm": force,
            "force_end": f_end,
            "sim_time_s": float(self._d.time),
            # Ball centres (x, y) in the maze frame, the frame of `position` (steps.csv, S37).
            "balls_xy": [(float(self._d.qpos[a] - self._arena.origin[0]),
                          float(self._d.qpos[a + 1] - self._arena.origin[1]))
                         for a in self._ball_qpos],
        }

    def get_reward(self, physics):
        return self._reward

    def should_terminate_episode(self, physics):
        return self._terminated

    def get_discount(self, physics):
        return 0.0 if self._terminated else 1.0

    # ---- helpers for tools and tests ----------------------------------------------------------
    @property
    def arena(self) -> MazeArena:
        return self._arena

    def ball_positions(self) -> np.ndarray:
        """(n, 3) ball centres in the maze frame."""
        return np.array([self._d.qpos[a: a + 3] - self._arena.origin for a in self._ball_qpos])

    def ball_start_xy(self) -> list[tuple[float, float]]:
        """The balls' start centres (x, y) in the maze frame (S4): along the centreline from
        ball_start_s, ball_spacing apart, as `initialize_episode` places them."""
        lay = self.layout
        s0 = lay.ball_start_s if lay.ball_start_s is not None else self.cfg.ball_start_s
        return [tuple(float(v) for v in obstacles.pose(lay, s0 + p.slot * self.cfg.ball_spacing,
                                                        p)[0])
                for p in self._placements]

    def pose(self, data: mujoco.MjData, tip_xy, balls_xy=None, q_init=None) -> np.ndarray:
        """A kinematic state for a replay (srlvic.video): writes into `data` (an MjData of this
        task's model, not the simulation's own) the arm joints that put the peg tip at `tip_xy`
        (maze frame, at tip_height, peg vertical; IK from `q_init`, default the home pose) and the
        balls at `balls_xy` (None: their start centres), resting on the floor, then runs the
        kinematics. Returns the arm's joint angles (the next call's `q_init`)."""
        target = self._arena.to_world([tip_xy[0], tip_xy[1], self.cfg.tip_height])
        q, _ = ik.solve_site_pose(self._m, data, self._tip_id, self._qpos_ids, self._dof_ids,
                                  target, self.quat_d, HOME_QPOS if q_init is None else q_init)
        data.qpos[self._qpos_ids] = q
        balls = self.ball_start_xy() if balls_xy is None else balls_xy
        for adr, (x, y) in zip(self._ball_qpos, balls, strict=True):
            data.qpos[adr: adr + 3] = self._arena.to_world([x, y, self.cfg.ball_radius])
            data.qpos[adr + 3: adr + 7] = (1, 0, 0, 0)
        mujoco.mj_kinematics(self._m, data)
        return q
