"""The package's layering: no import cycle (imports under ``TYPE_CHECKING`` and inside functions count) and no
module reading the private members of a class defined in another module of the package."""

import ast
import collections
from pathlib import Path
from typing import NamedTuple

import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_fdmarl"
UPSTREAM_CLASSES = (A2C, ActorCriticPolicy, BaseCallback, th.nn.Module, th.optim.Optimizer, NamedTuple("Row", [("x", int)]))
"""Private members that belong to SB3, torch or ``NamedTuple`` (their extension points) are not the package's."""


def _modules() -> dict[str, tuple[Path, bool]]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


def _absolute(module: str | None, level: int, importer: str, is_package: bool) -> str:
    if not level:
        return module or ""
    base = importer.split(".")
    base = base[: len(base) - level + (1 if is_package else 0)]
    return ".".join(base + ([module] if module else []))


def _import_graph() -> dict[str, set[str]]:
    """``{module: modules of the package it imports}``, every import statement of its source included."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, (path, is_package) in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _absolute(node.module, node.level, name, is_package)
                # ``from package import submodule`` imports the submodule; any other name comes from the package
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
            else:
                continue
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(graph[node]):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_cycle():
    graph = _import_graph()
    assert "sb3_fdmarl.team.trainer" in graph["sb3_fdmarl.team"]  # the walk sees the package's imports
    cycles = _cycles(graph)
    edges = [f"{a} -> {b}" for cycle in cycles for a in cycle for b in sorted(graph[a] & set(cycle))]
    assert not cycles, "import cycles:\n" + "\n".join(edges)


def _private_members() -> dict[str, set[str]]:
    """``{private member name: modules whose classes define it}`` (methods and ``self._x = ...`` attributes)."""
    owners: dict[str, set[str]] = collections.defaultdict(set)
    for name, (path, _) in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                for member in ast.walk(node):
                    if isinstance(member, ast.FunctionDef | ast.AsyncFunctionDef) and _is_private(member.name):
                        owners[member.name].add(name)
                    elif (
                        isinstance(member, ast.Attribute)
                        and isinstance(member.ctx, ast.Store)
                        and isinstance(member.value, ast.Name)
                        and member.value.id == "self"
                        and _is_private(member.attr)
                    ):
                        owners[member.attr].add(name)
    return owners


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_module_reads_the_privates_of_another_modules_class():
    owners = _private_members()
    reads = []
    for name, (path, _) in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Attribute) and _is_private(node.attr) and node.attr in owners):
                continue
            receiver = node.value
            if isinstance(receiver, ast.Name) and receiver.id in ("self", "cls"):
                continue
            if isinstance(receiver, ast.Call) and isinstance(receiver.func, ast.Name) and receiver.func.id == "super":
                continue
            if not owners[node.attr] - {name} or any(hasattr(upstream, node.attr) for upstream in UPSTREAM_CLASSES):
                continue
            reads.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} reads {node.attr} ({sorted(owners[node.attr])})")
    assert not reads, "\n".join(reads)
