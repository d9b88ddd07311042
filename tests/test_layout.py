"""The layout is the architecture: imports run only down the layers, no circle, short files."""

import ast
from pathlib import Path

CAMS = Path(__file__).resolve().parents[1] / "cams"
#: Each package may import only packages of a lower rank (and itself).
LAYERS = {
    "config": 0,
    "world": 1,
    "net": 1,
    "drivers": 2,
    "planning": 2,
    "motion": 3,
    "team": 4,
    "runtime": 5,
    "tools": 6,
}
#: cams/cli, cams/console (the browser console, beside the CLI that starts it) and
#: cams/behavior.py (the plug-in API's stable path) sit above all
TOP = 7
MAX_LINES = 500


def _module(path: Path) -> str:
    parts = path.relative_to(CAMS.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every cams module this file imports, lazily or for type checking included."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cams"):
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                out.add(sub if _exists(sub) else node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("cams")}
    return out


def _exists(module: str) -> bool:
    base = CAMS.parent.joinpath(*module.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _rank(module: str) -> int:
    parts = module.split(".")
    return LAYERS.get(parts[1], TOP) if len(parts) > 1 else TOP


def _graph() -> dict[str, set[str]]:
    return {_module(p): _imports(p) for p in CAMS.rglob("*.py")}


def test_imports_run_only_down_the_layers():
    upward = [
        f"{mod} imports {dep}"
        for mod, deps in _graph().items()
        for dep in deps
        if _rank(dep) > _rank(mod)
        or (_rank(dep) == _rank(mod) < TOP and dep.split(".")[1] != mod.split(".")[1])
    ]
    assert upward == []


def test_no_import_circle():
    graph = _graph()
    state: dict[str, int] = {}
    circles = []

    def visit(mod: str, trail: list[str]) -> None:
        state[mod] = 1
        for dep in sorted(graph.get(mod, ())):
            if state.get(dep) == 1:
                circles.append(" -> ".join([*trail[trail.index(dep) :], dep]))
            elif dep not in state:
                visit(dep, [*trail, dep])
        state[mod] = 2

    for mod in sorted(graph):
        if mod not in state:
            visit(mod, [mod])
    assert circles == []


def test_no_module_over_500_lines():
    long = {
        str(p.relative_to(CAMS.parent)): n
        for p in CAMS.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}
