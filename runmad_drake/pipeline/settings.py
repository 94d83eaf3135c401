"""How a problem is solved: :class:`JobSettings`, the IPOPT barrier starts, and the soft
first stage's recipe (:func:`soft_start_recipe`)."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from runmad_drake.problems.base import (
    DEFAULT_SOFT_START_MAX_ITER,
    DEFAULT_SOFT_START_MU_STRATEGY,
)
from runmad_drake.solvers.options import MU_STRATEGIES, SOLVER_NAMES

#: ``JobSettings.soft_start_weight`` / ``soft_start_rows`` / ``soft_start_max_iter`` /
#: ``soft_start_nodes`` / ``soft_start_mu_strategy`` / ``random_attempts`` value meaning
#: "the problem's own recipe" (``Problem.soft_start_*``, ``Problem.random_attempts``).
AUTO = "auto"


@dataclass
class JobSettings:
    """How to solve a problem.

    Attributes:
        solver: ``"ipopt-mumps"`` (default), ``"ipopt"`` or ``"snopt"``.
        init: ``"random"`` (every variable uniform within its bounds, independently per
            node: the paper's random initial guess; a cold start: soft first stage,
            multi-start), ``"data"`` (the problem's ``data_guess``: tracked data on the
            nodes) or a path to a saved result (``.npz``) to start from.
        seed: random initial-guess seed.
        ground_feet: in a random guess, set each node's pelvis height so that its lowest
            contact point touches the ground (all other variables stay random). Without it,
            a random pelvis height puts the feet up to a metre into the ground, where the
            contact model's forces are thousands of body weights.
        max_iter: iteration limit (``None``: the problem's default).
        tol: IPOPT tolerance (``None``: the problem's default).
        progress: True: print one line per iteration; False: silent; or a callback
            ``progress(IterationRecord)`` (``runmad``'s reporter). Stage headers go to the
            ``runmad_drake`` logger.
        warm_barrier: when starting from a previous result, start IPOPT with a small
            barrier parameter and keep the start (``mu_init = 1e-4``,
            ``bound_push = bound_frac = 1e-6``, see :data:`WARM_START_IPOPT_OPTIONS`). With
            IPOPT's default ``mu_init = 0.1`` an interior-point solve first walks away from
            a good start; measured at N = 10 straight running: default 1500 iterations
            without convergence, warm barrier 302 iterations to Solve_Succeeded. Not for
            a standing result starting a running problem (that start is far from the
            solution; IPOPT's default barrier is used, see
            :func:`~runmad_drake.transcription.initial_guess.guess_from_static_pose`).
        restart_when_stalled: if IPOPT stops at ``max_iter`` at a feasible point, restart
            once from that iterate with the warm-start barrier options (measured at N = 10:
            a run stalled at objective 10.93 after 3000 iterations converged in 302 more).
        coarse_nodes: solve the problem at this many intervals first (from the requested
            start), then warm-start the full problem from that solution (phase-resampled;
            warm-start barrier options). Needs a problem with ``rebuild``; ignored when
            the problem has no more intervals than this.
        soft_start_weight: for a start far from any solution -- a *random* start, or a
            static (standing) result starting a running problem -- of a trajectory problem
            (one with ``rebuild``), first solve a copy whose multibody rows are a quadratic
            penalty of this weight [1 / BW²] instead of equalities
            (:func:`~runmad_drake.transcription.soft_dynamics.soften_multibody_rows`, at
            most ``soft_start_max_iter`` iterations), then the problem itself from that
            solution (warm-start barrier). ``"auto"`` (default): the problem's
            ``soft_start_weight`` (straight running 100, curved running 10); ``None``
            switches the stage off.
        soft_start_max_iter: iteration limit of that first stage (an integer >= 1, at
            most ``max_iter``); ``"auto"`` (default): the problem's ``soft_start_max_iter``
            (straight running 400, curved running 1100).
        soft_start_nodes: solve that first stage at this many intervals (an integer
            >= 2; the exact problem then starts from its solution, phase-resampled); None:
            at the problem's own N; ``"auto"`` (default): the problem's
            ``soft_start_node_fraction`` of its N (straight running 1, curved running
            1/2).
        soft_start_rows: ``"joints"`` (the 27 joint rows; the pelvis rows stay exact) or
            ``"all"`` (all 33 multibody rows) are softened; ``"auto"`` (default): the
            problem's ``soft_start_rows`` (straight running joints, curved running all).
        soft_start_mu_strategy: IPOPT's barrier update (``mu_strategy``) in that first
            stage, ``"monotone"`` or ``"adaptive"`` (it wins over a ``mu_strategy`` in
            ``options`` there); ``"auto"`` (default): a ``mu_strategy`` given in
            ``options`` or ``first_stage_options``, else the problem's
            ``soft_start_mu_strategy`` (straight running adaptive, curved running
            monotone), for random and static starts alike. The exact stage uses
            ``options``' (IPOPT's default: monotone). Not used by SNOPT.
        random_attempts: a random start (``init`` in :data:`RANDOM_INITS`, no initial
            result) tries
            the seeds ``seed, seed + 1, …`` up to this many times: it stops at the first
            solve that converges and that the problem accepts
            (``Problem.accept_random_start``, standing: both feet flat), else keeps the
            converged attempt with the lowest objective (else the one with the smallest
            constraint violation). Each attempt runs without ``restart_when_stalled`` (the
            next seed replaces the restart); the reported iterations and times are those
            of all attempts together, the seeds and outcomes are in
            ``details["random_attempts"]``. An integer >= 1 or ``"auto"`` (default): the
            problem's ``random_attempts`` (standing 8; straight and curved running 4,
            accepted when the cycle is an accepted running gait,
            :func:`~runmad_drake.analysis.acceptance.is_running_gait`).
        first_stage_options: :class:`~runmad_drake.solvers.SolverOptions` fields for the
            first stages (coarse N, soft dynamics; default
            :data:`FIRST_STAGE_IPOPT_OPTIONS`); ``options`` given by the user win.
            Empty: first stages use the job's options.
        options: further :class:`~runmad_drake.solvers.SolverOptions` fields.
    """

    solver: str = "ipopt-mumps"
    init: str = "random"
    seed: int = 0
    max_iter: int | None = None
    tol: float | None = None
    progress: Any = True
    ground_feet: bool = True
    warm_barrier: bool = True
    restart_when_stalled: bool = True
    coarse_nodes: int | None = None
    soft_start_weight: float | str | None = AUTO
    soft_start_max_iter: int | str = AUTO
    soft_start_rows: str = AUTO
    soft_start_nodes: int | str | None = AUTO
    soft_start_mu_strategy: str = AUTO
    random_attempts: int | str = AUTO
    first_stage_options: dict[str, Any] = field(
        default_factory=lambda: copy.deepcopy(FIRST_STAGE_IPOPT_OPTIONS)
    )
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the fields (``ValueError`` naming the field and its range)."""
        if self.solver not in SOLVER_NAMES:
            raise ValueError(
                f"JobSettings.solver must be one of {SOLVER_NAMES}, got {self.solver!r}"
            )
        if not isinstance(self.init, str) or not self.init:
            raise ValueError(
                f"JobSettings.init must be {NAMED_INITS} or a result file, got {self.init!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"JobSettings.seed must be an integer >= 0, got {self.seed!r}")
        m = self.max_iter
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 1):
            raise ValueError(f"JobSettings.max_iter must be an integer >= 1 or None, got {m!r}")
        t = self.tol
        if t is not None and not (isinstance(t, int | float) and math.isfinite(t) and t > 0):
            raise ValueError(f"JobSettings.tol must be a finite number > 0 or None, got {t!r}")
        c = self.coarse_nodes
        if c is not None and (isinstance(c, bool) or not isinstance(c, int) or c < 2):
            raise ValueError(f"JobSettings.coarse_nodes must be an integer >= 2 or None, got {c!r}")


#: IPOPT settings of first stages (coarse N, soft dynamics): also stop at IPOPT's
#: *acceptable* level, set up as a stall detector -- for 25 iterations in a row the
#: objective changes by less than 1e-5 (relative), the constraint violation is below
#: 1e-3 and complementarity below IPOPT's default 1e-2; the overall scaled error is not
#: checked (``acceptable_tol = 100``), because with the limited-memory Hessian the dual
#: infeasibility stays at 1-20 in stalled phases. A first stage only starts the next one:
#: measured on straight running from a random guess at N = 25, the exact stage sat within
#: 0.5 % of its final objective for 2800 of its 3843 iterations.
FIRST_STAGE_IPOPT_OPTIONS: dict[str, Any] = {
    "acceptable_tol": 1e2,
    "acceptable_iter": 25,
    "acceptable_constr_viol_tol": 1e-3,
    "extra": {"acceptable_obj_change_tol": 1e-5},
}

#: ``JobSettings.init`` values of a random (cold) start.
RANDOM_INITS = ("random",)
#: ``JobSettings.init`` values that name a kind of start (anything else is a saved result).
NAMED_INITS = RANDOM_INITS + ("data",)

#: IPOPT options for a warm start from a previous result (see ``JobSettings.warm_barrier``).
WARM_START_IPOPT_OPTIONS = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}

#: IPOPT options for a start from the tracking data (``init="data"``): measured at N = 10
#: straight running, 822 iterations to Solve_Succeeded (objective 8.61) versus no
#: convergence in 3000 iterations with IPOPT's default ``mu_init = 0.1``.
DATA_START_IPOPT_OPTIONS = {"mu_init": 1e-3, "bound_push": 1e-6, "bound_frac": 1e-6}


def random_attempts(problem, settings: JobSettings) -> int:
    """``settings.random_attempts`` with ``"auto"`` resolved to the problem's
    ``random_attempts`` (1 if it has none).

    Raises:
        ValueError: naming the field, unless an integer >= 1 or ``"auto"``.
    """
    n = settings.random_attempts
    if n == AUTO:
        return int(getattr(problem, "random_attempts", 1))
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(
            f"JobSettings.random_attempts must be an integer >= 1 or 'auto' (got {n!r})"
        )
    return n


class SoftStartRecipe(NamedTuple):
    """The soft first stage of a cold start (:func:`soft_start_recipe`)."""

    #: penalty weight [1 / BW²], or None: no soft stage
    weight: float | None
    #: softened multibody rows, ``"joints"`` or ``"all"``
    rows: str
    #: iteration limit (the recipe's, at most the job's ``max_iter``)
    max_iter: int
    #: intervals N of the soft stage's problem
    n_intervals: int
    #: IPOPT ``mu_strategy`` of the soft stage, ``"monotone"`` or ``"adaptive"``
    mu_strategy: str = DEFAULT_SOFT_START_MU_STRATEGY


def soft_start_recipe(problem, settings: JobSettings) -> SoftStartRecipe:
    """The soft first stage for ``problem``: ``settings``' values, ``"auto"`` resolved to
    the problem's own (``Problem.soft_start_weight``, ``soft_start_rows``,
    ``soft_start_max_iter``, ``soft_start_node_fraction``, ``soft_start_mu_strategy``).

    Raises:
        ValueError: naming the field, for a weight that is not a number > 0, ``"auto"`` or
            None, rows other than ``"joints"``, ``"all"``, ``"auto"``, an iteration limit
            that is not an integer >= 1 or ``"auto"``, a node count that is not an
            integer >= 2, ``"auto"`` or None, or a barrier update other than
            ``"monotone"``, ``"adaptive"``, ``"auto"``.
    """
    weight, rows = settings.soft_start_weight, settings.soft_start_rows
    iterations = settings.soft_start_max_iter
    if iterations == AUTO:
        iterations = getattr(problem, "soft_start_max_iter", DEFAULT_SOFT_START_MAX_ITER)
    elif isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(
            "JobSettings.soft_start_max_iter must be an integer >= 1 or 'auto' "
            f"(got {iterations!r})"
        )
    if settings.max_iter is not None:
        iterations = min(iterations, int(settings.max_iter))
    n_own = problem.n_intervals
    nodes = settings.soft_start_nodes
    if nodes == AUTO:
        fraction = getattr(problem, "soft_start_node_fraction", 1.0)
        nodes = min(n_own, max(2, round(fraction * n_own)))
    elif nodes is None:
        nodes = n_own
    elif isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 2:
        raise ValueError(
            f"JobSettings.soft_start_nodes must be an integer >= 2, 'auto' or None (got {nodes!r})"
        )
    if weight == AUTO:
        weight = getattr(problem, "soft_start_weight", None)
    elif weight is not None:
        ok = isinstance(weight, int | float) and not isinstance(weight, bool)
        if not (ok and math.isfinite(weight) and weight > 0):
            raise ValueError(
                "JobSettings.soft_start_weight must be a number > 0 [1/BW²], 'auto' or None "
                f"(got {weight!r})"
            )
    if rows == AUTO:
        rows = getattr(problem, "soft_start_rows", "joints")
    if rows not in ("joints", "all"):
        raise ValueError(
            f"JobSettings.soft_start_rows must be 'joints', 'all' or 'auto' (got {rows!r})"
        )
    mu_strategy = settings.soft_start_mu_strategy
    if mu_strategy == AUTO:
        mu_strategy = getattr(problem, "soft_start_mu_strategy", DEFAULT_SOFT_START_MU_STRATEGY)
    if mu_strategy not in MU_STRATEGIES:
        raise ValueError(
            "JobSettings.soft_start_mu_strategy must be 'monotone', 'adaptive' or 'auto' "
            f"(got {mu_strategy!r})"
        )
    return SoftStartRecipe(
        None if weight is None else float(weight), rows, int(iterations), int(nodes), mu_strategy
    )


def soft_stage_mu_strategy(settings: JobSettings, options: dict, recipe: SoftStartRecipe) -> str:
    """IPOPT ``mu_strategy`` of a soft first stage whose merged options are ``options``:
    an explicit ``JobSettings.soft_start_mu_strategy``; else one the user set (``options``'
    ``extra`` first, as IPOPT receives it, then the field); else the recipe's, for a random
    start and a start from a static result alike (``problems.running``'s
    ``SOFT_START_MU_STRATEGY`` says why)."""
    if settings.soft_start_mu_strategy != AUTO:
        return recipe.mu_strategy
    user = (options.get("extra") or {}).get("mu_strategy", options.get("mu_strategy"))
    if user is not None:
        return str(user)
    return recipe.mu_strategy


#: Option keys a problem's ``soft_start_solver_options`` may not set: the soft-start recipe
#: sets the stage's iteration limit and barrier update itself, and ``extra`` is the job's.
RECIPE_OPTION_KEYS = frozenset({"max_iter", "mu_strategy", "extra"})
