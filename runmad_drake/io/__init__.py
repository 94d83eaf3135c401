"""Result files (atomic ``.npz`` + JSON metadata) and OpenSim file formats.

Never imports ``opensim``.
"""

from runmad_drake.io.atomic import atomic_open, atomic_write_text
from runmad_drake.io.opensim_files import (
    OpenSimTable,
    grf_column_names,
    read_grf_mot,
    read_kinematics_mot,
    read_opensim_table,
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_opensim_table,
    write_sto,
)
from runmad_drake.io.results import FORMAT_VERSION, Result, ResultFileError, SolverInfo, load_result

__all__ = [
    "FORMAT_VERSION",
    "OpenSimTable",
    "Result",
    "ResultFileError",
    "SolverInfo",
    "atomic_open",
    "atomic_write_text",
    "grf_column_names",
    "load_result",
    "read_grf_mot",
    "read_kinematics_mot",
    "read_opensim_table",
    "write_external_loads_xml",
    "write_grf_mot",
    "write_kinematics_mot",
    "write_opensim_table",
    "write_sto",
]
