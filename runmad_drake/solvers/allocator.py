"""Keep freed heap memory in the process, so that MUMPS does not fault its workspace in anew.

IPOPT + MUMPS allocate the factor and the frontal workspace at every factorisation (once
per iteration) and free them afterwards. With glibc's default settings, blocks above the
dynamic mmap threshold are ``mmap``-ed and returned with ``munmap``, and the top of the
heap is trimmed once more than 128 KiB is free. So each iteration faults tens of
megabytes of fresh, kernel-zeroed pages back in (≈ 11 800 minor page faults, 0.04 s of
system time per iteration of straight running at N = 50).

:func:`retain_freed_memory` sets glibc's ``M_MMAP_THRESHOLD`` (serve blocks up to 1 GiB
from the heap), ``M_TRIM_THRESHOLD`` (never give the heap's top back) and ``M_TOP_PAD``
(grow the heap 64 MiB at a time) with ``mallopt``. Freed blocks then stay mapped and are
reused. Arithmetic is untouched: IPOPT takes bit-identical iterates.

At N = 50 that takes the page faults per iteration from 11 800 to 1 200–1 700 and makes
the linear solver 5–24 % faster (``docs/performance.md``).

The settings apply to the whole process and cannot be undone for memory already kept:
a process's resident memory stays near its peak after a solve. That suits a solver
process; :attr:`~runmad_drake.solvers.options.SolverOptions.retain_freed_memory` = False
leaves the allocator alone.
"""

from __future__ import annotations

import ctypes
import platform

__all__ = ["retain_freed_memory", "MMAP_THRESHOLD_BYTES", "TOP_PAD_BYTES"]

# glibc's mallopt parameter numbers (<malloc.h>).
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

#: Blocks up to this size [bytes] come from the heap instead of their own mmap.
MMAP_THRESHOLD_BYTES = 1 << 30
#: The heap grows by at least this much [bytes] when it grows.
TOP_PAD_BYTES = 64 << 20
_NEVER_TRIM_BYTES = (1 << 31) - 1  # mallopt takes an int

_applied: dict[str, bool] | None = None


def retain_freed_memory() -> dict[str, bool]:
    """Tell glibc's malloc to keep freed memory for reuse (once per process).

    Returns:
        Which settings glibc accepted, ``{"mmap_threshold", "trim_threshold",
        "top_pad"}`` → bool; all False where the C library is not glibc (nothing is
        changed there). Later calls return the first call's answer without calling
        ``mallopt`` again.
    """
    global _applied
    if _applied is not None:
        return dict(_applied)
    names = ("mmap_threshold", "trim_threshold", "top_pad")
    result = dict.fromkeys(names, False)
    mallopt = None
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        mallopt = getattr(ctypes.CDLL(None), "mallopt", None)
    if mallopt is not None:
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        settings = (
            (_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
            (_M_TRIM_THRESHOLD, _NEVER_TRIM_BYTES),
            (_M_TOP_PAD, TOP_PAD_BYTES),
        )
        for name, (param, value) in zip(names, settings, strict=True):
            result[name] = bool(mallopt(param, value))
    _applied = result
    return dict(result)
