"""The package's shape: no import cycle among its modules, no module over :data:`MAX_LINES` lines, and ``import sirl``
and ``import sirl.cli`` light (no torch, no statistics until they are needed).

The import graph is read from the source with :mod:`ast`, every ``import`` statement counted wherever it stands
(at module level or inside a function: a function-level import is a cycle put off, not removed), except those
under ``if TYPE_CHECKING:``, which never run. ``import sirl.a.b`` is an edge to ``sirl.a.b``; ``from sirl.x import
y`` is an edge to ``sirl.x.y`` where that is a module of the package and to ``sirl.x`` otherwise (relative imports
resolved the same way).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "sirl"
MAX_LINES = 450

# Known cycles and long modules that other changes are splitting up. Each entry is there only until that work
# lands: remove it then (a cycle may shrink to fewer of its modules meanwhile, never grow). Do not add to it.
ALLOWED_CYCLES: list[set[str]] = []
ALLOWED_LONG: set[str] = set()


def modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its own name, for its ``__init__``)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST):
    """Every Import and ImportFrom of ``tree``, those under ``if TYPE_CHECKING:`` left out."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        children = list(ast.iter_child_nodes(node))
        if isinstance(node, ast.If) and _is_type_checking(node):
            children = node.orelse
        stack.extend(children)


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that module ``name`` (at ``path``) imports."""
    is_package = path.name == "__init__.py"
    out = set()
    for node in _imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:  # relative: from the module's own package (its parent, for a plain module)
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in known else source for a in node.names]
        out |= {t for t in targets if t in known and t != name}
    return out


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports_of(name, path, set(mods)) for name, path in mods.items()}


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                scc = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    scc.add(w)
                    if w == v:
                        break
                if len(scc) > 1:
                    out.append(scc)
    return out


def test_the_graph_reader_sees_every_kind_of_import():
    graph = import_graph()
    assert "sirl.envs.town" in graph["sirl.envs.config"]  # from sirl.envs.town import NAMED_ROUTES
    assert "sirl.common.limits" in graph["sirl.cli"]  # from sirl import limits (a module, not a name of sirl)
    assert "sirl.envs.config" in graph["sirl.common.limits"]  # an import inside a function
    assert "sirl.experts" not in graph["sirl.wrappers"]  # under if TYPE_CHECKING: never runs
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]


def test_no_import_cycle():
    found = cycles(import_graph())
    new = [sorted(c) for c in found if not any(c <= allowed for allowed in ALLOWED_CYCLES)]
    assert not new, f"import cycles among the package's modules: {new}"


def test_no_module_is_too_long():
    long = {name: n for name, path in modules().items() if (n := len(path.read_text().splitlines())) > MAX_LINES}
    new = {name: n for name, n in long.items() if name not in ALLOWED_LONG}
    assert not new, f"modules over {MAX_LINES} lines (split them): {new}"


# -- what importing sirl and sirl.cli pulls in -----------------------------------------------------------------
def test_the_command_line_imports_no_statistics_before_it_needs_them():
    heavy = "('scipy.stats', 'sirl.experiments', 'torch')"
    code = f"import sys, sirl.cli; print(sorted(m for m in {heavy} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def test_import_sirl_stays_light():
    code = "import sys, sirl; sirl.load; print(sorted(m for m in ('torch', 'sirl.training') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout
