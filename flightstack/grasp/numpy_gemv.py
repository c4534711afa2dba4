"""numpy's own matrix-vector product, callable from numba kernels: the same cblas_dgemv of the same BLAS library
numpy's `A @ x` calls, with the arguments numpy passes, so the kernel's product has numpy's bits.

Why: numpy's `@` on small float64 arrays goes to BLAS (OpenBLAS's dgemv kernels: blocked, fused multiply-adds), so a
loop in a kernel does not reproduce its last bits; and from Python each `@` costs ~1.5 us (more with the cold caches
of a flight tick). numba's own np.dot calls scipy's BLAS, another library. Here the symbol numpy's BLAS exports is
registered with LLVM under a fixed name (llvmlite.binding.add_symbol) at import, before any kernel using it is
compiled or loaded from the cache; the kernels reference the name, so they cache.

numpy's matmul for a C-contiguous A (m x n) and a contiguous x calls cblas_dgemv(ColMajor, Trans, n, m, 1, A, n,
x, 1, 0, y, 1); for A's transpose (F-contiguous) cblas_dgemv(ColMajor, NoTrans, n, m, ...) on the same memory.
tests/test_grasp_gemv.py checks both against numpy's `@` on random inputs of every shape the kernels use."""
from __future__ import annotations

import ctypes
import glob
import os

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import intrinsic

SYMBOL = "dragon_numpy_cblas_dgemv"
_COL_MAJOR, _NO_TRANS, _TRANS = 102, 111, 112
# (exported name, integer width) of cblas_dgemv in the BLAS builds numpy ships or links
_CANDIDATES = (("scipy_cblas_dgemv64_", 64), ("cblas_dgemv64_", 64), ("scipy_cblas_dgemv", 32), ("cblas_dgemv", 32))


def _numpy_blas_libraries() -> list[str]:
    """The BLAS library files numpy has loaded: its wheel's bundled OpenBLAS, else what the process maps."""
    here = os.path.dirname(np.__file__)
    found = sorted(glob.glob(os.path.join(here, os.pardir, "numpy.libs", "*openblas*")) +
                   glob.glob(os.path.join(here, ".dylibs", "*openblas*")))
    try:
        with open("/proc/self/maps") as maps:
            found += sorted({line.split()[-1] for line in maps if "blas" in line.lower() and "/" in line})
    except OSError:
        pass
    return found


def _register() -> int:
    """Registers numpy's cblas_dgemv under SYMBOL; returns its integer width (bits)."""
    for path in _numpy_blas_libraries():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name, bits in _CANDIDATES:
            fn = getattr(lib, name, None)
            if fn is not None:
                llvm.add_symbol(SYMBOL, ctypes.cast(fn, ctypes.c_void_p).value)
                return bits
    raise ImportError("numpy_gemv: numpy's BLAS (cblas_dgemv) was not found; the compiled observer and thrust-loss "
                      "kernels need it to reproduce numpy's products")


INT_BITS = _register()
_int = types.int64 if INT_BITS == 64 else types.int32
_dptr = types.CPointer(types.float64)
_dgemv = types.ExternalFunction(SYMBOL, types.void(types.int32, types.int32, _int, _int, types.float64, _dptr, _int,
                                                   _dptr, _int, types.float64, _dptr, _int))


@intrinsic
def _data(typingctx, arr):
    """The data pointer of a contiguous float64 array."""
    def codegen(context, builder, sig, args):
        return context.make_array(sig.args[0])(context, builder, args[0]).data
    return _dptr(arr), codegen


@njit(cache=True)
def matvec(A, x, y):
    """y = A @ x as numpy computes it, A C-contiguous (m x n), x and y contiguous."""
    m, n = A.shape
    _dgemv(_COL_MAJOR, _TRANS, n, m, 1.0, _data(A), n, _data(x), 1, 0.0, _data(y), 1)


@njit(cache=True)
def matvec_t(A, x, y):
    """y = A.T @ x as numpy computes it (A.T F-contiguous), A C-contiguous (m x n), x (m) and y (n) contiguous."""
    m, n = A.shape
    _dgemv(_COL_MAJOR, _NO_TRANS, n, m, 1.0, _data(A), n, _data(x), 1, 0.0, _data(y), 1)


__all__ = ["matvec", "matvec_t"]
