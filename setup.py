"""Build step for the one compiled piece: the BLAS forwarding library (see
runmad_drake/solvers/_blas_forward.c). Everything else is in pyproject.toml.

The extension is optional: without a C compiler the package still installs, and the
ipopt-mumps backend then uses the casadi wheel's own BLAS (SolveResult.details["blas"]).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "runmad_drake.solvers._blas_forward",
            sources=["runmad_drake/solvers/_blas_forward.c"],
            optional=True,
        )
    ]
)
