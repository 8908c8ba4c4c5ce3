"""The package's shape: imports form no cycle (counting those inside functions), no module takes
another's private name, and the config depends on nothing above it. A change that breaks one of
these gets a failing test that names the modules."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "msr_tutorial"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports() -> dict:
    """{module: {imported module: [names taken]}} over every import statement of the package, at
    any depth (a function-level import hides a cycle from Python's import, not from this)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {m: {} for m in modules}
    for m, path in modules.items():
        package = m if path.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
                for alias in node.names:
                    name = f"{target}.{alias.name}"
                    if name in modules:  # `from . import checks`: the module itself
                        graph[m].setdefault(name, [])
                    elif target in modules:
                        graph[m].setdefault(target, []).append(alias.name)
            elif isinstance(node, ast.ImportFrom) and node.module in modules:  # from msr_tutorial.x import y
                graph[m].setdefault(node.module, []).extend(a.name for a in node.names)
            elif isinstance(node, ast.Import):  # import msr_tutorial.x
                for alias in node.names:
                    if alias.name in modules:
                        graph[m].setdefault(alias.name, [])
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w == "msr_tutorial":  # the package's face: it only hands names on
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_imports_form_no_cycle():
    found = cycles(imports())
    assert not found, f"import cycles (counting imports inside functions): {found}"


def test_the_cycle_finder_finds_one():
    assert cycles({"a": {"b": []}, "b": {"c": []}, "c": {"a": []}, "d": {"a": []}}) == [["a", "b", "c"]]


def test_no_module_imports_a_private_name_of_another():
    private = [(m, target, name) for m, targets in imports().items() for target, names in targets.items()
               for name in names if name.startswith("_") and not name.startswith("__")]
    assert not private, f"private names imported across modules: {private}"


def test_the_config_depends_on_nothing_above_it():
    """Config is what every other layer reads: it may use only the checks and the env registry."""
    taken = set(imports()["msr_tutorial.config"])
    assert taken <= {"msr_tutorial.checks", "msr_tutorial.envs"}, taken
