"""The import contract: dependencies run one way, down the layers of docs/architecture.md, and no module
imports one that imports it back.

Every module of the package and of the build tools has a layer (``LAYERS``, lowest first); an import may go to its
own layer or a lower one, never up. So the library never imports the build tools (``datasets_build``, the top),
the experiments reach the exporter and the experts through their commands only, and the operations tools
(``tools/``, outside the wheel) are imported by nothing of the package. Imports inside functions count: a lazy
import is still a dependency.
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


# The layers, lowest first: (name, the modules or packages in it). docs/architecture.md's table lists the same.
LAYERS = [
    ("helpers", ["lerobot_dcrl.atomic", "lerobot_dcrl.checks", "lerobot_dcrl.cli_errors", "lerobot_dcrl.cli_flags",
                 "lerobot_dcrl.extras", "lerobot_dcrl.paths", "lerobot_dcrl.returns", "lerobot_dcrl.hub",
                 "lerobot_dcrl.optimizer", "lerobot_dcrl.lerobot_compat", "lerobot_dcrl_forkserver"]),
    ("network", ["lerobot_dcrl.network"]),
    ("demonstrations", ["lerobot_dcrl.demos"]),
    ("envs", ["lerobot_dcrl.envs"]),
    ("reporting", ["lerobot_dcrl.reporting"]),
    ("policy", ["lerobot_dcrl.configuration_dcrl", "lerobot_dcrl.modeling_dcrl", "lerobot_dcrl.processor_dcrl",
                "lerobot_dcrl.behaviour_cloning", "lerobot_dcrl", "lerobot_policy_dcrl"]),
    ("rl", ["lerobot_dcrl.rl"]),
    ("training", ["lerobot_dcrl.training"]),
    ("evaluation", ["lerobot_dcrl.evaluation"]),
    ("experiments", ["lerobot_dcrl.experiments"]),
    ("studies", ["lerobot_dcrl.experiments.studies"]),
    ("build tools", ["datasets_build"]),
]  # fmt: skip


def layer_of(module: str) -> int:
    """The rank of ``module``'s layer: its longest matching entry (``lerobot_dcrl.experiments.studies.x`` is a
    study, ``lerobot_dcrl.experiments.stages`` an experiment, ``lerobot_dcrl`` itself the plugin's registration)."""
    best = max(
        ((len(entry), rank) for rank, (_, entries) in enumerate(LAYERS) for entry in entries
         if module == entry or (entry != "lerobot_dcrl" and _is(module, entry))),
        default=None,
    )  # fmt: skip
    if best is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS (and to docs/architecture.md)")
    return best[1]


def upward_edges(graph: dict[str, set[str]]) -> list[str]:
    return sorted(
        f"{module} ({LAYERS[layer_of(module)][0]}) -> {target} ({LAYERS[layer_of(target)][0]})"
        for module, targets in graph.items() for target in targets if layer_of(target) > layer_of(module)
    )  # fmt: skip


def test_imports_run_down_the_layers():
    wrong = upward_edges(import_graph(project_modules()))
    assert not wrong, "imports against the layer order (docs/architecture.md):\n" + "\n".join(wrong)


def test_the_layer_check_sees_an_upward_edge():
    graph = {"lerobot_dcrl.network.attention": {"lerobot_dcrl.envs.benchmarks"},
             "lerobot_dcrl.experiments.stages": {"lerobot_dcrl.experiments.studies.rl_vs_bc"},
             "lerobot_dcrl.evaluation.protocol": {"lerobot_dcrl.reporting.tables"}}  # fmt: skip
    assert [edge.split(" ")[0] for edge in upward_edges(graph)] == [
        "lerobot_dcrl.experiments.stages", "lerobot_dcrl.network.attention"]  # fmt: skip


def test_the_layer_table_of_the_architecture_doc_is_the_tests():
    """docs/architecture.md's layer table names the layers in this order."""
    doc = (REPO / "docs" / "architecture.md").read_text()
    table = doc[doc.index("## The layers") : doc.index("## Where each fact lives")]
    rows = [
        line.split("|")[1].strip()
        for line in table.splitlines()
        if line.startswith("| ") and "---" not in line
    ]
    assert rows[1:] == [name for name, _ in LAYERS] + ["operations tools"], rows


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
