import numpy as np
import pytest

from gyf.robot.go1_model import SceneCfg, build_model


@pytest.fixture(scope="session")
def model():
    return build_model(SceneCfg())


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
