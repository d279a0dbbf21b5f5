"""The packages' import layers (docs/DESIGN.md section 2), read from the source with ast:
a lower layer never imports a higher one, even lazily inside a function."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OURS = {"schemas", "fleetbus", "planner", "dispatcher", "robot_agent", "fleetlog", "vda5050",
        "vda5050_bridge", "antfleet", "benchmarks", "tests"}
# package -> our packages it may import (besides itself)
ALLOWED = {
    "schemas": set(),
    "fleetbus": {"schemas"},
    "planner": {"schemas"},
    "robot_agent": {"schemas", "planner", "fleetbus"},
    "dispatcher": {"schemas", "planner", "fleetbus"},
    "fleetlog": {"schemas", "planner", "fleetbus"},
    "vda5050": {"schemas"},
    "vda5050_bridge": {"schemas", "planner", "fleetbus", "vda5050"},
    "antfleet": {"schemas", "planner", "fleetbus", "dispatcher", "robot_agent", "fleetlog",
                 "vda5050", "vda5050_bridge"},
}


def imports(package: str) -> dict[str, set[str]]:
    """Top-level module name -> the files of `package` that import it."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                found.setdefault(name.split(".")[0], set()).add(str(path.relative_to(ROOT)))
    return found


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_package_imports_only_the_layers_below_it(package: str) -> None:
    ours = {m: files for m, files in imports(package).items() if m in OURS and m != package}
    wrong = {m: sorted(f) for m, f in ours.items() if m not in ALLOWED[package]}
    assert not wrong, f"{package} imports {wrong}"


def test_schemas_needs_nothing_but_pydantic() -> None:
    """The models load (and are testable) without the transport or the planner's stack."""
    third = {m for m in imports("schemas") if m not in OURS and m not in sys.stdlib_module_names}
    assert third == {"pydantic"}


def test_vda5050_needs_nothing_but_pydantic() -> None:
    """The VDA 5050 models and mappings are pure: no MQTT client, no transport, no planner."""
    third = {m for m in imports("vda5050") if m not in OURS and m not in sys.stdlib_module_names}
    assert third <= {"pydantic"}
