"""The BLAS swap of the ipopt-mumps backend (runmad_drake.solvers.blas).

Independent paths: the forwarding library's routines against numpy, the dynamic loader's
own record of which library each of MUMPS's symbols was bound to (``LD_DEBUG=bindings``),
``nm``'s list of what casadi's libraries import, and the optimum of one program solved with
either BLAS. Every solve that swaps runs in a subprocess: the swap is permanent for a
process.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runmad_drake.solvers import SolverOptions
from runmad_drake.solvers.blas import (
    CASADI_LIBRARIES,
    FORWARDED_SYMBOLS,
    forwarding_library_path,
    use_scipy_openblas,
)

SOURCE = Path(__file__).resolve().parents[2] / "runmad_drake" / "solvers" / "_blas_forward.c"
FORWARDER = forwarding_library_path()
needs_forwarder = pytest.mark.skipif(
    FORWARDER is None or not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="the forwarding library is built on Linux/glibc with a C compiler",
)


def _casadi_dir() -> str:
    import casadi

    return os.path.dirname(os.path.realpath(casadi.__file__))


def test_forwarded_symbols_match_the_c_source():
    names = re.findall(r"^RUNMAD_FORWARD\((\w+)\)$", SOURCE.read_text(), flags=re.M)
    assert tuple(names) == FORWARDED_SYMBOLS


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs binutils' nm")
def test_forwarded_symbols_cover_what_casadi_imports():
    """Every BLAS/LAPACK routine that casadi's MUMPS and IPOPT import (those that
    scipy-openblas32 exports with its prefix) is forwarded; nothing else is."""
    import scipy_openblas32

    lib = os.path.join(scipy_openblas32.get_lib_dir(), scipy_openblas32.get_library(True))
    exported = set(
        subprocess.run(
            ["nm", "-D", "--defined-only", "--format=just-symbols", lib],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
    )
    imported = set()
    for name in CASADI_LIBRARIES:
        out = subprocess.run(
            ["nm", "-D", "--undefined-only", "--format=just-symbols"]
            + [os.path.join(_casadi_dir(), name)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        imported |= {s.split("@")[0] for s in out if "scipy_" + s.split("@")[0] in exported}
    assert imported == set(FORWARDED_SYMBOLS)


_ROUTINES_SCRIPT = r"""
import ctypes, json, os, sys
import numpy as np
import scipy_openblas32  # noqa: F401  (loads the prefixed library globally)

fwd = ctypes.CDLL(sys.argv[1], mode=os.RTLD_LOCAL | os.RTLD_NOW)
rng = np.random.default_rng(3)
m, n, k = 7, 5, 9
a = np.asfortranarray(rng.standard_normal((k, m)))  # used transposed
b = np.asfortranarray(rng.standard_normal((k, n)))
c = np.asfortranarray(rng.standard_normal((m, n)))
expected = 0.7 * a.T @ b - 1.3 * c
i32, f64 = ctypes.c_int, ctypes.c_double
ptr = ctypes.POINTER(f64)
ref = ctypes.byref
fwd.dgemm_(ctypes.c_char_p(b"T"), ctypes.c_char_p(b"N"), ref(i32(m)), ref(i32(n)),
           ref(i32(k)), ref(f64(0.7)), a.ctypes.data_as(ptr), ref(i32(k)),
           b.ctypes.data_as(ptr), ref(i32(k)), ref(f64(-1.3)), c.ctypes.data_as(ptr),
           ref(i32(m)), ctypes.c_size_t(1), ctypes.c_size_t(1))
x = rng.standard_normal(11)
y = rng.standard_normal(11)
one = ref(i32(1))
fwd.ddot_.restype = f64
fwd.idamax_.restype = i32
fwd.dlamch_.restype = f64
print(json.dumps({
    "dgemm_error": float(np.max(np.abs(c - expected))),
    "ddot": [fwd.ddot_(ref(i32(11)), x.ctypes.data_as(ptr), one, y.ctypes.data_as(ptr), one),
             float(x @ y)],
    "idamax": [fwd.idamax_(ref(i32(11)), x.ctypes.data_as(ptr), one),
               int(np.argmax(np.abs(x))) + 1],
    "dlamch_e": [fwd.dlamch_(ctypes.c_char_p(b"E"), ctypes.c_size_t(1)),
                 float(np.finfo(float).eps / 2)],
}))
"""


def _run_script(script: str, arg: str, env: dict[str, str] | None = None) -> dict:
    """Run ``script`` with ``arg`` in a fresh Python process (this one's sys.path, plus
    ``env``) and return the JSON of its last output line."""
    full_env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), **(env or {})}
    run = subprocess.run(
        [sys.executable, "-c", script, arg],
        env=full_env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


@needs_forwarder
def test_forwarded_routines_compute_like_numpy():
    """dgemm_ (a transpose, alpha and beta), ddot_, idamax_ and dlamch_ called through the
    forwarding library (Fortran ABI: every argument by reference, hidden string lengths
    last) against numpy; in a subprocess, so that this one keeps its libraries as they
    are."""
    out = _run_script(_ROUTINES_SCRIPT, FORWARDER)
    assert out["dgemm_error"] < 1e-13
    assert out["ddot"][0] == pytest.approx(out["ddot"][1], rel=1e-14)
    assert out["idamax"][0] == out["idamax"][1]
    assert out["dlamch_e"][0] == out["dlamch_e"][1]


_SOLVE_SCRIPT = r"""
import json, sys
import numpy as np
from pydrake.solvers import MathematicalProgram
from runmad_drake.solvers import SolverOptions, solve

mode = sys.argv[1]
if mode == "ipopt-first":  # a casadi IPOPT solver created before ours
    import casadi as ca
    z = ca.MX.sym("z")
    ca.nlpsol("first", "ipopt", {"x": z, "f": z**2}, {"print_time": False, "ipopt.sb": "yes"})
# a least-squares fit with dense equality rows: MUMPS factors fronts of 100+ rows (dgemm)
rng = np.random.default_rng(7)
n, m = 90, 40
prog = MathematicalProgram()
x = prog.NewContinuousVariables(n, "x")
A = rng.standard_normal((n, n))
prog.AddQuadraticCost(A.T @ A + np.eye(n), rng.standard_normal(n), x)
prog.AddLinearEqualityConstraint(rng.standard_normal((m, n)), rng.standard_normal(m), x)
prog.AddConstraint(lambda v: np.array([v @ v]), [0.0], [50.0], x)
prog.AddBoundingBoxConstraint(-3.0, 3.0, x)
opts = SolverOptions(tol=1e-10, constr_viol_tol=1e-10)  # default: scipy-openblas
if mode == "casadi":
    opts = opts.replace(mumps_blas="casadi")
r = solve(prog, "ipopt-mumps", options=opts)
print(json.dumps({"x": r.x.tolist(), "success": r.success, "blas": r.details["blas"]}))
"""


def _solve_in_subprocess(mode: str, tmp_path: Path, bind_now: bool = False) -> tuple[dict, str]:
    """Run _SOLVE_SCRIPT in a fresh process with the loader's binding log; returns the
    script's record and the log lines about libcoinmumps's dgemm_."""
    env = {"LD_DEBUG": "bindings", "LD_DEBUG_OUTPUT": str(tmp_path / f"ld_{mode}")}
    if bind_now:
        env["LD_BIND_NOW"] = "1"
    record = _run_script(_SOLVE_SCRIPT, mode, env)
    lines = []
    for part in tmp_path.glob(f"ld_{mode}.*"):
        with open(part, errors="replace") as fh:
            lines += [ln for ln in fh if "libcoinmumps.so" in ln and "symbol `dgemm_'" in ln]
    return record, "".join(lines)


@needs_forwarder
def test_swap_binds_mumps_to_the_forwarder_and_keeps_the_optimum(tmp_path):
    """The loader's own log: with ``mumps_blas="scipy-openblas"``, libcoinmumps's dgemm_
    is bound to the forwarding library; with the default (lazy binding, so the entry also shows
    that MUMPS called dgemm_ on this program) to casadi's OpenBLAS. Both optima agree."""
    swapped, swapped_log = _solve_in_subprocess("swap", tmp_path)
    own, own_log = _solve_in_subprocess("casadi", tmp_path)
    assert swapped["success"] and own["success"]
    assert swapped["blas"]["library"] == "scipy-openblas32"
    assert swapped["blas"]["threads"] == 1 and swapped["blas"]["reason"] is None
    assert "DYNAMIC_ARCH" in swapped["blas"]["description"]
    assert os.path.basename(FORWARDER) in swapped_log
    assert "libcasadi-tp-openblas" not in swapped_log
    assert own["blas"]["library"] == "casadi"
    assert "libcasadi-tp-openblas" in own_log and os.path.basename(FORWARDER) not in own_log
    np.testing.assert_allclose(swapped["x"], own["x"], rtol=0, atol=1e-7)


@needs_forwarder
def test_no_swap_once_casadi_ipopt_is_loaded(tmp_path):
    """A casadi IPOPT solver created before the first swap has bound MUMPS already: the
    backend keeps casadi's BLAS, says why, and the loader's log agrees."""
    record, log = _solve_in_subprocess("ipopt-first", tmp_path, bind_now=True)
    assert record["success"]
    assert record["blas"]["library"] == "casadi"
    assert "loaded before the swap" in record["blas"]["reason"]
    assert "libcasadi-tp-openblas" in log and os.path.basename(FORWARDER) not in log


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mumps_blas": "mkl"}, r"SolverOptions\.mumps_blas must be one of"),
        ({"mumps_blas_threads": 0}, r"SolverOptions\.mumps_blas_threads"),
    ],
)
def test_blas_options_validation(kwargs, match):
    assert SolverOptions().mumps_blas == "scipy-openblas"
    with pytest.raises(ValueError, match=match):
        SolverOptions(**kwargs)


@pytest.mark.parametrize("threads", [0, 1.0, True])
def test_use_scipy_openblas_rejects_bad_threads(threads):
    with pytest.raises(ValueError, match="threads must be an integer >= 1"):
        use_scipy_openblas(threads)


def test_without_the_forwarding_library_casadi_blas_is_kept(monkeypatch):
    """An install without a C compiler has no forwarding library: nothing is loaded, and
    the record names the reason (checked before anything touches this process)."""
    from runmad_drake.solvers import blas

    monkeypatch.setattr(blas, "forwarding_library_path", lambda: None)
    loaded = len(blas._handles)
    record = blas._swap(1)
    assert record["library"] == "casadi"
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert "was not built" in record["reason"]
    assert len(blas._handles) == loaded  # nothing was loaded
