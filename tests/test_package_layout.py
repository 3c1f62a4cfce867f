"""The import graph of DESIGN §2, read from the sources: every import statement of each package (at module
level, in functions and under TYPE_CHECKING alike) names only packages it may depend on. `bus` is the
lowest package and imports none of the others."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("bus", "world", "maps", "localizer", "layers", "recorder", "scenarios")
MUST_NOT_IMPORT = {                       # DESIGN §2, the table's last column
    "bus": {"world", "maps", "layers", "localizer", "recorder", "scenarios"},
    "world": {"localizer", "layers", "maps"},
    "maps": {"world"},
    "localizer": {"world"},
    "layers": {"world"},
}


def imported_packages(source: str) -> set[str]:
    """The top-level names of every absolute import in a module's source."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module" \
                and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            names.add(node.args[0].value.split(".")[0])
    return names


def violations(package: str) -> list[str]:
    found = []
    for path in sorted((REPO / package).rglob("*.py")):
        for name in sorted(imported_packages(path.read_text(encoding="utf-8")) & MUST_NOT_IMPORT[package]):
            found.append(f"{path.relative_to(REPO)} imports {name}")
    return found


def test_the_packages_of_the_layout_exist():
    for package in PACKAGES:
        assert (REPO / package / "__init__.py").is_file(), package


@pytest.mark.parametrize("package", sorted(MUST_NOT_IMPORT))
def test_a_package_imports_only_what_the_layout_allows(package):
    assert violations(package) == []


def test_the_parser_sees_every_kind_of_import():
    source = ("import scenarios.loader\nfrom recorder.reader import x\ndef f():\n    from world import y\n"
              "if TYPE_CHECKING:\n    from maps.scenario import z\nfrom . import sibling\n"
              "importlib.import_module('layers.vital')\n")
    assert imported_packages(source) == {"scenarios", "recorder", "world", "maps", "layers"}
