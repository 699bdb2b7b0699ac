"""Every third-party module the package imports is declared in pyproject.toml (a dependency, or an extra)."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _imported_modules() -> dict[str, set[str]]:
    """Top-level modules imported anywhere in mm_pin (module-level or inside functions), with the files."""
    found: dict[str, set[str]] = {}
    for path in (ROOT / "mm_pin").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                found.setdefault(name.split(".")[0], set()).add(path.name)
    return found


def _declared() -> dict[str, str]:
    """Declared distribution names (normalised) -> where (``dependencies`` or the extra's name)."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    out = {}
    for where, requirements in [("dependencies", project["dependencies"]),
                                *project.get("optional-dependencies", {}).items()]:
        for requirement in requirements:
            name = re.match(r"[A-Za-z0-9_.-]+", requirement).group(0)
            out.setdefault(re.sub(r"[-_.]+", "-", name).lower(), where)
            if requirement.startswith("dask[distributed]"):  # dask's extra is the distributed package
                out.setdefault("distributed", where)
    return out


def test_every_imported_distribution_is_declared():
    """A module mm_pin imports (trimesh for mesh wheel radii, say) comes from a distribution that
    pyproject.toml names, not only from another package's dependencies."""
    distributions = importlib.metadata.packages_distributions()
    declared = _declared()
    missing = {}
    for module, files in sorted(_imported_modules().items()):
        if module in sys.stdlib_module_names or module in ("mm_pin", "__future__", "tomli"):
            continue
        names = {re.sub(r"[-_.]+", "-", d).lower() for d in distributions.get(module, [])}
        if not names:
            continue  # not installed here (an optional module the code guards): nothing to map it to
        if not names & set(declared):
            missing[module] = (sorted(names), sorted(files))
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"
