"""The engine's shape, as the design asks it: one readable module per stage, speed in
``pipeline/fast/`` behind the dispatcher, no import cycles, no reach-ins, small units."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PIPELINE = ROOT / "pipeline"
CORE_STAGES = ("scene", "vertex", "clip", "project", "rasterize", "depth", "interpolate",
               "lighting", "shade", "output", "frame", "explain", "stages")


def modules():
    return sorted(PIPELINE.rglob("*.py"))


def name_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path):
    """(module imported, names) for every import of ``path``, relative ones resolved (at
    module level and inside functions alike)."""
    pkg = name_of(path) if path.name == "__init__.py" else name_of(path).rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = pkg.split(".")
            if node.level:
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            names = [a.name for a in node.names]
            if node.level and not node.module:      # from . import x: modules x
                for n in names:
                    yield f"{mod}.{n}", []
            else:
                yield mod, names
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []


def test_one_module_per_stage_in_pipeline_order():
    for stage in CORE_STAGES:
        assert (PIPELINE / f"{stage}.py").is_file(), stage
    assert not (PIPELINE / "render.py").exists()     # the module is not named like render()
    assert not (PIPELINE / "parallel.py").exists()


def test_the_core_never_imports_fast():
    for path in modules():
        name = name_of(path)
        if name.startswith("pipeline.fast") or name in ("pipeline.engine", "pipeline"):
            continue
        for mod, _ in imports(path):
            assert not (mod or "").startswith("pipeline.fast"), f"{name} imports {mod}"


def test_no_import_cycles_in_pipeline():
    graph = {}
    for path in modules():
        deps = set()
        for mod, _ in imports(path):
            if mod and mod.startswith("pipeline") and mod != "pipeline":
                while mod not in {name_of(p) for p in modules()} and "." in mod:
                    mod = mod.rsplit(".", 1)[0]
                deps.add(mod)
        graph[name_of(path)] = deps - {name_of(path)}
    graph.pop("pipeline", None)
    state = {}

    def visit(n, trail):
        if state.get(n) == "done":
            return
        assert state.get(n) != "open", "import cycle: " + " -> ".join(trail + [n])
        state[n] = "open"
        for d in graph.get(n, ()):
            if d != "pipeline":
                visit(d, trail + [n])
        state[n] = "done"

    for n in graph:
        visit(n, [])


@pytest.mark.parametrize("path", modules() + [ROOT / "explorer" / "bench" / "run.py"],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_another_modules_private_names(path):
    for mod, names in imports(path):
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, f"{path.name} imports {private} from {mod}"


def test_small_units():
    for path in modules():
        lines = path.read_text().count("\n")
        if not name_of(path).startswith("pipeline.fast"):
            assert lines <= 450, f"{path.name}: {lines} lines"
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                assert n <= 100, f"{path.name}: {node.name} is {n} lines"


def test_no_process_parameters_in_the_engine():
    import inspect

    from pipeline import render
    assert "processes" not in inspect.signature(render).parameters
