import math

import numpy as np
import pytest
import torch

from srlvic.core.gate import PassThroughGate, RiskGate, make_gate


class StubCritic:
    risk_dim = 6

    def __init__(self, risk):
        self.value, self.seen = risk, None

    def risk(self, wrench, act):
        self.seen = (wrench.clone(), act.clone())
        return torch.tensor([self.value], dtype=torch.float32)


class StubRecovery:
    def __init__(self):
        self.calls = []

    def act(self, wrench, deterministic):
        self.calls.append(deterministic)
        return np.array([0.5, -0.5, 0.1, -0.1])


OBS = np.arange(9, dtype=np.float32)
A_TASK = np.array([0.2, 0.3, -0.4, 1.0])
EPS = np.float32(0.7)


def test_risk_equal_to_threshold_keeps_task_action():
    gate = RiskGate(StubCritic(float(EPS)), StubRecovery(), eps_risk=float(EPS))
    a, recovered, risk = gate.select(OBS, A_TASK, deterministic=False)
    assert not recovered and np.array_equal(a, A_TASK) and risk == pytest.approx(float(EPS))
    wrench, _ = gate.safety_critic.seen
    assert np.array_equal(wrench[0].numpy(), OBS[:6])  # the critic sees the wrench only (S15)


def test_risk_just_above_threshold_recovers():
    above = float(np.nextafter(EPS, np.float32(1.0)))
    rec = StubRecovery()
    gate = RiskGate(StubCritic(above), rec, eps_risk=float(EPS))
    a, recovered, _ = gate.select(OBS, A_TASK, deterministic=True)
    assert recovered and np.array_equal(a, [0.5, -0.5, 0.1, -0.1]) and rec.calls == [True]


def test_task_action_is_clipped():
    gate = RiskGate(StubCritic(0.0), StubRecovery(), eps_risk=0.7)
    a, _, _ = gate.select(OBS, np.array([1.5, -2.0, 0.0, 0.3]), deterministic=False)
    assert np.array_equal(a, [1.0, -1.0, 0.0, 0.3])


def test_pass_through_gate():
    a, recovered, risk = PassThroughGate().select(OBS, A_TASK, deterministic=False)
    assert not recovered and np.array_equal(a, A_TASK) and math.isnan(risk)
    a, recovered, risk = PassThroughGate(StubCritic(0.9)).select(OBS, A_TASK, False)
    assert not recovered and np.array_equal(a, A_TASK) and risk == pytest.approx(0.9)


def test_make_gate():
    class Agents:
        safety_critic, recovery_policy = StubCritic(0.1), StubRecovery()

    assert isinstance(make_gate(Agents(), 0.7), RiskGate)
    Agents.recovery_policy = None
    assert isinstance(make_gate(Agents(), 0.7), PassThroughGate)


# -- the re-check (D-SAFE-3), on the real critic and recovery policy -----------------------------
def _real(seed=0):
    from srlvic.agents.recovery import RecoveryPolicy
    from srlvic.agents.safety_critic import SafetyCritic

    critic = SafetyCritic(6, 4, hidden=16, lr=1e-3, gamma_risk=0.65, tau_risk=0.1, seed=seed)
    return critic, RecoveryPolicy(6, 4, hidden=16, lr=1e-3, init_std=0.1, seed=seed)


def _risks(critic, obs, actions):
    with torch.no_grad():
        w = torch.as_tensor(obs[:6], dtype=torch.float32).expand(len(actions), -1)
        return critic.risk(w, torch.as_tensor(np.asarray(actions), dtype=torch.float32)).numpy()


def test_fixed_candidates():
    from srlvic.core.gate import fixed_candidates

    c = fixed_candidates(16, 0.3)
    assert c.shape == (14, 4) and np.array_equal(c[0], [-1.0, -1.0, 0.0, 0.0])  # hold still
    assert np.allclose(np.hypot(c[1:, 2], c[1:, 3]), 0.3) and np.all(c[:, :2] == -1.0)
    assert fixed_candidates(2, 0.3).shape == (0, 4) and fixed_candidates(3, 0.3).shape == (1, 4)


@pytest.mark.parametrize("seed", range(4))
def test_least_risky_fallback_never_executes_a_riskier_candidate(seed):
    from srlvic.core.gate import GateOptions, fixed_candidates

    critic, rec = _real(seed)
    rng = np.random.default_rng(seed)
    fallbacks = 0
    for _ in range(50):
        obs = rng.normal(size=9).astype(np.float32) * 3
        a_task = rng.uniform(-1, 1, size=4)
        a_rec = rec.act(obs[:6], True)
        cands = np.concatenate([a_rec[None], a_task[None], fixed_candidates(16, 0.3)])
        risks = _risks(critic, obs, cands)
        # eps between the candidates' risks, so that the gate fires and the re-check matters
        eps = float(np.quantile(risks, 0.4))
        if not risks[1] > eps:
            continue
        gate = RiskGate(critic, rec, eps, GateOptions(recheck=True, fallback="least_risky"))
        a, recovered, risk = gate.select(obs, a_task, True)
        got = float(_risks(critic, obs, [a])[0])
        assert recovered and risk == pytest.approx(float(risks[1]), abs=1e-6)
        if risks[0] <= eps:  # the recovery action passes its re-check
            assert np.array_equal(a, a_rec) and gate.last == "recovery"
        else:  # never above eps when a candidate at or below it exists: the least risky
            assert got == pytest.approx(float(risks.min()), abs=1e-6) and got <= eps
            assert gate.last == "fallback"
            fallbacks += 1
        off = RiskGate(critic, rec, eps)  # Recovery RL: no re-check
        assert np.array_equal(off.select(obs, a_task, True)[0], a_rec)
    assert fallbacks > 0


def test_along_force_fallback_moves_with_the_measured_force():
    from srlvic.core.gate import GateOptions

    critic, rec = _real()
    obs = np.zeros(9, dtype=np.float32)
    obs[:2] = [-1.5, 0.5]  # scaled force on the peg: pressed by a wall on its -x / +y side
    a_task = np.array([1.0, 1.0, -1.0, 0.3])
    risks = _risks(critic, obs, [rec.act(obs[:6], True), a_task])
    eps = float(min(risks)) - 1e-3  # both the task and the recovery action are too risky
    gate = RiskGate(critic, rec, eps, GateOptions(recheck=True, fallback="along_force", step=0.3))
    a, recovered, _ = gate.select(obs, a_task, True)
    assert recovered and gate.last == "fallback"
    assert np.allclose(a, [-1.0, -1.0, *(0.3 * np.array([-1.5, 0.5]) / np.hypot(1.5, 0.5))])
    obs[:6] = 0.0  # no measured force: hold still
    eps = float(min(_risks(critic, obs, [rec.act(obs[:6], True), a_task]))) - 1e-3
    gate = RiskGate(critic, rec, eps, GateOptions(recheck=True, fallback="along_force"))
    assert np.array_equal(gate.select(obs, a_task, True)[0], [-1.0, -1.0, 0.0, 0.0])


def test_gate_options_of_a_config():
    from experiments.base import agent_config
    from srlvic.core.gate import GateOptions, gate_options

    a = agent_config()
    assert gate_options(a) == GateOptions() and not gate_options(a).recheck
    a.gate_recheck, a.gate_fallback, a.gate_candidates = True, "along_force", 5
    assert gate_options(a) == GateOptions(True, "along_force", 5, a.gate_fallback_step)
    for k in ("gate_recheck", "gate_fallback", "gate_candidates", "gate_fallback_step"):
        del a[k]  # a config.json from before the keys: Recovery RL's gate
    assert gate_options(a) == GateOptions()
    with pytest.raises(ValueError, match="fallback"):
        RiskGate(StubCritic(0.1), StubRecovery(), 0.7, GateOptions(fallback="nearest"))


# -- D-SAFE-9: the gate's relief ---------------------------------------------------------------
def test_relieve_takes_out_the_move_into_the_force_only():
    from srlvic.core.gate import relieve

    f = np.array([0.0, 0.5])  # scaled: 5 N on the peg along +y (the contact is on its -y side)
    into = np.array([0.3, -0.2, 0.4, -0.6])
    np.testing.assert_allclose(relieve(into, f, 0.1), [0.3, -0.2, 0.4, 0.0])  # along the wall kept
    away = np.array([0.3, -0.2, 0.4, 0.6])
    assert relieve(away, f, 0.1) is away
    assert relieve(into, np.array([0.0, 0.05]), 0.1) is into  # 0.5 N: not in contact
    angled = relieve(np.array([1.0, 1.0, -1.0, 0.0]), np.array([0.3, 0.4]), 0.1)
    assert abs(angled[2] * 0.6 + angled[3] * 0.8) < 1e-12 and angled[:2].tolist() == [1.0, 1.0]
    # A projection that leaves the box is scaled back into it, still with no part into the force.
    big = relieve(np.array([-1.0, -1.0, 1.0, 1.0]), np.array([-0.4, 0.3]), 0.1)  # -> (0.84, 1.12)
    np.testing.assert_allclose(big, [-1.0, -1.0, 0.84 / 1.12, 1.0])
    # A retreat: the part along the force raised to 0.3, the part along the wall kept.
    np.testing.assert_allclose(relieve(into, f, 0.1, retreat=0.3), [0.3, -0.2, 0.4, 0.3])
    np.testing.assert_allclose(relieve(np.array([0.0, 0.0, 0.0, 0.0]), f, 0.1, 0.3),
                               [0.0, 0.0, 0.0, 0.3])  # holding still in contact backs off
    assert relieve(away, f, 0.1, retreat=0.3) is away  # already backs off by more


def test_the_tangential_bound_shortens_only_the_slide_along_the_contact():
    """D-SAFE-10: in contact, the relieved move's part across the force is at most the bound (the
    retreat as before); out of contact, or within the bound, nothing changes; the default bounds
    nothing, bit for bit."""
    from srlvic.core.gate import TANGENTIAL_OFF, relieve

    f = np.array([0.0, 0.5])  # the force along +y: the wall runs along x
    into = np.array([0.3, -0.2, 0.8, -0.6])  # slides 0.8 along the wall, presses 0.6 into it
    np.testing.assert_allclose(relieve(into, f, 0.1, 0.3, tangential=0.3), [0.3, -0.2, 0.3, 0.3])
    slide = np.array([0.3, -0.2, -0.9, 0.5])  # backs off enough, slides too far the other way
    np.testing.assert_allclose(relieve(slide, f, 0.1, 0.3, tangential=0.3),
                               [0.3, -0.2, -0.3, 0.5])
    short = np.array([0.3, -0.2, 0.2, 0.5])
    assert relieve(short, f, 0.1, 0.3, tangential=0.3) is short
    assert relieve(into, np.array([0.0, 0.05]), 0.1, 0.3, tangential=0.3) is into
    angled = relieve(np.array([0.0, 0.0, 1.0, 0.0]), np.array([0.3, 0.4]), 0.1, 0.3, 0.3)
    along, across = angled[2] * 0.6 + angled[3] * 0.8, angled[3] * 0.6 - angled[2] * 0.8
    assert abs(along - 0.6) < 1e-12 and abs(abs(across) - 0.3) < 1e-12
    for a in (into, slide, np.array([1.0, 1.0, -1.0, -1.0])):
        for force in (f, np.array([-0.4, 0.3])):
            assert np.array_equal(relieve(a, force, 0.1, 0.3),
                                  relieve(a, force, 0.1, 0.3, TANGENTIAL_OFF))


def test_the_light_contact_bound_shortens_the_slide_of_light_touches_only():
    """D-SAFE-13: with a force limit the tangential bound acts in contacts under it only; a firm
    press keeps the full slide (D-SAFE-9); 0 bounds every contact, bit for bit as D-SAFE-10."""
    from srlvic.core.gate import GateOptions, gate_options, relieve

    slide = np.array([0.3, -0.2, 0.8, -0.6])  # 0.8 along a wall that runs along x, 0.6 into it
    light, firm = np.array([0.0, 0.3]), np.array([0.0, 0.8])  # scaled: 3 N and 8 N along +y
    np.testing.assert_allclose(relieve(slide, light, 0.1, 0.3, 0.3, tangential_below=0.5),
                               [0.3, -0.2, 0.3, 0.3])
    np.testing.assert_allclose(relieve(slide, firm, 0.1, 0.3, 0.3, tangential_below=0.5),
                               relieve(slide, firm, 0.1, 0.3))  # the full slide, backing off
    for f in (light, firm):
        assert np.array_equal(relieve(slide, f, 0.1, 0.3, 0.3, tangential_below=0.0),
                              relieve(slide, f, 0.1, 0.3, 0.3))
    obs = np.zeros(9, dtype=np.float32)
    obs[1] = 0.3

    class Slide:
        def act(self, wrench, deterministic):
            return slide

    options = GateOptions(relieve=True, retreat=0.3, tangential=0.3, tangential_below=0.5)
    a, recovered, _ = RiskGate(StubCritic(0.9), Slide(), 0.7, options).select(obs, A_TASK, True)
    assert recovered and np.allclose(a, [0.3, -0.2, 0.3, 0.3])
    obs[1] = 0.8
    a = RiskGate(StubCritic(0.9), Slide(), 0.7, options).select(obs, A_TASK, True)[0]
    assert np.allclose(a, relieve(slide, firm, 0.1, 0.3))
    from experiments import srl_vic

    config = srl_vic.get_config("quick")
    assert gate_options(config.agent).tangential_below == 0.0
    config.agent.gate_relieve_tangential_below = 5.0  # N, scaled by force_scale 10
    assert gate_options(config.agent).tangential_below == 0.5


def test_gate_relieves_only_what_it_hands_out_instead_of_the_task_action():
    from srlvic.core.gate import GateOptions

    obs = np.zeros(9, dtype=np.float32)
    obs[0] = -0.5  # 5 N along -x; the stub recovery's move (0.1, -0.1) points into it
    on = RiskGate(StubCritic(0.9), StubRecovery(), 0.7, GateOptions(relieve=True))
    a, recovered, _ = on.select(obs, A_TASK, deterministic=True)
    assert recovered and np.allclose(a, [0.5, -0.5, 0.0, -0.1])
    off = RiskGate(StubCritic(0.9), StubRecovery(), 0.7, GateOptions())
    assert np.allclose(off.select(obs, A_TASK, True)[0], StubRecovery().act(None, True))
    task = np.array([0.0, 0.0, 1.0, 0.0])  # into the contact too, but passed by the critic
    assert np.array_equal(RiskGate(StubCritic(0.1), StubRecovery(), 0.7, GateOptions(
        relieve=True)).select(obs, task, True)[0], task)


def _pressed_at_10_newtons():
    """The smoke config, its env with the peg pressed into the first contact site's wall at about
    10 N (real physics), the observation there and |F|."""
    from experiments import srl_vic
    from srlvic.core import rollout
    from tasks import scripted_moves

    config = srl_vic.get_config("smoke")
    env = rollout.make_env(config, seed=0)
    site = scripted_moves.contact_sites(env)[0]
    env.reset(start_xy=lambda lay: site.point(lay, 0.5))
    obs, f, _ = scripted_moves.press(env, site.direction, 10.0)
    assert obs is not None and f > 5.0
    return config, env, obs, f


def test_a_relieved_push_into_a_wall_lets_the_force_fall_in_the_simulator():
    """Real physics: the peg pressed into a wall at 10 N; a k_max push further into it holds
    the force, the same push relieved by the gate lets it fall."""
    from srlvic.core.gate import relieve
    from tasks import snapshot

    config, env, obs, f = _pressed_at_10_newtons()
    fx, fy = float(obs[0]), float(obs[1])
    unit = np.array([fx, fy]) / np.hypot(fx, fy)
    push = np.array([1.0, 1.0, -0.5 * unit[0] + 0.3 * unit[1], -0.5 * unit[1] - 0.3 * unit[0]])
    snap = snapshot.take(env)
    pressed = env.step(push)[0]
    snapshot.restore(env, snap)
    relieved = env.step(relieve(push, np.array([fx, fy]) / config.agent.force_scale, 0.1))[0]
    assert np.hypot(*relieved[:2]) < 1.0 < f <= np.hypot(*pressed[:2]) + 5.0
    snapshot.restore(env, snap)
    slide = np.array([-1.0, -1.0, 0.6 * unit[1], -0.6 * unit[0]])  # along the wall, at k_min
    backed = env.step(relieve(slide, np.array([fx, fy]) / config.agent.force_scale, 0.1, 0.3))[0]
    assert np.hypot(*backed[:2]) < 1.0


def test_the_soft_gate_sets_only_the_stiffness_of_its_own_actions():
    """D-SAFE-12: with `soft`, what the gate hands out instead of the task action is at k_min in
    both axes, its move as the relief leaves it; a task action it passes is untouched; off, the
    gate is as before."""
    from experiments import srl_vic
    from srlvic.core.gate import GateOptions, gate_options

    obs = np.zeros(9, dtype=np.float32)
    obs[0] = -0.5  # 5 N along -x; the stub recovery's move (0.1, -0.1) points into it
    soft = RiskGate(StubCritic(0.9), StubRecovery(), 0.7, GateOptions(relieve=True, soft=True))
    a, recovered, _ = soft.select(obs, A_TASK, deterministic=True)
    assert recovered and np.allclose(a, [-1.0, -1.0, 0.0, -0.1])
    free = RiskGate(StubCritic(0.9), StubRecovery(), 0.7, GateOptions(soft=True))
    rec = StubRecovery().act(None, True)
    assert np.allclose(free.select(np.zeros(9, np.float32), A_TASK, True)[0],
                       [-1.0, -1.0, *rec[2:]])  # out of contact too
    passed = RiskGate(StubCritic(0.1), StubRecovery(), 0.7, GateOptions(soft=True))
    assert np.array_equal(passed.select(obs, A_TASK, True)[0], np.clip(A_TASK, -1, 1))
    config = srl_vic.get_config("quick")
    assert not gate_options(config.agent).soft
    config.agent.gate_soft = True
    assert gate_options(config.agent).soft


def test_a_soft_retreat_meets_the_far_wall_softly_in_the_simulator():
    """Real physics (D-SAFE-12): from a wall pressed at 10 N, two full 3 cm retreats cross the
    channel's clearance into the far wall; at the recovery's k_max the second presses it past the
    25 N limit, at k_min (the soft gate) it stays under half of it."""
    from srlvic.core.gate import GateOptions
    from tasks import snapshot

    _, env, obs, _ = _pressed_at_10_newtons()
    unit = np.array([obs[0], obs[1]]) / np.hypot(obs[0], obs[1])

    class Retreat:  # a recovery policy that backs off the first contact at k_max, 3 cm a step
        def act(self, wrench, deterministic):
            return np.array([1.0, 1.0, *unit])

    snap = snapshot.take(env)
    after = {}
    for soft in (False, True):
        gate = RiskGate(StubCritic(0.9), Retreat(), 0.7, GateOptions(soft=soft))
        snapshot.restore(env, snap)
        o = obs
        for _ in range(2):
            o = env.step(gate.select(o, A_TASK, True)[0])[0]
        after[soft] = np.hypot(*o[:2])
    assert after[True] < 12.5 < 25.0 < after[False]


def test_the_soft_gate_softens_the_re_checks_fallback_too():
    """D-SAFE-12 with the re-check (D-SAFE-3): the fallback the critic picked, here the task
    action itself (the only candidate it rates low), is executed at k_min, its move kept."""
    from srlvic.core.gate import GateOptions

    class TaskLeast(StubCritic):  # the task action 0.9 (the gate fires), every other one 0.95
        def risk(self, wrench, act):
            task = (act == torch.as_tensor(A_TASK, dtype=act.dtype)).all(-1)
            return torch.where(task, 0.9, 0.95).to(torch.float32)

    gate = RiskGate(TaskLeast(0.9), StubRecovery(), 0.7, GateOptions(recheck=True, soft=True))
    a, recovered, _ = gate.select(np.zeros(9, np.float32), A_TASK, True)
    assert recovered and gate.last == "fallback"
    assert np.allclose(a, [-1.0, -1.0, *np.clip(A_TASK, -1, 1)[2:]])


def test_a_bounded_slide_leaves_a_light_touch_of_a_ball_in_the_simulator():
    """Real physics (D-SAFE-13): the peg touches the first ball at about 3 N; a recovery move that
    slides along the ball at k_max, relieved with the 9 mm retreat, crosses into the wall past the
    25 N limit with its full slide, and leaves the contact with the slide bounded in light
    contact. The same move from a firm press keeps its full slide."""
    from experiments import srl_vic
    from srlvic.core import rollout
    from srlvic.core.gate import GateOptions
    from srlvic.core.obs import ObsScaler
    from tasks import scripted_moves, snapshot

    config = srl_vic.get_config("quick")
    env = rollout.make_env(config, seed=0)
    site = next(s for s in scripted_moves.contact_sites(env) if s.name == "balls")
    env.reset(start_xy=lambda lay: site.point(lay, 0.5))
    obs, f, _ = scripted_moves.press(env, site.direction, 3.0)
    assert obs is not None and 1.0 < f < 5.0
    unit = np.array([obs[0], obs[1]]) / np.hypot(obs[0], obs[1])

    class Slide:  # along the ball, towards the wall, at k_max
        def act(self, wrench, deterministic):
            return np.array([1.0, 1.0, unit[1], -unit[0]])

    scale = ObsScaler.from_agent(config.agent)
    full = GateOptions(relieve=True, retreat=0.3, contact_scaled=1.0 / config.agent.force_scale)
    light = full._replace(tangential=0.3, tangential_below=5.0 / config.agent.force_scale)

    def gate_action(options, o):
        return RiskGate(StubCritic(0.9), Slide(), 0.7, options).select(scale(o), A_TASK, True)[0]

    snap = snapshot.take(env)
    after = {}
    for name, options in (("full", full), ("light", light)):
        snapshot.restore(env, snap)
        after[name] = env.step(gate_action(options, obs))[0]
    assert np.hypot(*after["light"][:2]) < 1.0 and np.hypot(*after["full"][:2]) > 25.0
    firm = obs.copy()
    firm[:2] *= 8.0 / f  # the same contact as a firm press: the bound does not act
    assert np.array_equal(gate_action(light, firm), gate_action(full, firm))
