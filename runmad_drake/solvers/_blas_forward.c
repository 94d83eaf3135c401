/*
 * Fortran BLAS/LAPACK entry points (dgemm_, dtrsm_, ...) that jump straight to the
 * prefixed ones of scipy-openblas32 (scipy_dgemm_, scipy_dtrsm_, ...).
 *
 * Why: the casadi wheel's MUMPS and IPOPT call an OpenBLAS 0.3.24 built for the Core 2
 * target only (SSE2 kernels). scipy-openblas32 is OpenBLAS built with DYNAMIC_ARCH: on an
 * AVX2 machine it picks the Haswell/Zen kernels. Its symbols carry a "scipy_" prefix, so
 * MUMPS cannot bind to them directly; this library gives them the names MUMPS asks for.
 *
 * How it is used (runmad_drake/solvers/blas.py): scipy-openblas32 is loaded with
 * RTLD_GLOBAL, then this library with RTLD_GLOBAL | RTLD_NOW, then casadi's libcoinmumps
 * and libipopt with RTLD_NOW, before casadi dlopens its IPOPT plugin. Their BLAS symbols
 * then bind here (the global scope is searched before a library's own dependencies).
 *
 * Each entry point is a bare tail jump, so every argument (including gfortran's hidden
 * string lengths) and the return value pass through untouched, whatever the signature.
 * All integers are 32-bit (LP64), as in both libraries.
 *
 * It is also a (docstring-only) Python extension module, so that setuptools builds and
 * installs it like any other; it is never imported, only loaded with ctypes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* A tail jump to scipy_<name> ("%function": GNU as reads it on both architectures). */
#if defined(__x86_64__)
#define RUNMAD_TAIL_JUMP(name) "\tjmp scipy_" #name "@PLT\n"
#elif defined(__aarch64__)
#define RUNMAD_TAIL_JUMP(name) "\tb scipy_" #name "\n"
#else
#error "runmad_drake._blas_forward: only x86_64 and aarch64 are supported"
#endif

#define RUNMAD_FORWARD(name)                                                                 \
    __asm__(".text\n"                                                                        \
            ".globl " #name "\n"                                                             \
            ".type " #name ", %function\n" #name ":\n" RUNMAD_TAIL_JUMP(name)                \
            ".size " #name ", .-" #name "\n");

/* The list must match FORWARDED_SYMBOLS in blas.py (a test checks it): every BLAS and
 * LAPACK routine that casadi 3.8.2's libcoinmumps.so.3 and libipopt.so.3 import. */
RUNMAD_FORWARD(dasum_)
RUNMAD_FORWARD(daxpy_)
RUNMAD_FORWARD(dcopy_)
RUNMAD_FORWARD(ddot_)
RUNMAD_FORWARD(dgemm_)
RUNMAD_FORWARD(dgemmt_)
RUNMAD_FORWARD(dgemv_)
RUNMAD_FORWARD(dgesvd_)
RUNMAD_FORWARD(dgetrf_)
RUNMAD_FORWARD(dgetrs_)
RUNMAD_FORWARD(dlamch_)
RUNMAD_FORWARD(dlarfg_)
RUNMAD_FORWARD(dnrm2_)
RUNMAD_FORWARD(dorgqr_)
RUNMAD_FORWARD(dormqr_)
RUNMAD_FORWARD(dpotrf_)
RUNMAD_FORWARD(dpotrs_)
RUNMAD_FORWARD(dppsv_)
RUNMAD_FORWARD(dscal_)
RUNMAD_FORWARD(dswap_)
RUNMAD_FORWARD(dsyev_)
RUNMAD_FORWARD(dsymv_)
RUNMAD_FORWARD(dsyrk_)
RUNMAD_FORWARD(dsytrf_)
RUNMAD_FORWARD(dtrsm_)
RUNMAD_FORWARD(dtrsv_)
RUNMAD_FORWARD(dtrtrs_)
RUNMAD_FORWARD(idamax_)
RUNMAD_FORWARD(ilaenv_)

static struct PyModuleDef blas_forward_module = {
    PyModuleDef_HEAD_INIT,
    "_blas_forward",
    "Fortran BLAS/LAPACK names forwarded to scipy-openblas32 (load with ctypes, see "
    "runmad_drake.solvers.blas).",
    -1,
    NULL,
};

PyMODINIT_FUNC PyInit__blas_forward(void) { return PyModule_Create(&blas_forward_module); }
