"""The config rules of the safety-layer and offline-data options (srlvic/run/config_safety.py,
D-SAFE-1..4, D-LEARN-5)."""

import pytest

from experiments import srl_vic
from srlvic.run import config_checks, config_safety


def _validate(**values):
    config = srl_vic.get_config("smoke").to_dict()  # a plain dict: ml-collections would type-check
    for path, value in values.items():
        section, key = path.split("__")
        config[section][key] = value
    config_checks.validate(config)


def test_every_rule_is_in_config_checks_and_names_a_real_field():
    flat = config_checks._flatten(srl_vic.get_config("smoke").to_dict())
    for path, rule in config_safety.RULES.items():
        assert config_checks.RULES[path] is rule and path in flat


@pytest.mark.parametrize("path,value", [
    ("agent__recovery_loss_action", "clipped"), ("agent__recovery_risk_reduce", "median"),
    ("agent__recovery_relief", -0.1), ("agent__recovery_relief", "x"),
    ("agent__gate_recheck", 1), ("agent__gate_relieve", "yes"), ("agent__gate_soft", 0),
    ("agent__gate_relieve_retreat", 1.5), ("agent__gate_fallback", "nearest"),
    ("agent__gate_relieve_tangential_below", -1.0),
    ("agent__gate_candidates", 1), ("agent__gate_fallback_step", 1.5),
    ("offline__ball_starts", -0.1), ("offline__contact_starts", 2.0),
    ("offline__contact_forces", ()), ("offline__contact_forces", (5.0, -1.0)),
    ("offline__demo_episodes", -1), ("offline__demo_episodes", 1.5),
    ("offline__demo_dp", (0.02, 0.01)), ("offline__demo_dp", (0.02,)),
    ("offline__demo_stiffness", 1.5),
])
def test_bad_values(path, value):
    with pytest.raises(config_checks.ConfigError, match=path.split("__")[1]):
        _validate(**{path: value})


def test_cross_checks():
    _validate(offline__contact_starts=0.5, offline__ball_starts=0.5)  # every share used: fine
    with pytest.raises(config_checks.ConfigError, match="1 - offline.ball_starts"):
        _validate(offline__contact_starts=0.6, offline__ball_starts=0.5)
    with pytest.raises(config_checks.ConfigError, match="force_threshold"):
        _validate(offline__contact_starts=0.2, offline__contact_forces=(5.0, 25.0))
    _validate(offline__contact_forces=(5.0, 25.0))  # unused without contact starts
    with pytest.raises(config_checks.ConfigError, match="without balls"):
        _validate(offline__ball_starts=0.1, task__ball_count=0)


def test_demo_moves_stay_inside_one_action():
    _validate(offline__demo_episodes=2, offline__demo_dp=(0.01, 0.03))  # dp_max = 3 cm
    with pytest.raises(config_checks.ConfigError, match="task.dp_max"):
        _validate(offline__demo_episodes=2, offline__demo_dp=(0.01, 0.04))
    _validate(offline__demo_episodes=0, offline__demo_dp=(0.01, 0.04))  # unused: no complaint
