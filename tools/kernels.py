"""The numba kernels compiled ahead, on every core: `python -m tools.kernels precompile` (run by `make test`).

Every kernel here is `@njit(cache=True)`: numba compiles it on its first call, for the argument types of that call,
and keeps the machine code in NUMBA_CACHE_DIR (the Makefile's build/numba-cache). A fresh clone has no cache, so the
first run of the suite compiled every kernel one after another in whichever test called it first (CI on a clean
clone: the suite's first SITL flight alone spent ~3 min compiling, on one core). The manifest
(tools/kernel_manifest.txt) lists the signatures the suite compiles, by module and kernel; `precompile` compiles
them in `--jobs` processes at once (default: the CPUs this process may use), each taking whole modules from a
queue, largest first, so a kernel's callees are compiled once per process. Everything it compiles lands in the same
cache the tests then read.

An entry the code no longer matches (a kernel renamed or moved, a signature the kernel no longer accepts) is skipped
and counted: that kernel compiles on its first call as it always did; a signature it still accepts but no caller
uses compiles for nothing. A stale manifest costs time, never a result.
`python -m tools.kernels manifest` adds the current cache's signatures to the list (after a run of the suite;
`--fresh`: the cache's alone).

Signatures with a literal argument are left out: they are the specialisations numba makes of a callee for a
caller's constants, compiled with that caller.
"""
from __future__ import annotations

import argparse
import base64
import importlib
import os
import pickle
import pkgutil
import sys
import time
import types
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

PACKAGES = ("params", "flightstack", "hal", "sim_bridge", "tools")
MANIFEST = Path(__file__).with_name("kernel_manifest.txt")
HEADER = ("# numba signatures compiled ahead by `python -m tools.kernels precompile` (make test); extended by\n"
          "# `python -m tools.kernels manifest` from a warm cache. module<TAB>kernel<TAB>signature (pickled numba "
          "types, base64)<TAB>readable form\n")


def _modules():
    """Every module of our packages, imported (a module that fails to import is skipped: not ours to judge here)."""
    for pkg_name in PACKAGES:
        try:
            pkg = importlib.import_module(pkg_name)
        except Exception:      # noqa: BLE001 - any import failure: the kernels there compile on first use
            continue
        yield pkg
        for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
            if info.name == __name__ or info.name.endswith("__main__"):
                continue
            try:
                yield importlib.import_module(info.name)
            except Exception:  # noqa: BLE001
                continue


def dispatchers() -> list[tuple[str, str, object]]:
    """(module, attribute, dispatcher) of every cached njit kernel at module level, each dispatcher once (under the
    module that defines its Python function where it is bound there too, else the first module binding it)."""
    from numba.core.dispatcher import Dispatcher
    found: dict[int, tuple[str, str, object]] = {}
    for mod in _modules():
        for name, obj in list(vars(mod).items()):
            if not isinstance(obj, Dispatcher) or getattr(obj, "_cache", None) is None:
                continue
            if not hasattr(obj._cache, "_cache_file"):      # cache=False: a NullCache
                continue
            home = getattr(obj.py_func, "__module__", None) == mod.__name__
            if id(obj) not in found or home:
                found[id(obj)] = (mod.__name__, name, obj)
    return sorted(found.values(), key=lambda e: (e[0], e[1]))


def _precompilable(sig) -> bool:
    """False for a signature with a literal argument: a callee's specialisation for a caller's constant, compiled
    with that caller (a call from Python passes no literals). An omitted default is kept: Python calls omit them too
    (the transform check's allocate(..., phi_guess omitted) compiled for 15 s in the first `make sitl` flight)."""
    from numba.core import types as nbtypes
    return not any(isinstance(t, nbtypes.Literal) for t in sig)


def cached_signatures(dispatcher) -> list[tuple]:
    """The argument-type tuples the cache holds for `dispatcher` (for its current source)."""
    try:
        index = dispatcher._cache._cache_file._load_index()
    except Exception:          # noqa: BLE001 - an unreadable index is an empty one
        return []
    return [key[0] for key in index if isinstance(key, tuple) and key and isinstance(key[0], tuple)]


def encode_signature(sig: tuple) -> str:
    return base64.b64encode(pickle.dumps(sig, protocol=4)).decode("ascii")


def decode_signature(text: str) -> tuple:
    sig = pickle.loads(base64.b64decode(text.encode("ascii"), validate=True))
    if not isinstance(sig, tuple):
        raise ValueError("a signature is a tuple of numba types")
    return sig


def manifest_lines(keep: list[str] = ()) -> list[str]:
    """The manifest's lines: an `@after` line per module naming the modules whose kernels its kernels call (they
    are compiled first, so two processes do not compile the same callee at once), then the entries: the cache's,
    and those of `keep` (earlier entry lines) that still name a kernel of the code."""
    from numba.core.dispatcher import Dispatcher
    found = dispatchers()
    home = {id(d): m for m, _, d in found}
    known = {(m, n) for m, n, _ in found}
    by_key: dict[tuple, str] = {}         # (module, kernel, signature) -> line: pickles of equal types may differ
    for line in keep:
        module, name, text = line.split("\t")[:3]
        try:
            sig = decode_signature(text)
        except Exception:      # noqa: BLE001 - an entry that no longer decodes is dropped
            continue
        if (module, name) in known and _precompilable(sig):
            by_key.setdefault((module, name, sig), line)
    for module, name, disp in found:
        for sig in cached_signatures(disp):
            if _precompilable(sig) and (module, name, sig) not in by_key:
                readable = ", ".join(map(str, sig)).replace("\t", " ").replace("\n", " ")
                by_key[(module, name, sig)] = f"{module}\t{name}\t{encode_signature(sig)}\t{readable}"
    entries = list(by_key.values())
    listed = {line.split("\t", 1)[0] for line in entries}
    after = []
    for module in sorted(listed):
        mod = sys.modules[module]
        # kernels bound by name, and kernel modules imported whole (`import two_stage as ts`: ts.kernel(...))
        deps = {home.get(id(v)) for v in vars(mod).values() if isinstance(v, Dispatcher)}
        deps |= {v.__name__ for v in vars(mod).values() if isinstance(v, types.ModuleType)}
        deps -= {module, None}
        deps &= listed
        if deps:
            after.append(f"@after\t{module}\t{' '.join(sorted(deps))}")
    return after + sorted(entries)


def write_manifest(path: Path = MANIFEST, merge: bool = True) -> int:
    """Write the manifest from the cache; with `merge` the entries already in `path` that still name a kernel of
    the code stay (a cache from part of the suite adds to the list, it does not shrink it)."""
    keep = []
    if merge:
        try:
            keep = [line for line in Path(path).read_text(encoding="utf-8").splitlines()
                    if line and not line.startswith(("#", "@")) and len(line.split("\t")) >= 3]
        except OSError:
            keep = []
    lines = manifest_lines(keep)
    Path(path).write_text(HEADER + "".join(line + "\n" for line in lines), encoding="utf-8")
    return sum(1 for line in lines if not line.startswith("@"))


def read_manifest(path: Path = MANIFEST) -> tuple[dict[str, list[tuple[str, str]]], dict[str, set[str]]]:
    """({module: [(kernel, encoded signature), ...]}, {module: modules to compile before it}); lines that are
    neither (comments, blanks, malformed) are left out."""
    by_module: dict[str, list[tuple[str, str]]] = {}
    after: dict[str, set[str]] = {}
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError:
        return {}, {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        parts = line.split("\t")
        if parts[0] == "@after":
            if len(parts) >= 3 and parts[1]:
                after[parts[1]] = set(parts[2].split())
            continue
        if len(parts) < 3 or not parts[0] or not parts[1] or not parts[2]:
            continue
        by_module.setdefault(parts[0], []).append((parts[1], parts[2]))
    return by_module, after


def compile_module(module: str, entries: list[tuple[str, str]]) -> tuple[str, int, int, float]:
    """Compile (or load from the cache) one module's entries in this process: (module, compiled or loaded,
    skipped, seconds)."""
    from numba.core.dispatcher import Dispatcher
    t0 = time.monotonic()
    try:
        mod = importlib.import_module(module)
    except Exception:          # noqa: BLE001 - a module gone or broken: its entries are stale
        return module, 0, len(entries), time.monotonic() - t0
    done = skipped = 0
    for name, text in entries:
        disp = getattr(mod, name, None)
        try:
            if not isinstance(disp, Dispatcher):
                raise LookupError(name)
            disp.compile(decode_signature(text))
            done += 1
        except Exception:      # noqa: BLE001 - stale (retyped, renamed) or unpicklable: compiled on first use
            skipped += 1
    return module, done, skipped, time.monotonic() - t0


def precompile(path: Path = MANIFEST, jobs: int | None = None, report=None) -> dict:
    """Compile the manifest's entries in `jobs` processes, whole modules per task: a module once the modules it
    calls into are done, the one with the most entries first; `report(module, compiled, skipped, seconds)` after
    each module."""
    by_module, after = read_manifest(path)
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    jobs = max(1, jobs or usable)
    pending = set(by_module)
    t0 = time.monotonic()
    done = skipped = 0
    lost: set[str] = set()

    def next_ready(in_flight: set[str]) -> str | None:
        ready = [m for m in pending if not (after.get(m, set()) & (pending | in_flight))]
        if not ready and not in_flight and pending:   # a cycle: break it by size
            ready = list(pending)
        return min(ready, key=lambda m: (-len(by_module[m]), m)) if ready else None

    def take(r) -> None:
        nonlocal done, skipped
        done, skipped = done + r[1], skipped + r[2]
        if report is not None:
            report(*r)

    if jobs == 1 or len(pending) <= 1:
        while pending:
            m = next_ready(set())
            pending.discard(m)
            take(compile_module(m, by_module[m]))
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            running: dict = {}
            while pending or running:
                while len(running) < jobs:
                    m = next_ready(set(running.values()))
                    if m is None:
                        break
                    pending.discard(m)
                    running[pool.submit(compile_module, m, by_module[m])] = m
                finished_now, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in finished_now:
                    m = running.pop(fut)
                    try:
                        take(fut.result())
                    except BrokenProcessPool:
                        # a worker died (a crash in the compiler, killed): what is left compiles on first use
                        lost.update([m, *running.values(), *pending])
                        pending.clear()
                        running.clear()
                        break
    left = sum(len(by_module[m]) for m in lost)
    return {"entries": done + skipped + left, "compiled_or_cached": done, "skipped": skipped, "jobs": jobs,
            "not_compiled": left, "seconds": round(time.monotonic() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.kernels", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    pc = sub.add_parser("precompile", help="compile the manifest's kernels into NUMBA_CACHE_DIR, in parallel")
    pc.add_argument("--jobs", type=int, default=None, help="processes (default: the usable CPUs)")
    pc.add_argument("--manifest", default=str(MANIFEST))
    pc.add_argument("--verbose", action="store_true", help="each module's signatures and time")
    mf = sub.add_parser("manifest", help="add the current cache's signatures to the manifest")
    mf.add_argument("--out", default=str(MANIFEST))
    mf.add_argument("--fresh", action="store_true", help="only the cache's signatures (default: added to the file's)")
    args = ap.parse_args(argv)
    if args.what == "precompile":
        if args.jobs is not None and args.jobs < 1:
            ap.error(f"--jobs {args.jobs}; allowed: >= 1")
        def report(module, done, skipped, seconds):
            print(f"  {module}: {done} compiled or cached, {skipped} stale, {seconds:.1f} s", flush=True)
        r = precompile(Path(args.manifest), args.jobs, report if args.verbose else None)
        print(f"kernels: {r['compiled_or_cached']} of {r['entries']} signatures compiled or found in the cache, "
              f"{r['skipped']} stale, {r['jobs']} processes, {r['seconds']} s")
        if r["not_compiled"]:
            # not an error for `make test`: those kernels compile on their first call, as without a manifest
            print(f"kernels: a compiling process died; {r['not_compiled']} signatures are left to their first "
                  f"call", file=sys.stderr)
        return 0
    n = write_manifest(Path(args.out), merge=not args.fresh)
    print(f"kernels: {n} signatures written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
