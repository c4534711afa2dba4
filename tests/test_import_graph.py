"""The import graph of our packages: no new import cycles (deferred imports inside functions count too: they
still make two modules that each need the other, and only the call order keeps them working), and the layering
of DESIGN.md (params imports none of the others, the simulator never the flight stack)."""
import ast
import functools
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("flightstack", "hal", "sim_bridge", "params", "tools")
GENERATED = {"params.mavlink.dragon"}  # mavgen's output (24k lines): imports pymavlink only
# cycles that were there before this test; remove an entry when its cycle is broken, never add one
KNOWN_CYCLES = {
    frozenset({"tools.cmd_fly", "tools.cmd_sim", "tools.sitl.options"}),
    frozenset({"tools.bench_hover", "tools.bench_sitl"}),
    frozenset({"tools.cmd_gcs", "tools.gcs.mission_cli"}),
}


def _modules() -> dict[str, tuple[Path, bool]]:
    mods = {}
    for pkg in PACKAGES:
        for path in (REPO / pkg).rglob("*.py"):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


@functools.cache
def import_graph() -> dict[str, set[str]]:
    """module -> the modules of ours it imports anywhere in its source (`from pkg import submodule` counts as the
    submodule); tools.cli's subcommand table (importlib) counts as imports."""
    mods = _modules()

    def ours(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, (path, is_pkg) in mods.items():
        package = name if is_pkg else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse("" if name in GENERATED else path.read_text())):
            if isinstance(node, ast.Import):
                deps.update(ours(a.name) for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")[:len(package.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                deps.update(ours(f"{target}.{a.name}") if f"{target}.{a.name}" in mods else ours(target)
                            for a in node.names)
        deps.discard(None)
        deps.discard(name)
        graph[name] = deps
    from tools.cli import COMMANDS
    graph["tools.cli"] |= set(COMMANDS.values())
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def test_cycle_finder_on_a_known_graph():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a", "e"}, "e": {"d"}, "f": set()}
    assert sorted(map(sorted, cycles(g))) == [["a", "b", "c"], ["d", "e"]]


def test_no_new_import_cycles():
    found = set(cycles(import_graph()))
    new = [sorted(c) for c in found - KNOWN_CYCLES]
    assert not new, f"import cycles: {new}"
    gone = [sorted(c) for c in KNOWN_CYCLES - found]
    assert not gone, f"cycles broken: remove them from KNOWN_CYCLES: {gone}"


def test_the_graph_sees_deferred_and_table_imports():
    graph = import_graph()
    assert "tools.cmd_log" in graph["tools.cli"]                       # the subcommand table
    assert "tools.log_read" in graph["tools.logs"]                     # a relative import
    assert "tools.sitl.options" in graph["tools.cmd_fly"]                # one inside a function


def test_layering():
    graph = import_graph()
    for name, deps in graph.items():
        if name.startswith("params"):
            assert all(d.startswith("params") for d in deps), (name, deps)
        if name.startswith("sim_bridge"):
            assert not any(d.startswith(("flightstack", "hal", "tools")) for d in deps), (name, deps)
        if name.startswith("hal"):
            assert not any(d.startswith(("flightstack", "sim_bridge", "tools")) for d in deps), (name, deps)
