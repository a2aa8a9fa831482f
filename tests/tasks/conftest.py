import copy

import pytest

from experiments.base import get_config


@pytest.fixture()
def config():
    return copy.deepcopy(get_config())
