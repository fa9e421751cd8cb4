"""The house rules of the code: floors that only import downwards, and sizes a newcomer can read."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import hrmopt

PACKAGE = Path(hrmopt.__file__).resolve().parent

#: The floors of the package, from the models up to the command line; a module imports only
#: from its own floor or the floors below (model -> geometry -> planning -> motion -> execution).
FLOORS = [
    {"errors", "documents", "codegen", "_codegen_worker"},
    {"kinematics", "robot", "robot_file", "urdf_import", "centerline", "pipe", "servos", "inertia"},
    {"clearance", "certificate", "fastclearance", "fastverdict", "validity", "loading"},
    {"configuration", "motion"},
    {"crawl", "tracking"},
    {"inspection"},
    {"exec", "mission"},
    {"viz"},
    {"demo", "sweep"},
    {"bench"},
    {"cli"},
]
FLOOR = {name: k for k, names in enumerate(FLOORS) for name in names}


def modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def top_level(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0].removesuffix(".py")


def imported_top_levels(path: Path) -> set[str]:
    """hrmopt's top-level modules/packages that ``path`` imports (relative or absolute)."""
    tree = ast.parse(path.read_text())
    depth = len(path.relative_to(PACKAGE).parts) - 1  # 0 for hrmopt/x.py
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = list(path.relative_to(PACKAGE).parts[:-1])[: depth - (node.level - 1)] if node.level > 1 else list(
                    path.relative_to(PACKAGE).parts[:-1])
                target = parts + (node.module.split(".") if node.module else [])
                if target:
                    out.add(target[0])
                else:  # "from . import x" at the top level
                    out.update(a.name for a in node.names)
            elif node.module and node.module.split(".")[0] == "hrmopt" and "." in node.module:
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("hrmopt."))
    return out


def test_every_module_is_on_a_floor() -> None:
    names = {top_level(p) for p in modules()} - {"__init__", "py"}
    assert names <= set(FLOOR), sorted(names - set(FLOOR))


def test_modules_import_only_downwards() -> None:
    wrong = []
    for path in modules():
        me = top_level(path)
        if me == "__init__":
            continue
        for other in imported_top_levels(path) - {me}:
            if other in FLOOR and FLOOR[other] > FLOOR[me]:
                wrong.append(f"{path.relative_to(PACKAGE)} imports {other} (floor {FLOOR[other]} > {FLOOR[me]})")
    assert not wrong, "\n".join(wrong)


def test_sizes() -> None:
    big = []
    for path in modules():
        src = path.read_text()
        if src.count("\n") > 500:
            big.append(f"{path.name}: {src.count(chr(10))} lines")
        for node in ast.walk(ast.parse(src)):
            if not isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            if isinstance(node, ast.ClassDef) and length > 300:
                big.append(f"class {path.name}:{node.name}: {length} lines")
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and length > 60:
                big.append(f"function {path.name}:{node.name}: {length} lines")
    assert not big, "\n".join(big)


@pytest.mark.parametrize("name", sorted(m.name for m in pkgutil.walk_packages(hrmopt.__path__, "hrmopt.")
                                        if not m.name.endswith("__main__")))
def test_every_module_imports(name: str) -> None:
    importlib.import_module(name)


def test_every_data_file_the_package_reads_is_package_data() -> None:
    """C sources, pipes, robots: a wheel or a non-editable install must carry them (pyproject's package-data)."""
    import fnmatch
    import tomllib

    config = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["hrmopt"]
    data = [p for p in PACKAGE.rglob("*") if p.is_file() and p.suffix in {".c", ".yaml", ".urdf"}]
    assert any(p.name == "fastclearance.c" for p in data)

    def shipped(rel: tuple[str, ...]) -> bool:  # setuptools' glob: "*" stays within one folder
        return any(len(pat.split("/")) == len(rel) and all(map(fnmatch.fnmatch, rel, pat.split("/")))
                   for pat in patterns)

    missing = [str(p.relative_to(PACKAGE)) for p in data if not shipped(p.relative_to(PACKAGE).parts)]
    assert not missing, missing
