"""Shared fixtures: the runMaD model and its implicit dynamics, built once per session."""

from __future__ import annotations

import pytest

from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.model import load_runmad


@pytest.fixture(scope="session")
def model():
    """The default runMaD model (OpenSim knee spline)."""
    return load_runmad()


@pytest.fixture(scope="session")
def dyn(model):
    """:class:`RunmadDynamics` of :func:`model`."""
    return RunmadDynamics(model)


@pytest.fixture(scope="session")
def dynamics(dyn):
    """Alias of :func:`dyn`."""
    return dyn
