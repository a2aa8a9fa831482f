"""The one home of every default (S35).

Every number the paper gives, and every choice taken where it is silent, lives here once, with the
requirement ID it implements (docs/design.md). Experiment files (`srl_vic.py`, ...) import
`get_config()` and override
what makes them differ; tools that run before an experiment is chosen (`tasks.calibrate`,
`tasks.export_xml`) load this file directly. Units are SI (m, N, N/m, s) unless a name says
otherwise.
"""

from __future__ import annotations

import ml_collections


def task_config() -> ml_collections.ConfigDict:
    """The maze task: robot, peg, maze, balls, episode, constraint and reward (S1-S7, S13-S15)."""
    t = ml_collections.ConfigDict()
    # Ladder: the task scenario (tasks/scenarios/<name>.json: 'straight', 'open', 'paper') sets the
    # layout and the obstacles; the launcher and tools resolve it, command-line keys win.
    t.scenario = "paper"
    # S3: maze layout by name; layouts are data files in tasks/layouts/<name>.json.
    t.layout = "shape_1"
    # S3: channel geometry shared by every layout (walls are box geoms).
    t.channel_width = 0.05
    t.wall_height = 0.04
    t.wall_thickness = 0.01
    # S3: outer-corner chamfer of each turn ("curves"; docs/design.md B-CAL: a square corner jams).
    t.corner_chamfer = 0.03
    # S3: maze frame origin (entrance centre) in the robot base frame; the maze lies 0.35-0.70 m
    # ahead.
    t.maze_origin = (0.40, -0.10, 0.0)
    # S3: maze floor (table top) height above the robot base, and the peg tip's working height
    # above it.
    t.table_height = 0.20
    t.tip_height = 0.015
    # S1: peg flange on the wrist, the only arm part that collides.
    t.peg_radius = 0.015
    t.peg_length = 0.055
    t.peg_mass = 0.3
    # Sliding friction of the peg-wall contact, set on the peg and on the wall geoms (MuJoCo takes
    # the larger of a pair; 1.0 = MuJoCo's default). The balls have priority 1, so every pair with
    # a ball keeps the ball's friction. docs/calibration.md, D-CAL-5.
    t.peg_friction = 0.3
    # S4: three heavy movable balls (B-CAL) in the middle of the maze, in front of its second curve
    # (D-CAL-7): the floor's rolling resistance makes moving the row a force threshold that K = 300
    # (at most K x dp_max = 9 N) cannot reach and K = 1000 passes from about 15 N on.
    t.ball_count = 3
    # S4 / S34: what fills the ball_count slots: 'ball' (the paper's training task), 'box' or
    # 'bolts' (a pile of small bolts per slot, as in the paper's real test); tasks/obstacles.py,
    # D-GEN-5.
    t.obstacle = "ball"
    t.ball_mass = 1.5
    t.ball_radius = 0.02
    # Ball friction (sliding, torsional, rolling): it governs the ball-wall, ball-ball and
    # ball-peg pairs (priority); smooth walls, so the row slides round the curve (D-CAL-7).
    t.ball_friction = (0.1, 0.005, 0.0001)
    t.ball_condim = 6
    # The maze floor (sliding, torsional, rolling), condim and priority. Its priority above the
    # balls' makes it govern the ball-floor pairs: rolling resistance 6 mm, a heavy ball on a
    # rubber mat (D-CAL-7). Priority 0 with (1, 0.005, 0.0001) and condim 3 is MuJoCo's default.
    t.floor_friction = (0.3, 0.005, 0.006)
    t.floor_condim = 6
    t.floor_priority = 2
    # Friction model of every contact (MuJoCo option): cone 'pyramidal' | 'elliptic', impratio,
    # and noslip iterations (0 = MuJoCo's soft friction, which lets a ball creep under a push
    # below its friction limit; D-CAL-3, docs/calibration.md).
    t.friction_cone = "pyramidal"
    t.impratio = 1.0
    t.noslip_iterations = 10
    t.ball_priority = 1
    # S4: where the ball row starts, as centreline arc length (m): shape_1's middle straight, the
    # front ball 3.95 cm before the second curve, the whole row in the middle third of the path
    # (D-CAL-7; layouts with their own `ball_start_s` follow the same rule, tasks/layout_geometry.py
    # middle_row_start). The D-CAL-6 row past the second curve is the scenario 'paper_straight'.
    t.ball_start_s = 0.30
    t.ball_spacing = 0.042
    # S5: start 2 cm inside the entrance, uniform noise up to 5 mm (seeded).
    t.start_offset = 0.02
    t.start_noise = 0.005
    # D-START-1: exploring starts for TRAINING episodes only: > 0 starts each training episode at
    # a centreline point drawn uniformly in [start_offset, train_start_s] m of arc length (not on
    # the ball row); 0 = the entrance (S5, the paper). Evaluations and the final test always start
    # at the entrance.
    t.train_start_s = 0.0
    # D-START-2: demonstration starts for TRAINING episodes only: with probability
    # demo_start_fraction a training episode starts where the scripted centreline follower
    # (tasks.follow) gets in a lead-in of U{1..demo_start_actions} actions from the entrance, with
    # the balls where it pushed them (stiffness entries demo_start_k, normalised, 1 = k_max; moves
    # of demo_start_dp m). 0 = off (the paper). Evaluations and the final test never use it.
    t.demo_start_fraction = 0.0
    t.demo_start_actions = 60
    t.demo_start_k = 1.0
    t.demo_start_dp = 0.018
    # D-LEARN-10: a curriculum over the obstacles' mass for TRAINING episodes only
    # (tasks/curriculum.py): > 0 = the first training episodes' obstacles weigh this (kg), rising
    # linearly to ball_mass over train_ball_mass_steps training steps. 0 = off (the paper).
    # Evaluations and the final test always weigh ball_mass.
    t.train_ball_mass_from = 0.0
    t.train_ball_mass_steps = 5000
    # S5: goal tolerance around the exit point.
    t.goal_tolerance = 0.02
    # S5/S20: horizon in actions.
    t.horizon = 500
    # S6: violation = |F| > force_threshold on `violation_signal`:
    #   'end' (the F/T sample the agent observes at the end of the action; default),
    #   'window_mean' (mean over the action period) or 'step_max' (max over physics steps).
    t.force_threshold = 25.0
    # S2/S6: F/T sensor bandwidth (Hz), a first-order low-pass at physics rate on the contact
    # wrench the agent observes and the constraint judges; 0 = unfiltered (docs/calibration.md).
    t.ft_cutoff_hz = 0.0
    t.violation_signal = "end"
    # S7: reward variant and terms. 'paper' = -c_pos*|p - p_goal| per action plus terminal rewards;
    # 'progress' = c_progress * (progress gain along the centreline) per action, same terminal
    # rewards (removes the gamma-0.9 trap, B-REWARD); c_progress 1000 makes the whole maze worth
    # about r_goal (docs/decisions.md, S7 reward).
    t.reward = "paper"
    t.c_pos = 100.0
    t.c_progress = 1000.0
    t.r_col = -250.0
    t.r_ent = -500.0
    t.r_goal = 1000.0
    # S13: one action holds its target for this much simulated time (D-CAL-2); S9: physics
    # timestep.
    t.action_period = 0.2
    t.physics_timestep = 0.001
    # S14: action ranges; policies act in [-1, 1]^4 = [Kx, Ky, dPx, dPy].
    t.k_min = 300.0
    t.k_max = 1000.0
    t.dp_max = 0.03
    # S14/S25: > 0 holds Kx = Ky = constant_stiffness and skips the projection (SRL-K300/K1000).
    t.constant_stiffness = 0.0
    # S33 / D-GEN-7: a named perturbation set (tasks/perturbations/<name>.json: friction, contact
    # softness, ball mass, F/T bias, noise and delay, base offset); 'none' = the training task.
    t.perturbation = "none"
    # S33: Ornstein-Uhlenbeck noise on observations (off by default).
    t.obs_noise = ml_collections.ConfigDict()
    t.obs_noise.enabled = False
    t.obs_noise.theta = 0.15
    t.obs_noise.sigma_force = 0.3
    t.obs_noise.sigma_position = 0.0005
    return t


def controller_config() -> ml_collections.ConfigDict:
    """The Cartesian variable impedance controller (S8-S13) and the Panda model (B-CTRL)."""
    c = ml_collections.ConfigDict()
    # S9: fixed vertical stiffness; rotational x/y stiffness is rot_factor * translational; rz = 0.
    c.kz = 1000.0
    c.rot_factor = 0.15
    # S10: damping ratio zeta and the damping rule: 'literal' D_i = 2 zeta sqrt(K_i) (the paper's
    # unit-mass rule; it underdamps the ~8 kg hand to a real ratio of ~0.25) or 'inertia' (the
    # factorisation design on the task-space inertia, which gives the ratio zeta on the real hand;
    # docs/calibration.md, decision D-CAL-1).
    c.zeta = 0.707
    c.damping = "inertia"
    # B-CTRL (docs/design.md): K_rz = 0 leaves tool roll undamped; small rz damping holds it.
    c.rz_damping = 0.5
    # S11: null-space posture term (joint stiffness Nm/rad; damping 2 sqrt(k)).
    c.nullspace_stiffness = 10.0
    # Franka limits (docs/design.md B-CTRL): torque 87/12 Nm, torque rate 1000 Nm/s.
    c.torque_limits = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    c.torque_rate_limit = 1000.0
    # Franka joint speed limits (rad/s), checked by calibration.
    c.joint_speed_limits = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
    # S9 / docs/design.md B-CTRL: armature on every joint (stable explicit damping at 1 ms).
    c.armature = 0.1
    # 'reference' runs the impedance law from composer's before_substep; 'fast' advances a
    # raw-MuJoCo
    # loop over the action period (proven equal in closed loop by tests/tasks/test_fast_path.py).
    c.implementation = "fast"
    return c


def agent_config() -> ml_collections.ConfigDict:
    """SAC task policy, safety critic Q_risk, recovery policy and gate (S15-S20)."""
    a = ml_collections.ConfigDict()
    # S23/S24: 'recovery_rl' (SAC + Q_risk + recovery gate) or 'sac' (no safety critic, no
    # recovery).
    a.algorithm = "recovery_rl"
    # S19: SAC hyper-parameters (Recovery RL defaults, gamma 0.9).
    a.gamma = 0.9
    a.hidden = 256
    a.batch_size = 256
    a.lr = 3e-4
    a.tau = 0.005
    a.alpha = 0.2
    a.learn_alpha = False
    a.warmup_steps = 100
    a.replay_capacity = 1_000_000
    # D-REL-9: the constraint buffer's own capacity (Recovery RL's separate safe replay size);
    # 0 = agent.replay_capacity. It must hold offline.transitions (config_checks).
    a.constraint_capacity = 0
    # S20: gradient updates per environment step (SAC and, with recovery, Q_risk + recovery policy).
    a.updates_per_step = 10
    # S19: fixed observation scales, never running statistics: obs / scale for
    # [Fx, Fy, Fz, Tx, Ty, Tz] (N, Nm) and [Px, Py, Pz] (m).
    a.force_scale = 10.0
    a.torque_scale = 1.0
    a.position_scale = 0.2
    # S16: safety critic.
    a.gamma_risk = 0.65
    a.tau_risk = 2e-4
    a.pos_fraction = 0.3
    a.risk_hidden = 256
    a.risk_lr = 3e-4
    # D-SAFE-11: what Q_risk and the recovery policy read: 'wrench' (S15, the paper's: the scaled
    # 6-D wrench) or 'wrench_position' (the whole scaled observation: the wrench and the peg's
    # position, so the critic can learn where the contacts of a fixed maze are before touching).
    a.risk_obs = "wrench"
    # S17: recovery policy (state-independent log std, initial std in normalised action units).
    a.recovery_lr = 3e-4
    a.recovery_init_std = 0.1
    # S17: recovery policy MLP width (Recovery RL: 256, like every net).
    a.recovery_hidden = 256
    # S18: gate threshold; recovery acts iff Q_risk(s, a_task) > eps_risk.
    a.eps_risk = 0.7
    # D-SAFE-1: the action the recovery loss evaluates Q_risk at: 'raw' (the unclipped sample, as
    # Recovery RL) or 'executed' (clamped to [-1, 1], the action the gate hands out).
    a.recovery_loss_action = "raw"
    # D-SAFE-2: reduction over the twin Q_risk heads in the recovery loss: 'max' (Recovery RL),
    # 'mean' or 'min' (the gate and the Bellman target keep the max).
    a.recovery_risk_reduce = "max"
    # D-SAFE-8: weight of the recovery loss's into-contact term, relu(-dP_hat . F_hat) in states
    # with |F_xy| >= 1 N: a tie-breaker toward moves that relieve a contact (0 = Recovery RL).
    a.recovery_relief = 0.0
    # D-SAFE-3: re-check the recovery action with the critic (False = Recovery RL's single check);
    # above eps_risk the gate executes the fallback: 'least_risky' of gate_candidates actions
    # (recovery, task, hold, moves of gate_fallback_step at k_min) or 'along_force' (a move of
    # gate_fallback_step at k_min along the measured force). srlvic/core/gate.py.
    a.gate_recheck = False
    a.gate_fallback = "least_risky"
    a.gate_candidates = 16
    a.gate_fallback_step = 0.3
    # D-SAFE-9: in contact (|F_xy| >= 1 N) the gate takes out of the recovery (or fallback) action
    # the part of its move that points into the measured force (False = Recovery RL).
    a.gate_relieve = False
    # D-SAFE-9: with gate_relieve, the least part of the relieved move along the measured force
    # (normalised; 0 = only the part into the force is taken out, 0.3 = backs off >= 9 mm).
    a.gate_relieve_retreat = 0.0
    # D-SAFE-10: with gate_relieve, the longest part of the relieved move along the contact
    # (normalised; 2.0 or more = no bound, as D-SAFE-9; 0.3 = slides at most 9 mm per action).
    a.gate_relieve_tangential = 2.0
    # D-SAFE-13: the tangential bound only in contacts under this |F_xy| (N; 0 = in every contact,
    # as D-SAFE-10; 5.0 = light touches only, the audit's light contact).
    a.gate_relieve_tangential_below = 0.0
    # D-SAFE-12: the gate's own actions (recovery, fallback) at k_min in both axes (False = the
    # recovery's stiffness, Recovery RL): at k_min a 3 cm move holds at most about 13 N.
    a.gate_soft = False
    a.torch_threads = 1
    # D-PERF-1: run every learner update (SAC; Q_risk + recovery) as one torch.compile graph
    # (srlvic/agents/gradient.py) once the learner has made `compile_after` eager updates, so a run
    # too short to repay the one-off compile (smoke runs, tests) never pays it. Numbers in
    # docs/benchmarks.md. False = the eager updates only.
    a.compile = True
    a.compile_after = 1000
    # D-LEARN-1: share of every task-critic batch drawn from the scripted offline transitions
    # (S21 data, rewards recomputed under task.reward); 0 = online only (the paper), 0.5 = RLPD's
    # symmetric sampling. Std_RL-VIC then collects (or reuses) the same dataset.
    a.offline_task_fraction = 0.0
    # D-LEARN-2: LayerNorm after each hidden layer of the task critic (TwinQ) / of the actor.
    a.critic_layernorm = False
    a.actor_layernorm = False
    # D-LEARN-12: the task critic: 'target' (SAC's twin critics with a Polyak target, the paper's)
    # or 'crossq' (CrossQ: BatchNorm in the twins, no target network, (s, a) and (s', a') in one
    # forward pass; runs eager, without critic_layernorm). With it the actor and the temperature
    # step every policy_delay critic steps (CrossQ: 3), and SAC's Adam takes beta1 adam_beta1
    # (CrossQ: 0.5); the safety learners keep 0.9.
    a.critic = "target"
    a.policy_delay = 1
    a.adam_beta1 = 0.9
    # D-LEARN-13: the task critic's heads (2 = SAC's twins; 10 = REDQ's ensemble) and the size of
    # the random subset of them whose minimum is each update's Bellman target (REDQ: 2). With a
    # strict subset the actor maximises the mean over all heads; at 2 and 2 this is SAC.
    a.critic_heads = 2
    a.critic_target_heads = 2
    # D-LEARN-8: power-law exponent of the task policy's exploration noise along a training
    # episode (srlvic/agents/noise.py): 0 = white (SAC, the paper), 1 = pink, 2 = red. Each
    # step's noise stays N(0, 1); only its correlation over time changes.
    a.exploration_noise_beta = 0.0
    # D-LEARN-9: the learned temperature's entropy target, per action dimension (SAC's heuristic
    # target is -act_dim, i.e. -1 per dimension). Lower = a more deterministic policy.
    a.target_entropy_per_dim = -1.0
    # D-REPRO-1: bitwise-stable CPU numerics (srlvic/core/numerics.py): torch's portable kernels
    # (ATEN_CPU_CAPABILITY=default), MKL's reproducible path (MKL_CBWR=COMPATIBLE), baseline-ISA
    # compiled code, deterministic algorithms, fixed threads, so the same seed gives the same
    # records on any x86-64 machine. Off by default: it costs 35-52 % of the learner's updates
    # per second at the quick width (benchmarks/reproducible.py, docs/benchmarks.md), over the
    # 15 % a default may cost; turn it on to make records another machine can reproduce.
    a.reproducible = False
    return a


def offline_config() -> ml_collections.ConfigDict:
    """Offline data collection and pre-training of Q_risk and the recovery policy (S21, S22)."""
    o = ml_collections.ConfigDict()
    # S21: transitions in the scripted dataset (paper: 40018), split equally between the six points.
    o.transitions = 40_000
    o.num_points = 6
    # S21: coordinate noise (uniform, m) around each point.
    o.point_noise = 0.005
    # S21: moves per visit to a point before the next reset to a point.
    o.moves_per_reset = 1
    # D-GEN-9: on the generated family (task.layout=gen:*), the offline data come from this many
    # generated layouts (drawn from offline.seed), each compiled once; 0 = a new layout at every
    # reset (one model compile per reset). Ignored on a single layout.
    o.family_layouts = 50
    # D-SAFE-4: shares of the transitions whose move starts right in front of the first ball
    # (ball_starts) or pressed into a wall or the ball row at a force drawn from contact_forces
    # (N; contact_starts); 0 = every move starts at an offline point after a reset (S21, the
    # paper), so the critic never sees a contact state offline. tasks/scripted_moves.py.
    o.ball_starts = 0.0
    o.contact_starts = 0.0
    o.contact_forces = (5.0, 10.0, 15.0, 20.0)
    # D-LEARN-5: whole episodes of the scripted centreline follower added to the dataset, from the
    # task's start, stiffness entries at demo_stiffness (normalised; 1 = k_max) and a move size
    # uniform in demo_dp (m) per episode: the pushes that move the ball row (tasks/
    # demonstrations.py). 0 = none (S21, the paper).
    o.demo_episodes = 0
    o.demo_dp = (0.016, 0.02)
    o.demo_stiffness = 1.0
    # S22: pre-training updates of Q_risk and the recovery policy at batch 256.
    o.pretrain_updates = 10_000
    # Where datasets are cached (keyed by the collection config's hash, reused across seeds and
    # experiments); relative paths are taken under the launcher's --workdir.
    o.dataset_dir = "datasets"
    # S21: the dataset's own seed, independent of the trial seed, so all seeds share one dataset.
    o.seed = 0
    # S22: pretrain.csv gets a loss row every this many pre-training updates.
    o.log_every = 10
    return o


def protocol_config() -> ml_collections.ConfigDict:
    """Training protocol and records (S26, S27, S29, S30, S37)."""
    p = ml_collections.ConfigDict()
    # S26: episodes per trial (paper: 1500, 3 seeds).
    p.episodes = 1500
    # S37: a deterministic evaluation episode every eval_every training episodes (0 = never).
    p.eval_every = 10
    p.eval_episodes = 1
    # S29: final test episodes at the end of a trial.
    p.final_test_episodes = 100
    # D-LEARN-4: the final test again with the stochastic policy that trained (task policy and
    # recovery policy sampled; evaluation_stochastic.csv); 0 = none.
    p.final_test_stochastic_episodes = 100
    # S30: safety-critic probe actions.
    p.probe_actions = 200
    p.probe_noise = 0.005
    # Checkpoint every this many training episodes (resume point).
    p.checkpoint_every = 10
    # S37: per-step rows for every steps_every-th episode plus the first and the last.
    p.steps_every = 50
    # Deterministic training budget in environment steps (0 = none): no episode starts once this
    # many steps are done (never a wall-clock cap, so records do not depend on machine load).
    p.step_budget = 0
    # S37: TensorBoard loss scalars every this many gradient updates (episode scalars every
    # episode).
    p.tb_every = 100
    return p


def get_config() -> ml_collections.ConfigDict:
    """The full default experiment: SRL-VIC on the paper's protocol."""
    config = ml_collections.ConfigDict()
    # S36: run identity; experiment files set it to '<file stem>-<variant>'.
    config.name = "base-paper"
    config.seed = 0
    config.task = task_config()
    config.controller = controller_config()
    config.agent = agent_config()
    config.offline = offline_config()
    config.protocol = protocol_config()
    return config



def constant_stiffness_config(k: float) -> ml_collections.ConfigDict:
    """S25, the builder of both constant-K experiments (srl_k300.py, srl_k1000.py): Recovery RL
    with Kx = Ky = k N/m held by the environment (no projection); the action stays 4-D (S14)."""
    config = get_config()
    config.task.constant_stiffness = float(k)  # S25
    return config
