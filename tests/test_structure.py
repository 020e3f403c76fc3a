"""The repository's shape, as the design asks it: one readable module per stage of the engine,
speed in ``pipeline/fast/`` behind the dispatcher, dependencies pointing one way (pipeline never
imports explorer), and over the whole tree — pipeline/, explorer/, tests/, scripts/, app.py — no
import cycle, no reach-in for another module's private names, small units."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PIPELINE = ROOT / "pipeline"
EXPLORER = ROOT / "explorer"
TESTS = ROOT / "tests"
CORE_STAGES = ("scene", "vertex", "clip", "project", "rasterize", "depth", "interpolate",
               "lighting", "shade", "output", "frame", "explain", "stages")


def modules():
    return sorted(PIPELINE.rglob("*.py"))


def tree():
    """Every module of the repository. Not tests/submissions/: those are students' files (some
    hostile on purpose), the grader's input, not modules of this project."""
    tests = [p for p in sorted(TESTS.rglob("*.py")) if "submissions" not in p.parts]
    return (modules() + sorted(EXPLORER.rglob("*.py")) + tests
            + sorted((ROOT / "scripts").glob("*.py")) + [ROOT / "app.py"])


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


def import_graph() -> dict:
    """{module: the modules of ``tree()`` it imports}. ``from package import name`` is an edge
    to the submodule ``package.name`` when there is one, else to ``package``; a package's
    ``__init__`` running before its submodules is not an edge (it would make every package that
    re-exports its parts a cycle). tests/'s helpers are imported by their bare names (conftest
    puts tests/ on the path)."""
    paths = {name_of(p): p for p in tree()}
    helpers = {p.stem: name_of(p) for p in TESTS.glob("*.py")}

    def known(mod):
        head, _, rest = mod.partition(".")
        if head in helpers:
            mod = helpers[head] + (f".{rest}" if rest else "")
        while mod not in paths and "." in mod:
            mod = mod.rsplit(".", 1)[0]
        return mod if mod in paths else None

    graph = {}
    for name, path in paths.items():
        deps = set()
        for mod, names in imports(path):
            if not mod:
                continue
            target = known(mod)
            subs = [m for m in (known(f"{mod}.{n}") for n in names) if m != target]
            deps.update(subs)
            if len(subs) < len(names) or not names:  # a name of the module, or the module
                deps.add(target)
        graph[name] = {d for d in deps if d and d != name}
    return graph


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


def test_no_import_cycle_anywhere():
    """Among all modules of pipeline/, explorer/, tests/, scripts/ and app.py, module-level and
    function-level imports alike: no module reaches itself again."""
    graph = import_graph()
    state, trail = {}, []

    def visit(n):
        if state.get(n) == "done":
            return
        if state.get(n) == "open":
            loop = trail[trail.index(n):] + [n]
            pytest.fail("import cycle: " + " -> ".join(loop))
        state[n] = "open"
        trail.append(n)
        for d in sorted(graph[n]):
            visit(d)
        trail.pop()
        state[n] = "done"

    for n in sorted(graph):
        visit(n)


def test_no_module_imports_another_modules_private_names():
    offenders = [f"{path.relative_to(ROOT)} imports {', '.join(private)} from {mod}"
                 for path in tree() for mod, names in imports(path)
                 if (private := [n for n in names if n.startswith("_") and not n.startswith("__")])]
    assert not offenders, "private names imported: " + "; ".join(offenders)


def test_dependencies_point_one_way():
    """The engine never imports the explorer (at module level or inside a function)."""
    offenders = [f"{path.relative_to(ROOT)} imports {mod}" for path in modules()
                 for mod, _ in imports(path) if (mod or "").split(".")[0] == "explorer"]
    assert not offenders, "pipeline/ depends on explorer/: " + "; ".join(offenders)


def _too_big(paths, max_lines, max_function_lines, lines_too=lambda path: True) -> list[str]:
    out = []
    for path in paths:
        text = path.read_text()
        lines = text.count("\n")
        if lines_too(path) and lines > max_lines:
            out.append(f"{path.relative_to(ROOT)}: {lines} lines (at most {max_lines})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > max_function_lines:
                    out.append(f"{path.relative_to(ROOT)}: {node.name} is {n} lines (at most "
                               f"{max_function_lines})")
    return out


def test_small_units():
    """pipeline/: a core module at most 450 lines (pipeline/fast/ is exempt), a function at most
    100; explorer/: a module at most 600 lines, a function at most 80."""
    big = _too_big(modules(), 450, 100, lambda p: not name_of(p).startswith("pipeline.fast"))
    big += _too_big(sorted(EXPLORER.rglob("*.py")), 600, 80)
    assert not big, "too big: " + "; ".join(big)


def test_no_process_parameters_in_the_engine():
    import inspect

    from pipeline import render
    assert "processes" not in inspect.signature(render).parameters
