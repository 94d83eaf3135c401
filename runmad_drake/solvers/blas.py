"""Give the casadi wheel's MUMPS and IPOPT a BLAS built for this CPU.

casadi 3.8.2's IPOPT and MUMPS call ``libcasadi-tp-openblas.so.0``: OpenBLAS 0.3.24 built
for the Core 2 target only (``strings`` shows ``CORE2``), so its ``dgemm`` runs SSE2
kernels even on an AVX2/FMA machine, and MUMPS spends most of its factorisation in
``dgemm`` (straight running at N = 50: 27 % of the time in ``dgemm_kernel``, 10 % more
in its packing routines).

``scipy-openblas32`` (PyPI, the OpenBLAS that SciPy's wheels use) is built with
``DYNAMIC_ARCH`` and picks its kernels at load time (Haswell kernels on Zen 3, here).
Its symbols carry a ``scipy_`` prefix, so the compiled helper
``runmad_drake.solvers._blas_forward`` (``_blas_forward.c``, built by ``pip install``)
exports the plain Fortran names (``dgemm_``, ...) as tail jumps to the prefixed ones.

casadi loads its IPOPT plugin with ``RTLD_DEEPBIND``, which makes a library's own
dependencies win over the process's global symbols; ``LD_PRELOAD`` does not help. So
:func:`use_scipy_openblas` loads, before casadi does:

1. scipy-openblas32 with ``RTLD_GLOBAL`` (importing ``scipy_openblas32`` does that);
2. the forwarding library with ``RTLD_GLOBAL | RTLD_NOW``;
3. casadi's ``libcoinmumps.so.3`` and ``libipopt.so.3`` with ``RTLD_NOW``: their BLAS
   and LAPACK symbols are bound right away, and a normal (non-deep) load searches the
   global scope first, so they bind to the forwarding library. When casadi's plugin later
   asks for the same files, the loader reuses them as they are.

This changes arithmetic (other kernels round differently), not the algorithm: IPOPT takes
slightly different iterates. It applies to the whole process and cannot be undone; if
casadi's IPOPT was already loaded before the first call, nothing can be swapped any more
and :func:`use_scipy_openblas` says so.

It is the default (``SolverOptions.mumps_blas``): 24-46 % less time in the linear solver
on the same KKT systems at N = 50 (``benchmarks/results/mumps_blas.md``).
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import platform
from typing import Any

__all__ = [
    "FORWARDED_SYMBOLS",
    "CASADI_LIBRARIES",
    "blas_in_use",
    "forwarding_library_path",
    "use_scipy_openblas",
]

#: The Fortran BLAS/LAPACK routines that casadi 3.8.2's ``libcoinmumps.so.3`` and
#: ``libipopt.so.3`` import; ``_blas_forward.c`` exports each of them.
FORWARDED_SYMBOLS: tuple[str, ...] = (
    "dasum_",
    "daxpy_",
    "dcopy_",
    "ddot_",
    "dgemm_",
    "dgemmt_",
    "dgemv_",
    "dgesvd_",
    "dgetrf_",
    "dgetrs_",
    "dlamch_",
    "dlarfg_",
    "dnrm2_",
    "dorgqr_",
    "dormqr_",
    "dpotrf_",
    "dpotrs_",
    "dppsv_",
    "dscal_",
    "dswap_",
    "dsyev_",
    "dsymv_",
    "dsyrk_",
    "dsytrf_",
    "dtrsm_",
    "dtrsv_",
    "dtrtrs_",
    "idamax_",
    "ilaenv_",
)

#: casadi's libraries (in its package folder) that are loaded early, dependencies first.
CASADI_LIBRARIES: tuple[str, ...] = ("libcoinmumps.so.3", "libipopt.so.3")

_FORWARDING_MODULE = "runmad_drake.solvers._blas_forward"

# What this process's IPOPT/MUMPS use; None until the first call decides it.
_state: dict[str, Any] | None = None
_handles: list[ctypes.CDLL] = []  # keep the loaded libraries alive


def forwarding_library_path() -> str | None:
    """Path of the compiled forwarding library, or None when it was not built."""
    spec = importlib.util.find_spec(_FORWARDING_MODULE)
    if spec is None or spec.origin is None or not os.path.exists(spec.origin):
        return None
    return spec.origin


def _casadi_library_dir() -> str:
    import casadi  # the caller already imported it; never opensim's process

    return os.path.dirname(os.path.realpath(casadi.__file__))


def _is_loaded(path: str) -> bool:
    try:
        ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    except OSError:
        return False
    return True


def _casadi_blas(reason: str) -> dict[str, Any]:
    return {
        "library": "casadi",
        "description": (
            "the casadi wheel's OpenBLAS 0.3.24 (Core 2 kernels; its threads: OPENBLAS_NUM_THREADS)"
        ),
        "threads": None,  # OpenBLAS's own: OPENBLAS_NUM_THREADS, else the CPUs
        "reason": reason,
    }


def blas_in_use() -> dict[str, Any]:
    """Which BLAS this process's casadi IPOPT and MUMPS call (a copy).

    Returns:
        ``{"library": "scipy-openblas32" | "casadi", "description", "threads",
        "reason"}`` (``threads`` None for casadi's BLAS: it takes them from
        ``OPENBLAS_NUM_THREADS``), plus ``"version"`` and ``"core"`` (the kernel family
        OpenBLAS chose) for scipy-openblas32. Before any call of
        :func:`use_scipy_openblas`, casadi's own BLAS (reason: no swap was asked for, i.e.
        ``SolverOptions.mumps_blas = "casadi"``).
    """
    if _state is None:
        return _casadi_blas('no swap asked for (SolverOptions.mumps_blas = "casadi")')
    return dict(_state)


def use_scipy_openblas(threads: int = 1) -> dict[str, Any]:
    """Make casadi's IPOPT and MUMPS call scipy-openblas32 (process-wide, permanent).

    Must run before casadi loads its IPOPT plugin (the first ``casadi.nlpsol("...",
    "ipopt", ...)`` of the process); the ``ipopt-mumps`` backend calls it just before.
    Later calls only set the thread count again.

    Args:
        threads: OpenBLAS threads (>= 1). 1 keeps one solve on one core, so that solves
            side by side do not compete for cores.

    Returns:
        :func:`blas_in_use`'s record. ``library`` is ``"casadi"`` (with the reason) when
        the swap is impossible: not Linux/glibc, the forwarding library was not built (no
        C compiler at install time), ``scipy_openblas32`` is missing, or casadi's IPOPT
        was loaded before the first call.

    Raises:
        ValueError: ``threads`` is not an integer >= 1.
    """
    global _state
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1 (got {threads!r})")
    if _state is not None:
        if _state["library"] == "scipy-openblas32":
            _set_threads(threads)
            _state["threads"] = threads
        return dict(_state)
    _state = _swap(threads)
    return dict(_state)


def _set_threads(threads: int) -> None:
    import scipy_openblas32

    scipy_openblas32.dll.scipy_openblas_set_num_threads(ctypes.c_int(threads))


def _swap(threads: int) -> dict[str, Any]:
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return _casadi_blas("needs Linux with glibc")
    forwarder = forwarding_library_path()
    if forwarder is None:
        return _casadi_blas(f"{_FORWARDING_MODULE} was not built (no C compiler at install time?)")
    casadi_dir = _casadi_library_dir()
    paths = [os.path.join(casadi_dir, name) for name in CASADI_LIBRARIES]
    missing = [p for p in paths if not os.path.exists(p)]
    if missing:
        return _casadi_blas(f"casadi's {', '.join(map(os.path.basename, missing))} not found")
    loaded = [os.path.basename(p) for p in paths if _is_loaded(p)]
    if loaded:
        return _casadi_blas(
            f"casadi's {', '.join(loaded)} was loaded before the swap (an earlier "
            "casadi IPOPT solver in this process)"
        )
    try:
        import scipy_openblas32  # loads libscipy_openblas with RTLD_GLOBAL
    except ImportError as exc:
        return _casadi_blas(f"scipy_openblas32 is not installed ({exc})")
    _set_threads(threads)
    try:
        _handles.append(ctypes.CDLL(forwarder, mode=os.RTLD_GLOBAL | os.RTLD_NOW))
        for path in paths:
            _handles.append(ctypes.CDLL(path, mode=os.RTLD_LOCAL | os.RTLD_NOW))
    except OSError as exc:  # e.g. a scipy-openblas32 without one of the routines
        return _casadi_blas(f"loading failed: {exc}")
    corename = scipy_openblas32.dll.scipy_openblas_get_corename
    corename.restype = ctypes.c_char_p
    return {
        "library": "scipy-openblas32",
        "description": scipy_openblas32.get_openblas_config().strip(),
        "version": getattr(scipy_openblas32, "__version__", "unknown"),
        "core": corename().decode(),
        "threads": threads,
        "reason": None,
    }
