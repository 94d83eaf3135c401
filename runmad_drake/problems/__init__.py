"""The paper's three problems, composed from transcription pieces: standing
(:func:`build_standing`), straight running (:func:`build_running`) and curved running
(:func:`build_curved`), each a :class:`~runmad_drake.problems.base.Problem`."""

from runmad_drake.problems.base import Problem
from runmad_drake.problems.curved import CurvedProblem, CurvedSettings, build_curved
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.problems.standing import build_standing

__all__ = [
    "CurvedProblem",
    "CurvedSettings",
    "Problem",
    "RunningSettings",
    "build_curved",
    "build_running",
    "build_standing",
]
