"""DRAGON onboard flight stack: model, estimation, control, allocation, commander, loop, MAVLink link."""
import os as _os
from pathlib import Path as _Path

# Numba's on-disk cache lives in the repo's ignored build folder so repeated runs reuse compiled kernels.
_cache = _Path(__file__).resolve().parents[1] / "build" / "numba-cache"
if "NUMBA_CACHE_DIR" not in _os.environ:
    try:
        _cache.mkdir(parents=True, exist_ok=True)
        _os.environ["NUMBA_CACHE_DIR"] = str(_cache)
    except OSError:  # read-only install: fall back to the user's cache
        _os.environ["NUMBA_CACHE_DIR"] = str(_Path.home() / ".cache" / "dragon" / "numba")
