"""Shared fixtures: the runMaD model and its implicit dynamics, built once per session, and
a one-node (standing-like) result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runmad_drake import layout
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io.results import Result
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


@pytest.fixture
def standing_like() -> Result:
    """A one-node result: the straight-running N = 10 solution's first pose, at rest."""
    straight = Result.load(Path(__file__).parent / "data" / "straight_N10.npz")
    x = straight.x[:1].copy()
    x[:, layout.QDOT] = 0.0
    return Result(time=np.zeros(1), x=x, u=straight.u[:1], duration=0.0, periodic=False)
