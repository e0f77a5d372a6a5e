"""drives/ is a functional core: stdlib only, no I/O, no clock, no logging (except cia402_od)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import drives

PACKAGE = Path(drives.__file__).resolve().parent
CANOPEN_MODULE = "cia402_od.py"
THIRD_PARTY = ("can", "numpy", "yaml", "canopen")
# Stdlib modules that would bring I/O, a clock, logging or threads into the codecs.
FORBIDDEN_STDLIB = {
    "asyncio",
    "datetime",
    "io",
    "logging",
    "multiprocessing",
    "os",
    "random",
    "select",
    "socket",
    "subprocess",
    "sys",
    "threading",
    "time",
}
PURE_MODULES = sorted(
    f"drives.{path.stem}" for path in PACKAGE.glob("*.py") if path.name != CANOPEN_MODULE
)


def imported_top_level_names(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                names.add("drives")
            elif node.module is not None:
                names.add(node.module.split(".")[0])
    return names


def test_pure_modules_exist() -> None:
    assert {"drives.mit", "drives.cia402", "drives.codec"} <= set(PURE_MODULES)


def test_imports_are_stdlib_or_drives() -> None:
    for path in sorted(PACKAGE.glob("*.py")):
        allowed = set(sys.stdlib_module_names) | {"drives", "__future__"}
        if path.name == CANOPEN_MODULE:
            allowed.add("canopen")
        names = imported_top_level_names(path)
        assert names <= allowed, f"{path.name} imports {sorted(names - allowed)}"
        assert not names & FORBIDDEN_STDLIB, f"{path.name} imports {names & FORBIDDEN_STDLIB}"


def test_importing_drives_loads_no_third_party_module() -> None:
    code = (
        f"import sys; import {', '.join(['drives', *PURE_MODULES])}; "
        f"print(','.join(m for m in {THIRD_PARTY!r} if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=30
    )
    assert result.stdout.strip() == ""
