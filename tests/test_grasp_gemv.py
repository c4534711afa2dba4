"""flightstack/grasp/numpy_gemv.py: the kernels' matrix-vector products are numpy's `@`, bit for bit, for every shape
the compiled observer and thrust-loss monitor use (3 x 3; 6 x N for N = 3..8 modules), both layouts, over random
inputs spanning magnitudes (numpy's BLAS sums with fused multiply-adds in its own blocking: a plain loop differs)."""
import numpy as np
import pytest

from flightstack.grasp.numpy_gemv import matvec, matvec_t


@pytest.mark.parametrize("shape", [(3, 3), (6, 3), (6, 4), (6, 6), (6, 8), (4, 6)])
def test_matvec_and_its_transpose_are_numpys_matmul_bit_for_bit(shape):
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    y, yt = np.empty(shape[0]), np.empty(shape[1])
    differs_from_a_loop = 0
    for _ in range(3000):
        A = rng.normal(size=shape) * 10.0 ** rng.uniform(-4, 4)
        x = rng.normal(size=shape[1]) * 10.0 ** rng.uniform(-4, 4)
        xt = rng.normal(size=shape[0])
        matvec(A, x, y)
        matvec_t(A, xt, yt)
        assert (A @ x).tobytes() == y.tobytes()
        assert (A.T @ xt).tobytes() == yt.tobytes()
        differs_from_a_loop += any(sum(float(A[i, j]) * float(x[j]) for j in range(shape[1])) != y[i]
                                   for i in range(shape[0]))
    assert shape[1] < 4 or differs_from_a_loop > 0   # the product is not a plain sum (what the test guards)
