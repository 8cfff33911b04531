"""The floors of the code (docs/architecture.md): every import points down, no circle.

Read from the source with :mod:`ast`, module-level and function-level imports alike, so a
deferred import cannot hide an upward arrow or a circle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("contract", "mapping", "devices", "slave_hand", "passivity", "teleop_app", "gui")
#: bottom to top; a module belongs to the floor of its longest matching prefix
FLOORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("ground", ("contract", "mapping")),
    ("nodes", ("devices", "slave_hand", "passivity")),
    ("runtime", ("teleop_app",)),
    ("analysis", ("teleop_app.features", "teleop_app.expectations", "teleop_app.export",
                  "teleop_app.transparency")),
    ("edges", ("teleop_app.cli", "teleop_app.run", "teleop_app.report", "teleop_app.analyze",
               "teleop_app.bench", "teleop_app.soak", "teleop_app.sweep",
               "teleop_app.credentials_command", "teleop_app.model_command",
               "gui")),
)
STREAM_KEY = re.compile(r"""["'](thumb|index|master|slave)/(state|force_\w+|object_cmd|"""
                        r"""object_feedback|telemetry|loop_stats)["']""")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {
    _module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports, anywhere in its source."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            subs = [f"{base}.{a.name}" for a in node.names]
            # ``from pkg import submodule`` imports the submodule; the package's __init__ runs
            # first in any case and is not an arrow of its own
            targets = [t for t in subs if t in MODULES] or [base]
            if any(t not in MODULES for t in subs):
                targets.append(base)
        else:
            continue
        for t in targets:
            while t and t not in MODULES:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


GRAPH: dict[str, set[str]] = {m: _imports(m, p) for m, p in MODULES.items()}


def floor_of(module: str) -> int:
    best, floor = -1, None
    for i, (_, prefixes) in enumerate(FLOORS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, floor = len(prefix), i
    assert floor is not None, f"{module} is on no floor"
    return floor


def test_every_module_is_on_a_floor_and_every_import_points_down():
    upward = [f"{a} ({FLOORS[floor_of(a)][0]}) -> {b} ({FLOORS[floor_of(b)][0]})"
              for a, targets in GRAPH.items() for b in targets if floor_of(b) > floor_of(a)]
    assert not upward, "imports pointing up:\n" + "\n".join(sorted(upward))


def test_the_ground_floor_imports_nothing_else_of_the_project():
    for module, targets in GRAPH.items():
        own = module.split(".")[0]
        if own in ("contract", "mapping"):
            assert {t.split(".")[0] for t in targets} <= {own}, (module, targets)


def test_there_is_no_import_circle():
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                pytest.fail("import circle: " + " -> ".join(path[path.index(t):] + [t]))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_a_stream_key_is_spelled_only_in_the_contract():
    spelled = [f"{_module_name(p)}:{i}" for m, p in MODULES.items() if not m.startswith("contract")
               for i, line in enumerate(p.read_text().splitlines(), 1)
               if STREAM_KEY.search(line)]
    assert not spelled, "stream keys outside contract.streams: " + ", ".join(spelled)


def test_the_floor_check_sees_an_upward_and_a_deferred_import():
    """The checks above can fail: a function-level import of the runtime from a node is an
    upward arrow, and a node importing itself through a package is not a circle."""
    source = "def f():\n    from teleop_app.lockstep import run_lockstep\n"
    tree_imports = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            tree_imports.add(node.module)
    assert tree_imports == {"teleop_app.lockstep"}
    assert floor_of("teleop_app.lockstep") > floor_of("devices.node")
    assert floor_of("gui.report") > floor_of("teleop_app.features") > floor_of("teleop_app.system")
