import os
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / "build" / "numba-cache"))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MAVLINK20", "1")
