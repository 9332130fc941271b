"""The typed layout of every artifact kind, declared once (:class:`Kind`, :class:`Entry`): checked when an
artifact is written and when it is read, and rendered into ``docs/artifacts.md``'s tables.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: dtype names an entry may declare -> the numpy dtype kinds each accepts
DTYPES: dict[str, str] = {"float": "f", "float32": "f", "int": "iu", "bool": "b", "str": "U"}


@dataclass(frozen=True)
class Entry:
    """One dataset under ``/data``.

    Attributes:
        path: ``/``-separated path; ``<name>`` segments stand for every key of that group, ``NN``
            for the numbered layers of a network (``00``, ``01``, ...). A segment ``<s>`` stands for
            every key of that group (``subtasks/<s>/x``: each subtask has ``x``; the group has at least
            one key).
        shape: a tuple of dimensions, ``()`` a scalar: an int, a symbol (the same symbol must have the
            same size wherever it occurs, within one ``<s>`` key for rows under a placeholder), ``K+1``
            (one more than ``K``) or ``*`` (any size). The symbols of :mod:`rmpcli.io.kind_tables`: K
            demonstrations; n resampled points per demo, N = K·n; R raw samples (every loaded sample of
            every demo); m a subtask's dimension (3 for a robot's control points); T the potential's
            centres; W a warp's centres; the rollouts' R rollouts (``R`` again there: a rollouts artifact
            has no raw samples), S recorded samples, O obstacles, C checked contacts, V fired events, P
            pushes, U the updates of a training history.
        dtype: a key of :data:`DTYPES` (``str`` with shape ``()``: a scalar string).
        doc: unit, frame and meaning (the doc's last column); "unit" is the task's length unit
            (``task.units``: mm for LASA, m for robots).
        when: ``""`` every artifact of the kind has it; else a key of :attr:`Kind.when` (required in
            the artifacts that condition holds for) or ``"optional"`` (written by some runs only;
            checked where present).
    """

    path: str
    shape: tuple[int | str, ...]
    dtype: str
    doc: str
    when: str = ""


@dataclass(frozen=True)
class Condition:
    """Rows required only in some artifacts: those whose root attribute ``attr`` (``a/b``; a
    ``<s>`` segment is read per key of that group, and the rows are then required for the keys whose
    value matches, ``<s>`` filled in) equals ``value`` (``"a|b"``: one of them; ``"*"``: has the
    attribute at all).
    ``label`` is how the doc names them."""

    attr: str
    value: str
    label: str
    fills: str = "<s>"  # the path placeholder a matching key fills (rows without it: required once)


@dataclass(frozen=True)
class Kind:
    """One artifact kind: what writes it, its version, its root attributes and its datasets (one
    :class:`Entry` each; the entries themselves are in :mod:`rmpcli.io.kind_tables`).

    :func:`layout_error` is the one check; :func:`render_table` writes a kind's doc table, and
    ``python -m rmpcli.io docs/artifacts.md`` (:mod:`rmpcli.io.__main__`) rewrites them in place
    (``tests/unit/test_layouts.py`` fails when the doc and this declaration differ).
    """

    name: str
    producer: str  # the command that writes it (its file in a run folder: rmpcli/stages/table.py)
    version: int  # the schema version written
    min_version: int  # the oldest still read
    attrs: tuple[str, ...]  # root attributes every artifact of the kind has
    entries: tuple[Entry, ...]
    when: Mapping[str, Condition] = field(default_factory=dict)


# ------------------------------------------------------------------------------------ the check


class _Dims:
    """Symbol -> size bindings: global ones, and per placeholder key for rows under a ``<s>``."""

    def __init__(self) -> None:
        self.bound: dict[tuple[str, tuple[str, ...]], int] = {}

    def check(self, shape: tuple[int, ...], spec: tuple[int | str, ...], scope: tuple[str, ...]) -> str | None:
        """None when ``shape`` fits ``spec`` (binding new symbols), else what was expected."""
        if len(shape) != len(spec):
            return f"{len(spec)} dimension(s) {_fmt_shape(spec)}"
        for size, dim in zip(shape, spec, strict=True):
            if dim == "*":
                continue
            if isinstance(dim, int):
                if size != dim:
                    return _fmt_shape(spec)
                continue
            name, plus = (dim.split("+")[0], int(dim.split("+")[1])) if "+" in dim else (dim, 0)
            want = self.lookup(name, scope)
            if want is None:
                self.bound[(name, scope)] = size - plus
            elif size != want + plus:
                return f"{_fmt_shape(spec)} with {name} = {want}"
        return None

    def lookup(self, name: str, scope: tuple[str, ...]) -> int | None:
        for k in range(len(scope), -1, -1):
            if (name, scope[:k]) in self.bound:
                return self.bound[(name, scope[:k])]
        return None


def _fmt_shape(spec: tuple[int | str, ...]) -> str:
    return "(" + ", ".join(str(d) for d in spec) + ("," if len(spec) == 1 else "") + ")"


def _expand(tree: Any, parts: list[str], done: list[str], scope: tuple[str, ...], only: Mapping[str, str]
            ) -> Iterator[tuple[str, Any, tuple[str, ...]]]:
    """(concrete path, value or None if absent / an empty group, placeholder keys) for each match.
    ``only`` {placeholder: key}: that placeholder stands for that one key (a conditional row)."""
    if not parts:
        yield "/".join(done), tree, scope
        return
    head, rest = parts[0], parts[1:]
    if not isinstance(tree, Mapping):
        yield "/".join(done) or "/", _NOT_GROUP, scope
        return
    if head in only:
        key = only[head]
        if key not in tree:
            yield "/".join([*done, key]), None, scope
            return
        yield from _expand(tree[key], rest, [*done, key], (*scope, f"{head}={key}"), only)
        return
    if head == "NN" or (head.startswith("<") and head.endswith(">")):
        keys = [k for k in tree if str(k).isdigit()] if head == "NN" else list(tree)
        if not keys:
            yield "/".join([*done, head]) + " (an empty group)", None, scope
        for key in keys:
            sub = scope if head == "NN" else (*scope, f"{head}={key}")
            yield from _expand(tree[key], rest, [*done, str(key)], sub, only)
        return
    if head not in tree:
        yield "/".join([*done, head]), None, scope
        return
    yield from _expand(tree[head], rest, [*done, head], scope, only)


_NOT_GROUP = object()


def _holds(attrs: Any, parts: list[str], value: str) -> list[str | None]:
    """The keys of the ``<s>`` group for which the attribute path holds ``value`` ([None]: a path
    without a placeholder that holds it; []: none)."""
    head, rest = parts[0], parts[1:]
    if not isinstance(attrs, Mapping):
        return []
    if head == "<s>":
        return [k for k, sub in attrs.items() if _holds(sub, rest, value)]
    if not rest:
        return [None] if (head in attrs if value == "*" else attrs.get(head) in value.split("|")) else []
    return _holds(attrs.get(head), rest, value)


def _rows(kind: Kind, attrs: Mapping[str, Any]) -> Iterator[tuple[Entry, dict[str, str], bool]]:
    """(entry, {placeholder: key} that a condition restricts it to, required?) for every row that
    applies, the rows without a placeholder first (so that a symbol they bind, such as a demos
    artifact's N, holds under every placeholder key too)."""
    rows: list[tuple[Entry, dict[str, str], bool]] = []
    for e in kind.entries:
        if e.when in ("", "optional"):
            rows.append((e, {}, e.when == ""))
            continue
        cond = kind.when[e.when]
        keys = _holds(attrs, cond.attr.split("/"), cond.value)
        if cond.fills not in e.path.split("/"):
            keys = keys[:1]
        rows += [(e, {} if key is None or cond.fills not in e.path.split("/") else {cond.fills: str(key)}, True)
                 for key in keys]
    yield from sorted(rows, key=lambda row: "<" in row[0].path or "/NN/" in row[0].path)


def _dtype_ok(value: Any, dtype: str) -> bool:
    if dtype == "str" and isinstance(value, str):
        return True
    if not isinstance(value, np.ndarray):
        return False
    if dtype == "str" and value.size == 0 and value.dtype.kind == "S":  # an empty list of names, as rmpcli
        return True  # before December 20 2026 stored it (bytes); the same artifact schema
    return value.dtype.kind in DTYPES[dtype] and (dtype != "float32" or value.dtype == np.float32)


def _shape_of(value: Any) -> tuple[int, ...]:
    return () if isinstance(value, str) else tuple(value.shape)


def _declared_paths(rows: list[tuple[Entry, dict[str, str], bool]]) -> list[list[str]]:
    """The paths the applicable rows declare, a condition's key filled in."""
    return [[only.get(seg, seg) for seg in e.path.split("/")] for e, only, _ in rows]


def _undeclared(declared: list[list[str]], tree: Mapping[str, Any], prefix: list[str]) -> str | None:
    """The first dataset of ``tree`` that no applicable row declares, or None."""
    for key, value in tree.items():
        path = [*prefix, str(key)]
        if isinstance(value, Mapping):
            if not any(_covers(d, path, prefix_only=True) for d in declared):
                return "/".join(path) + "/"
            found = _undeclared(declared, value, path)
            if found:
                return found
        elif not any(_covers(d, path) for d in declared):
            return "/".join(path)
    return None


def _covers(decl: list[str], path: list[str], prefix_only: bool = False) -> bool:
    if len(decl) < len(path) or (not prefix_only and len(decl) != len(path)):
        return False
    for d, p in zip(decl, path, strict=False):
        if d == p or (d.startswith("<") and d.endswith(">")) or (d == "NN" and p.isdigit()):
            continue
        return False
    return True


def layout_error(kind: Kind, data: Mapping[str, Any], attrs: Mapping[str, Any], *, strict: bool = False) -> str | None:
    """What is wrong with an artifact of ``kind`` holding ``data`` (``/data``) and root ``attrs``,
    in a few words naming the path (``no /data/subtasks/gripper/x``, ``/data/t is (3, 2), the layout
    has (S,)``); None when it has the documented layout. ``strict``: a dataset that no row applying
    to this artifact declares is an error too (the writer's check: nothing undocumented is written)."""
    missing = [a for a in kind.attrs if a not in attrs]
    if missing:
        return f"no root attribute {missing[0]!r}"
    dims = _Dims()
    rows = list(_rows(kind, attrs))
    for e, only, required in rows:
        for concrete, value, scope in _expand(data, e.path.split("/"), [], (), only):
            if value is _NOT_GROUP:
                return f"/data/{concrete} is a dataset where the layout has a group"
            if value is None:
                if required:
                    return f"no /data/{concrete}"
                continue
            if isinstance(value, Mapping):
                return f"/data/{concrete} is a group where the layout has a dataset"
            if isinstance(value, (np.generic, bool, int, float)):  # a scalar, stored as a 0-d dataset
                value = np.asarray(value)
            if not _dtype_ok(value, e.dtype):
                found = "str" if isinstance(value, str) else getattr(value, "dtype", type(value).__name__)
                return f"/data/{concrete} has dtype {found}, the layout has {e.dtype}"
            wrong = dims.check(_shape_of(value), e.shape, scope)
            if wrong:
                return f"/data/{concrete} has shape {_shape_of(value)}, the layout has {wrong}"
    if strict:
        extra = _undeclared(_declared_paths(rows), data, [])
        if extra:
            return (f"/data/{extra} is not in the {kind.name!r} layout for this artifact "
                    "(rmpcli/io/kind_tables.py, docs/artifacts.md)")
    return None


# ---------------------------------------------------------------------------------- the doc tables

_BEGIN = "<!-- layout:{} (generated from rmpcli/io/kind_tables.py: python -m rmpcli.io docs/artifacts.md) -->"
_END = "<!-- /layout:{} -->"


def render_table(kind: Kind) -> str:
    """The Markdown table of ``kind``'s datasets, one row per entry."""
    lines = ["| path under `/data` | shape | dtype | unit / frame / meaning | present |", "|---|---|---|---|---|"]
    for e in kind.entries:
        present = "always" if e.when == "" else ("some runs" if e.when == "optional" else kind.when[e.when].label)
        shape = "scalar" if not e.shape else _fmt_shape(e.shape)
        lines.append(f"| `{e.path}` | {shape} | {e.dtype} | {e.doc.replace('|', '∣')} | {present} |")
    attrs = ", ".join(f"`{a}`" for a in kind.attrs)
    lines.append("")
    lines.append(f"Root attributes every `{kind.name}` artifact has: {attrs}.")
    return "\n".join(lines)


def render_kinds_table(kinds: Mapping[str, Kind]) -> str:
    lines = ["| kind | produced by | schema version |", "|---|---|---|"]
    for k in kinds.values():
        reads = "" if k.min_version == k.version else f" (reads {k.min_version}-{k.version})"
        lines.append(f"| `{k.name}` | `{k.producer}` | {k.version}{reads} |")
    return "\n".join(lines)


def blocks(kinds: Mapping[str, Kind]) -> dict[str, str]:
    """Marker name -> generated text for every generated block of the doc."""
    return {"kinds": render_kinds_table(kinds), **{k.name: render_table(k) for k in kinds.values()}}


def rewrite_doc(text: str, kinds: Mapping[str, Kind]) -> str:
    """``text`` with every generated block replaced by the current rendering (a block missing from
    the doc is a ValueError naming it)."""
    for name, body in blocks(kinds).items():
        begin, end = _BEGIN.format(name), _END.format(name)
        if begin not in text or end not in text:
            raise ValueError(f"docs/artifacts.md has no generated block {name!r} ({begin} ... {end})")
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = f"{head}{begin}\n{body}\n{end}{tail}"
    return text
