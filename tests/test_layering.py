"""The floors of DESIGN.md section 1: no import from a lower floor to a higher one, no circle.

Every ``import`` counts, those inside functions too: a lazy import is still a dependency.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"platform": "hpsp.platform", "agents": "hpsp.agents", "training": "hpsp.training"}
# Module prefix -> floor; the longest matching prefix decides.
FLOORS = {
    "hpsp.platform": 0,  # the package itself (``from hpsp.platform import glsetup``)
    "hpsp.platform.glsetup": 0,
    "hpsp.platform.fileio": 0,
    "hpsp.platform.timebase": 0,
    "hpsp.assets": 0,
    "hpsp.platform.world": 1,
    "hpsp.platform.sim": 2,
    "hpsp.platform.env": 3,
    "hpsp.platform.video": 3,
    "hpsp.platform.vizdoom": 3,
    "hpsp.agents": 4,
    "hpsp.training": 5,
    # The command line: it builds specs from arguments, calls the jobs and prints; nothing
    # imports it.
    "hpsp.training.commands": 6,
    "hpsp.training.cli": 6,
}
COMMAND_LINE = ("hpsp.training.commands", "hpsp.training.cli")
# The contract every backend shares: plain data, nothing from the simulator or the world.
CONTRACT = ("hpsp.platform.env.spaces", "hpsp.platform.env.features")


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts[0] = FOLDERS[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def floor_of(module: str) -> int:
    best = max((p for p in FLOORS if module == p or module.startswith(p + ".")), key=len)
    return FLOORS[best]


def imports_of(path: Path, module: str) -> set[str]:
    """Every hpsp module ``path`` imports, wherever the import statement stands."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("hpsp")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            if name.startswith("hpsp"):
                # "from package import module" depends on that module, not the whole package.
                subs = {f"{name}.{a.name}" for a in node.names} & MODULES
                out |= subs or {name}
    return out


PATHS = {module_name(p): p for f in FOLDERS for p in sorted((ROOT / f).rglob("*.py"))}
MODULES = set(PATHS)


def graph() -> dict[str, set[str]]:
    return {module: imports_of(path, module) for module, path in PATHS.items()}


EDGES = graph()


def test_every_module_has_a_floor():
    assert len(EDGES) > 50
    for module in EDGES:
        floor_of(module)


@pytest.mark.parametrize("module", sorted(EDGES))
def test_no_module_imports_from_a_higher_floor(module):
    up = sorted(t for t in EDGES[module] if floor_of(t) > floor_of(module))
    assert not up, f"{module} (floor {floor_of(module)}) imports {up}"


def test_the_shared_contract_depends_on_nothing_of_the_simulator():
    for module in CONTRACT:
        assert all(floor_of(t) in (0, 3) for t in EDGES[module]), (module, EDGES[module])
        assert all(t in CONTRACT for t in EDGES[module] if floor_of(t) == 3), EDGES[module]


def test_fsm_agents_see_the_platform_only_through_the_env_and_plain_plans():
    allowed = (
        "hpsp.platform.env",
        "hpsp.platform.world.plan",  # plain data
        "hpsp.platform.world.tables",  # loading their profile tables
        "hpsp.platform.world.validation",
        "hpsp.platform.sim.steering",  # shared geometry of steering and aiming
    )
    for module, targets in EDGES.items():
        if module.startswith("hpsp.agents.fsm"):
            inside = [t for t in targets if t.startswith("hpsp.platform")]
            bad = [t for t in inside if not t.startswith(allowed)]
            assert not bad, f"{module} imports {bad}"


def test_there_is_no_import_circle():
    # Resolve "from package import module" edges onto modules that exist, then look for a cycle.
    nodes = set(EDGES)
    adj = {m: {t for t in ts if t in nodes and t != m} for m, ts in EDGES.items()}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in sorted(adj[m]):
            if state.get(t) == 1:
                cycle = [*path[path.index(t) :], t]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(nodes):
        if m not in state:
            visit(m)


def test_learned_models_see_tensors_only():
    # DESIGN.md section 1: hpsp.agents.mdsl never imports mujoco nor the simulator.
    for module, path in PATHS.items():
        if module.startswith("hpsp.agents.mdsl"):
            tree = ast.parse(path.read_text())
            names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
            names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
            assert not any(n.split(".")[0] == "mujoco" for n in names), module
            # Of the platform only its file writes (plain Python: the atomic write with fsync).
            inside = [n for n in EDGES[module] if n.startswith("hpsp.platform")]
            assert all(n == "hpsp.platform.fileio" for n in inside), (module, inside)


@pytest.mark.parametrize("folder", ["examples", "benchmarks"])
def test_examples_and_benchmarks_call_jobs_not_the_command_line(folder):
    for path in sorted((ROOT / folder).rglob("*.py")):
        used = imports_of(path, "examples.script")
        bad = sorted(t for t in used if t.startswith(COMMAND_LINE))
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
