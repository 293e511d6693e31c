"""The README's layer order, checked on every import (module level and inside functions).

Each layer imports only from itself and the layers below it; the module graph (lazy imports
included, package ``__init__`` re-exports excluded) has no cycle; argparse lives only in the
CLI; no module imports another module's private names.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# (target module, imported name or None, line, only for the type checker)
Imports = tuple[tuple[str, str | None, int, bool], ...]

# Bottom up, as the README's layout draws it; packages on one rank must not import each other.
LAYERS: list[tuple[str, ...]] = [
    ("sim",),
    ("study.choices",),
    ("study.identification",),
    ("study.calibration",),
    ("study.selection",),
    ("study.experiments",),
    ("study.reporting", "study.env"),
    ("study.bench",),
    ("study.cli",),
    ("study.__init__", "study.__main__"),
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    found = {}
    for top in ("sim", "study"):
        for path in sorted((ROOT / top).rglob("*.py")):
            found[module_name(path)] = path
    return found


def resolve(name: str) -> str | None:
    """The module a dotted name refers to: itself, or its package's ``__init__``."""
    known = modules()
    while name:
        if name in known:
            return name
        if f"{name}.__init__" in known:
            return f"{name}.__init__"
        name = name.rpartition(".")[0]
    return None


@cache
def imports(module: str) -> Imports:
    """Every import in ``module``, at module level or in a function (see :data:`Imports`)."""
    path = modules()[module]
    tree = ast.parse(path.read_text(), str(path))
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and ast.unparse(block.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")
                   for inner in block.body for n in ast.walk(inner)}
    package = module.rpartition(".")[0] if not module.endswith("__init__") else module[:-9]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = resolve(alias.name)
                if target:
                    found.append((target, None, node.lineno, id(node) in typing_only))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                target = resolve(f"{base}.{alias.name}") if base else None
                if target == resolve(base) or target is None:
                    target = resolve(base)
                    name = alias.name
                else:
                    name = None
                if target:
                    found.append((target, name, node.lineno, id(node) in typing_only))
    return tuple(found)


def rank(module: str) -> tuple[int, str]:
    for index, group in enumerate(LAYERS):
        for prefix in group:
            if module == prefix or module.startswith(prefix + "."):
                return index, prefix
    raise AssertionError(f"{module} is in no layer: add it to LAYERS (tests/test_layers.py)")


def test_every_module_has_a_layer() -> None:
    for module in modules():
        rank(module)


def layer_violations(imports_of: Callable[[str], Imports]) -> list[str]:
    """Every import of a module from a higher layer or from another package of its rank."""
    wrong = []
    for module in modules():
        mine, my_package = rank(module)
        for target, _, line, _ in imports_of(module):
            theirs, their_package = rank(target)
            if theirs > mine or (theirs == mine and their_package != my_package):
                wrong.append(f"{module}:{line} imports {target}")
    return wrong


def find_cycle(imports_of: Callable[[str], Imports]) -> list[str]:
    """One cycle of the run-time module graph, or ``[]``.

    Package ``__init__`` files (lazy re-exports) and imports only for the type checker are
    left out: neither runs a module's code before the module that imports it is done.
    """
    graph = {m: sorted({t for t, _, _, typing in imports_of(m)
                        if not typing and not t.endswith("__init__") and t != m})
             for m in modules() if not m.endswith("__init__")}
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str]:
        for nxt in graph.get(node, []):
            if nxt in path:
                return [*path[path.index(nxt):], nxt]
            if nxt not in done:
                found = visit(nxt, [*path, nxt])
                if found:
                    return found
        done.add(node)
        return []

    for start in graph:
        if start not in done:
            found = visit(start, [start])
            if found:
                return found
    return []


def test_each_layer_imports_only_from_itself_and_below() -> None:
    wrong = layer_violations(imports)
    assert not wrong, "layer order broken:\n" + "\n".join(wrong)


def test_the_module_graph_has_no_cycle() -> None:
    cycle = find_cycle(imports)
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def imports_argparse(module: str) -> bool:
    tree = ast.parse(modules()[module].read_text())
    return any((isinstance(n, ast.Import) and any(a.name == "argparse" for a in n.names))
               or (isinstance(n, ast.ImportFrom) and n.module == "argparse")
               for n in ast.walk(tree))


def test_argparse_only_in_the_cli() -> None:
    outside = [m for m in modules() if imports_argparse(m)
               and not m.startswith(("study.cli", "study.bench"))]
    assert not outside, f"argparse imported below study/cli: {outside}"


def test_no_module_imports_another_modules_private_names() -> None:
    wrong = [f"{m}:{line} imports {name} from {t}" for m in modules()
             for t, name, line, _ in imports(m)
             if name and name.startswith("_") and not name.startswith("__") and t != m]
    assert not wrong, "\n".join(wrong)


def test_the_checks_can_fail() -> None:
    """A planted upward import and a planted cycle are both caught."""
    def planted(module: str) -> Imports:
        extra: Imports = ()
        if module == "study.identification.jacobian":
            extra = (("study.cli.common", None, 1, False),)
        if module == "sim.errors":
            extra = (("sim.kinematics", None, 1, False),)
        return imports(module) + extra

    assert "study.identification.jacobian:1 imports study.cli.common" in layer_violations(planted)
    assert not find_cycle(imports)
    assert find_cycle(planted)
