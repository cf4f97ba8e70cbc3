"""The package tree is the map of the method: the import rules of docs/architecture.md, read from the code.

The graph is built from the source (``ast``), not from what happens to be imported at run time, so a rule
broken by a module nobody imports yet is caught too.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "symexp_cli"
ROOT_HELPERS = {"errors", "config", "fileio", "budget", "angles", "provenance", "aot", "aot_build"}

# Which subpackages each subpackage may import (besides itself and the root helpers); docs/architecture.md.
MAY_IMPORT = {
    "formats": set(),
    "maps": set(),
    "viz": {"maps"},
    "robots": {"maps"},
    "symbolic": {"robots", "maps", "formats"},
    "targets": {"symbolic", "robots", "maps", "formats"},
    "composition": {"symbolic", "robots", "maps", "formats"},
    "reservations": {"symbolic", "robots", "maps", "formats"},
    "verify": {"symbolic", "robots", "maps", "formats"},
    "sim": {"robots", "maps", "formats", "viz"},
    "exploration": {"targets", "composition", "reservations", "symbolic", "robots", "maps", "formats", "sim"},
    "baselines": {"sim", "robots", "maps"},
    "ros": {"sim", "robots", "maps", "formats", "viz"},
    "experiments": {"exploration", "baselines", "sim", "ros", "verify", "targets", "composition", "reservations",
                    "symbolic", "robots", "maps", "formats", "viz"},
    "cli": None,  # everything
}
# Narrower rules inside a permitted subpackage: (importer subpackage, imported subpackage) -> allowed modules.
ONLY = {
    ("verify", "symbolic"): {"symbolic.grid"},          # the cell rule; never reach, abstraction, synthesis
    ("exploration", "sim"): {"sim.interface"},          # the planner interface, not the world
    ("baselines", "sim"): {"sim.interface"},
}
# Third-party modules the numpy-only file formats may use.
FORMATS_MAY_USE = {"numpy"}
# Function-local imports are only for optional or platform-only dependencies, and for lazy loading at the
# top (the CLI keeps `symexp --help` fast; the planner table loads only the planner named).
OPTIONAL = {"matplotlib", "PIL", "rosbags", "roslibpy", "distributed", "dask", "resource", "fcntl", "websockets"}
LAZY_MODULES = ("cli", "experiments.planners")
# Modules over 500 lines, each one concept (docs/architecture.md says why); nothing may pass 650.
LONG_MODULES = {
    "composition.joint_reach": "the joint search kernels and the documented arrays they share",
    "exploration.reservation_planner": "one decision loop: targets, synthesis, coordination, commit",
    "verify.joint": "the joint verifier's checks, one per lemma, in one pass over the file",
    "composition.controlled_robot": "one robot's controlled system as the joint game reads it, in named steps",
}
MAX_LINES = 650


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str | None:
    """The dotted module (inside the package, '' for the package itself) an ImportFrom names; None outside."""
    if node.level == 0:
        name = node.module or ""
        if name == "symexp_cli":
            return ""
        return name[len("symexp_cli."):] if name.startswith("symexp_cli.") else None
    base = module.split(".") if is_package else module.split(".")[:-1]
    if module == "":
        base = []
    base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
    return ".".join(base + ([node.module] if node.module else []))


class Import:
    def __init__(self, importer, target, names, local, line, node):
        self.importer, self.target, self.names, self.local, self.line, self.node = (
            importer, target, names, local, line, node)


def imports_of(module: str, path: Path):
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = resolve(module, is_package, node)
            if target is None:
                out.append(Import(module, None, [a.name for a in node.names], id(node) not in top, node.lineno,
                                  node))
                continue
            for a in node.names:
                sub = f"{target}.{a.name}" if target else a.name
                if sub in MODULES:
                    out.append(Import(module, sub, [], id(node) not in top, node.lineno, node))
                else:
                    out.append(Import(module, target, [a.name], id(node) not in top, node.lineno, node))
        elif isinstance(node, ast.Import):
            for a in node.names:
                target = a.name[len("symexp_cli."):] if a.name.startswith("symexp_cli.") else None
                out.append(Import(module, target, [], id(node) not in top, node.lineno, node))
    return out


IMPORTS = {m: imports_of(m, p) for m, p in MODULES.items()}


def subpackage(module: str) -> str:
    return module.split(".")[0] if "." in module or module not in ROOT_HELPERS else "root"


def internal(module: str):
    return [i for i in IMPORTS[module] if i.target is not None]


def test_no_import_cycle():
    graph = {m: {i.target for i in internal(m) if i.target in MODULES and i.target != m} for m in MODULES}
    sys.setrecursionlimit(10_000)
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, cycles


def test_no_private_names_across_modules():
    bad = [(i.importer, i.target, n) for m in MODULES for i in internal(m) for n in i.names
           if n.startswith("_") and not (n.startswith("__") and n.endswith("__"))]
    assert not bad, bad


@pytest.mark.parametrize("module", sorted(m for m in MODULES if subpackage(m) in MAY_IMPORT))
def test_imports_run_one_way(module):
    mine = subpackage(module)
    allowed = MAY_IMPORT[mine]
    for i in internal(module):
        theirs = subpackage(i.target) if i.target else "root"
        if allowed is None or theirs in ("root", mine) or i.target == "":
            continue
        assert theirs in allowed, f"{module} imports {i.target} ({mine} may import {sorted(allowed)})"
        only = ONLY.get((mine, theirs))
        if only is not None:
            assert i.target in only, f"{module} imports {i.target} (only {sorted(only)} of {theirs})"


def test_root_helpers_import_only_each_other():
    for m in ROOT_HELPERS:
        for i in internal(m):
            assert i.target in ROOT_HELPERS | {""}, f"{m} imports {i.target}"


def test_file_formats_need_numpy_and_the_standard_library_only():
    stdlib = set(sys.stdlib_module_names)
    for m in (m for m in MODULES if subpackage(m) == "formats"):
        for i in IMPORTS[m]:
            if i.target is not None:
                assert i.target.startswith("formats"), f"{m} imports symexp's {i.target or 'package'}"
                continue
            node = i.node
            names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            for name in names:
                top = (name or "").split(".")[0]
                assert top == "__future__" or top in stdlib or top in FORMATS_MAY_USE, f"{m} imports {name}"


def test_the_verifier_shares_no_code_with_synthesis():
    forbidden = {"symbolic.reach", "symbolic.abstraction", "symbolic.transitions", "symbolic.synthesis",
                 "symbolic.domains", "symbolic.controller_files"}
    for m in (m for m in MODULES if subpackage(m) == "verify"):
        used = {i.target for i in internal(m)}
        assert not used & forbidden, (m, used & forbidden)


def _comment_above(lines, lineno):
    """The comments on an import's line and above it, up through its block of imports (blank lines included)."""
    k = lineno - 1
    found = [lines[k]]
    while k > 0 and (not lines[k - 1].strip() or lines[k - 1].strip().startswith(("from ", "import ", "#"))):
        k -= 1
        found.append(lines[k])
    return " ".join(line for line in found if "#" in line)


def test_function_local_imports_are_lazy_on_purpose():
    bad = []
    for m, path in MODULES.items():
        lines = path.read_text().splitlines()
        for i in IMPORTS[m]:
            if not i.local:
                continue
            node = i.node
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            optional = i.target is None and all(n.split(".")[0] in OPTIONAL for n in names)
            lazy_module = m.startswith(LAZY_MODULES)
            if not (optional or lazy_module):
                bad.append(f"{m}:{i.line} imports {names[0] or i.target} inside a function")
            elif "lazy" not in _comment_above(lines, i.line):
                bad.append(f"{m}:{i.line}: a function-local import without a '# lazy: why' comment")
    assert not bad, "\n".join(bad)


def test_no_module_passes_the_size_of_one_concept():
    sizes = {m: len(p.read_text().splitlines()) for m, p in MODULES.items()}
    assert max(sizes.values()) <= MAX_LINES, {m: n for m, n in sizes.items() if n > MAX_LINES}
    long = {m for m, n in sizes.items() if n > 500}
    assert long <= set(LONG_MODULES), f"over 500 lines without a reason in LONG_MODULES: {sorted(long - set(LONG_MODULES))}"


def test_every_planner_implements_the_planner_protocol():
    from symexp_cli.experiments.planners import PLANNERS
    from symexp_cli.sim.interface import Planner

    for name in PLANNERS:
        planner = PLANNERS[name]()
        assert isinstance(planner, Planner), name
    assert not isinstance(object(), Planner)


def test_every_subpackage_says_what_it_holds_and_may_import():
    for m, path in MODULES.items():
        doc = ast.get_docstring(ast.parse(path.read_text()))
        assert doc, f"{m} has no docstring"
        if path.name == "__init__.py" and m not in ("", "cli", "baselines"):
            assert "May import" in doc, f"{m}'s docstring does not state its import rule"


def test_every_subpackage_is_installed():
    """A non-editable install ships only the packages pyproject.toml lists: every subpackage must be there."""
    import re

    text = (PACKAGE.parent / "pyproject.toml").read_text()
    listed = set(re.findall(r'"(symexp_cli[.\w]*)"', re.search(r"^packages = \[(.*?)\]", text, re.M | re.S).group(1)))
    packages = {"symexp_cli" + ("." + m if m else "") for m, p in MODULES.items() if p.name == "__init__.py"}
    assert packages <= listed, sorted(packages - listed)
