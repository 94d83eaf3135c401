"""The ``runmad`` command (:mod:`.commands`: the parser and the commands; :mod:`.sweep`:
``runmad sweep``, a study of many commands on Dask, from a spec file, :mod:`.spec`)."""

from __future__ import annotations

from runmad_drake.cli import commands
from runmad_drake.cli.commands import (
    CLI_SYMMETRY,
    CURVE_BANDS_BY_DEFAULT,
    DEFAULT_STARTS,
    UserError,
    band_argument,
    build_parser,
)

__all__ = [
    "CLI_SYMMETRY",
    "CURVE_BANDS_BY_DEFAULT",
    "DEFAULT_STARTS",
    "UserError",
    "band_argument",
    "build_parser",
    "main",
]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``runmad``; returns the exit status."""
    from runmad_drake.cli.sweep import cmd_sweep

    return commands.main(argv, {"sweep": cmd_sweep})
