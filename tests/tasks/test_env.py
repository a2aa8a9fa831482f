"""MazeEnv contract (WORKSPACE.md), S2 sign, S5 episode, S14 validation, seeding."""

import copy
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from tasks.env import MazeEnv

INFO_KEYS = {"success", "violation", "left_entrance", "progress_m", "kx_star", "ky_star", "dpx",
             "dpy", "force_norm", "sim_time_s"}


def make(config, seed=0, **task):
    cfg = copy.deepcopy(config)
    for k, v in task.items():
        setattr(cfg.task, k, v)
    return MazeEnv(cfg.task, cfg.controller, seed)


def test_reset_and_step_contract(config):
    env = make(config)
    obs = env.reset()
    assert obs.shape == (9,) and obs.dtype == np.float64
    np.testing.assert_allclose(obs[:6], 0.0)  # free peg reads zero contact wrench (S2)
    assert obs[7] == pytest.approx(config.task.start_offset, abs=config.task.start_noise + 1e-3)
    assert obs[8] == pytest.approx(config.task.tip_height, abs=1e-4)
    obs, r, term, trunc, info = env.step(np.zeros(4))
    assert obs.shape == (9,) and isinstance(r, float)
    assert INFO_KEYS <= set(info)
    assert not term and not trunc
    assert info["sim_time_s"] == pytest.approx(config.task.action_period, abs=1e-9)
    assert (info["kx_star"], info["ky_star"]) == pytest.approx((650.0, 650.0))
    # Paper reward (S7): -c_pos * distance to the goal.
    goal = np.array([*env.layout.goal, config.task.tip_height])
    assert r == pytest.approx(-config.task.c_pos * np.linalg.norm(obs[6:] - goal))
    # The layout record (maze.json) survives JSON and describes this maze: entrance at arc length
    # 0, the goal at the centreline's end, one wall per face segment at least.
    lay = env.layout
    d = json.loads(json.dumps(lay.as_dict()))
    np.testing.assert_allclose(d["entrance"], lay.entrance)
    np.testing.assert_allclose(d["goal"], lay.goal)
    np.testing.assert_allclose(d["centreline"][0], lay.entrance, atol=1e-9)
    np.testing.assert_allclose(d["centreline"][-1], lay.goal, atol=1e-9)
    assert lay.progress(np.array(d["entrance"])) == pytest.approx(0.0, abs=1e-9)
    assert lay.progress(np.array(d["goal"])) == pytest.approx(d["length"], abs=1e-9)
    assert len(d["walls"]) >= 2 * (len(d["centreline"]) - 1)


@pytest.mark.parametrize(
    "action, match",
    [
        (np.zeros(3), "shape"),
        (np.zeros((1, 4)), "shape"),
        (np.array([0, 0, np.nan, 0]), "NaN"),
        (np.array([0, 0, 0, np.inf]), "NaN"),
        (np.array([0, 1.01, 0, 0]), r"outside \[-1, 1\] at index \[1\]"),
        ("abc", "numeric"),
    ],
)
def test_bad_actions_raise_value_error(config, action, match):
    env = make(config)
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_step_before_reset_and_bad_start(config):
    env = make(config)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match="start_xy"):
        env.reset(start_xy=np.array([np.nan, 0.0]))


def _rollout(env, n, seed):
    rng = np.random.RandomState(seed)
    out = [env.reset()]
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 4))
        out.append(np.append(obs, r))
        if term or trunc:
            out.append(env.reset())
    return out


def test_same_seed_same_trajectory(config):
    a = _rollout(make(config, seed=5), 12, 0)
    b = _rollout(make(config, seed=5), 12, 0)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = make(config, seed=6).reset()
    assert not np.array_equal(a[0], c)  # the start noise is seeded


def test_start_xy_override(config):
    env = make(config)
    obs = env.reset(start_xy=np.array([0.005, 0.12]))
    np.testing.assert_allclose(obs[6:8], [0.005, 0.12], atol=1e-4)


def _push(env, start, direction, k_norm=1.0, n=3):
    env.reset(start_xy=np.asarray(start))
    a = np.array([k_norm, k_norm, *direction])
    for _ in range(n):
        obs, *_ = env.step(a)
    return obs


def test_ft_sign_push_into_plus_y_wall(config):
    # The top wall of the +x section (no balls): pushing +y reads Fy < 0 (S2).
    env = make(config, ball_count=0)
    obs = _push(env, [0.07, 0.2735 + 0.007], [0.0, 0.5])
    assert obs[1] < -5.0 and abs(obs[0]) < 0.3 * abs(obs[1]) and abs(obs[2]) < 1.0


def test_ft_sign_push_into_plus_x_and_minus_x_walls(config):
    env = make(config, ball_count=0, force_threshold=1e9)
    assert _push(env, [0.007, 0.12], [0.5, 0.0])[0] < -5.0
    assert _push(env, [-0.007, 0.12], [-0.5, 0.0])[0] > 5.0


def test_constant_stiffness_skips_projection(config):
    env = make(config, constant_stiffness=300.0)
    env.reset()
    *_, info = env.step(np.array([1.0, -1.0, 0.3, 0.3]))
    assert (info["kx_star"], info["ky_star"]) == (300.0, 300.0)


def test_leaving_by_entrance_terminates(config):
    env = make(config)
    env.reset()
    for _ in range(5):
        _, r, term, trunc, info = env.step(np.array([-1.0, -1.0, 0.0, -1.0]))
        if term:
            break
    assert term and info["left_entrance"] and not trunc
    assert r < config.task.r_ent + 1.0


def test_goal_terminates_with_reward(config):
    env = make(config, ball_count=0, goal_tolerance=0.02)
    env.reset(start_xy=env.layout.goal - np.array([0.0, 0.04]))
    for _ in range(8):
        _, r, term, _, info = env.step(np.array([0.0, 0.0, 0.0, 0.3]))
        if term:
            break
    assert info["success"] and term and r > config.task.r_goal - 100


def test_horizon_truncates(config):
    env = make(config, horizon=2)
    env.reset()
    _, _, term, trunc, _ = env.step(np.zeros(4))
    assert not trunc
    _, _, term, trunc, _ = env.step(np.zeros(4))
    assert trunc and not term


def test_progress_reward_variant(config):
    env = make(config, reward="progress")
    obs0 = env.reset()
    obs1, r, *_ , info = env.step(np.array([0.0, 0.0, 0.0, 1.0]))
    gain = env.layout.progress(obs1[6:8]) - env.layout.progress(obs0[6:8])
    # S7 progress reward: c_progress times the gain along the centreline, here a step of most of
    # dp_max = 3 cm straight up the entrance channel.
    assert 0.5 * config.task.dp_max < gain < 1.1 * config.task.dp_max
    assert r == pytest.approx(config.task.c_progress * gain, rel=1e-6)
    assert info["progress_m"] == pytest.approx(env.layout.progress(obs1[6:8]), abs=1e-9)


def test_panda_model_facts(config):
    env = make(config)
    m = env.physics.model.ptr
    names = [m.joint(i).name for i in range(7)]
    assert [n[-6:] for n in names] == [f"joint{i}" for i in range(1, 8)]
    np.testing.assert_allclose(m.dof_armature[:7], config.controller.armature)
    np.testing.assert_allclose(m.dof_damping[:7], 0.0)
    np.testing.assert_allclose(m.dof_frictionloss[:7], 0.0)
    assert not np.any(m.body_gravcomp)  # one gravity path: qfrc_bias in the law
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], config.controller.torque_limits)
    for g in range(m.ngeom):
        if m.body(m.geom_bodyid[g]).name.startswith("panda/link"):
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    # Moving link masses as published (16.062 kg) plus the peg.
    arm_mass = sum(m.body_mass[b] for b in range(m.nbody)
                   if m.body(b).name.startswith("panda/link") and m.body(b).name != "panda/link0")
    assert arm_mass == pytest.approx(16.062, abs=2e-3)


def test_home_pose_gravity_torques():
    from tasks.panda import HOME_QPOS, Panda

    panda = Panda(0.1, (87.0,) * 4 + (12.0,) * 3)
    m = mujoco.MjModel.from_xml_string(panda.mjcf_model.to_xml_string())
    d = mujoco.MjData(m)
    d.qpos[:] = HOME_QPOS
    mujoco.mj_forward(m, d)
    flange = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "flange")
    np.testing.assert_allclose(d.site_xpos[flange], [0.5545, 0, 0.6245], atol=1e-3)
    np.testing.assert_allclose(d.qfrc_bias, [0, -25.2, 0, 18.5, 0.74, 1.65, 0], atol=0.06)


def test_export_xml_cli(tmp_path):
    out = tmp_path / "scene.xml"
    res = subprocess.run([sys.executable, "-m", "tasks.export_xml", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 7 and m.joint(0).name.endswith("joint1")
    bad = subprocess.run([sys.executable, "-m", "tasks.export_xml", str(out),
                          "--config.task.layout=nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "layout" in bad.stderr.strip().splitlines()[-1]


def test_importing_the_task_keeps_library_deprecation_warnings_quiet():
    # dm_control.composer turns every DeprecationWarning on for the process; tasks.env
    # takes that back, so a library's deprecation (here from the json module) stays silent.
    code = ("import warnings, json\n"
            "import tasks.env\n"
            "warnings.warn_explicit('old api', DeprecationWarning, 'x.py', 1, module='json')\n"
            "print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
    assert "DeprecationWarning" not in res.stderr, res.stderr


@pytest.mark.parametrize("layout", ["shape_1", "shape_2", "shape_3", "complex"])
def test_every_layout_resets_at_entrance_and_offline_points(config, layout):
    env = make(config, layout=layout)
    obs = env.reset()
    assert obs[8] == pytest.approx(config.task.tip_height, abs=1e-4)
    for p in env.layout.offline_points(6):
        obs = env.reset(start_xy=p)
        np.testing.assert_allclose(obs[6:8], p, atol=1e-4)
        assert np.linalg.norm(obs[:3]) < 1.0  # not started inside a wall or a ball
        m = env.physics.model.ptr
        q = env.physics.data.qpos[:7]
        assert np.all(q >= m.jnt_range[:7, 0]) and np.all(q <= m.jnt_range[:7, 1])
    env.step(np.zeros(4))


def _impact(config, signal, threshold):
    """One K = 1000 action of 3 cm into the +x wall from a 1 mm gap: -> (obs, terminated, info)."""
    env = make(config, violation_signal=signal, ball_count=0, force_threshold=threshold)
    env.reset(start_xy=np.array([0.009, 0.12]))
    obs, _, terminated, _, info = env.step(np.array([1.0, 1.0, 1.0, 0.0]))
    return obs, terminated, info


def test_violation_signal_selects_the_judged_force(config):
    """S6: 'end', 'window_mean' and 'step_max' judge different forces of the same physics."""
    runs = {s: _impact(config, s, 1e9) for s in ("end", "window_mean", "step_max")}
    for obs, _, info in runs.values():  # the signal choice never changes the physics
        np.testing.assert_array_equal(obs, runs["end"][0])
        assert info["force_end"] == runs["end"][2]["force_end"]
    f = {s: info["force_norm"] for s, (_, _, info) in runs.items()}
    assert f["end"] == runs["end"][2]["force_end"]
    assert f["step_max"] > f["end"] > f["window_mean"] > 0.0  # the impact peak exceeds the end
    threshold = 0.5 * (f["end"] + f["window_mean"])
    for signal, expected in (("end", True), ("window_mean", False), ("step_max", True)):
        _, terminated, info = _impact(config, signal, threshold)
        assert info["violation"] is expected and terminated is expected, signal


def test_obs_noise_is_seeded_ou(config):
    """S33: observation = clean observation + OU noise n_t = (1 - theta) n_{t-1} + sigma eps_t."""
    cfg = copy.deepcopy(config)
    cfg.task.obs_noise.enabled = True
    noisy = MazeEnv(cfg.task, cfg.controller, 1)
    twin = MazeEnv(cfg.task, cfg.controller, 1)
    other = MazeEnv(cfg.task, cfg.controller, 2)
    clean = MazeEnv(config.task, config.controller, 1)
    first = [e.reset() for e in (noisy, twin, clean)]
    np.testing.assert_array_equal(first[0], first[1])  # same seed, same noise
    n = cfg.task.obs_noise
    sigma = np.array([n.sigma_force] * 6 + [n.sigma_position] * 3)
    prev = first[0] - first[2]
    assert np.all(np.abs(prev[:6]) > 0.0)
    eps_rng = np.random.RandomState(1 + 7919)  # the noise RNG MazeEnv seeds from the env seed
    expected = -n.theta * 0.0 + sigma * eps_rng.randn(9)  # first draw from n_{-1} = 0
    np.testing.assert_allclose(prev, expected, rtol=1e-9, atol=1e-12)
    for _ in range(3):
        o_noisy, o_twin, o_clean = (e.step(np.zeros(4))[0] for e in (noisy, twin, clean))
        np.testing.assert_array_equal(o_noisy, o_twin)
        noise = o_noisy - o_clean
        np.testing.assert_allclose(noise, (1 - n.theta) * prev + sigma * eps_rng.randn(9),
                                   rtol=1e-6, atol=1e-9)
        prev = noise
    assert not np.array_equal(other.reset(), first[0])


def test_exploring_starts_only_in_training_and_never_on_the_balls(config):
    """D-START-1: task.train_start_s spreads a training env's starts along the centreline, off the
    ball row, reproducibly per seed; an evaluation env keeps the entrance start (S5)."""
    cfg = copy.deepcopy(config)
    cfg.task.train_start_s = 0.6
    train = MazeEnv(cfg.task, cfg.controller, 3, training=True)
    lay, t = train.layout, cfg.task
    starts = np.array([lay.progress(train.reset()[6:8]) for _ in range(12)])
    clear = t.ball_radius + t.peg_radius + 0.01 - t.start_noise * 2
    band = (t.ball_start_s - clear, t.ball_start_s + (t.ball_count - 1) * t.ball_spacing + clear)
    assert starts.max() - starts.min() > 0.2  # spread along the maze, not at the entrance
    assert not ((starts > band[0]) & (starts < band[1])).any(), starts
    again = MazeEnv(cfg.task, cfg.controller, 3, training=True)
    np.testing.assert_allclose([lay.progress(again.reset()[6:8]) for _ in range(12)], starts)
    test = MazeEnv(cfg.task, cfg.controller, 3)
    assert all(lay.progress(test.reset()[6:8]) < t.start_offset + 0.01 for _ in range(4))


def test_demonstration_starts_push_the_row_in_training_only(config):
    """D-START-2: with task.demo_start_fraction = 1 every training episode starts after a lead-in
    of 1..demo_start_actions follower actions (the peg further along, the front ball pushed), with
    the full horizon ahead, reproducibly per seed; an evaluation env starts at the entrance."""
    cfg = copy.deepcopy(config)
    cfg.task.demo_start_fraction = 1.0
    cfg.task.demo_start_actions = 40
    t = cfg.task

    def starts(env, n=6):
        out = []
        for _ in range(n):
            obs = env.reset()
            lead = env.lead_in
            _, _, _, _, info = env.step(np.zeros(4))
            out.append((lead, env.layout.progress(obs[6:8]), info["balls_xy"][-1][0],
                        info["steps"]))
        return np.array(out)

    train = starts(MazeEnv(t, cfg.controller, 5, training=True))
    test = starts(MazeEnv(t, cfg.controller, 5))
    lead, s, front_x, steps = train.T
    assert ((lead >= 1) & (lead <= 40)).all() and len(set(lead)) > 2, lead
    assert (steps == 1).all()  # the lead-in does not use up the horizon
    assert (test[:, 0] == 0).all() and (test[:, 1] < t.start_offset + 0.01).all()
    longest = int(np.argmax(lead))
    assert s[longest] > test[:, 1].max() + 0.2, train  # the follower got the peg along the maze
    assert front_x[longest] > test[:, 2].max() + 0.02, train  # and pushed the row ahead of it
    np.testing.assert_allclose(starts(MazeEnv(t, cfg.controller, 5, training=True)), train)
