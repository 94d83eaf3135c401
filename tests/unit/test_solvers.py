"""Tests of the solver layer: sparse evaluators, options, the three backends agreeing."""

from __future__ import annotations

import os
import platform
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver

from runmad_drake.solvers import (
    FunctionSparseEvaluator,
    SolverOptions,
    add_sparse_constraint,
    add_sparse_cost,
    constraint_violation,
    expected_ipopt_counts,
    parse_ipopt_output,
    registered_evaluator,
    solve,
)
from runmad_drake.solvers.nlp import AssembledNLP, column_coloring

HAS_SNOPT = SnoptSolver().available() and SnoptSolver().enabled()


def _circle(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """z0^2 + z1 - 0.3 (1 output), Jacobian nonzeros (0,0), (0,1)."""
    return np.array([z[0] ** 2 + z[1] - 0.3]), np.array([2 * z[0], 1.0])


def small_program() -> tuple[MathematicalProgram, np.ndarray, dict]:
    """Bounding box, linear eq/ineq, quadratic + sparse + generic costs, registered and
    unregistered nonlinear constraints.  Returns (prog, x vars, expected Jacobian nnz)."""
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(4, "x")
    prog.AddBoundingBoxConstraint(-1, 1, x)
    prog.AddBoundingBoxConstraint(-0.9, 2, x[3])  # intersected with the first box
    prog.AddQuadraticCost(np.eye(4), np.ones(4), x)
    prog.AddLinearEqualityConstraint(np.array([[1.0, 0, 0, 1]]), [0.2], x)  # 2 nnz
    prog.AddLinearConstraint(np.array([[1.0, 1, 0, 0]]), [-0.5], [0.5], x)  # 2 nnz
    ev = FunctionSparseEvaluator(_circle, 2, 1, [0, 0], [0, 1])
    add_sparse_constraint(prog, ev, 0.0, 0.0, x[:2], "circle")  # 2 nnz, equality
    prog.AddConstraint(  # unregistered, no declared pattern -> dense 2x3 = 6 nnz
        lambda z: np.array([z[0] * z[1] + z[2] ** 2, z[2]]),
        [-1, -0.5],
        [0.1, 0.5],
        x[[0, 2, 3]],
        "unregistered",
    )
    cost = FunctionSparseEvaluator(
        lambda z: (np.array([z[0] * z[2]]), np.array([z[2], z[0]])), 3, 1, [0, 0], [0, 2]
    )
    add_sparse_cost(prog, cost, x[:3], "sparse cost")
    prog.AddCost(lambda z: z[0] ** 4, x[2:3])
    return prog, x, {"eq": 4, "ineq": 8}


# --------------------------------------------------------------------------- evaluators
def test_registry_identity_and_clone():
    prog, _, _ = small_program()
    regs = [registered_evaluator(prog, b) for b in prog.generic_constraints()]
    assert regs[0] is not None and regs[0].sparsity[1].tolist() == [0, 1]
    assert regs[1] is None  # added with prog.AddConstraint
    assert registered_evaluator(prog, prog.generic_costs()[0]) is not None
    assert registered_evaluator(prog, prog.generic_costs()[1]) is None
    clone = prog.Clone()
    assert registered_evaluator(clone, clone.generic_constraints()[0]) is regs[0]


def test_sparse_constraint_autodiff_paths_and_pattern():
    rng = np.random.default_rng(0)
    m, n = 3, 5
    rows = np.array([0, 0, 1, 2, 2, 2])  # (2,4) twice: duplicates are summed
    cols = np.array([0, 3, 1, 2, 4, 4])
    A = rng.normal(size=rows.size)

    def fun(z):
        J = np.zeros((m, n))
        np.add.at(J, (rows, cols), A * np.cos(z[cols]))
        v = np.zeros(m)
        np.add.at(v, rows, A * np.sin(z[cols]))
        return v, A * np.cos(z[cols])

    ev = FunctionSparseEvaluator(fun, n, m, rows, cols)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(n)
    b = add_sparse_constraint(prog, ev, -np.inf, 1.0, x, "sin")
    assert sorted(b.evaluator().gradient_sparsity_pattern()) == [
        (0, 0),
        (0, 3),
        (1, 1),
        (2, 2),
        (2, 4),
    ]
    z = rng.normal(size=n)
    Jd = np.zeros((m, n))
    np.add.at(Jd, (rows, cols), A * np.cos(z[cols]))
    for seed in (np.eye(n), rng.normal(size=(n, 2))):
        y = b.evaluator().Eval(InitializeAutoDiff(z.reshape(-1, 1), seed).ravel())
        np.testing.assert_allclose(ExtractValue(y).ravel(), fun(z)[0])
        np.testing.assert_allclose(ExtractGradient(y), Jd @ seed, atol=1e-14)
    np.testing.assert_allclose(b.evaluator().Eval(z), fun(z)[0])


def test_sparse_constraint_input_errors():
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3)
    ev = FunctionSparseEvaluator(_circle, 2, 1, [0, 0], [0, 1])
    with pytest.raises(ValueError, match="num_inputs=2"):
        add_sparse_constraint(prog, ev, 0, 0, x, "bad")
    with pytest.raises(ValueError, match="lb has 2 entries"):
        add_sparse_constraint(prog, ev, [0, 0], 0, x[:2], "bad")
    with pytest.raises(ValueError, match="out of range"):
        FunctionSparseEvaluator(_circle, 2, 1, [0, 1], [0, 1])
    with pytest.raises(ValueError, match="num_outputs must be 1"):
        add_sparse_cost(prog, FunctionSparseEvaluator(_circle, 2, 2, [0], [0]), x[:2])


def test_column_coloring_and_compressed_autodiff_jacobian():
    rng = np.random.default_rng(1)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(6)
    pattern = [(0, 0), (0, 1), (1, 2), (1, 3), (2, 4), (2, 5), (2, 0)]

    def f(z):
        return np.array([z[0] * z[1], np.sin(z[2]) + z[3] ** 2, z[4] * z[5] + z[0]])

    b = prog.AddConstraint(f, np.zeros(3), np.zeros(3), x)
    b.evaluator().SetGradientSparsityPattern(pattern)
    r = np.array([p[0] for p in pattern])
    c = np.array([p[1] for p in pattern])
    colour = column_coloring(r, c, 6)
    for i in range(3):  # columns sharing a row have distinct colours
        cs = c[r == i]
        assert len(set(colour[cs].tolist())) == cs.size
    assert colour.max() + 1 == 3  # compressed: 3 colours for 6 columns
    nlp = AssembledNLP(prog)
    assert nlp.nnz == len(pattern)
    z = rng.normal(size=6)
    J = nlp.jacobian(z).toarray()
    zad = InitializeAutoDiff(z.reshape(-1, 1), np.eye(6)).ravel()
    Jref = ExtractGradient(b.evaluator().Eval(zad))
    np.testing.assert_allclose(J, Jref, atol=1e-14)


# --------------------------------------------------------------------------- options
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tol": -1.0}, r"SolverOptions\.tol must be a finite number > 0"),
        ({"max_iter": 1.5}, r"SolverOptions\.max_iter must be an integer >= 0"),
        ({"print_level": 13}, r"print_level must be an integer in \[0, 12\]"),
        ({"mu_strategy": "fast"}, r"mu_strategy must be one of"),
        ({"mumps_pivot_order": 9}, r"mumps_pivot_order must be an integer in \[0, 7\]"),
        ({"mumps_permuting_scaling": 8}, r"mumps_permuting_scaling must be an integer in \[0, 7\]"),
        ({"limited_memory_aug_solver": "dense"}, r"limited_memory_aug_solver must be one of"),
        ({"mumps_pivtol": 1.0}, r"mumps_pivtol must be in \(0, 1\)"),
        ({"mumps_pivtol": 0.0}, r"mumps_pivtol must be a finite number > 0"),
        ({"max_wall_time_s": 0.0}, r"max_wall_time_s must be a finite number > 0"),
        ({"hessian_approximation": "bfgs"}, r"hessian_approximation must be one of"),
        ({"extra": {"warm_start_init_point": True}}, r"extra\['warm_start_init_point'\]"),
        ({"snopt_major_optimality_tol": 0}, r"snopt_major_optimality_tol must be"),
        ({"retain_freed_memory": 1}, r"SolverOptions\.retain_freed_memory must be a bool"),
    ],
)
def test_options_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SolverOptions(**kwargs)


def test_options_dicts():
    o = SolverOptions(tol=1e-7, constr_viol_tol=1e-6, extra={"mu_init": 0.01})
    d = o.ipopt_options("ipopt-mumps")
    assert d["linear_solver"] == "mumps" and d["mumps_pivot_order"] == 4
    assert d["mumps_pivtol"] == 1e-6 and "limited_memory_aug_solver" not in d
    assert d["mumps_permuting_scaling"] == 7  # IPOPT's default, passed explicitly
    assert o.replace(mumps_permuting_scaling=0).ipopt_options()["mumps_permuting_scaling"] == 0
    d = o.replace(limited_memory_aug_solver="extended").ipopt_options("ipopt-mumps")
    assert d["limited_memory_aug_solver"] == "extended"
    assert d["hessian_approximation"] == "limited-memory" and d["mu_init"] == 0.01
    assert "spral_scaling" not in d
    d = o.ipopt_options("ipopt")
    assert d["linear_solver"] == "spral" and d["spral_scaling"] == "none"
    assert "mumps_pivot_order" not in d and "limited_memory_aug_solver" not in d
    assert "mumps_permuting_scaling" not in d
    s = o.snopt_options()
    assert s["Major optimality tolerance"] == 1e-7 and s["Major feasibility tolerance"] == 1e-6
    with pytest.raises(ValueError):
        o.replace(tol=0.0)
    with pytest.raises(ValueError, match="solver must be one of"):
        solve(MathematicalProgram(), "cplex")


# --------------------------------------------------------------------------- backends
def test_backends_agree_on_small_program():
    prog, x, nnz = small_program()
    opts = SolverOptions(tol=1e-9, constr_viol_tol=1e-9)
    r_d = solve(prog, "ipopt", options=opts)
    r_c = solve(prog, "ipopt-mumps", options=opts)
    for r in (r_d, r_c):
        assert r.success and r.status == "Solve_Succeeded", r.summary()
        assert r.ipopt_report.nnz_jac_eq == nnz["eq"]
        assert r.ipopt_report.nnz_jac_ineq == nnz["ineq"]
        assert r.ipopt_report.n_variables == 4
        counts = expected_ipopt_counts(prog)
        assert counts["nnz_jac_eq"] == r.ipopt_report.nnz_jac_eq
        assert counts["nnz_jac_ineq"] == r.ipopt_report.nnz_jac_ineq
        assert (counts["n_eq"], counts["n_ineq"]) == (r.ipopt_report.n_eq, r.ipopt_report.n_ineq)
        assert r.iterations == len(r.history) - 1 > 0
        assert r.constraint_violation < 1e-8
        assert r.constraint_violation == constraint_violation(prog, r.x)
    assert r_c.ipopt_report.linear_solver.startswith("MUMPS")
    assert r_d.ipopt_report.linear_solver.startswith("spral")
    np.testing.assert_allclose(r_c.x, r_d.x, atol=1e-6)
    assert abs(r_c.objective - r_d.objective) < 1e-8
    assert abs(r_c.iterations - r_d.iterations) <= 2
    np.testing.assert_allclose(r_c.value(x), r_c.x)
    assert r_c.value(x[2]) == r_c.x[2]
    assert r_c.details["block_kinds"] == {"linear": 2, "sparse": 1, "autodiff": 1}
    # one evaluation of every evaluator per distinct x, shared by f, grad f, g and jac g
    assert r_c.details["num_evaluations"] <= r_c.details["casadi_n_call"]["n_call_nlp_f"] + 1


def test_free_rows_are_not_passed_to_ipopt_and_change_nothing():
    """A constraint row with both bounds infinite constrains nothing: the ipopt-mumps
    backend leaves it out of IPOPT's problem (Drake's IpoptSolver passes it as an
    inequality); both reach the same optimum as the program without that row."""
    prog, x, _ = small_program()
    ev = FunctionSparseEvaluator(
        lambda z: (np.array([z[0] * z[1] - 0.05, np.sin(z[0]) + z[1] ** 3]),
                   np.array([z[1], z[0], np.cos(z[0]), 3 * z[1] ** 2])),
        2, 2, [0, 0, 1, 1], [0, 1, 0, 1],
    )  # fmt: skip
    add_sparse_constraint(prog, ev, [0.0, -np.inf], [np.inf, np.inf], x[:2], "half free")
    nlp = AssembledNLP(prog)
    assert nlp.ipopt_m == nlp.m - 1
    assert np.array_equal(nlp.ipopt_rows, np.delete(np.arange(nlp.m), nlp.m - 1))
    z = np.array([0.3, 0.9, -0.2, 0.5])
    f, grad, g, jac = nlp.evaluate(z)
    g_i, jac_i = nlp.for_ipopt(g, jac)
    full = nlp.jacobian(z).toarray()
    import scipy.sparse as sp

    passed = sp.csc_matrix((jac_i, nlp.ipopt_jac_indices, nlp.ipopt_jac_indptr),
                           shape=(nlp.ipopt_m, nlp.n)).toarray()  # fmt: skip
    np.testing.assert_array_equal(passed, full[nlp.ipopt_rows])
    np.testing.assert_array_equal(g_i, g[nlp.ipopt_rows])
    opts = SolverOptions(tol=1e-9, constr_viol_tol=1e-9)
    r_c = solve(prog, "ipopt-mumps", options=opts)
    r_d = solve(prog, "ipopt", options=opts)
    counts = expected_ipopt_counts(prog)
    assert r_d.ipopt_report.n_ineq == counts["n_ineq"]
    assert r_c.ipopt_report.n_ineq == counts["n_ineq"] - 1
    assert r_c.ipopt_report.nnz_jac_ineq == counts["nnz_jac_ineq"] - 2
    assert r_c.success and r_d.success
    np.testing.assert_allclose(r_c.x, r_d.x, atol=1e-6)
    assert abs(r_c.objective - r_d.objective) < 1e-8
    assert r_c.constraint_violation < 1e-8


def test_same_violation_at_same_point_all_backends():
    prog, _, _ = small_program()
    x = np.array([0.3, 0.9, -0.2, 0.5])
    nlp = AssembledNLP(prog)
    f, grad, g, _ = nlp.evaluate(x)
    v_ours = nlp.primal_infeasibility(x, g)
    assert abs(v_ours - constraint_violation(prog, x)) < 1e-12
    # max(eq 0.6, ineq 0.7, circle 0.69, bounds 0) = 0.7
    assert abs(v_ours - 0.7) < 1e-12


@pytest.mark.parametrize("backend", ["ipopt", "ipopt-mumps"])
def test_status_mapping_max_iter(backend):
    prog, _, _ = small_program()
    r = solve(prog, backend, options=SolverOptions(max_iter=3))
    assert r.status == "Maximum_Iterations_Exceeded" and not r.success
    assert r.iterations == 3
    assert abs(r.objective - r.history[-1].objective) < 1e-6 * max(1, abs(r.objective))


@pytest.mark.parametrize("backend", ["ipopt", "ipopt-mumps"])
def test_interrupt_via_progress_callback(backend):
    prog, _, _ = small_program()
    seen = []

    def progress(rec):
        seen.append(rec)
        if rec.iter == 4:
            raise KeyboardInterrupt

    r = solve(prog, backend, progress=progress)
    assert r.status == "interrupted" and r.interrupted and not r.success
    assert seen[-1].iter == 4
    # the returned x is the iterate of the last reported iteration
    assert abs(r.objective - seen[-1].objective) < 1e-6 * max(1.0, abs(r.objective))


@pytest.mark.parametrize("backend", ["ipopt", "ipopt-mumps"])
def test_interrupt_via_sigint(backend):
    prog, _, _ = small_program()

    def progress(rec):
        if rec.iter == 3:
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C

    before = signal.getsignal(signal.SIGINT)  # default, or SIG_IGN in a background job
    r = solve(prog, backend, progress=progress)
    assert r.status == "interrupted"
    assert signal.getsignal(signal.SIGINT) is before  # the caller's handler is restored


def test_unsupported_binding_names_type():
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3)
    prog.AddLorentzConeConstraint(x)
    with pytest.raises(NotImplementedError, match="LorentzConeConstraint"):
        solve(prog, "ipopt-mumps")


def test_initial_guess_checked():
    prog, _, _ = small_program()
    with pytest.raises(ValueError, match="initial_guess has 3 entries"):
        solve(prog, "ipopt", initial_guess=np.zeros(3))


@pytest.mark.skipif(not HAS_SNOPT, reason="SNOPT not available in this drake")
def test_snopt_small_program():
    prog, _, _ = small_program()
    r_s = solve(prog, "snopt", options=SolverOptions(tol=1e-8, constr_viol_tol=1e-9))
    r_d = solve(prog, "ipopt", options=SolverOptions(tol=1e-9, constr_viol_tol=1e-9))
    assert r_s.success and r_s.status.startswith("SNOPT 1 ")
    assert r_s.iterations > 0 and len(r_s.history) > 0
    np.testing.assert_allclose(r_s.x, r_d.x, atol=1e-5)
    assert r_s.constraint_violation < 1e-8


def test_parse_ipopt_output():
    text = (
        "This is Ipopt version 3.14.19, running with linear solver MUMPS 5.8.2.\n\n"
        "Number of nonzeros in equality constraint Jacobian...:      140\n"
        "Number of nonzeros in inequality constraint Jacobian.:        0\n"
        "Total number of variables............................:       62\n"
        "iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls\n"
        "   0  0.0000000e+00 3.00e-01 1.00e+00   0.0 0.00e+00    -  0.00e+00 0.00e+00   0\n"
        "   1r 1.0000000e+00 1.00e-01 2.00e+00  -1.0 1.00e+00    -  1.00e+00 1.00e+00h  1\n"
        "\nNumber of Iterations....: 1\n\nEXIT: Optimal Solution Found.\n"
    )
    r = parse_ipopt_output(text)
    assert (r.nnz_jac_eq, r.nnz_jac_ineq, r.nnz_jac, r.n_variables) == (140, 0, 140, 62)
    assert r.iterations == 1 and r.exit_message == "Optimal Solution Found."
    assert r.version == "3.14.19" and r.linear_solver == "MUMPS 5.8.2"


def test_package_import_does_not_import_casadi():
    code = "import sys, runmad_drake.solvers; sys.exit(1 if 'casadi' in sys.modules else 0)"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0


def test_mumps_permuting_scaling_reaches_ipopt():
    """The field reaches the casadi wheel's IPOPT: its table of user-set options lists the
    value as read ("yes"). That MUMPS then skips its matching is not observable here; the
    solve without it still reaches the default's optimum."""
    prog, x, _ = small_program()
    base = SolverOptions(tol=1e-9, constr_viol_tol=1e-9)
    r7 = solve(prog, "ipopt-mumps", options=base)
    extra = {"print_user_options": "yes"}
    r0 = solve(prog, "ipopt-mumps", options=base.replace(mumps_permuting_scaling=0, extra=extra))
    assert r0.success and r7.success
    assert re.search(r"mumps_permuting_scaling\s*=\s*0\s+yes", r0.log)
    np.testing.assert_allclose(r0.x, r7.x, atol=1e-8)


_PAGE_FAULTS_SCRIPT = """
import json, resource, sys
import numpy as np
if sys.argv[1] == "retain":
    from runmad_drake.solvers.allocator import retain_freed_memory
    print(json.dumps(retain_freed_memory()))
else:
    print("{}")
faults = []
for _ in range(4):  # allocate, touch and free 64 MiB, as MUMPS's workspace per iteration
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    block = np.empty(8 << 20)
    block[::512] = 1.0  # one write per 4 KiB page
    del block
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(json.dumps(faults))
"""


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="glibc's mallopt only",
)
def test_retain_freed_memory_reuses_pages():
    """Independent path: the kernel's count of minor page faults (getrusage). With glibc's
    defaults, a 64 MiB block is mmap-ed and unmapped, so every cycle faults its pages in
    anew; after ``retain_freed_memory`` the freed block is reused without a fault."""
    import json

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = {}
    for mode in ("default", "retain"):
        run = subprocess.run(
            [sys.executable, "-c", _PAGE_FAULTS_SCRIPT, mode],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        applied, faults = (json.loads(line) for line in run.stdout.splitlines())
        out[mode] = (applied, faults)
    applied, faults = out["retain"]
    assert applied == {"mmap_threshold": True, "trim_threshold": True, "top_pad": True}
    _, default_faults = out["default"]
    # 16 384 pages of 4 KiB; with transparent huge pages at least the 32 of 2 MiB
    assert min(default_faults) >= 32, default_faults
    assert max(faults[1:]) <= 0.02 * min(default_faults), (faults, default_faults)


def test_retain_freed_memory_is_recorded_and_optional():
    prog, x, _ = small_program()
    base = SolverOptions(tol=1e-9, constr_viol_tol=1e-9)
    r_on = solve(prog, "ipopt-mumps", options=base)
    r_off = solve(prog, "ipopt-mumps", options=base.replace(retain_freed_memory=False))
    assert r_off.details["retain_freed_memory"] is None
    assert set(r_on.details["retain_freed_memory"]) == {
        "mmap_threshold",
        "trim_threshold",
        "top_pad",
    }
    np.testing.assert_array_equal(r_on.x, r_off.x)  # the allocator changes no arithmetic
