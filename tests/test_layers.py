"""The package's import graph, read from its source (AST, nothing imported): the layers hold.

Each layer is a subpackage of ``src/opspace``, and a module imports only from its own
layer or from the layers below it:

    core -> control, plant -> experiment -> sim -> runtime -> studies -> cli

``control`` and ``plant`` sit side by side and import nothing of each other (what both need,
such as the friction law, is core). On top of the graph: no circle, no private name (``_x``)
imported from another module, and no import of an opspace module inside a function (an
optional third-party dependency may still be imported where it is used).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "opspace"

# rank of each layer: a module imports only from layers of lower rank, or from its own layer
RANK = {"core": 0, "control": 1, "plant": 1, "experiment": 2, "sim": 3, "runtime": 4,
        "studies": 5, "cli": 6, "package": 7}

# each layer is a subpackage (robots/: the robot descriptions, core); at the top only the
# package itself, its ``__main__`` and the compiled extension
SUBPACKAGES = {"core": "core", "robots": "core", "control": "control", "plant": "plant",
               "experiment": "experiment", "sim": "sim", "runtime": "runtime",
               "studies": "studies", "cli": "cli"}
TOP_LEVEL = {"_native": "core", "__main__": "package"}


def _modules() -> dict[str, tuple[pathlib.Path, bool]]:
    """Dotted name -> (file, is a package's ``__init__``) for every module of the package."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_package)
    return out


MODULES = _modules()


def layer_of(module: str) -> str:
    """The layer of a dotted module name; a module of no layer fails with its name."""
    parts = module.split(".")
    if len(parts) == 1:
        return "package"
    if parts[1] in SUBPACKAGES:
        return SUBPACKAGES[parts[1]]
    if parts[1] in TOP_LEVEL:
        return TOP_LEVEL[parts[1]]
    raise AssertionError(f"{module} belongs to no layer: put it in a layer's subpackage")


def _imports():
    """Every import of an opspace module: (importer, imported module, name or None, in a
    function, line)."""
    out = []
    for module, (path, is_package) in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            in_function = type_checking = False
            up = node
            while up in parents:
                up = parents[up]
                in_function |= isinstance(up, ast.FunctionDef | ast.AsyncFunctionDef)
                type_checking |= isinstance(up, ast.If) and "TYPE_CHECKING" in ast.unparse(up.test)
            if type_checking:
                continue
            for target, name in _targets(module, is_package, node):
                if target.split(".")[0] != "opspace":
                    continue
                out.append((module, _owner(target, name), name, in_function, node.lineno))
    return out


def _targets(module, is_package, node):
    if isinstance(node, ast.Import):
        return [(alias.name, None) for alias in node.names]
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module
    return [(target, alias.name) for alias in node.names]


def _owner(target: str, name: str | None) -> str:
    """The module an import reads: ``from opspace.control import stack`` reads the module
    ``opspace.control.stack``; ``from opspace import _native`` the compiled extension."""
    if name and f"{target}.{name}" in MODULES:
        return f"{target}.{name}"
    if name == "_native" and target == "opspace":
        return "opspace._native"
    while target not in MODULES and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


IMPORTS = _imports()


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_each_module_imports_only_its_layer_or_below():
    wrong = []
    for importer, imported, _, _, line in IMPORTS:
        if imported == importer:
            continue
        a, b = layer_of(importer), layer_of(imported)
        if RANK[b] > RANK[a] or (RANK[b] == RANK[a] and a != b):
            wrong.append(f"{importer}:{line} ({a}) imports {imported} ({b})")
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_no_import_circle():
    graph: dict[str, set[str]] = {}
    for importer, imported, _, _, _ in IMPORTS:
        if imported != importer and imported in MODULES:
            graph.setdefault(importer, set()).add(imported)
    circles = _strongly_connected(graph)
    assert not circles, "import circles:\n" + "\n".join(" <-> ".join(sorted(c)) for c in circles)


def test_no_private_name_from_another_module():
    wrong = [f"{importer}:{line} imports {name} from {imported}"
             for importer, imported, name, _, line in IMPORTS
             if name and name.startswith("_") and not name.startswith("__")
             and imported not in (importer, "opspace._native")]
    assert not wrong, "private names imported across modules:\n" + "\n".join(wrong)


def test_no_opspace_import_inside_a_function():
    wrong = [f"{importer}:{line} imports {imported} inside a function"
             for importer, imported, _, in_function, line in IMPORTS if in_function]
    assert not wrong, "imports inside functions:\n" + "\n".join(wrong)


def _strongly_connected(graph):
    """Tarjan's algorithm: the components of more than one module."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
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
                found.append(component)

    for v in list(graph):
        if v not in index:
            visit(v)
    return found


@pytest.mark.parametrize("graph, circles", [
    ({"a": {"b"}, "b": {"a"}}, 1), ({"a": {"b"}, "b": {"c"}}, 0),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, 1)])
def test_the_circle_finder_finds_circles(graph, circles):
    assert len(_strongly_connected(graph)) == circles


def test_the_checks_read_real_imports():
    # the AST reader sees the package's own imports (a reader that saw none would pass all)
    assert len(IMPORTS) > 200
    assert any(i == "opspace.sim.simulate" and m.startswith("opspace.plant")
               for i, m, *_ in IMPORTS)
