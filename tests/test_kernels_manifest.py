"""tools/kernels.py: the numba signatures `make test` compiles ahead, in parallel, into NUMBA_CACHE_DIR.

The oracle is numba's own cache: after `precompile`, a fresh process finds the entry's machine code there (its
index holds the signature) without compiling; a stale entry (unknown kernel, other argument types, garbage) is
counted and skipped, never an error; the committed manifest names only kernels the code has."""
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core import types

from tools import kernels

ROOT = Path(__file__).resolve().parents[1]
F64_1D = types.Array(types.float64, 1, "C")


def _run(args, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    return subprocess.run([sys.executable, "-m", "tools.kernels", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


def _cache_holds(cache_dir, module, name, sig) -> bool:
    """Whether numba's cache index in `cache_dir` holds `sig` for module.name (asked in a fresh process)."""
    code = ("import base64, pickle, importlib, sys\n"
            f"d = getattr(importlib.import_module({module!r}), {name!r})\n"
            f"sig = pickle.loads(base64.b64decode({kernels.encode_signature(sig)!r}))\n"
            "print(sig in [k[0] for k in d._cache._cache_file._load_index()])\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip() == "True"


def test_precompile_fills_the_cache_and_skips_stale_entries(tmp_path):
    # hal.servo._counts_kernel: a small kernel (under a second to compile), with the signature the HAL calls it with
    sig = (F64_1D,) * 7 + (types.Array(types.int64, 1, "C"), types.Array(types.boolean, 1, "C"))
    manifest = tmp_path / "manifest.txt"
    manifest.write_text(kernels.HEADER + "\n".join([
        f"hal.servo\t_counts_kernel\t{kernels.encode_signature(sig)}\treadable",
        f"hal.servo\tno_such_kernel\t{kernels.encode_signature(sig)}\tx",           # renamed away
        f"hal.no_such_module\tk\t{kernels.encode_signature(sig)}\tx",               # moved away
        "hal.servo\t_counts_kernel\tnot-base64!\tx",                                   # garbage
        "a line that is not an entry",
        f"hal.servo\t_counts_kernel\t{kernels.encode_signature((types.unicode_type,))}\tx",   # other types
    ]) + "\n", encoding="utf-8")
    cache = tmp_path / "cache"
    assert not _cache_holds(cache, "hal.servo", "_counts_kernel", sig)
    r = _run(["precompile", "--manifest", str(manifest), "--jobs", "2"], cache)
    assert r.returncode == 0, r.stderr
    assert "1 of 5 signatures compiled or found in the cache, 4 stale, 2 processes" in r.stdout
    assert _cache_holds(cache, "hal.servo", "_counts_kernel", sig)
    r = _run(["precompile", "--manifest", str(manifest), "--jobs", "1"], cache)    # again: found, not compiled
    assert r.returncode == 0 and "1 of 5 signatures" in r.stdout


def test_a_bad_jobs_count_is_refused_and_a_missing_manifest_is_empty(tmp_path):
    r = _run(["precompile", "--jobs", "0"], tmp_path)
    assert r.returncode == 2 and "--jobs 0; allowed: >= 1" in r.stderr
    r = _run(["precompile", "--manifest", str(tmp_path / "none.txt")], tmp_path)
    assert r.returncode == 0 and "0 of 0 signatures" in r.stdout


def test_signatures_round_trip_and_literals_are_left_to_their_callers():
    sig = (F64_1D, types.float64, types.boolean, types.UniTuple(types.float64, 4))
    assert kernels.decode_signature(kernels.encode_signature(sig)) == sig
    assert kernels._precompilable(sig)
    assert not kernels._precompilable((F64_1D, types.IntegerLiteral(3)))
    assert kernels._precompilable((F64_1D, types.Omitted(None)))     # a Python call omitting a default
    with pytest.raises(ValueError):
        kernels.decode_signature(kernels.encode_signature(sig).replace("A", "!"))
    import base64
    with pytest.raises(ValueError):
        kernels.decode_signature(base64.b64encode(pickle.dumps([1, 2])).decode())


def test_the_committed_manifest_names_kernels_the_code_has():
    by_module, after = kernels.read_manifest()
    assert sum(map(len, by_module.values())) >= 150          # the suite's kernels, not an empty file
    known = {(m, n) for m, n, _ in kernels.dispatchers()}
    missing = [(m, n) for m, entries in by_module.items() for n, _ in entries if (m, n) not in known]
    assert missing == [], f"stale entries (rewrite with `python -m tools.kernels manifest`): {missing}"
    for m, entries in by_module.items():
        for _, text in entries:
            assert kernels._precompilable(kernels.decode_signature(text))
    assert set(after) <= set(by_module) and all(deps <= set(by_module) for deps in after.values())


def test_rewriting_the_manifest_adds_the_caches_entries_to_the_files(tmp_path):
    """`manifest` keeps the file's entries that still name a kernel (a cache from part of the suite does not shrink
    the list), drops those naming none, adds the cache's, each signature once; `--fresh` keeps the cache's only."""
    path = tmp_path / "m.txt"
    odd = (types.unicode_type,)                        # a signature no run compiled: in no cache
    path.write_text(kernels.HEADER + f"hal.servo\t_counts_kernel\t{kernels.encode_signature(odd)}\tkept\n"
                    f"hal.servo\tgone_kernel\t{kernels.encode_signature(odd)}\tdropped\n", encoding="utf-8")
    n = kernels.write_manifest(path)
    by_module, _ = kernels.read_manifest(path)
    servo = [kernels.decode_signature(t) for name, t in by_module["hal.servo"] if name == "_counts_kernel"]
    assert odd in servo and "gone_kernel" not in {name for name, _ in by_module["hal.servo"]}
    assert kernels.write_manifest(path) == n                 # again: nothing doubled
    kernels.write_manifest(path, merge=False)
    by_module, _ = kernels.read_manifest(path)
    assert odd not in [kernels.decode_signature(t) for _, t in by_module.get("hal.servo", [])]


def test_a_worker_that_dies_leaves_its_kernels_to_their_first_call(tmp_path):
    """A compiling process that dies (a crash in the compiler, an OOM kill) does not fail `make test`: the modules it
    and the pool still had are counted as left to their first call, the others are compiled, exit 0."""
    sig = (F64_1D,) * 7 + (types.Array(types.int64, 1, "C"), types.Array(types.boolean, 1, "C"))
    manifest = tmp_path / "manifest.txt"
    manifest.write_text(kernels.HEADER +
                        f"tests.kernels_crash_helper\tk\t{kernels.encode_signature(sig)}\tx\n"
                        f"tests.kernels_crash_helper\tk2\t{kernels.encode_signature(sig)}\tx\n"
                        f"hal.servo\t_counts_kernel\t{kernels.encode_signature(sig)}\tx\n", encoding="utf-8")
    r = _run(["precompile", "--manifest", str(manifest), "--jobs", "2"], tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    assert "signatures are left to their first call" in r.stderr
    assert "of 3 signatures" in r.stdout
