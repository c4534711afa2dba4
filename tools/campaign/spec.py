"""Campaign specs: a YAML file that names many SITL flights, expanded into resolved runs with stable keys.

    name: hover-robustness
    scenarios: [hover, transform]          # dragon sitl --scenario
    methods: [proposed, conventional]      # dragon sitl --method
    seeds: {start: 0, count: 10}           # or a list [0, 3, 7], or "0..9" (inclusive)
    duration: {hover: 5, transform: 5}     # optional --duration, one number or per scenario
    robot: params/robots/dragon_quad.yaml  # optional, the flight stack's description (--robot)
    sim_robot: null                        # optional, the simulated one (--sim-robot)
    params: null                           # optional flight parameter file (--params)
    profile: realistic                     # --profile
    world: {wind: "1.5:90", mocap-latency: 0.02}      # fixed world options (dragon sitl's names, no dashes)
    set: {POS_KP_Z: 3.0}                   # fixed flight parameters
    grid: {POS_KP_X: [3.0, 4.0], mass-error: [0.0, 0.1]}    # cartesian product (parameters or world options)
    distributions: {mass-error: {uniform: [-0.1, 0.1]}, POS_KD_Z: {normal: [2.8, 0.3]}}   # one draw per run
    group_by: [scenario, method]           # optional; default: scenario, method and every grid key
    timeout_s: 900                         # wall-clock limit of one flight
    retries: 2                             # a run whose worker died is run again this many times at most

Names in UPPER case are flight parameters (checked against the registry; a grid value outside its bounds is refused,
a distribution's draw is clipped to them); lower-case names are `dragon sitl` world options. A distribution draw is
a function of the run's seed and the key's name only, so the same spec always gives the same runs.
A run's key hashes its resolved settings and the code version (a digest of the flight code's git trees and its
uncommitted changes, FLIGHT_CODE), so a resumed campaign reruns nothing that finished with the same code.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import subprocess
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from params.yaml_load import safe_load as yaml_safe_load
from tools.sitl.runner import BRIDGE_FAULTS

SPEC_KEYS = {"name", "scenarios", "methods", "seeds", "duration", "robot", "sim_robot", "params", "profile",
             "world", "set", "grid", "distributions", "group_by", "timeout_s", "retries", "description"}
METHODS = ("proposed", "conventional")
# world options a spec may set: dragon sitl's (the bridge's fault options, as the runner passes them through);
# each distinct world of a spec is checked as `dragon sitl` checks it before any process starts (check_runs)
WORLD_SCALARS = {"wind", "scene"} | {name for name, repeatable in BRIDGE_FAULTS.items() if not repeatable}
WORLD_LISTS = {name for name, repeatable in BRIDGE_FAULTS.items() if repeatable}
DISTRIBUTIONS = ("uniform", "normal", "choice")
DEFAULT_TIMEOUT_S = 900.0
DEFAULT_RETRIES = 2
SEED_MAX = 2 ** 32 - 1


class SpecError(ValueError):
    """A campaign spec that cannot be run (the message names the file, key and value)."""


@dataclass(frozen=True)
class Run:
    """One resolved flight: everything `dragon sitl` is given, plus the group it is compared in."""
    scenario: str
    method: str
    seed: int
    duration: float | None
    profile: str
    robot: str | None
    sim_robot: str | None
    params: str | None
    sets: tuple[tuple[str, float], ...]          # flight parameters (sorted by name)
    world: tuple[tuple[str, object], ...]        # world options (sorted by name)
    variables: tuple[tuple[str, object], ...]    # the grid's and distributions' values of this run (for the table)
    group: str
    key: str = ""

    def sitl_argv(self, report: str, log: str | None = None) -> list[str]:
        """The `dragon sitl` arguments of this run."""
        argv = ["sitl", "--scenario", self.scenario, "--method", self.method, "--seed", str(self.seed),
                "--profile", self.profile, "--report", report, "--quiet"]
        argv += ["--duration", f"{self.duration:g}"] if self.duration is not None else []
        argv += ["--robot", self.robot] if self.robot else []
        argv += ["--sim-robot", self.sim_robot] if self.sim_robot else []
        argv += ["--params", self.params] if self.params else []
        argv += ["--log", log] if log else []
        for name, value in self.sets:
            argv += ["--set", f"{name}={value!r}"]
        for name, value in self.world:
            for v in (value if isinstance(value, (list, tuple)) else [value]):
                argv += [f"--{name}", str(v)]
        return argv

    def as_dict(self) -> dict:
        d = asdict(self)
        d["sets"] = dict(self.sets)
        d["world"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.world}
        d["variables"] = dict(self.variables)
        return d


@dataclass
class Spec:
    name: str
    runs: list[Run]
    timeout_s: float
    retries: int
    grid_keys: list[str]
    source: str
    raw: dict = field(default_factory=dict)


# what a flight runs: a change anywhere here gives every run a new key (a change elsewhere, e.g. to the campaign
# tools themselves, reruns nothing)
# (example campaign specs under params/ are not flight code: adding one must not rerun a campaign)
FLIGHT_CODE = ("flightstack", "hal", "sim_bridge", "params", "tools/sitl", "tools/cmd_sitl.py", "tools/cmd_fly.py",
               "tools/cmd_sim.py", "tools/lifecycle.py")
NOT_FLIGHT_CODE = "params/campaigns/"


def code_version(root: Path | None = None) -> str:
    """A digest of the flight code: the committed git trees of FLIGHT_CODE plus any uncommitted change to them
    ('git-<digest>'); the package version when the code is not in a git work tree."""
    root = root or Path(__file__).resolve().parents[2]
    try:
        git = ["git", "-C", str(root)]
        tree = subprocess.run([*git, "ls-tree", "-r", "HEAD", "--", *FLIGHT_CODE], capture_output=True, timeout=10,
                              check=True).stdout
        tree = b"\n".join(line for line in tree.splitlines()
                          if not line.split(b"\t", 1)[-1].startswith(NOT_FLIGHT_CODE.encode()))
        diff = subprocess.run([*git, "diff", "HEAD", "--", *FLIGHT_CODE, f":(exclude){NOT_FLIGHT_CODE}"],
                              capture_output=True, timeout=30, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        from importlib.metadata import PackageNotFoundError, version
        try:
            return "dragon-flightstack " + version("dragon-flightstack")
        except PackageNotFoundError:
            return "unknown"
    return "git-" + hashlib.sha256(tree + b"\0" + diff).hexdigest()[:16]


def run_key(run: Run, version: str) -> str:
    """A stable 16-hex-digit hash of the run's resolved settings and the code version."""
    d = run.as_dict()
    d.pop("key", None)
    d.pop("group", None)           # grouping is presentation, not the flight
    blob = json.dumps({"run": d, "code": version}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _seeds(value, where: str) -> list[int]:
    if isinstance(value, int) and not isinstance(value, bool):
        seeds = [value]
    elif isinstance(value, str) and ".." in value:
        a, _, b = value.partition("..")
        try:
            seeds = list(range(int(a), int(b) + 1))
        except ValueError:
            raise SpecError(f"{where}: seeds '{value}': expected 'FIRST..LAST' with whole numbers") from None
    elif isinstance(value, dict):
        if set(value) - {"start", "count"} or "count" not in value:
            raise SpecError(f"{where}: seeds {value}: expected {{start: N, count: M}}")
        start, count = value.get("start", 0), value["count"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (start, count)) or count < 1:
            raise SpecError(f"{where}: seeds {value}: start and count must be whole numbers, count >= 1")
        seeds = list(range(start, start + count))
    elif isinstance(value, list):
        seeds = value
    else:
        raise SpecError(f"{where}: seeds {value!r}: expected a list, 'FIRST..LAST' or {{start, count}}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= SEED_MAX:
            raise SpecError(f"{where}: seed {s!r} must be a whole number in 0..{SEED_MAX}")
    if not seeds:
        raise SpecError(f"{where}: seeds: empty")
    if len(set(seeds)) != len(seeds):
        raise SpecError(f"{where}: seeds: duplicates in {seeds}")
    return seeds


def _registry():
    from flightstack.parameters import ParameterRegistry
    return ParameterRegistry()


def check_parameter(registry, name: str, value, where: str) -> float:
    """The value as the registry would store it; SpecError naming the allowed range if it would refuse it."""
    if name not in registry:
        raise SpecError(f"{where}: unknown flight parameter '{name}'")
    problem = registry.check(name, value)
    if problem:
        raise SpecError(f"{where}: {problem}")
    return float(value)


def _check_key(name: str, where: str) -> None:
    if not isinstance(name, str) or not name:
        raise SpecError(f"{where}: key {name!r} is not a name")
    if name.isupper() or name.replace("_", "").isupper():
        return
    if name not in WORLD_SCALARS | WORLD_LISTS:
        raise SpecError(f"{where}: '{name}' is neither a flight parameter (UPPER case) nor a world option "
                        f"({', '.join(sorted(WORLD_SCALARS | WORLD_LISTS))})")


def _draw(dist, name: str, seed: int, where: str):
    """One draw of the distribution for this run: a function of (seed, name) only."""
    if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
        raise SpecError(f"{where}: {name}: expected one of {{uniform: [LOW, HIGH]}}, {{normal: [MEAN, STD]}}, "
                        f"{{choice: [A, B, ...]}}, got {dist!r}")
    kind, args = next(iter(dist.items()))
    if not isinstance(args, list) or not args:
        raise SpecError(f"{where}: {name}: {kind} needs a list of arguments, got {args!r}")
    digest = hashlib.sha256(f"{name}:{seed}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
        raise SpecError(f"{where}: {name}: {kind} needs two numbers, got {args!r}")
    a, b = float(args[0]), float(args[1])
    if kind == "uniform":
        if not a <= b:
            raise SpecError(f"{where}: {name}: uniform [{a}, {b}]: LOW must not exceed HIGH")
        return round(float(rng.uniform(a, b)), 6)
    if not b >= 0:
        raise SpecError(f"{where}: {name}: normal std {b} must not be negative")
    return round(float(rng.normal(a, b)), 6)


def _mapping(raw: dict, key: str, where: str) -> dict:
    value = raw.get(key) or {}
    if not isinstance(value, dict):
        raise SpecError(f"{where}: '{key}' must be a mapping, got {type(value).__name__}")
    for name in value:
        _check_key(name, f"{where}: {key}")
    return value


def parse_spec(raw: dict, source: str = "<spec>", version: str | None = None) -> Spec:
    """Validate a spec mapping and expand it into runs (each with its key)."""
    from tools.sitl.scenarios import SCENARIOS
    where = source
    if not isinstance(raw, dict):
        raise SpecError(f"{where}: expected a mapping at the top level")
    unknown = set(raw) - SPEC_KEYS
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(SPEC_KEYS))}")
    name = str(raw.get("name") or Path(source).stem)
    scenarios = raw.get("scenarios")
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    if not scenarios or not isinstance(scenarios, list):
        raise SpecError(f"{where}: 'scenarios' must name at least one scenario")
    for s in scenarios:
        if s not in SCENARIOS:
            raise SpecError(f"{where}: unknown scenario '{s}'; known: {', '.join(SCENARIOS)}")
    methods = raw.get("methods", ["proposed"])
    methods = [methods] if isinstance(methods, str) else methods
    if not methods or not isinstance(methods, list) or any(m not in METHODS for m in methods):
        raise SpecError(f"{where}: methods {methods!r}: each must be one of {', '.join(METHODS)}")
    seeds = _seeds(raw.get("seeds", [0]), where)
    duration = raw.get("duration")
    durations = {}
    for s in scenarios:
        d = duration.get(s) if isinstance(duration, dict) else duration
        if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0):
            raise SpecError(f"{where}: duration {d!r} of '{s}' must be a positive number of seconds")
        durations[s] = None if d is None else float(d)
    profile = str(raw.get("profile", "realistic"))
    for k in ("robot", "sim_robot", "params"):
        if raw.get(k) is not None and not Path(raw[k]).is_file():
            raise SpecError(f"{where}: {k} '{raw[k]}': no such file")
    registry = _registry()
    world = _mapping(raw, "world", where)
    sets = _mapping(raw, "set", where)
    grid = _mapping(raw, "grid", where)
    dists = _mapping(raw, "distributions", where)
    for k, v in sets.items():
        if not k.isupper():
            raise SpecError(f"{where}: set: '{k}' is not a flight parameter (world options go under 'world')")
        check_parameter(registry, k, v, f"{where}: set")
    for k in world:
        if k.isupper():
            raise SpecError(f"{where}: world: '{k}' is a flight parameter (it goes under 'set')")
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"{where}: grid: {k}: expected a non-empty list of values")
        if k.isupper():
            for v in values:
                check_parameter(registry, k, v, f"{where}: grid")
    overlap = (set(grid) & set(dists)) | ((set(grid) | set(dists)) & (set(sets) | set(world)))
    if overlap:
        raise SpecError(f"{where}: {', '.join(sorted(overlap))} set in more than one of set/world/grid/distributions")
    grid_keys = list(grid)
    group_by = raw.get("group_by", ["scenario", "method", *grid_keys])
    if not isinstance(group_by, list) or any(g not in ("scenario", "method", *grid_keys, *dists) for g in group_by):
        raise SpecError(f"{where}: group_by {group_by!r}: each must be scenario, method or a grid/distribution key")
    timeout_s = raw.get("timeout_s", DEFAULT_TIMEOUT_S)
    retries = raw.get("retries", DEFAULT_RETRIES)
    if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not timeout_s > 0:
        raise SpecError(f"{where}: timeout_s {timeout_s!r} must be a positive number of seconds")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise SpecError(f"{where}: retries {retries!r} must be a whole number >= 0")

    version = version if version is not None else code_version()
    runs = []
    combos = list(itertools.product(*grid.values())) if grid else [()]
    for scenario, method, combo, seed in itertools.product(scenarios, methods, combos, seeds):
        variables = dict(zip(grid_keys, combo))
        for k, dist in dists.items():
            v = _draw(dist, k, seed, f"{where}: distributions")
            if k.isupper():
                d = registry.definition(k)
                v = float(min(max(v, d.min), d.max))      # a draw never leaves the registry's bounds
            variables[k] = v
        run_sets = {k: float(v) for k, v in sets.items()}
        run_world = dict(world)
        for k, v in variables.items():
            (run_sets if k.isupper() else run_world)[k] = v
        fields = {"scenario": scenario, "method": method, **variables}
        group = " ".join(f"{g}={fields[g]}" if g not in ("scenario", "method") else str(fields[g])
                         for g in group_by)
        run = Run(scenario=scenario, method=method, seed=seed, duration=durations[scenario], profile=profile,
                  robot=raw.get("robot"), sim_robot=raw.get("sim_robot"), params=raw.get("params"),
                  sets=tuple(sorted(run_sets.items())),
                  world=tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in run_world.items())),
                  variables=tuple(variables.items()), group=group or "all")
        runs.append(Run(**{**run.__dict__, "key": run_key(run, version)}))
    check_runs(runs, where)
    return Spec(name=name, runs=runs, timeout_s=float(timeout_s), retries=retries, grid_keys=grid_keys,
                source=source, raw=raw)


def sitl_options(run: Run):
    """The `dragon sitl` options of a run (tools.sitl.runner.SitlOptions), as the command line builds them."""
    from tools.sitl.runner import METHOD_SETS, SitlOptions
    if run.method not in METHOD_SETS:
        raise SpecError(f"method '{run.method}' is not one of {', '.join(METHOD_SETS)}")
    world = dict(run.world)
    # as the command line gives them: only the options set
    faults = {name: list(world[name]) if repeatable else world[name]
              for name, repeatable in BRIDGE_FAULTS.items() if world.get(name) not in (None, [], ())}
    return SitlOptions(scenario=run.scenario, duration=run.duration, method=run.method, robot=run.robot,
                       params=run.params, sets=[f"{k}={v!r}" for k, v in run.sets], seed=run.seed,
                       scene=str(world.get("scene", "empty")), profile=run.profile,
                       wind=None if world.get("wind") is None else str(world["wind"]), sim_robot=run.sim_robot,
                       faults=faults)


def check_runs(runs: list[Run], where: str) -> None:
    """Refuse, before any flight, a run that `dragon sitl` would refuse before starting its processes (a world
    option's value: a wind that does not parse, a turbulence without wind, a fault out of range, an event the
    scene cannot take; the parameter file and settings): SpecError naming the run's settings. Without this every
    run of the campaign would fly nothing and be recorded as an error. Each distinct world is checked whole once
    (it may cost a MuJoCo model), each further combination of parameter file and settings by its registry."""
    from tools.cmd_fly import build_registry
    from tools.errors import CommandError
    from tools.sitl.runner import SitlError, check_flight, flight_sets
    from tools.sitl.scenarios import SCENARIOS
    worlds: set = set()
    settings: set = set()
    for run in runs:
        world = (run.scenario, run.robot, run.sim_robot, run.profile, run.world)
        setting = (run.scenario, run.method, run.params, run.sets)
        if world in worlds and setting in settings:
            continue
        try:
            opt = sitl_options(run)
            if world not in worlds:
                check_flight(opt)
            else:
                build_registry(opt.params, flight_sets(SCENARIOS[opt.scenario], opt))
            worlds.add(world)
            settings.add(setting)
        except (CommandError, SitlError, ValueError) as e:
            shown = ", ".join(f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in run.world) or "none"
            raise SpecError(f"{where}: the run {run.scenario}/{run.method}/seed {run.seed} (world: {shown}; "
                            f"profile {run.profile}) would be refused: {e}") from None


def load_spec(path: str | Path, version: str | None = None) -> Spec:
    """Read and expand a spec file; SpecError (file, key, value) on anything wrong."""
    path = Path(path)
    return parse_spec(read_yaml(path), str(path), version)


def read_yaml(path: Path):
    """A spec file's YAML; SpecError naming the file when it cannot be read or parsed."""
    try:
        return yaml_safe_load(path.read_text())
    except OSError as e:
        raise SpecError(f"{path}: cannot read: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise SpecError(f"{path}: not valid YAML: {e}") from None
