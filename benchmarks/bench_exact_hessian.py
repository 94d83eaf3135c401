"""Would IPOPT's exact-Hessian mode need fewer iterations than L-BFGS here?

An experiment, not a product feature. The package gives IPOPT first derivatives only, and
IPOPT approximates the Hessian of the Lagrangian by L-BFGS; a running solve from a random
guess then takes 1200-2000 iterations. Analytic second derivatives of every force element
would be a large piece of work, so this script measures what they would buy: it hands
IPOPT an *exact* Hessian, computed here by finite differences, and counts
iterations. Its cost per iteration is not the point (seconds instead of milliseconds).

The Hessian of the Lagrangian ``H = ∇²(σ f + λᵀ g)`` [units of f per unit of x_i x_j]:

- column by column from central differences of the analytic gradient of the Lagrangian,
  ``σ ∇f + Jᵀ λ`` (``AssembledNLP.evaluate``), step ``1e-6 · max(1, |x_j|)``;
- its sparsity is probed numerically: one-sided differences of that gradient at random
  points within the bounds (exact zeros are structural), and every entry between two
  node-indexed variables ``v(k, i)`` is copied to every node shift, so that a coupling seen
  at one node (e.g. a muscle-length polynomial inside its fit range) counts for all;
- columns are coloured in three levels by their number of nonzeros: *global* (the
  duration, coupled to every node), *dense* (mostly the joint coordinates, which enter
  every force element of their node) and the rest. A column is coloured on, and
  recovers, the rows of its own level or above only; the entries of the rows of a lower
  level come from those rows' own columns (symmetry). At N = 10: 99 colours (1 + 69 +
  29), so about 200 gradient evaluations per Hessian;
- validated during the solve (printed and recorded): ``H v`` against a directional
  central difference of the gradient for random ``λ``, ``v`` at IPOPT's first point and
  at every 50th Hessian's point.

The solves go through the package's pipeline (``benchmarks/solve_times.run_one``, the
benchmark's bands for straight running); in this process ``casadi.nlpsol`` is wrapped to
pass ``hess_lag`` (a ``casadi.Callback``) and ``hessian_approximation = exact`` to the
chosen IPOPT stages. ``--hessian``: ``lbfgs`` (the package as shipped), ``exact`` (every
stage) or ``exact-last`` (the soft first stage as shipped, the exact stage with the exact
Hessian: isolates the stage that takes most iterations).

Run ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_exact_hessian.py --problem straight
--nodes 10 --init random --seed 0 --hessian exact-last [--max-iter 3000] [--tag NAME]``;
prints one JSON row, appends it to ``benchmarks/results/exact_hessian[_NAME].jsonl`` and
rewrites ``exact_hessian[_NAME].md`` (both atomically) from all rows.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

RESULTS = Path(__file__).resolve().parent / "results"
HESSIAN_MODES = ("lbfgs", "exact", "exact-last")
#: Relative finite-difference step of the Hessian columns.
STEP = 1e-6
#: The callback checks the Hessian (:meth:`FiniteDifferenceHessian.validate`) at the
#: point of every this many-th call, starting with IPOPT's first point.
VALIDATE_EVERY = 50
_NODE_VARIABLE = re.compile(r"^(\w+)\((\d+),(\d+)\)$")


class FiniteDifferenceHessian:
    """The Hessian of the Lagrangian of an :class:`AssembledNLP` by coloured central
    differences of its analytic gradient (see the module docstring).

    Args:
        nlp: the assembled program (``n`` variables, ``ipopt_m`` rows passed to IPOPT).
        names: the decision variables' names (n,), for the node-shift copy of the pattern.
        probes: random points at which the sparsity is probed.
        seed: random seed of those points.
    """

    def __init__(self, nlp: Any, names: list[str], probes: int = 2, seed: int = 0) -> None:
        self.nlp = nlp
        n = self.n = int(nlp.n)
        self._cols = np.repeat(np.arange(n), np.diff(nlp.ipopt_jac_indptr))
        self._rows = np.asarray(nlp.ipopt_jac_indices)
        self.gradient_evaluations = 0
        #: ``[call, max relative error of validate()]`` pairs (set by the callback)
        self.validation: list[list[float]] = []
        self.calls = 0
        self.time_s = 0.0
        t0 = time.perf_counter()
        self.free = np.flatnonzero(nlp.lbx < nlp.ubx)
        pattern = self._probe(probes, seed)
        pattern = _copy_to_node_shifts(pattern, names)
        keep = np.zeros(n, bool)
        keep[self.free] = True
        pattern = pattern.tocoo()
        inside = keep[pattern.row] & keep[pattern.col]
        ones = np.ones(int(inside.sum()))
        rc = (pattern.row[inside], pattern.col[inside])
        self.pattern = sp.csc_matrix((ones, rc), shape=(n, n))
        counts = np.diff(self.pattern.indptr)
        dense = max(40, int(np.percentile(counts[self.free], 90)))
        level = np.full(n, 3, dtype=np.int64)  # 3: fixed variables (no column)
        level[self.free] = 2
        level[self.free[counts[self.free] > dense]] = 1
        level[self.free[counts[self.free] > max(10 * dense, n // 4)]] = 0
        self.level = level
        self.colours: list[np.ndarray] = []
        self.colour_level: list[int] = []
        for lev in (0, 1, 2):
            for group in self._colour(np.flatnonzero(level == lev), level >= lev):
                self.colours.append(np.asarray(group, dtype=np.int64))
                self.colour_level.append(lev)
        self.triu = sp.triu(self.pattern).tocsc()
        self.triu.sort_indices()
        self.setup_s = time.perf_counter() - t0

    def describe(self) -> dict:
        """Sizes of the pattern and the colouring."""
        return {
            "n": self.n,
            "free": int(self.free.size),
            "pattern_nnz": int(self.pattern.nnz),
            "triu_nnz": int(self.triu.nnz),
            "levels": np.bincount(self.level[self.free], minlength=3).tolist(),
            "colours": np.bincount(self.colour_level, minlength=3).tolist(),
            "setup_s": round(self.setup_s, 1),
        }

    def gradient(self, x: np.ndarray, sigma: float, lam: np.ndarray) -> np.ndarray:
        """``σ ∇f(x) + J(x)ᵀ λ`` (n,), λ over the IPOPT rows (ipopt_m,)."""
        _, grad, _, jac = self.nlp.evaluate(x)
        self.gradient_evaluations += 1
        data = self.nlp.for_ipopt(np.zeros(self.nlp.m), jac)[1]
        jtl = np.bincount(self._cols, weights=data * lam[self._rows], minlength=self.n)
        return sigma * grad + jtl

    def _probe(self, probes: int, seed: int) -> sp.csc_matrix:
        nlp, n = self.nlp, self.n
        rng = np.random.default_rng(seed)
        lb, ub = nlp.lbx.copy(), nlp.ubx.copy()
        lb[~np.isfinite(lb)], ub[~np.isfinite(ub)] = -1.0, 1.0
        total = sp.csc_matrix((n, n))
        for _ in range(probes):
            x = lb + (ub - lb) * rng.uniform(0.3, 0.7, n)
            lam = rng.standard_normal(nlp.ipopt_m)
            g0 = self.gradient(x, 1.0, lam)
            rows, cols = [], []
            for j in self.free:
                xp = x.copy()
                xp[j] += 1e-3 * max(1.0, abs(x[j]))
                nz = np.flatnonzero(self.gradient(xp, 1.0, lam) - g0)
                rows.append(nz)
                cols.append(np.full(nz.size, j))
            r, c = np.concatenate(rows), np.concatenate(cols)
            total = total + sp.csc_matrix((np.ones(r.size), (r, c)), shape=(n, n))
        return ((total + total.T) != 0).tocsc()

    def _colour(self, columns: np.ndarray, row_ok: np.ndarray) -> list[list[int]]:
        """Greedy colouring (``solvers.nlp.column_coloring``): no two of ``columns`` in a
        colour share a row with ``row_ok``."""
        from runmad_drake.solvers.nlp import column_coloring

        coo = self.pattern.tocoo()
        mine = np.zeros(self.n, bool)
        mine[columns] = True
        keep = mine[coo.col] & row_ok[coo.row]
        colour = column_coloring(coo.row[keep], coo.col[keep], self.n)[columns]
        return [columns[colour == k].tolist() for k in range(int(colour.max(initial=-1)) + 1)]

    def triu_values(self, x: np.ndarray, sigma: float, lam: np.ndarray) -> np.ndarray:
        """The upper triangle's values in the CSC order of :attr:`triu`."""
        t0 = time.perf_counter()
        x = np.asarray(x, dtype=float)
        pat, level = self.pattern, self.level
        rows, cols, vals = [], [], []
        for group, lev in zip(self.colours, self.colour_level, strict=True):
            h = STEP * np.maximum(1.0, np.abs(x[group]))
            xp, xm = x.copy(), x.copy()
            xp[group] += h
            xm[group] -= h
            diff = self.gradient(xp, sigma, lam) - self.gradient(xm, sigma, lam)
            for j, hj in zip(group, h, strict=True):
                r = pat.indices[pat.indptr[j] : pat.indptr[j + 1]]
                r = r[level[r] >= lev]
                rows.append(r)
                cols.append(np.full(r.size, j))
                vals.append(diff[r] / (2.0 * hj))
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        lower = level[c] < level[r]  # entries only this column gives: mirror them
        r, c, v = (
            np.concatenate([r, c[lower]]),
            np.concatenate([c, r[lower]]),
            np.concatenate([v, v[lower]]),
        )
        value = sp.csc_matrix((v, (r, c)), shape=(self.n, self.n))
        count = sp.csc_matrix((np.ones(v.size), (r, c)), shape=(self.n, self.n))
        value, count = (value + value.T).tocsr(), (count + count.T).tocsr()
        tr = self.triu.indices
        tc = np.repeat(np.arange(self.n), np.diff(self.triu.indptr))
        num = np.asarray(value[tr, tc]).ravel()
        den = np.asarray(count[tr, tc]).ravel()
        self.calls += 1
        self.time_s += time.perf_counter() - t0
        return np.where(den > 0, num / np.maximum(den, 1.0), 0.0)

    def matrix(self, x: np.ndarray, sigma: float, lam: np.ndarray) -> sp.csc_matrix:
        """The full symmetric Hessian (n, n)."""
        t = self.triu
        upper = sp.csc_matrix((self.triu_values(x, sigma, lam), t.indices, t.indptr), t.shape)
        return (upper + sp.triu(upper, 1).T).tocsc()

    def validate(self, x: np.ndarray, trials: int = 3, seed: int = 1) -> list[float]:
        """Relative errors ‖H v − (∇L(x + h v) − ∇L(x − h v)) / 2h‖ / ‖·‖ for random λ, v."""
        rng = np.random.default_rng(seed)
        lam = rng.standard_normal(self.nlp.ipopt_m)
        H = self.matrix(x, 1.0, lam)
        errors = []
        for _ in range(trials):
            v = np.zeros(self.n)
            v[self.free] = rng.standard_normal(self.free.size)
            v *= 1e-2 * np.maximum(1.0, np.abs(x))
            h = 1e-4
            ref = (self.gradient(x + h * v, 1.0, lam) - self.gradient(x - h * v, 1.0, lam)) / (
                2 * h
            )
            errors.append(float(np.linalg.norm(H @ v - ref) / np.linalg.norm(ref)))
        return errors


def _copy_to_node_shifts(pattern: sp.spmatrix, names: list[str]) -> sp.csc_matrix:
    """Copy every entry between node-indexed variables ``v(k, i)``, ``w(l, j)`` to
    ``v(k + s, i)``, ``w(l + s, j)`` for every shift s that names two variables."""
    n = len(names)
    prefix, node, local = np.full(n, -1), np.full(n, -1), np.full(n, -1)
    prefixes: dict[str, int] = {}
    for g, name in enumerate(names):
        match = _NODE_VARIABLE.match(name)
        if match:
            prefix[g] = prefixes.setdefault(match.group(1), len(prefixes))
            node[g], local[g] = int(match.group(2)), int(match.group(3))
    coo = pattern.tocoo()
    if not prefixes:
        return coo.tocsc()
    K, L = int(node.max()) + 1, int(local.max()) + 1
    table = np.full((len(prefixes), K, L), -1)
    named = prefix >= 0
    table[prefix[named], node[named], local[named]] = np.flatnonzero(named)
    both = named[coo.row] & named[coo.col]
    r, c = coo.row[both], coo.col[both]
    rows, cols = [coo.row], [coo.col]
    for s in range(-K + 1, K):
        kr, kc = node[r] + s, node[c] + s
        ok = (kr >= 0) & (kr < K) & (kc >= 0) & (kc < K)
        gr = table[prefix[r[ok]], kr[ok], local[r[ok]]]
        gc = table[prefix[c[ok]], kc[ok], local[c[ok]]]
        hit = (gr >= 0) & (gc >= 0)
        rows.append(gr[hit])
        cols.append(gc[hit])
    rr, cc = np.concatenate(rows), np.concatenate(cols)
    return (sp.csc_matrix((np.ones(rr.size), (rr, cc)), shape=(n, n)) != 0).tocsc()


def _hessian_callback(ca: Any, nlp: Any, hessian: FiniteDifferenceHessian) -> Any:
    """A casadi.Callback with nlpsol's ``hess_lag`` signature (x, p, lam_f, lam_g) ->
    the upper triangle of the Hessian of the Lagrangian."""
    n, m = nlp.n, nlp.ipopt_m
    t = hessian.triu
    sparsity = ca.Sparsity(n, n, t.indptr.tolist(), t.indices.tolist())

    class HessianCallback(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("runmad_fd_hessian", {})

        def get_n_in(self) -> int:
            return 4

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return ("x", "p", "lam_f", "lam_g")[i]

        def get_name_out(self, i: int) -> str:
            return "triu_hess_gamma_x_x"

        def get_sparsity_in(self, i: int) -> Any:
            dense = ca.Sparsity.dense
            return (dense(n, 1), ca.Sparsity(0, 0), dense(1, 1), dense(m, 1))[i]

        def get_sparsity_out(self, i: int) -> Any:
            return sparsity

        def eval(self, arg: list) -> list:
            x = np.asarray(arg[0], dtype=float).ravel()
            lam = np.asarray(arg[3], dtype=float).ravel()
            if hessian.calls % VALIDATE_EVERY == 0:  # IPOPT's first point, then every 50th
                errors = hessian.validate(x)
                hessian.validation.append([hessian.calls, max(errors)])
                print(f"Hessian call {hessian.calls}: H v relative error {max(errors):.1e}")
            return [ca.DM(sparsity, hessian.triu_values(x, float(arg[2]), lam))]

    return HessianCallback()


def run(
    problem: str, nodes: int, init: str, seed: int, mode: str, max_iter: int, wall_s: float
) -> dict:
    """One solve through ``solve_times.run_one`` with the chosen Hessian (see module)."""
    import casadi

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import solve_times

    from runmad_drake.solvers.nlp import AssembledNLP

    assembled: list[Any] = []
    stages: list[dict] = []
    original_init = AssembledNLP.__init__

    def recording_init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        assembled.append(self)

    original_nlpsol = casadi.nlpsol
    keep_alive: list[Any] = []

    def nlpsol(name, plugin, nlp_dict, opts):
        stage = {"stage": len(stages), "hessian": "lbfgs"}
        stages.append(stage)
        staged = init == "random"  # the soft first stage comes first on a random start
        if mode == "exact" or (mode == "exact-last" and (not staged or len(stages) >= 2)):
            nlp = assembled[-1]
            names = [v.get_name() for v in nlp.prog.decision_variables()]
            hessian = FiniteDifferenceHessian(nlp, names)
            stage.update(hessian="exact", **hessian.describe())
            callback = _hessian_callback(casadi, nlp, hessian)
            keep_alive.append(callback)
            stage["_hessian"] = hessian
            ipopt = {k: v for k, v in opts["ipopt"].items() if not k.startswith("limited_memory")}
            ipopt["hessian_approximation"] = "exact"
            opts = {**opts, "ipopt": ipopt, "hess_lag": callback}
            print("stage", json.dumps({k: v for k, v in stage.items() if k[0] != "_"}), flush=True)
        return original_nlpsol(name, plugin, nlp_dict, opts)

    AssembledNLP.__init__ = recording_init
    casadi.nlpsol = nlpsol
    bands = {"straight": ((0.98, 1.02), (0.4, 0.6))}.get(problem, (None, None))
    try:
        row = solve_times.run_one(
            problem, "ipopt-mumps", nodes, seed, max_iter, init=init, staged=init == "random",
            impulse_band=bands[0], foot_impulse_band=bands[1], stage_wall_limit_s=wall_s,
        )  # fmt: skip
    finally:
        casadi.nlpsol = original_nlpsol
        AssembledNLP.__init__ = original_init
    for stage in stages:
        hessian = stage.pop("_hessian", None)
        if hessian is not None:
            stage.update(
                validation_rel_errors=hessian.validation,
                hessian_calls=hessian.calls,
                hessian_s=round(hessian.time_s, 1),
                gradient_evaluations=hessian.gradient_evaluations,
            )
    keys = ("problem", "nodes", "init", "seed", "status", "iterations", "wall_time_s",
            "objective", "constraint_violation", "gait_check", "stages")  # fmt: skip
    out = {k: row.get(k) for k in keys}
    out.update(hessian=mode, ipopt_stages=stages)
    return out


def _markdown(rows: list[dict]) -> str:
    lines = [
        "# IPOPT's exact-Hessian mode against L-BFGS (finite-difference Hessian)",
        "",
        "`benchmarks/bench_exact_hessian.py`; one row per solve. Random starts: the soft "
        "first stage (L-BFGS in every row) and the exact problem, with the Hessian named. "
        "`interrupted`: stopped by Ctrl-C (SIGINT), the last iterate reported.",
        "",
        "| problem | N | start | Hessian | status | gait | iterations (stages) | wall [s] | "
        "objective | Hessian: colours, s per call | H v check (rel. error) | date, commit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        soft = (r.get("stages") or {}).get("soft_start") or {}
        its = str(r["iterations"])
        if soft.get("iterations") is not None:
            its += f" (soft {soft['iterations']} + exact {r['iterations'] - soft['iterations']})"
        ex = [s for s in r["ipopt_stages"] if s.get("hessian") == "exact"]
        colours = "; ".join(
            f"{sum(s['colours'])}, {s['hessian_s'] / max(s['hessian_calls'], 1):.2f} s" for s in ex
        )
        checks = "; ".join(
            "max {:.1e} ({} checks)".format(
                max(e for _, e in s["validation_rel_errors"]), len(s["validation_rel_errors"])
            )
            for s in ex
            if s.get("validation_rel_errors")
        )
        start = r["init"] + (f" (seed {r['seed']})" if r["init"] == "random" else "")
        obj = r.get("objective")
        lines.append(
            f"| {r['problem']} | {r['nodes']} | {start} | {r['hessian']} | {r['status']} | "
            f"{r.get('gait_check') or ''} | {its} | {r['wall_time_s']:.0f} | "
            f"{obj if obj is None else f'{obj:.6g}'} | {colours} | {checks} | "
            f"{r['date']}, {r['commit']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="straight", choices=("straight", "curved", "standing"))
    ap.add_argument("--nodes", type=int, default=10, help="N intervals (>= 2)")
    ap.add_argument("--init", default="random", choices=("random", "data"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hessian", default="exact-last", choices=HESSIAN_MODES)
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument(
        "--stage-wall-limit", type=float, default=3600.0, metavar="S",
        help="wall-time limit of each IPOPT stage [s] (> 0; IPOPT max_wall_time)",
    )  # fmt: skip
    ap.add_argument("--tag", default=None)
    args = ap.parse_args(argv)
    if args.nodes < 2:
        ap.error(f"--nodes must be >= 2 (got {args.nodes})")
    if not args.stage_wall_limit > 0:
        ap.error(f"--stage-wall-limit must be > 0 s (got {args.stage_wall_limit})")
    import subprocess

    from runmad_drake.io.atomic import atomic_open

    row = run(
        args.problem, args.nodes, args.init, args.seed, args.hessian, args.max_iter,
        args.stage_wall_limit,
    )  # fmt: skip
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
        cwd=Path(__file__).resolve().parent,
    ).stdout.strip()  # fmt: skip
    row.update(
        date=time.strftime("%Y-%m-%d %H:%M"), commit=commit, python=platform.python_version()
    )
    print(json.dumps(row), flush=True)
    stem = "exact_hessian" + (f"_{args.tag}" if args.tag else "")
    jsonl = RESULTS / f"{stem}.jsonl"
    rows = [json.loads(line) for line in jsonl.read_text().splitlines()] if jsonl.exists() else []
    rows.append(row)
    with atomic_open(jsonl) as fh:
        fh.write("".join(json.dumps(r) + "\n" for r in rows))
    with atomic_open(RESULTS / f"{stem}.md") as fh:
        fh.write(_markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
