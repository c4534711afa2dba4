"""Imported only by a precompile worker in tests/test_kernels_manifest.py: the worker dies at once, as a crash of the
compiler would end it (never imported by the test process itself)."""
import os

os._exit(3)
