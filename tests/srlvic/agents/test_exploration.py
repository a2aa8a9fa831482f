"""D-LEARN-8: coloured exploration noise, and D-LEARN-9: the entropy target. The synthesis
keeps every step N(0, 1) and gives the requested spectral slope; the SAC sample with given noise
is the tanh-Gaussian of that noise; a trial's training episodes use the episode's sequence (their
actions follow it), and the deterministic tests never do; the temperature moves towards the
configured entropy target."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srlvic.agents.noise import powerlaw_noise
from srlvic.agents.sac import SAC
from srlvic.core import trainer
from tests.srlvic.test_trainer import smoke_config


def _ensemble(beta: float, steps: int, n: int = 300) -> np.ndarray:
    return np.stack([powerlaw_noise(beta, steps, 4, np.random.default_rng(i)) for i in range(n)])


@pytest.mark.parametrize("steps", [150, 151])
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_each_step_is_standard_normal(beta, steps):
    x = _ensemble(beta, steps)
    assert x.shape == (300, steps, 4)
    # Over the ensemble every step (first, middle, last) has mean 0 and variance 1.
    for t in (0, steps // 2, steps - 1):
        assert abs(x[:, t].mean()) < 0.1
        assert 0.85 < x[:, t].var() < 1.15


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_the_spectrum_falls_as_f_to_the_minus_beta(beta):
    steps = 256
    x = _ensemble(beta, steps, n=200)
    psd = (np.abs(np.fft.rfft(x, axis=1)) ** 2).mean(axis=(0, 2))
    f = np.fft.rfftfreq(steps)
    sel = slice(1, -1)  # away from the real-valued end bins
    slope = np.polyfit(np.log(f[sel]), np.log(psd[sel]), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.1)


def test_correlation_grows_with_beta_and_draws_are_seeded():
    lag1 = [np.mean(x[:, 1:] * x[:, :-1]) for x in (_ensemble(b, 150) for b in (0, 1, 2))]
    assert lag1[0] < 0.05 < lag1[1] < lag1[2]
    a = powerlaw_noise(1.0, 150, 4, np.random.default_rng(7))
    np.testing.assert_array_equal(a, powerlaw_noise(1.0, 150, 4, np.random.default_rng(7)))
    assert not np.array_equal(a, powerlaw_noise(1.0, 150, 4, np.random.default_rng(8)))
    with pytest.raises(ValueError, match="beta"):
        powerlaw_noise(-1.0, 150, 4, np.random.default_rng(0))


def test_a_sample_with_given_noise_is_the_squashed_gaussian_of_it():
    sac = SAC(9, 4, 16, 1e-3, 0.9, 0.005, 0.2, True, seed=0)
    obs = np.linspace(-1, 1, 9).astype(np.float32)
    eps = np.array([0.5, -1.0, 2.0, 0.0])
    before = sac.generator.get_state()
    a = sac.act(obs, False, eps)
    assert torch.equal(sac.generator.get_state(), before)  # the generator drew nothing
    with torch.no_grad():
        mean, log_std = sac.actor(torch.as_tensor(obs)[None])
    expected = torch.tanh(mean + log_std.exp() * torch.as_tensor(eps, dtype=torch.float32))[0]
    np.testing.assert_allclose(a, expected.numpy(), atol=1e-6)


def test_episode_noise_is_a_function_of_seed_and_episode(tmp_path):
    config = smoke_config(tmp_path)
    assert trainer.episode_noise(config, 0) is None  # the default: SAC's white noise
    config.agent.exploration_noise_beta = 1.0
    n0 = trainer.episode_noise(config, 0)
    assert n0.shape == (config.task.horizon, 4)
    np.testing.assert_array_equal(n0, trainer.episode_noise(config, 0))
    assert not np.array_equal(n0, trainer.episode_noise(config, 1))


def test_training_actions_follow_the_episode_noise(tmp_path):
    """After the warm-up, every task action of a training episode is the policy's tanh-Gaussian
    of that step's noise row (checked against the stored task actions; a batch larger than the
    episode keeps the policy fixed, so each step can be recomputed)."""
    config = smoke_config(tmp_path / "datasets", episodes=2, algorithm="sac")
    config.agent.warmup_steps = 0
    config.agent.exploration_noise_beta = 2.0
    config.agent.batch_size = 1000  # no update inside the episode
    run, state = trainer.open_trial(config, tmp_path / "trial", None)
    try:
        res = trainer.train_episode(run, state)
        n = res.row["steps"]
        assert n >= 2
        data = state.task_buffer._data
        obs, act = data["obs"][:n], data["act"][:n]
        noise = torch.as_tensor(trainer.episode_noise(config, 0)[:n], dtype=torch.float32)
        with torch.no_grad():
            mean, log_std = state.agents.task_policy.actor(torch.as_tensor(obs))
        expected = torch.tanh(mean + log_std.exp() * noise).numpy()
        np.testing.assert_allclose(act, expected, atol=1e-5)
        # The deterministic tests act with the mean: no noise reaches them.
        np.testing.assert_allclose(state.agents.task_policy.act(obs[0], True),
                                   torch.tanh(mean[0]).numpy(), atol=1e-6)
    finally:
        run.scalar_log.close()


def test_the_entropy_target_is_a_config_value(tmp_path):
    """D-LEARN-9: agent.target_entropy_per_dim sets the temperature's target (SAC: -act_dim), and
    the temperature moves towards it: with the policy's entropy above a low target, one update
    lowers alpha; with it below a high target, the same update raises alpha."""
    from srlvic.core.train_state import build_agents

    config = smoke_config(tmp_path)
    config.agent.learn_alpha = True  # the quick protocol's learned temperature
    assert build_agents(config.agent, 0).task_policy.target_entropy == -4.0
    batch = {"obs": torch.randn(32, 9), "act": torch.rand(32, 4) * 2 - 1,
             "rew": torch.randn(32), "next_obs": torch.randn(32, 9), "mask": torch.ones(32)}
    moved = {}
    for target in (-50.0, 50.0):
        config.agent.target_entropy_per_dim = target / 4
        sac = build_agents(config.agent, 0).task_policy
        assert sac.target_entropy == target
        before = float(sac.alpha)
        sac.update(batch)
        moved[target] = float(sac.alpha) - before
    assert moved[-50.0] < 0 < moved[50.0], moved
