import numpy as np
import pytest

from srlvic.core.obs import ObsScaler


def test_scaling():
    scaler = ObsScaler(force_scale=10.0, torque_scale=1.0, position_scale=0.2)
    obs = np.array([10.0, -20.0, 5.0, 1.0, -2.0, 0.5, 0.2, 0.4, -0.1])
    scaled = scaler(obs)
    assert scaled.dtype == np.float32
    np.testing.assert_allclose(scaled, [1, -2, 0.5, 1, -2, 0.5, 1, 2, -0.5], rtol=1e-6)
    assert scaler(np.stack([obs, obs])).shape == (2, 9)


def test_bad_inputs():
    with pytest.raises(ValueError):
        ObsScaler(0.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        ObsScaler(1.0, 1.0, 1.0)(np.zeros(6))
