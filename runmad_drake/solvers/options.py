"""Solver settings shared by all backends (``ipopt-mumps``, ``ipopt``, ``snopt``).

One flat, validated dataclass, :class:`SolverOptions`, holds the settings that matter for
our trajectory optimisation problems, with defaults that suit them (limited-memory Hessian,
``spral_scaling=none`` for Drake's IPOPT, the PORD ordering requested from MUMPS, which
the casadi wheel's MUMPS replaces by its own choice).  Anything
else is passed through unchanged with :attr:`SolverOptions.extra` (IPOPT, both backends) and
:attr:`SolverOptions.snopt_extra` (SNOPT).

The dictionaries actually handed to a solver are built by :meth:`SolverOptions.ipopt_options`
and :meth:`SolverOptions.snopt_options`; they are recorded in ``SolveResult.solver_options``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["SolverOptions", "SOLVER_NAMES"]

#: Names accepted by :func:`runmad_drake.solvers.solve`.
SOLVER_NAMES: tuple[str, ...] = ("ipopt-mumps", "ipopt", "snopt")

_HESSIAN = ("limited-memory", "exact")
#: IPOPT ``mu_strategy`` values (``SolverOptions.mu_strategy``, the soft stage's too).
MU_STRATEGIES = ("monotone", "adaptive")
#: ``SolverOptions.mumps_blas`` values.
MUMPS_BLAS = ("casadi", "scipy-openblas")
_NLP_SCALING = ("gradient-based", "none", "equilibration-based", "user-scaling")
_SPRAL_SCALING = ("none", "mc64", "mc77", "matching", "auction")
_LOW_RANK_SOLVERS = ("sherman-morrison", "extended")
_LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso")
#: IPOPT's own default of ``mumps_permuting_scaling`` (MUMPS ``ICNTL(6)`` = 7, automatic):
#: the default of :attr:`SolverOptions.mumps_permuting_scaling`.
IPOPT_MUMPS_PERMUTING_SCALING = 7

OptionValue = float | int | str


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"SolverOptions.{name} must be a finite number {rng} (got {value!r})")


def _check_int(name: str, value: int, lo: int, hi: int | None = None) -> None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= lo
    ok = ok and (hi is None or value <= hi)
    if not ok:
        rng = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"SolverOptions.{name} must be an integer {rng} (got {value!r})")


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"SolverOptions.{name} must be one of {list(choices)} (got {value!r})")


def _check_extra(name: str, extra: dict[str, Any]) -> None:
    if not isinstance(extra, dict):
        raise ValueError(f"SolverOptions.{name} must be a dict of option name -> value")
    for k, v in extra.items():
        if not isinstance(k, str):
            raise ValueError(f"SolverOptions.{name}: option names must be str (got {k!r})")
        if isinstance(v, bool) or not isinstance(v, int | float | str):
            raise ValueError(
                f"SolverOptions.{name}[{k!r}] must be an int, float or str (got {v!r}); "
                "IPOPT/SNOPT yes/no options take the strings 'yes'/'no'"
            )


@dataclass
class SolverOptions:
    """Settings for :func:`runmad_drake.solvers.solve` (all backends).

    IPOPT fields (used by ``ipopt-mumps`` and ``ipopt``; dimensionless unless stated):

    Attributes:
        tol: IPOPT ``tol``, desired convergence tolerance (relative NLP error), > 0.
        constr_viol_tol: IPOPT ``constr_viol_tol``, absolute constraint violation
            tolerance (units of the constraint functions), > 0.
        acceptable_tol: IPOPT ``acceptable_tol`` (> 0); a point is "acceptable" after
            ``acceptable_iter`` consecutive iterations below it.
        acceptable_iter: IPOPT ``acceptable_iter`` (>= 0; 0 disables the heuristic).
        acceptable_constr_viol_tol: IPOPT ``acceptable_constr_viol_tol`` (> 0).
        max_iter: maximum number of iterations (IPOPT ``max_iter``; SNOPT major
            iterations limit unless ``snopt_major_iterations_limit`` is set), >= 0.
        max_wall_time_s: wall-clock limit of one solve in seconds (> 0), or None for no
            limit.  IPOPT: option ``max_wall_time`` (status ``Maximum_WallTime_Exceeded``,
            last iterate returned).  SNOPT: checked per evaluation by our callback
            (status ``"wall_time_exceeded"``).
        print_level: IPOPT console print level, 0 (silent) .. 12.  Our own per-iteration
            progress is controlled by the ``progress`` argument of ``solve``.
        hessian_approximation: ``"limited-memory"`` (L-BFGS; our default) or ``"exact"``
            (needs Hessians, which our evaluators do not provide).
        limited_memory_max_history: L-BFGS history length, >= 1 (IPOPT default 6).
        limited_memory_aug_solver: how IPOPT solves with the L-BFGS low-rank term,
            ``"sherman-morrison"`` (extra back-solves per iteration) or ``"extended"`` (the
            low-rank vectors become extra rows of one factorised system); None = IPOPT's
            default, sherman-morrison, kept: ``"extended"`` makes an iteration 7-16 %
            cheaper but changes the iterates, and random starts stall with it
            (``docs/performance.md``).
        mu_strategy: barrier update, ``"monotone"`` (IPOPT default) or ``"adaptive"``.
        nlp_scaling_method: ``"gradient-based"`` (IPOPT default), ``"none"``,
            ``"equilibration-based"`` or ``"user-scaling"``.
        linear_solver: IPOPT ``linear_solver``; None = backend default (``"mumps"`` for
            ``ipopt-mumps``; Drake's IPOPT supports only ``"spral"``).
        spral_scaling: Drake IPOPT (SPRAL) ``spral_scaling``; ``"none"`` (default) is 1.7x
            faster per iteration than SPRAL's default on our structure.
        mumps_pivot_order: MUMPS ``ICNTL(7)`` ordering, 0..7 (0 AMD, 2 AMF, 4 PORD,
            5 METIS, 6 QAMD, 7 automatic).  Default 4 (PORD): 2.5x faster per iteration
            than automatic (which picks AMF) at N = 50. The casadi wheel's MUMPS is built
            without PORD, so with 4 it chooses for itself (METIS at N = 50, the factor of
            5); on the one-node standing problem 4 and 5 give different iterates, and 5
            can stall where 4 converges.
        mumps_mem_percent: MUMPS workspace increase in percent (IPOPT default 1000), >= 0.
        mumps_permuting_scaling: MUMPS ``ICNTL(6)``, 0..7: the maximum-weight matching
            (column permutation) MUMPS computes at the analysis; by MUMPS's manual, for a
            symmetric matrix it also feeds the fill-reducing ordering, and the automatic
            scaling (IPOPT's ``mumps_scaling``, left at its automatic 77) depends on it.
            0 = none, 7 = automatic (IPOPT's default, kept). 0 changes the iterates and
            makes curved running's factor 27 % smaller (straight running's is unchanged),
            so curved running's exact problem uses 0
            (``problems.curved.MUMPS_PERMUTING_SCALING``) and its soft stage 7 (0 there too
            keeps random starts from running gaits, ``docs/performance.md``).
        mumps_pivtol: MUMPS pivot tolerance ``CNTL(1)`` in (0, 1) (IPOPT's default
            1e-6, kept): a pivot smaller than this times its column's largest entry is
            delayed, which adds fill; IPOPT raises it (up to ``mumps_pivtolmax``, 0.1) when
            a solve is inaccurate. 1e-10 keeps the factor from growing (up to 35 %
            cheaper iterations) but its tiny pivots spoil the inertia MUMPS reports, and
            random starts end in worse optima (``docs/performance.md``).
        print_timing_statistics: ask IPOPT to print its timing statistics (output file).
        retain_freed_memory: ``ipopt-mumps`` only: before solving, tell glibc's malloc to
            keep freed memory for reuse (:func:`runmad_drake.solvers.allocator.
            retain_freed_memory`), so that MUMPS's per-iteration workspace is not faulted
            in anew; process-wide, iterates unchanged. False leaves the allocator alone.
        mumps_blas: ``ipopt-mumps`` only: the BLAS that casadi's MUMPS and IPOPT call.
            ``"scipy-openblas"`` (default): before the process's first IPOPT solve, swap
            in scipy-openblas32, OpenBLAS with kernels for this CPU
            (:func:`runmad_drake.solvers.blas.use_scipy_openblas`; process-wide and
            permanent; where it cannot swap, e.g. without the compiled forwarding library
            or once casadi's IPOPT is loaded, it keeps casadi's BLAS and says why in
            ``SolveResult.details["blas"]``). ``"casadi"``: the casadi wheel's own
            OpenBLAS (Core 2 kernels): the fallback where scipy-openblas32 misbehaves.
            The tuned kernels spend 24-46 % less time in the linear solver
            (``benchmarks/results/mumps_blas.md``).
        mumps_blas_threads: OpenBLAS threads for ``mumps_blas="scipy-openblas"`` (>= 1;
            default 1: a second thread makes one solve slower, ``docs/performance.md``).
        extra: further IPOPT options passed through verbatim (override the above).

    SNOPT fields:

    Attributes:
        snopt_major_feasibility_tol: "Major feasibility tolerance" (> 0); None = use
            ``constr_viol_tol``.
        snopt_major_optimality_tol: "Major optimality tolerance" (> 0); None = ``tol``.
        snopt_minor_feasibility_tol: "Minor feasibility tolerance" (> 0); None =
            ``constr_viol_tol``.
        snopt_major_iterations_limit: "Major iterations limit"; None = ``max_iter``.
        snopt_minor_iterations_limit: "Minor iterations limit" (>= 1).
        snopt_iterations_limit: "Iterations limit" (total minor iterations, >= 1).
        snopt_superbasics_limit: "Superbasics limit" (>= 1); raised from SNOPT's 500
            because collocation problems have thousands of degrees of freedom.
        snopt_workspace: "Total real workspace" and "Total integer workspace" (>= 500),
            or None to let Drake size the workspace.
        snopt_extra: further SNOPT options passed through verbatim.
    """

    # --- IPOPT
    tol: float = 1e-6
    constr_viol_tol: float = 1e-6
    acceptable_tol: float = 1e-6
    acceptable_iter: int = 15
    acceptable_constr_viol_tol: float = 1e-2
    max_iter: int = 3000
    max_wall_time_s: float | None = None
    print_level: int = 0
    hessian_approximation: str = "limited-memory"
    limited_memory_max_history: int = 6
    limited_memory_aug_solver: str | None = None
    mu_strategy: str = "monotone"
    nlp_scaling_method: str = "gradient-based"
    linear_solver: str | None = None
    spral_scaling: str = "none"
    mumps_pivot_order: int = 4
    mumps_mem_percent: int = 1000
    mumps_permuting_scaling: int = IPOPT_MUMPS_PERMUTING_SCALING
    mumps_pivtol: float = 1e-6
    print_timing_statistics: bool = False
    retain_freed_memory: bool = True
    mumps_blas: str = "scipy-openblas"
    mumps_blas_threads: int = 1
    extra: dict[str, OptionValue] = field(default_factory=dict)
    # --- SNOPT
    snopt_major_feasibility_tol: float | None = None
    snopt_major_optimality_tol: float | None = None
    snopt_minor_feasibility_tol: float | None = None
    snopt_major_iterations_limit: int | None = None
    snopt_minor_iterations_limit: int = 500
    snopt_iterations_limit: int = 10_000_000
    snopt_superbasics_limit: int = 5000
    snopt_workspace: int | None = None
    snopt_extra: dict[str, OptionValue] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field; raise ``ValueError`` naming the field and its valid range."""
        for name in ("tol", "constr_viol_tol", "acceptable_tol", "acceptable_constr_viol_tol"):
            _check_positive(name, getattr(self, name))
        _check_int("acceptable_iter", self.acceptable_iter, 0)
        _check_int("max_iter", self.max_iter, 0)
        if self.max_wall_time_s is not None:
            _check_positive("max_wall_time_s", self.max_wall_time_s)
        _check_int("print_level", self.print_level, 0, 12)
        _check_choice("hessian_approximation", self.hessian_approximation, _HESSIAN)
        _check_int("limited_memory_max_history", self.limited_memory_max_history, 1)
        if self.limited_memory_aug_solver is not None:
            _check_choice(
                "limited_memory_aug_solver", self.limited_memory_aug_solver, _LOW_RANK_SOLVERS
            )
        _check_choice("mu_strategy", self.mu_strategy, MU_STRATEGIES)
        _check_choice("nlp_scaling_method", self.nlp_scaling_method, _NLP_SCALING)
        if self.linear_solver is not None:
            _check_choice("linear_solver", self.linear_solver, _LINEAR_SOLVERS)
        _check_choice("spral_scaling", self.spral_scaling, _SPRAL_SCALING)
        _check_int("mumps_pivot_order", self.mumps_pivot_order, 0, 7)
        _check_int("mumps_mem_percent", self.mumps_mem_percent, 0)
        _check_int("mumps_permuting_scaling", self.mumps_permuting_scaling, 0, 7)
        _check_positive("mumps_pivtol", self.mumps_pivtol)
        if not self.mumps_pivtol < 1:
            raise ValueError(
                f"SolverOptions.mumps_pivtol must be in (0, 1) (got {self.mumps_pivtol!r})"
            )
        _check_choice("mumps_blas", self.mumps_blas, MUMPS_BLAS)
        _check_int("mumps_blas_threads", self.mumps_blas_threads, 1)
        for name in ("print_timing_statistics", "retain_freed_memory"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"SolverOptions.{name} must be a bool (got {getattr(self, name)!r})"
                )
        _check_extra("extra", self.extra)
        for name in (
            "snopt_major_feasibility_tol",
            "snopt_major_optimality_tol",
            "snopt_minor_feasibility_tol",
        ):
            if getattr(self, name) is not None:
                _check_positive(name, getattr(self, name))
        if self.snopt_major_iterations_limit is not None:
            _check_int("snopt_major_iterations_limit", self.snopt_major_iterations_limit, 1)
        _check_int("snopt_minor_iterations_limit", self.snopt_minor_iterations_limit, 1)
        _check_int("snopt_iterations_limit", self.snopt_iterations_limit, 1)
        _check_int("snopt_superbasics_limit", self.snopt_superbasics_limit, 1)
        if self.snopt_workspace is not None:
            _check_int("snopt_workspace", self.snopt_workspace, 500)
        _check_extra("snopt_extra", self.snopt_extra)

    def replace(self, **changes: Any) -> SolverOptions:
        """Return a validated copy with ``changes`` applied (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def ipopt_options(self, backend: str = "ipopt-mumps") -> dict[str, OptionValue]:
        """IPOPT option dictionary for ``backend`` (``"ipopt-mumps"`` or ``"ipopt"``).

        Only options the backend's IPOPT build understands are included (SPRAL options
        for Drake's IPOPT, MUMPS options for casadi's).  ``extra`` is applied last.
        Output-file options are added by the backend, not here.
        """
        if backend not in ("ipopt-mumps", "ipopt"):
            raise ValueError(f"backend must be 'ipopt-mumps' or 'ipopt' (got {backend!r})")
        o: dict[str, OptionValue] = {
            "tol": float(self.tol),
            "constr_viol_tol": float(self.constr_viol_tol),
            "acceptable_tol": float(self.acceptable_tol),
            "acceptable_iter": int(self.acceptable_iter),
            "acceptable_constr_viol_tol": float(self.acceptable_constr_viol_tol),
            "max_iter": int(self.max_iter),
            "print_level": int(self.print_level),
            "hessian_approximation": self.hessian_approximation,
            "limited_memory_max_history": int(self.limited_memory_max_history),
            "mu_strategy": self.mu_strategy,
            "nlp_scaling_method": self.nlp_scaling_method,
        }
        if self.max_wall_time_s is not None:
            o["max_wall_time"] = float(self.max_wall_time_s)
        if self.print_timing_statistics:
            o["print_timing_statistics"] = "yes"
        low_rank = self.limited_memory_aug_solver
        if low_rank is not None and self.hessian_approximation == "limited-memory":
            o["limited_memory_aug_solver"] = low_rank
        if backend == "ipopt-mumps":
            o["linear_solver"] = self.linear_solver or "mumps"
            if o["linear_solver"] == "mumps":
                o["mumps_pivot_order"] = int(self.mumps_pivot_order)
                o["mumps_mem_percent"] = int(self.mumps_mem_percent)
                o["mumps_permuting_scaling"] = int(self.mumps_permuting_scaling)
                o["mumps_pivtol"] = float(self.mumps_pivtol)
        else:
            o["linear_solver"] = self.linear_solver or "spral"
            if o["linear_solver"] == "spral":
                o["spral_scaling"] = self.spral_scaling
        o.update(self.extra)
        return o

    def snopt_options(self) -> dict[str, OptionValue]:
        """SNOPT option dictionary (names as in the SNOPT manual); ``snopt_extra`` last."""

        def pick(v: float | None, default: float) -> float:
            return float(default if v is None else v)

        o: dict[str, OptionValue] = {
            "Major feasibility tolerance": pick(
                self.snopt_major_feasibility_tol, self.constr_viol_tol
            ),
            "Major optimality tolerance": pick(self.snopt_major_optimality_tol, self.tol),
            "Minor feasibility tolerance": pick(
                self.snopt_minor_feasibility_tol, self.constr_viol_tol
            ),
            "Major iterations limit": int(
                self.max_iter
                if self.snopt_major_iterations_limit is None
                else self.snopt_major_iterations_limit
            ),
            "Minor iterations limit": int(self.snopt_minor_iterations_limit),
            "Iterations limit": int(self.snopt_iterations_limit),
            "Superbasics limit": int(self.snopt_superbasics_limit),
        }
        if self.snopt_workspace is not None:
            o["Total real workspace"] = int(self.snopt_workspace)
            o["Total integer workspace"] = int(self.snopt_workspace)
        o.update(self.snopt_extra)
        return o
