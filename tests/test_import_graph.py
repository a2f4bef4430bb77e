"""The house rules, read from the code with ``ast`` (no imports executed).

- No import cycle among our packages. Every ``import`` counts, also the ones inside functions
  (a lazy import is still a dependency); only ``if TYPE_CHECKING:`` blocks are left out, since
  annotations do not run.
- ``controllers`` (the ``fly`` process, which must run on a companion computer) never imports
  ``harness`` or ``aircraft``; ``harness`` never imports ``controllers``. What both ends of the
  link share lives in ``link_protocol``, which imports neither. Exceptions are declared entry
  points, listed in :data:`ALLOWED_CROSSINGS`.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "controllers", "aircraft", "link_protocol", "tuning")

#: which top-level packages each package may import
MAY_IMPORT: dict[str, set[str]] = {
    "link_protocol": set(),
    "aircraft": set(),
    "controllers": {"link_protocol"},
    "harness": {"aircraft", "link_protocol"},
    # in-process tuning of fly's learner on the simulated vehicle: wires both sides together
    "tuning": {"aircraft", "controllers", "harness", "link_protocol"},
}

#: declared entry points (importer module, imported module) that cross the rule above
ALLOWED_CROSSINGS: set[tuple[str, str]] = {
    # ``sitl refine|screen|demo-fit``: sitl's parser adds the tuning commands (argparse only;
    # each command imports its module when it runs)
    ("harness.cli", "tuning.cli"),
    # ``sitl run --in-process`` / ``sitl sweep``: the in-process runner is a wiring point like the
    # launcher's ``python -m controllers.cli``: it runs fly's own main (policies, session) with
    # the controller's end of the in-memory link in this process
    ("harness.runner.inprocess", "controllers.cli"),
    ("harness.runner.inprocess", "controllers.link.memory"),
    ("harness.runner.inprocess", "controllers.policies"),
    # the Gymnasium env (smp_sitl/Hover-v0) on that runner: its actions are fly's AttitudeThrust
    ("harness.envs.hover", "controllers.policies"),
}


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg in PACKAGES:
        base = ROOT / pkg
        if not base.is_dir():
            continue
        for path in base.rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is one of our modules."""
    parts = name.split(".")
    while parts and ".".join(parts) not in mods:
        parts.pop()
    return ".".join(parts) if parts else None


def _imports(module: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Our modules this module imports at run time (module-level, lazy, conditional);
    ``from pkg import submodule`` counts as the submodule, not as ``pkg``."""
    is_pkg = path.name == "__init__.py"
    names: set[str] = set()

    def walk(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    walk_one(other)
                continue
            walk_one(child)

    def walk_one(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                full = f"{source}.{alias.name}"
                names.add(full if full in mods else source)
        walk(node)

    walk(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    targets = {_resolve(name, mods) for name in names}
    return {t for t in targets if t is not None and t != module}


def import_graph() -> dict[str, set[str]]:
    """module -> the modules of ours it imports."""
    mods = _modules()
    return {module: _imports(module, path, mods) for module, path in mods.items()}


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_graph_sees_our_packages():
    graph = import_graph()
    assert "harness.vehicle" in graph
    assert "controllers.cli" in graph
    assert "harness.autopilot.commander" in graph["harness.vehicle"]


def test_cycle_detection_works():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    assert find_cycles(import_graph()) == []


def test_packages_import_only_what_they_may():
    bad = []
    for module, targets in sorted(import_graph().items()):
        top = module.split(".")[0]
        for target in sorted(targets):
            other = target.split(".")[0]
            if other == top or other in MAY_IMPORT[top]:
                continue
            if (module, target) not in ALLOWED_CROSSINGS:
                bad.append(f"{module} -> {target}")
    assert bad == []


def test_one_class_name_one_meaning():
    """No two top-level classes of our packages share a name."""
    where: dict[str, list[str]] = {}
    for module, path in sorted(_modules().items()):
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(module)
    assert {name: mods for name, mods in where.items() if len(mods) > 1} == {}
