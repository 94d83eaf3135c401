"""Is a solved running cycle a running gait a biomechanist would accept? One verdict, used
by the multi-start, the CLI, ``summary.json`` and the benchmarks.

IPOPT converging is not enough: converged optima of the running problems include floating
(mean vertical GRF 0.19 BW), hopping on one leg, a foot on the ground 80 % of the cycle,
and gaits that pass all of those and still are not running at the tracked speed (a 1.21 s
cycle against the data's 0.771 s, 7 BW contact spikes). :func:`running_verdict` checks:

* **always** (every running cycle): converged; mean vertical GRF 1 BW ± 2 % (over a
  periodic cycle the vertical ground impulse is m g T for the continuous dynamics; the
  discretised one can trade limb motion for ground force, which the band rules out); each
  foot on the ground 20–45 % of the cycle
  (:data:`~runmad_drake.analysis.checks.RUNNING_STANCE_RANGE`); exactly one stance phase
  per foot per cycle (:func:`~runmad_drake.analysis.gait.stance_phases`); each foot's
  peak vertical GRF at most :data:`PEAK_GRF_FACTOR` times the data's peak plus two SDs
  (without data: at most :data:`PEAK_GRF_LIMIT_BW`);
* **against the tracked data** (when given): a free cycle duration within
  :data:`DURATION_TOLERANCE` of the data's; each foot's touchdown and toe-off within
  :data:`TIMING_TOLERANCE` of the cycle of the data's (plus one interval, the grid's
  resolution); each foot's stance, as a fraction of the cycle, within
  :data:`STANCE_DURATION_TOLERANCE` of the data's (plus two intervals); the tracked angles
  within :data:`MAX_ANGLE_ERROR_SD` of the data's mean on average, in units of the data's
  SD (RMS / SD per angle, averaged). A prediction (curved running's ``mode = "predict"``)
  tracks the straight data only loosely, heading-relative and at another speed, so it is
  judged by the checks that need no data, and the lean. The
  duration is judged only where it was free (a fixed ``--duration`` is the user's), the
  timing only where both the result and the data have one stance phase per foot. The
  GRF is judged by its timing and its peak, not by a plain RMS, which punishes a small
  timing shift: a good gait whose contact comes 4 % of the cycle late has a vertical-GRF
  RMS of 52 % BW on that foot;
* **on a circle** (a result with a finite ``radius``): the whole-body lean into the turn
  within :data:`LEAN_TOLERANCE_DEG` of the steady-turn lean ``atan(v² / g r)``.

Derivation of the bounds from the data's own variability (the bundled straight running:
T = 0.771 s, SD 0.017 s; stance 28.5 % per foot; vertical GRF peaks 2.68 / 2.71 BW, SD
0.07 / 0.06 BW; angle SDs 2.1° on average, floored at 2° as the tracking cost does):
10 % of the duration is 4.5 of its SDs; 10 % of the cycle is 77 ms, a third of a stance;
1.5 times the peak plus two SDs is 4.2 BW, above every measured running peak at 4 m/s
(≈ 2.5–3 BW) and far below the contact spikes of non-running optima; 2.5 SDs on average
keeps the data-started optima (1.6 at N = 50, 2.0 at N = 10) inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from runmad_drake import constants, layout
from runmad_drake.analysis.checks import (
    RUNNING_GRF_TOLERANCE_BW,
    RUNNING_STANCE_RANGE,
)
from runmad_drake.analysis.gait import gait_metrics, stance_phases
from runmad_drake.analysis.loads import ground_reactions

#: Relative tolerance of a free cycle duration against the data's [-].
DURATION_TOLERANCE = 0.10
#: Tolerance of touchdown and toe-off times against the data's [fraction of the cycle]
#: (one interval ``1 / N`` is added: the grid's resolution).
TIMING_TOLERANCE = 0.10
#: Relative tolerance of a foot's stance duration against the data's [-] (two intervals
#: ``2 / N`` are added: both ends of the stance are on the grid).
STANCE_DURATION_TOLERANCE = 0.25
#: A foot's peak vertical GRF at most this times the data's peak plus two SDs [-].
PEAK_GRF_FACTOR = 1.5
#: A foot's peak vertical GRF without data to compare with [BW].
PEAK_GRF_LIMIT_BW = 4.2
#: The tracked angles' mean RMS / SD at most this [SD].
MAX_ANGLE_ERROR_SD = 2.5
#: The whole-body lean into a turn within this of ``atan(v² / g r)`` [deg].
LEAN_TOLERANCE_DEG = 3.0

_FEET = (("r", 1), ("l", 4))  # foot, column of its vertical GRF in the (n, 6) GRF
_SIDE = {"r": "right", "l": "left"}


@dataclass(frozen=True)
class Check:
    """One check of a verdict: ``name``, the measured ``value`` (SI, or the unit in the
    name), the ``bound`` in words, whether it ``passed``, and a sentence ``message`` that
    says what failed (empty when it passed)."""

    name: str
    value: float | int | bool | None
    bound: str
    passed: bool
    message: str = ""

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict of the fields."""
        return {"name": self.name, "value": self.value, "bound": self.bound, "passed": self.passed}


@dataclass
class Verdict:
    """The outcome of :func:`running_verdict`: ``accepted`` when every check passed."""

    checks: list[Check] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        """True when every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failures(self) -> list[str]:
        """The sentences of the failed checks, in order."""
        return [c.message for c in self.checks if not c.passed]

    def to_json(self) -> dict[str, Any]:
        """``{"accepted", "failures", "checks": [...]}`` (JSON-serialisable)."""
        return {
            "accepted": self.accepted,
            "failures": self.failures,
            "checks": [c.to_json() for c in self.checks],
        }


def _check(out: list[Check], name: str, value, passed: bool, bound: str, message: str) -> None:
    out.append(Check(name, value, bound, bool(passed), "" if passed else message))


def _cycle_offset(a: float, b: float) -> float:
    """Shortest distance between two phases in [0, 1) on the cycle [fraction]."""
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def running_verdict(result, model, dynamics, data=None) -> Verdict:
    """The verdict on a running cycle ``result`` (module docstring for the checks and the
    derivation of their bounds).

    Args:
        result: a :class:`~runmad_drake.io.results.Result` with ``N + 1`` nodes (the last
            is the next cycle's first); ``result.problem`` says whether its duration was
            free (``settings["duration"]`` None) and its circle (``radius`` [m]).
        model: the :class:`~runmad_drake.model.runmad.RunmadModel`.
        dynamics: the :class:`~runmad_drake.dynamics.residual.RunmadDynamics` of ``model``
            (for the lean on a circle).
        data: the tracked :class:`~runmad_drake.data.tracking.TrackingData`, or None.

    Returns:
        A :class:`Verdict`; a static (one-node) result gets an empty, accepted one.
    """
    out: list[Check] = []
    if result.n_nodes < 2:
        return Verdict(out)
    settings = result.problem.get("settings", {})
    if settings.get("mode") == "predict":
        data = None
    N = result.n_nodes - 1
    T = float(result.duration)
    _check(
        out,
        "converged",
        bool(result.solver.success),
        result.solver.success,
        "IPOPT converged",
        f"the solve did not converge ({result.solver.status})",
    )
    grf = ground_reactions(model, result.x[:N]).grf_bw
    mean_fy = float(grf[:, [1, 4]].sum(axis=1).mean())
    tol = RUNNING_GRF_TOLERANCE_BW
    _check(
        out,
        "mean_vertical_grf_bw",
        mean_fy,
        abs(mean_fy - 1.0) <= tol,
        f"1 ± {tol} BW",
        f"mean vertical GRF {mean_fy:.3f} BW is not within 1 ± {tol} BW",
    )
    has_grf = data is not None and all(("GRF", f"GRF_y_{f}") in data for f, _ in _FEET)
    measured = data.grf() if has_grf else None
    lo, hi = RUNNING_STANCE_RANGE
    for foot, col in _FEET:
        side = _SIDE[foot]
        stance = stance_phases(grf[:, col], T)
        fraction = stance["fraction_nodes"]
        _check(
            out,
            f"stance_fraction_{foot}",
            fraction,
            lo <= fraction <= hi,
            f"{100 * lo:.0f}–{100 * hi:.0f} % of the cycle",
            f"stance of the {side} foot {100 * fraction:.0f} % of the cycle is not within "
            f"{100 * lo:.0f}–{100 * hi:.0f} %",
        )
        phases = len(stance["phases"])
        _check(
            out,
            f"stance_phases_{foot}",
            phases,
            phases == 1,
            "one per cycle",
            f"the {side} foot has {phases} stance phases per cycle, not one",
        )
        peak = float(grf[:, col].max())
        if measured is not None:
            j = measured.names.index(f"GRF_y_{foot}")
            i = int(np.argmax(measured.mean[:, j]))
            limit = PEAK_GRF_FACTOR * float(measured.mean[i, j] + 2 * measured.sd[i, j])
            bound = f"≤ {PEAK_GRF_FACTOR} × (the data's peak + 2 SD) = {limit:.2f} BW"
        else:
            limit, bound = PEAK_GRF_LIMIT_BW, f"≤ {PEAK_GRF_LIMIT_BW} BW"
        _check(
            out,
            f"peak_vertical_grf_{foot}_bw",
            peak,
            peak <= limit,
            bound,
            f"the {side} foot's peak vertical GRF {peak:.2f} BW exceeds {limit:.2f} BW",
        )
        if measured is None or phases != 1:
            continue
        data_stance = stance_phases(measured.mean[:, j], data.duration)
        if len(data_stance["phases"]) != 1:
            continue
        mine, theirs = stance["phases"][0], data_stance["phases"][0]
        if None in (mine["touchdown_s"], theirs["touchdown_s"]):
            continue  # a foot on the ground all cycle: its stance fraction check fails
        timing = TIMING_TOLERANCE + 1.0 / N
        for event, key in (("touchdown", "touchdown_s"), ("toe_off", "toe_off_s")):
            offset = _cycle_offset(mine[key] / T, theirs[key] / data.duration)
            _check(
                out,
                f"{event}_{foot}_offset",
                offset,
                offset <= timing,
                f"≤ {timing:.3f} of the cycle from the data's",
                f"the {side} foot's {event.replace('_', '-')} is {100 * offset:.0f} % of "
                f"the cycle from the data's (at most {100 * timing:.0f} %)",
            )
        ours, data_fraction = mine["duration_s"] / T, theirs["duration_s"] / data.duration
        rel = ours / data_fraction - 1.0
        allowed = STANCE_DURATION_TOLERANCE + (2.0 / N) / data_fraction  # + two intervals
        _check(
            out,
            f"stance_duration_{foot}_relative",
            rel,
            abs(rel) <= allowed,
            f"within ± {allowed:.2f} of the data's {100 * data_fraction:.1f} % of the cycle",
            f"the {side} foot's stance lasts {100 * ours:.1f} % of the cycle, "
            f"{100 * rel:+.0f} % against the data's {100 * data_fraction:.1f} %",
        )
    if data is not None and "duration" in settings and settings["duration"] is None:
        rel = T / data.duration - 1.0
        tol = DURATION_TOLERANCE
        _check(
            out,
            "duration_relative",
            rel,
            abs(rel) <= tol,
            f"within ± {tol:.2f} of the data's {data.duration:.3f} s",
            f"the cycle lasts {T:.3f} s, {100 * rel:+.0f} % against the data's "
            f"{data.duration:.3f} s",
        )
    radius = result.problem.get("radius")
    if data is not None:
        error = angle_error_sd(result, model, data, curved=radius is not None)
        if error is not None:
            _check(
                out,
                "angle_error_sd",
                error,
                error <= MAX_ANGLE_ERROR_SD,
                f"≤ {MAX_ANGLE_ERROR_SD} SD on average",
                f"the tracked angles are {error:.2f} SD from the data's mean on average "
                f"(at most {MAX_ANGLE_ERROR_SD})",
            )
    if radius is not None and math.isfinite(radius):
        turn = settings.get("turn", "left")
        lean = gait_metrics(result, model, dynamics, turn=turn)["lean_deg"]["whole_body"]
        expected = math.degrees(math.atan(result.speed**2 / (constants.GRAVITY * radius)))
        ok = lean is not None and abs(lean - expected) <= LEAN_TOLERANCE_DEG
        _check(
            out,
            "lean_into_turn_deg",
            lean,
            ok,
            f"atan(v²/g r) = {expected:.1f}° ± {LEAN_TOLERANCE_DEG}°",
            f"the whole-body lean into the turn {lean}° is not within "
            f"{LEAN_TOLERANCE_DEG}° of atan(v²/g r) = {expected:.1f}°",
        )
    return Verdict(out)


def angle_error_sd(result, model, data, curved: bool = False) -> float | None:
    """The mean over the tracked angles of ``RMS(q − mean) / SD`` at the ``N`` distinct
    nodes, against ``data`` resampled to them, with the SD floored at 2° as the tracking
    cost does (:data:`~runmad_drake.constants.MIN_ANGLE_VARIANCE`) [SD]; ``curved``
    leaves out ``pelvis_rotation`` (a heading on a circle, tracked relative to the path);
    None when the data have no angle of the model."""
    N = result.n_nodes - 1
    rs = data.resample(N)
    q = result.x[:N, layout.Q]
    floor = math.sqrt(constants.MIN_ANGLE_VARIANCE)
    ratios = []
    for j, name in enumerate(model.dof_names):
        if ("angle", name) not in rs or (curved and name == "pelvis_rotation"):
            continue
        v = rs[("angle", name)]
        sd = np.maximum(np.sqrt(v.var), floor)
        ratios.append(float(np.sqrt(np.mean(((q[:, j] - v.mean) / sd) ** 2))))
    return float(np.mean(ratios)) if ratios else None


def is_running_gait(problem, result) -> bool:
    """``Problem.accept_random_start`` of the running problems: the :func:`running_verdict`
    on ``result`` against the data the problem tracks."""
    dynamics = problem.dynamics
    return running_verdict(result, dynamics.model, dynamics, problem.data).accepted
