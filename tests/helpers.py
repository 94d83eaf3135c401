"""Central-difference checks of derivatives, shared by the tests (a derivative is checked
against central differences with a stated tolerance)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest

from runmad_drake.model.paths import SHARED_RUNMAD_DIR, SIDECAR_PATH

#: Central-difference step.
FD_STEP = 1e-6
#: ``|g − g_fd| <= REL_TOL · max(1, |g_fd|)``.
REL_TOL = 1e-5


def assert_gradient_matches_central_differences(
    value: Callable[[np.ndarray], np.ndarray],
    grad: np.ndarray,
    z: np.ndarray,
    columns: Iterable[int],
) -> None:
    """``grad[j]`` against ``(value(z + h e_j)[0] − value(z − h e_j)[0]) / 2h``
    (``h`` = :data:`FD_STEP`) for each ``j`` in ``columns``, within
    ``REL_TOL · max(1, |fd|)``."""
    for j in columns:
        zp, zm = z.copy(), z.copy()
        zp[j] += FD_STEP
        zm[j] -= FD_STEP
        fd = (value(zp)[0] - value(zm)[0]) / (2 * FD_STEP)
        assert abs(grad[j] - fd) <= REL_TOL * max(1.0, abs(fd)), (j, grad[j], fd)


def assert_row_gradient_matches_central_differences(
    value: Callable[[np.ndarray], np.ndarray],
    grad: np.ndarray,
    z: np.ndarray,
    rng: np.random.Generator,
    n_columns: int = 8,
) -> None:
    """A one-row constraint's gradient ``grad`` at ``z``: against central differences on
    ``n_columns`` random columns with a real derivative (``|grad| > 1e-3``; at least that
    many must exist), and along one random direction through all columns, each within
    ``REL_TOL · max(1, |fd|)`` (step :data:`FD_STEP`)."""
    live = np.flatnonzero(np.abs(grad) > 1e-3)
    assert live.size >= n_columns, live.size
    assert_gradient_matches_central_differences(
        value, grad, z, rng.choice(live, n_columns, replace=False)
    )
    d = rng.standard_normal(z.size)
    fd = (value(z + FD_STEP * d)[0] - value(z - FD_STEP * d)[0]) / (2 * FD_STEP)
    assert abs(grad @ d - fd) <= REL_TOL * max(1.0, abs(fd)), (grad @ d, fd)


def declared_jacobian(ev, z: np.ndarray) -> np.ndarray:
    """The dense ``(num_outputs, num_inputs)`` Jacobian that a sparse evaluator ``ev``
    declares at ``z`` (``value_and_jacobian`` data placed at ``ev.sparsity``)."""
    _, data = ev.value_and_jacobian(z)
    J = np.zeros((ev.num_outputs, ev.num_inputs))
    np.add.at(J, ev.sparsity, data)
    return J


def central_differences(fun: Callable, z: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """``(m, z.size)``: column ``j`` is ``(fun(z + h e_j) − fun(z − h e_j)) / 2h``."""
    f0 = np.atleast_1d(fun(z))
    J = np.zeros((f0.size, z.size))
    for j in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[j] += step
        zm[j] -= step
        J[:, j] = (np.atleast_1d(fun(zp)) - np.atleast_1d(fun(zm))) / (2 * step)
    return J


def assert_sparse_jacobian_matches_central_differences(
    ev, z: np.ndarray, tol: float, outside_tol: float | None = None
) -> np.ndarray:
    """``ev``'s declared Jacobian at ``z`` within ``tol`` (absolute) of central differences
    of ``ev.value`` (step :data:`FD_STEP`), and no difference above ``outside_tol``
    (default ``tol``) outside the declared sparsity; returns the declared Jacobian."""
    J = declared_jacobian(ev, z)
    Jfd = central_differences(ev.value, np.asarray(z, dtype=float))
    assert np.abs(J - Jfd).max() < tol, np.abs(J - Jfd).max()
    mask = np.zeros_like(J, dtype=bool)
    mask[ev.sparsity] = True
    assert np.abs(Jfd[~mask]).max(initial=0.0) < (tol if outside_tol is None else outside_tol)
    return J


def _number(text: str):
    try:
        v = float(text)
    except ValueError:
        return text
    if math.isnan(v):
        return None
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def sidecar_records() -> tuple[list[dict], list[dict]]:
    """(dof records, muscle records) in the sidecar format: from ``models/runmad.json``, or
    else from the reference tables in ``../shared/runmad`` (the test skips without both)."""
    if SIDECAR_PATH.exists():
        data = json.loads(SIDECAR_PATH.read_text())
        return data["dofs"], data["muscles"]
    if not (SHARED_RUNMAD_DIR / "muscles.csv").exists():
        pytest.skip("neither models/runmad.json nor ../shared/runmad is available")
    dofs = _read_csv(SHARED_RUNMAD_DIR / "dofs.csv")
    poly = json.loads((SHARED_RUNMAD_DIR / "muscle_polynomials.json").read_text())
    paths = {m["name"]: m for m in poly["muscles"]}
    muscles = _read_csv(SHARED_RUNMAD_DIR / "muscles.csv")
    for rec in muscles:
        rec["dof_names"] = str(rec["dof_names"]).split(";")
        p = paths[rec["name"]]
        rec["path"] = {k: p[k] for k in ("dof_names", "exponents", "coefficients_m")}
    return dofs, muscles
