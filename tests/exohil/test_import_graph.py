"""Imports point one way: the static import graph of exohil, drives and sim_bus.

The graph is read from the source with :mod:`ast` (nothing is imported): one edge per import
statement, wherever it stands (module level, inside a function, under ``if TYPE_CHECKING:``;
a type-only import still names a dependency, so it counts). ``from a.b import c`` is an edge
to ``a.b.c`` when that is a module, else to ``a.b``; a package's ``__init__`` is not added as
an implicit dependency of its modules. The rules:

* no cycles between modules;
* ``drives`` imports nothing from exohil or sim_bus;
* ``sim_bus`` imports only ``drives``, itself and :data:`SIM_BUS_MAY_IMPORT` (exohil's pure
  arm model, plant, signals, errors and config helpers), a set closed under its own imports;
* only the composition root (:data:`COMPOSITION_ROOT`) imports sim_bus.

Each failure names the offending import as ``importer -> imported (file:line)``.
"""

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGES = ("exohil", "drives", "sim_bus")
#: The exohil modules sim_bus may import: pure model and helpers, no I/O, no daemon.
SIM_BUS_MAY_IMPORT = frozenset(
    {"exohil.arm_model", "exohil.plant", "exohil.signals", "exohil.errors", "exohil.config_loader"}
)
#: The only modules that build concrete objects from the config and import sim_bus.
COMPOSITION_ROOT = frozenset({"exohil.cli", "exohil.app", "exohil.protocols"})


@dataclass(frozen=True, slots=True)
class Edge:
    """One import statement between two modules of the walked packages."""

    importer: str
    imported: str
    path: Path
    line: int

    def __str__(self) -> str:
        return f"{self.importer} -> {self.imported} ({self.path}:{self.line})"


def module_files(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Every module of ``packages`` under ``root``, by dotted name (packages by their own)."""
    modules: dict[str, Path] = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    base = base[: len(base) - node.level + (1 if is_package else 0)]
    return ".".join([*base, *([node.module] if node.module else [])])


def import_edges(root: Path, packages: Iterable[str]) -> list[Edge]:
    """The import edges between the modules of ``packages`` (other imports are left out)."""
    modules = module_files(root, packages)
    edges: list[Edge] = []
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                source = _resolve(name, is_package, node)
                targets = [
                    f"{source}.{a.name}" if f"{source}.{a.name}" in modules else source
                    for a in node.names
                ]
            rel = path.relative_to(root)
            edges += [
                Edge(name, target, rel, node.lineno)
                for target in dict.fromkeys(targets)
                if target in modules and target != name
            ]
    return edges


def find_cycles(edges: Iterable[Edge]) -> list[list[Edge]]:
    """One cycle (as its edges, in order) per strongly connected group of modules."""
    graph: dict[str, dict[str, Edge]] = {}
    for edge in edges:
        graph.setdefault(edge.importer, {}).setdefault(edge.imported, edge)
    cycles: list[list[Edge]] = []
    done: set[str] = set()
    for start in sorted(graph):
        if start in done:
            continue
        # depth-first search keeping the current path; a back edge closes a cycle
        path: list[Edge] = []
        on_path = {start}
        stack = [iter(sorted(graph.get(start, {}).values(), key=str))]
        while stack:
            edge = next(stack[-1], None)
            if edge is None:
                stack.pop()
                if path:
                    on_path.discard(path.pop().imported)
                continue
            if edge.imported in on_path:
                first = next(
                    (i for i, e in enumerate(path) if e.importer == edge.imported), len(path)
                )
                cycles.append([*path[first:], edge])
                continue
            if edge.imported in done:
                continue
            done.add(edge.imported)
            path.append(edge)
            on_path.add(edge.imported)
            stack.append(iter(sorted(graph.get(edge.imported, {}).values(), key=str)))
        done.add(start)
    return cycles


def _package(module: str) -> str:
    return module.split(".", maxsplit=1)[0]


def rule_violations(
    edges: Iterable[Edge],
    sim_bus_may_import: frozenset[str] = SIM_BUS_MAY_IMPORT,
    composition_root: frozenset[str] = COMPOSITION_ROOT,
) -> dict[str, list[Edge]]:
    """The edges that break each one-way rule (empty lists when the graph is clean)."""
    edges = list(edges)
    broken: dict[str, list[Edge]] = {
        "drives imports exohil or sim_bus": [
            e
            for e in edges
            if _package(e.importer) == "drives" and _package(e.imported) != "drives"
        ],
        "sim_bus imports exohil beyond its pure set": [
            e
            for e in edges
            if _package(e.importer) == "sim_bus"
            and _package(e.imported) == "exohil"
            and e.imported not in sim_bus_may_import
        ],
        "sim_bus's pure exohil set imports outside itself": [
            e
            for e in edges
            if e.importer in sim_bus_may_import
            and _package(e.imported) != "drives"
            and e.imported not in sim_bus_may_import
        ],
        "a module outside the composition root imports sim_bus": [
            e
            for e in edges
            if _package(e.imported) == "sim_bus"
            and _package(e.importer) != "sim_bus"
            and e.importer not in composition_root
        ],
    }
    return broken


def _report(broken: Mapping[str, list[Edge]]) -> str:
    return "\n".join(
        f"{rule}:\n" + "\n".join(f"  {e}" for e in found) for rule, found in broken.items() if found
    )


@pytest.fixture(scope="module")
def edges(repo_root: Path) -> list[Edge]:
    return import_edges(repo_root, PACKAGES)


def test_the_walk_sees_every_package_and_the_lazy_and_type_only_imports(
    edges: list[Edge],
) -> None:
    """The graph holds edges of all three packages, function-local imports (the CLI's lazy
    ones) and ``TYPE_CHECKING`` imports (exohil.metrics' config type)."""
    pairs = {(e.importer, e.imported) for e in edges}
    assert {_package(e.importer) for e in edges} == set(PACKAGES)
    assert ("exohil.cli", "exohil.daemon.runner") in pairs
    assert ("exohil.metrics", "exohil.config") in pairs
    assert ("sim_bus.emulator", "drives.frame") in pairs


def test_the_import_graph_has_no_cycles(edges: list[Edge]) -> None:
    """No module reaches itself through its imports (lazy and type-only ones included)."""
    cycles = find_cycles(edges)
    assert not cycles, "import cycles:\n" + "\n".join(
        "  " + "; ".join(str(e) for e in cycle) for cycle in cycles
    )


def test_imports_point_one_way(edges: list[Edge]) -> None:
    """drives stands alone, sim_bus sees only drives and exohil's pure model, and only the
    composition root (the CLI and exohil.app, exohil.protocols) imports sim_bus."""
    broken = rule_violations(edges)
    assert not any(broken.values()), _report(broken)


# -- the checker itself: a small tree with one of each mistake ---------------------------


def _write(root: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_checks_name_each_offending_import(tmp_path: Path) -> None:
    """A cycle (through a function-local import), a relative import, drives importing exohil,
    sim_bus importing the daemon and the daemon importing sim_bus are each reported, with the
    file and line of the import."""
    _write(
        tmp_path,
        {
            "exohil/__init__.py": "",
            "exohil/errors.py": "",
            "exohil/cli.py": "import sim_bus.emulator\nfrom exohil.daemon import runner\n",
            "exohil/daemon/__init__.py": "",
            "exohil/daemon/runner.py": "def f():\n    from exohil.cli import g\n",
            "exohil/daemon/ctl.py": "from . import runner\nfrom sim_bus.emulator import x\n",
            "drives/__init__.py": "",
            "drives/codec.py": "from exohil.errors import E\n",
            "sim_bus/__init__.py": "",
            "sim_bus/emulator.py": "from exohil.errors import E\nfrom exohil.daemon import ctl\n",
        },
    )
    edges = import_edges(tmp_path, PACKAGES)
    assert "exohil.daemon.ctl -> exohil.daemon.runner (exohil/daemon/ctl.py:1)" in map(str, edges)
    cycles = [[str(e) for e in cycle] for cycle in find_cycles(edges)]
    assert [
        "exohil.cli -> exohil.daemon.runner (exohil/cli.py:2)",
        "exohil.daemon.runner -> exohil.cli (exohil/daemon/runner.py:2)",
    ] in cycles
    broken = {rule: [str(e) for e in found] for rule, found in rule_violations(edges).items()}
    assert broken == {
        "drives imports exohil or sim_bus": ["drives.codec -> exohil.errors (drives/codec.py:1)"],
        "sim_bus imports exohil beyond its pure set": [
            "sim_bus.emulator -> exohil.daemon.ctl (sim_bus/emulator.py:2)"
        ],
        "sim_bus's pure exohil set imports outside itself": [],
        "a module outside the composition root imports sim_bus": [
            "exohil.daemon.ctl -> sim_bus.emulator (exohil/daemon/ctl.py:2)"
        ],
    }
    assert "exohil.daemon.ctl -> sim_bus.emulator" in _report(rule_violations(edges))
