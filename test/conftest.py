"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.robot_model import load_robot


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
