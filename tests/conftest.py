"""Shared fixtures; helpers.py has the shared-data paths and synthetic data."""

import pytest

from drakecap.models.library import load_model
from drakecap.models.plant import build_plant


@pytest.fixture(scope="session")
def generic():
    return load_model()


@pytest.fixture(scope="session")
def generic_plant(generic):
    return build_plant(generic)
