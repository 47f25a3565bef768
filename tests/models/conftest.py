"""Shared fixtures: the paper's actuator and a second, made-up one."""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.models import ActuatorParams, CubicModel, FullModel, load_actuator, published_cubic

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def li2021() -> ActuatorParams:
    return load_actuator()


@pytest.fixture(scope="session")
def full(li2021: ActuatorParams) -> FullModel:
    return FullModel(li2021)


@pytest.fixture(scope="session")
def cubic(li2021: ActuatorParams) -> CubicModel:
    return published_cubic(li2021)


@pytest.fixture(scope="session")
def other() -> ActuatorParams:
    return load_actuator(DATA / "other_actuator.toml")
