"""Small pieces: no function in rmpcli/ over 80 lines, no signature over 8 parameters, ≥ 95 % of arguments
annotated. A wider signature is allowed only where the line above its ``def`` (or its decorators) says why,
starting ``# flat arguments:`` (a numba kernel, a typer command with one parameter per option)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "rmpcli"
MAX_LINES, MAX_PARAMS, MIN_ANNOTATED = 80, 8, 0.95
MARKER = "# flat arguments:"


def _functions():
    for path in sorted(ROOT.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                a = node.args
                params = [p for p in (*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg)
                          if p is not None and p.arg not in ("self", "cls")]
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                above = lines[first - 2].strip() if first >= 2 else ""
                yield f"{path.relative_to(ROOT.parent)}:{node.lineno} {node.name}", node, params, above


def test_no_function_is_longer_than_80_lines():
    long = [f"{name} ({node.end_lineno - node.lineno + 1} lines)" for name, node, _, _ in _functions()
            if node.end_lineno - node.lineno + 1 > MAX_LINES]
    assert not long, "split these: " + "; ".join(long)


def test_no_signature_has_more_than_8_parameters_unless_it_says_why():
    wide = [f"{name} ({len(params)})" for name, _, params, above in _functions()
            if len(params) > MAX_PARAMS and not above.startswith(MARKER)]
    assert not wide, f"group these parameters, or say why above the def with {MARKER!r}: " + "; ".join(wide)
    said = [above for _, _, params, above in _functions() if above.startswith(MARKER)]
    assert all(len(s) > len(MARKER) + 10 for s in said), "a `# flat arguments:` comment must say why"


def test_95_percent_of_arguments_are_annotated():
    params = [p for _, _, ps, _ in _functions() for p in ps]
    bare = [p for p in params if p.annotation is None]
    assert 1 - len(bare) / len(params) >= MIN_ANNOTATED, f"{len(bare)} of {len(params)} arguments unannotated"


def test_each_module_docstring_says_what_the_module_is_in_a_few_lines():
    """The detail (method, shapes, units, frames) lives at the function or class it describes."""
    long = []
    for path in sorted(ROOT.rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        if len(doc.split()) > 60 or len(doc.splitlines()) > 5:
            long.append(f"{path.relative_to(ROOT.parent)} ({len(doc.split())} words)")
    assert not long, "shorten these module docstrings: " + "; ".join(long)
