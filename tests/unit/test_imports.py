"""The package's import graph: no cycle between files, none between folders, no stage importing
another stage, no file over 400 lines and no stage module over 120 (issue 14's rules).

Every ``import`` counts, including those inside functions (a lazy import still ties the modules
together). A top-level module (``rmpcli/cli.py``) is its own folder node; a package folder
(``rmpcli/engine/``) is one node for the folder graph.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "rmpcli"
STAGE_MODULES = {"preprocess", "select_nominal", "fit_potential", "fit_metric", "build_tree", "simulate", "evaluate"}


def _modules() -> dict[str, Path]:
    out = {}
    for f in PKG.rglob("*.py"):
        parts = f.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("rmpcli"):
                mod = node.module or ""
                # `from rmpcli.x import y` imports module rmpcli.x.y if it exists, else the name y of rmpcli.x
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.startswith("rmpcli")]
            graph[m].update(t for t in targets if t in mods and t != m)
    return graph


def _folder(m: str) -> str:
    parts = m.split(".")
    return ".".join(parts[:2]) if len(parts) >= 2 and (PKG / parts[1]).is_dir() else m


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its nodes in order), or None: depth-first search with colours."""
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        colour[n] = 1
        stack.append(n)
        for t in sorted(graph.get(n, ())):
            if colour.get(t) == 1:
                return [*stack[stack.index(t):], t]
            if t not in colour and (found := visit(t)):
                return found
        stack.pop()
        colour[n] = 2
        return None

    for n in sorted(graph):
        if n not in colour and (found := visit(n)):
            return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_only_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_between_files():
    graph = _edges(_modules())
    assert sum(len(v) for v in graph.values()) > 100  # the parser sees the package's imports
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_no_import_cycle_between_folders():
    folders: dict[str, set[str]] = {}
    for m, targets in _edges(_modules()).items():
        folders.setdefault(_folder(m), set()).update(_folder(t) for t in targets if _folder(t) != _folder(m))
    # the package's __init__ (rmpcli) only re-exports: it is left out, or every folder would depend on all
    folders = {k: {t for t in v if t != "rmpcli"} for k, v in folders.items() if k != "rmpcli"}
    assert _cycle(folders) is None, " -> ".join(_cycle(folders) or [])


def test_no_stage_module_imports_another_and_sizes_stay_small():
    mods = _modules()
    graph = _edges(mods)
    for s in STAGE_MODULES:
        m = f"rmpcli.stages.{s}"
        assert not {t for t in graph[m] if t.rsplit(".", 1)[-1] in STAGE_MODULES}, m
        assert len(mods[m].read_text().splitlines()) <= 120, m
    long = {m: n for m, f in mods.items() if (n := len(f.read_text().splitlines())) > 400}
    assert not long, long
