"""The import contract: dependencies run one way, and no module imports one that imports it back.

The library (``lerobot_dcrl`` and the plugin entry module) never imports the build tools (``datasets_build``);
the library outside ``lerobot_dcrl.experiments`` never imports the experiments; the experiments reach the
exporter and the experts through their commands only. Imports inside functions count: a lazy import is still a
dependency.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("lerobot_dcrl", "datasets_build")


def _module_name(path: Path) -> str:
    name = ".".join(path.relative_to(REPO).with_suffix("").parts)
    return name.removesuffix(".__init__")


def project_modules() -> dict[str, Path]:
    modules = {_module_name(p): p for package in PACKAGES for p in (REPO / package).rglob("*.py")}
    modules["lerobot_policy_dcrl"] = REPO / "lerobot_policy_dcrl.py"
    modules["lerobot_dcrl_forkserver"] = REPO / "lerobot_dcrl_forkserver.py"
    return modules


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports anywhere in its body (``from a import b`` counts ``a.b`` when it
    is a module, else ``a``)."""
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                candidates = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                candidates = [f"{node.module}.{alias.name}" for alias in node.names] + [node.module]
            else:
                continue
            for candidate in candidates:
                while candidate and candidate not in modules:
                    candidate = candidate.rpartition(".")[0]
                if candidate and candidate != name:
                    targets.add(candidate)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _is(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_the_library_never_imports_the_build_tools_or_the_experiments():
    graph = import_graph(project_modules())
    wrong = []
    for module, targets in graph.items():
        if not (_is(module, "lerobot_dcrl") or module == "lerobot_policy_dcrl"):
            continue
        for target in targets:
            if _is(target, "datasets_build"):
                wrong.append(f"{module} -> {target}")
            if _is(target, "lerobot_dcrl.experiments") and not _is(module, "lerobot_dcrl.experiments"):
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports against the one-way contract:\n" + "\n".join(sorted(wrong))


def test_no_import_cycles():
    found = cycles(import_graph(project_modules()))
    assert not found, f"import cycles: {found}"


def test_the_scan_sees_lazy_imports_and_cycles():
    """The checks above would fail on what they look for: a lazy import is an edge, a loop is a cycle."""
    graph = import_graph(project_modules())
    assert "datasets_build.expert_store" in graph["datasets_build.experts"]  # imported inside a function
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_forkserver_module_imports_nothing_of_the_project():
    """``lerobot_dcrl_forkserver`` arms a forkserver before it imports anything heavy: it must import only the
    standard library (a module of ``lerobot_dcrl`` would import that whole package first)."""
    assert import_graph(project_modules())["lerobot_dcrl_forkserver"] == set()


def test_the_policy_knows_no_benchmark():
    """The policy's configuration and model (as LeRobot's in-tree ones) import nothing of the envs: the state
    selection is data the training dataset's provenance gives them (``demos.dataset.policy_inputs``)."""
    graph = import_graph(project_modules())
    for module in ("lerobot_dcrl.configuration_dcrl", "lerobot_dcrl.modeling_dcrl"):
        assert not [t for t in graph[module] if _is(t, "lerobot_dcrl.envs")], graph[module]
