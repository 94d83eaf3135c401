"""Solver layer: sparse evaluators, options, the solve step and its result.

Importing this package never imports casadi (the ``ipopt-mumps`` backend imports it
lazily), because opensim and casadi cannot be loaded in the same process.
"""

from .nlp import AssembledNLP, expected_ipopt_counts
from .options import SOLVER_NAMES, SolverOptions
from .result import (
    IpoptReport,
    IterationRecord,
    SolveResult,
    constraint_violation,
    constraint_violations,
    evaluate_objective,
    parse_ipopt_iterations,
    parse_ipopt_output,
)
from .solve import available_solvers, print_progress, solve
from .sparse import (
    FunctionSparseEvaluator,
    SparseEvaluator,
    add_sparse_constraint,
    add_sparse_cost,
    registered_evaluator,
)

__all__ = [
    "AssembledNLP",
    "expected_ipopt_counts",
    "SOLVER_NAMES",
    "SolverOptions",
    "IpoptReport",
    "IterationRecord",
    "SolveResult",
    "constraint_violation",
    "constraint_violations",
    "evaluate_objective",
    "parse_ipopt_iterations",
    "parse_ipopt_output",
    "available_solvers",
    "print_progress",
    "solve",
    "FunctionSparseEvaluator",
    "SparseEvaluator",
    "add_sparse_constraint",
    "add_sparse_cost",
    "registered_evaluator",
]
