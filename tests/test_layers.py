"""The house's layers, read off the import graph of flatten/ and backends/ (every import
statement, inside functions too, and every importlib call with a literal name): the arrows run
one way, backends -> flatten; the real cell never imports the simulators' kit; no backend
imports another; and there is no cycle.

An import of `a.b.c` runs `a/__init__` and `a/b/__init__` first, so it is an edge to those
packages too, unless the importer is inside them (they are then already imported)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = ("flatten", "backends")
# What the backends share: not backends of their own (no SPEC), importable by any of them,
# except that the real cell takes only the Panda kit.
SHARED = {"backends.panda", "backends.sim", "backends.sim_scene", "backends.warp_cloth"}
SIMULATORS_KIT = {"backends.sim", "backends.sim_scene", "backends.warp_cloth", "backends.sapien", "backends.pybullet"}


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def project_modules(root: Path = REPO) -> dict[str, Path]:
    return {module_name(p, root): p for layer in LAYERS for p in sorted((root / layer).rglob("*.py"))}


def imported_names(tree: ast.AST, module: str, is_package: bool) -> Iterator[tuple[str, int]]:
    """(absolute module or module.attribute name, line) of every import in `tree`."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                yield f"{base}.{alias.name}", node.lineno
        elif isinstance(node, ast.Call):  # importlib.import_module("x.y") / __import__("x.y")
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if name in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant) \
                    and isinstance(node.args[0].value, str):
                yield node.args[0].value, node.lineno


def resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The project module `name` imports (`from a.b import c` is a.b.c when c is a module, else a.b)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(root: Path = REPO) -> dict[str, set[tuple[str, int]]]:
    """module -> {(imported project module, line)}, parent packages included."""
    modules = project_modules(root)
    graph: dict[str, set[tuple[str, int]]] = {m: set() for m in modules}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        for name, line in imported_names(tree, module, path.name == "__init__.py"):
            target = resolve(name, modules)
            if target is None:
                continue
            parts = target.split(".")
            for k in range(1, len(parts) + 1):
                dep = ".".join(parts[:k])
                if dep != module and not module.startswith(dep + ".") and dep in modules:
                    graph[module].add((dep, line))
    return graph


def cycles(graph: dict[str, set[tuple[str, int]]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    edges = {m: sorted({d for d, _ in deps}) for m, deps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def owner(module: str) -> str:
    """The backend package a module belongs to (backends.sapien.arm -> backends.sapien)."""
    return ".".join(module.split(".")[:2])


def is_entry_point(module: str) -> bool:
    """flatten/cli/ and the `python -m` names that call it (flatten/run.py, flatten/report/__main__.py, ...)."""
    return (module == "flatten.cli" or module.startswith("flatten.cli.") or module.endswith(".__main__")
            or module in {f"flatten.{name}" for name in ("run", "perceive", "calibrate", "bench", "train")})


def layer_violations(graph: dict[str, set[tuple[str, int]]]) -> list[str]:
    found = []
    for module, deps in sorted(graph.items()):
        for dep, line in sorted(deps):
            where = f"{module} (line {line}) imports {dep}"
            if module.startswith("flatten") and not is_entry_point(module) and is_entry_point(dep):
                found.append(f"{where}: the framework imports no entry point (flatten/cli/ imports the framework)")
            elif module.startswith("flatten") and dep.startswith("backends"):
                found.append(f"{where}: the framework imports no backend (find them through flatten.backends)")
            elif module.startswith("backends.real") and owner(dep) in SIMULATORS_KIT:
                found.append(f"{where}: the real cell imports the Panda kit (backends.panda), never the simulators'")
            elif (module.startswith("backends.") and dep.startswith("backends.") and owner(dep) != owner(module)
                  and owner(dep) not in SHARED):
                found.append(f"{where}: a backend imports no other backend")
    return found


def test_the_layers_hold_and_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 100 and sum(map(len, graph.values())) > 300  # (the whole house was read)
    assert layer_violations(graph) == []
    assert cycles(graph) == []


def test_the_check_finds_a_framework_import_of_a_backend_and_a_circle(tmp_path):
    """The same check on a small tree that breaks each rule, the kinds of import a real
    breach hides in (inside a function, relative, through importlib) among them."""
    def write(path: str, text: str) -> None:
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(text)

    write("flatten/__init__.py", "")
    write("flatten/env.py", "def make():\n    from backends.sapien import workcell\n")
    write("flatten/cli/__init__.py", "")
    write("flatten/cli/run.py", "from flatten import env\n")
    write("flatten/bench_helpers.py", "from flatten.cli.run import main\n")
    write("flatten/policies/__init__.py", "from .learned import Net\n")
    write("flatten/policies/learned.py", "import importlib\nimportlib.import_module('flatten.record')\n")
    write("flatten/record/__init__.py", "from flatten.policies.base import Action\n")
    write("flatten/policies/base.py", "")
    write("backends/__init__.py", "")
    write("backends/sapien/__init__.py", "")
    write("backends/sapien/workcell.py", "from backends.pybullet import arm\n")
    write("backends/pybullet/__init__.py", "")
    write("backends/pybullet/arm.py", "")
    write("backends/real/__init__.py", "")
    write("backends/real/arm.py", "from backends.sim.control import ArmModel\n")
    write("backends/sim/__init__.py", "")
    write("backends/sim/control.py", "")
    graph = import_graph(tmp_path)
    problems = layer_violations(graph)
    assert any(p.startswith("flatten.env (line 2) imports backends.sapien") for p in problems)
    assert any(p.startswith("flatten.bench_helpers (line 1) imports flatten.cli.run") for p in problems)
    assert not any(p.startswith("flatten.cli.run") for p in problems)
    assert any(p.startswith("backends.real.arm (line 1) imports backends.sim") for p in problems)
    assert any(p.startswith("backends.sapien.workcell (line 1) imports backends.pybullet") for p in problems)
    # flatten.policies -> .learned -> (importlib) flatten.record -> flatten.policies (the parent of .base)
    assert cycles(graph) == [["flatten.policies", "flatten.policies.learned", "flatten.record"]]


@pytest.mark.parametrize("path", ["flatten/run.py", "flatten/report/__main__.py"])
def test_the_python_m_names_are_thin(path):
    """`python -m flatten.X` names the entry point of flatten/cli/ and holds nothing else."""
    file = REPO / path
    if not file.exists():
        pytest.skip(f"{path} not in this tree")
    assert len(file.read_text().splitlines()) <= 8 and "flatten.cli." in file.read_text()
