"""DRAGON onboard flight stack: model, estimation, control, allocation, commander, loop, MAVLink link."""
from params.kernel_cache import configure_numba_cache as _configure_numba_cache

# Numba's on-disk cache lives in the repo's ignored build folder so repeated runs reuse compiled kernels, in a
# folder per version of the kernel sources (numba itself would reuse a kernel whose callees changed)
_configure_numba_cache()
