"""The layers of ARCHITECTURE.md, checked by parsing every file's imports (like the purity test).

core -> (stdlib, numpy, scipy, cv2) only; devices -> core; blender -> core, devices;
the registration's first tier imports no core at module level; no import cycle at
module level inside the core; no pure helper in the Blender layer; ARCHITECTURE.md's and the README's stage
tables list pipeline.STAGES in order.
"""
import ast
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = REPO / "humanmodel_addon"
STDLIB = set(sys.stdlib_module_names) | {"__future__"}

#: Layer -> (layers of this package it may import, third-party top-level modules it may import).
RULES = {
    "core": ({"core"}, {"numpy", "scipy", "cv2"}),
    "devices": ({"core", "devices"}, {"numpy", "cv2", "usb"}),
    "blender": ({"core", "devices", "blender"}, {"numpy", "bpy", "bmesh", "mathutils", "bpy_extras", "gpu"}),
}
#: Registration's first tier: always importable, whatever wheel is missing.
TIER_ONE = ("registration", "dependencies", "preferences")


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: pathlib.Path, *, top_level_only: bool = False):
    """(line, absolute module name) of every import in ``path``; relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                yield node.lineno, node.module
                continue
            base = package.split(".")
            base = base[:len(base) - (node.level - 1)]
            stem = ".".join(base + ([node.module] if node.module else []))
            if node.module:
                yield node.lineno, stem
            else:
                for alias in node.names:
                    yield node.lineno, f"{stem}.{alias.name}"


def _layer(module: str):
    parts = module.split(".")
    return parts[1] if parts[0] == "humanmodel_addon" and len(parts) > 1 else None


def test_each_layer_imports_only_what_it_may():
    offenders = []
    for layer, (layers, third_party) in RULES.items():
        files = sorted((PACKAGE / layer).rglob("*.py"))
        assert files, f"no files in {layer}/"
        for path in files:
            for line, name in _imports(path):
                top = name.split(".")[0]
                if top == "humanmodel_addon":
                    target = _layer(name)
                    if target is not None and target not in layers:
                        offenders.append(f"{path.relative_to(REPO)}:{line} ({layer}) imports {name}")
                elif top not in STDLIB and top not in third_party:
                    offenders.append(f"{path.relative_to(REPO)}:{line} ({layer}) imports {name}")
    assert not offenders, "layer rules of ARCHITECTURE.md broken:\n" + "\n".join(offenders)


def test_the_package_root_and_the_first_registration_tier_import_no_core():
    offenders = []
    roots = [PACKAGE / "__init__.py", REPO / "__init__.py"]
    for path in roots:
        offenders += [f"{path.name}:{line} imports {name} at module level"
                      for line, name in _imports(path, top_level_only=True) if name != "__future__"]
    for name in TIER_ONE:
        path = PACKAGE / "blender" / f"{name}.py"
        for line, module in _imports(path, top_level_only=True):
            allowed = module.split(".")[0] in STDLIB | {"bpy"} or module in {
                f"humanmodel_addon.blender.{m}" for m in TIER_ONE} or module == "humanmodel_addon.blender"
            if not allowed:
                offenders.append(f"blender/{name}.py:{line} imports {module} at module level")
    assert not offenders, "registration must stay two-tier:\n" + "\n".join(offenders)


def test_no_import_cycle_at_module_level_in_the_core():
    graph = {}
    for path in sorted((PACKAGE / "core").rglob("*.py")):
        me = _module_name(path)
        deps = set()
        for _, name in _imports(path, top_level_only=True):
            if _layer(name) == "core":
                # "from . import x" names a module or a symbol; keep the longest known module prefix
                deps.add(name)
        graph[me] = deps
    known = set(graph)

    def resolve(name):
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name

    graph = {m: {resolve(d) for d in deps} - {m, "", "humanmodel_addon.core"} for m, deps in graph.items()}
    state, cycle = {}, []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycle.append(" -> ".join(stack[stack.index(d):] + [d]) if d in stack else f"{m} -> {d}")
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycle, "module-level import cycles in the core:\n" + "\n".join(cycle)


#: The Blender layer's modules that import no Blender module, and why they still belong there (not pure helpers:
#: the rest of the core's kind of work goes to core/).
BLENDER_WITHOUT_BPY = {
    "__init__": "the package",
    "dependencies": "the first registration tier's wheel check, importable whatever is missing",
    "runtime": "the add-on's per-scene state between operators",
    "template_cache": "the extension's warm-up thread when Blender enables it",
}


def test_the_blender_layer_holds_no_pure_helpers():
    offenders = []
    for path in sorted((PACKAGE / "blender").glob("*.py")):
        blender = {"bpy", "bmesh", "mathutils", "bpy_extras", "gpu"}
        if not any(name.split(".")[0] in blender for _, name in _imports(path)) \
                and path.stem not in BLENDER_WITHOUT_BPY:
            offenders.append(f"blender/{path.name}")
    assert not offenders, ("modules of the Blender layer that use no Blender module belong in core/ (or, if they "
                           f"are Blender glue, in BLENDER_WITHOUT_BPY with why): {offenders}")


def _stage_table(path: pathlib.Path) -> list:
    """The first column of the table whose header starts with ``| stage |``, backticks stripped."""
    lines = path.read_text().splitlines()
    (start,) = [i for i, line in enumerate(lines) if line.startswith("| stage |")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append(line.split("|")[1].strip().strip("`"))
    return rows


def test_architecture_md_and_the_readme_list_the_stages_of_the_orchestrator_in_order():
    from humanmodel_addon.core.pipeline import STAGES

    names = [name for name, _ in STAGES]
    for doc in ("ARCHITECTURE.md", "README.md"):
        assert _stage_table(REPO / doc) == names, f"{doc}'s stage table differs from pipeline.STAGES {names}"
