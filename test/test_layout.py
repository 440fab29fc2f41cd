"""The package's layout from its AST: no module over ``MAX_LINES`` lines and no import cycle
among transfer_alignment modules (function-level imports included), and the checks
themselves catching a long module and a cycle in a made-up package."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parents[1] / "transfer_alignment"
MAX_LINES = 600


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file of every module of the package at ``root`` (a package's
    ``__init__.py`` under the package's name)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its body (``from pkg import
    name`` counts as importing ``pkg.name`` when that is a module, else ``pkg``)."""
    mods = modules(root)
    graph: dict[str, set[str]] = {name: set() for name in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        here = name.split(".") if is_pkg else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else []
                stem = ".".join(base + ([node.module] if node.module else []))
                targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in mods else stem
                           for a in node.names]
            for target in targets:
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def long_modules(root: Path, limit: int = MAX_LINES) -> dict[str, int]:
    """Module -> line count of those longer than ``limit``."""
    counts = {name: len(path.read_text().splitlines()) for name, path in modules(root).items()}
    return {name: n for name, n in counts.items() if n > limit}


def test_no_module_of_the_package_is_over_600_lines():
    assert long_modules(PACKAGE_ROOT) == {}


def test_no_import_cycle_among_the_package_modules():
    graph = import_graph(PACKAGE_ROOT)
    assert "transfer_alignment.align.loop" in graph["transfer_alignment.align.aligner"]
    assert cycles(graph) == []


def test_the_aligner_rooms_import_one_way():
    """guards -> pairing -> loop -> machine -> aligner: no room imports one after it."""
    graph = import_graph(PACKAGE_ROOT)
    rooms = ["events", "guards", "pairing", "health", "loop", "machine", "aligner"]
    names = [f"transfer_alignment.align.{r}" for r in rooms]
    for i, name in enumerate(names):
        assert not graph[name] & set(names[i + 1:]), name


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_checks_find_a_cycle_and_a_long_module(tmp_path):
    """A cycle through a relative, an absolute and a function-level import, and a module of
    601 lines; a one-way package passes."""
    root = _package(tmp_path, {
        "__init__.py": "",
        "a.py": "from . import b\n",
        "sub/__init__.py": "",
        "sub/c.py": "def f():\n    from pkg.a import thing\n",
        "b.py": "from .sub.c import f\n" + "x = 1\n" * 600,
        "d.py": "import pkg.b\n",
    })
    graph = import_graph(root)
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.sub.c"] == {"pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]
    assert long_modules(root) == {"pkg.b": 601}
    (root / "sub" / "c.py").write_text("def f():\n    return 1\n")
    assert cycles(import_graph(root)) == []
