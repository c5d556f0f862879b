"""Every third-party module surgcli imports is declared in pyproject.toml.

Modules imported anywhere must come from a base dependency, or from an optional extra
(plot, dask, video) whose absence the code reports as "install surgcli[extra]". A plain
`pip install surgcli` must not meet an ImportError on a documented path.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _requirement_names(reqs: list[str]) -> set[str]:
    """Distribution names of requirements; ``dask[distributed]`` also names ``distributed``, which it brings."""
    names = set()
    for r in reqs:
        names.add(re.split(r"[<>=!\[; ]", r, maxsplit=1)[0].strip().lower().replace("_", "-"))
        m = re.search(r"\[(.*?)\]", r)
        if m and r.startswith("dask"):
            names.update(x.strip() for x in m[1].split(","))
    return names


def _imports() -> dict[str, list[str]]:
    """Top-level module name -> files importing it, for every absolute import in surgcli/."""
    out: dict[str, list[str]] = {}
    for path in sorted((REPO / "surgcli").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for n in names:
                out.setdefault(n.split(".")[0], []).append(str(path.relative_to(REPO)))
    return out


def test_every_import_is_declared():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    base = _requirement_names(project["dependencies"])
    extras = {k: _requirement_names(v) for k, v in project["optional-dependencies"].items() if k != "dev"}
    optional = set().union(*extras.values())
    dists = packages_distributions()
    stdlib = set(sys.stdlib_module_names)
    undeclared = {}
    for mod, files in _imports().items():
        if mod in stdlib or mod in ("surgcli", "__future__"):
            continue
        names = {d.lower().replace("_", "-") for d in dists.get(mod, [mod])}
        if not names & (base | optional):
            undeclared[mod] = (sorted(names), files[:3])
    assert undeclared == {}, f"imported but not declared in pyproject.toml: {undeclared}"


def test_optional_extras_are_named_where_they_are_needed():
    """Each optional-extra module is imported only where the code can tell the user which extra to install."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    base = _requirement_names(project["dependencies"])
    dists = packages_distributions()
    for mod, files in _imports().items():
        names = {d.lower().replace("_", "-") for d in dists.get(mod, [mod])}
        if mod in sys.stdlib_module_names or names & base or mod in ("surgcli", "__future__"):
            continue
        for f in set(files):
            text = (REPO / f).read_text()
            assert "surgcli[" in text, f"{f} imports optional {mod} without saying which extra to install"
