"""Pipeline artifacts (one HDF5 file per stage output): the :class:`Artifact` type and its layout, the schema
versions, and reading (writing: :mod:`rmpcli.io.h5write`). These two are the only modules that touch h5py
(imported lazily, so that importing ``rmpcli.io`` stays cheap).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rmpcli.errors import ArtifactError, RmpError
from rmpcli.io.atomic import (  # noqa: F401  (re-exported: rmpcli.io's API)
    ensure_outputs_free,
    write_json_atomic,
    write_text_atomic,
)
from rmpcli.io.kind_tables import KINDS
from rmpcli.io.kinds import layout_error

if TYPE_CHECKING:  # pragma: no cover
    import h5py

__all__ = [
    "KIND_PRODUCER",
    "MIN_SCHEMA_VERSION",
    "SCHEMA_VERSION",
    "Artifact",
    "array_digest",
    "ensure_outputs_free",
    "non_finite_path",
    "read_artifact",
    "write_json_atomic",
    "write_text_atomic",
]

#: current schema version written for each artifact kind (rmpcli/io/kind_tables.py)
SCHEMA_VERSION: dict[str, int] = {k: kind.version for k, kind in KINDS.items()}

#: oldest schema version of each kind this rmpcli can still read
MIN_SCHEMA_VERSION: dict[str, int] = {k: kind.min_version for k, kind in KINDS.items()}

#: the command that produces each kind (named in "missing file" errors)
KIND_PRODUCER: dict[str, str] = {k: kind.producer for k, kind in KINDS.items()}

#: numpy dtype kinds that can be stored: bool, signed/unsigned int, float, complex,
#: fixed-length bytes, unicode str (stored as variable-length UTF-8)
_STORABLE_KINDS = frozenset("biufcSU")

#: dataset attribute recording the numpy dtype of a ``U`` (str) array
_U_DTYPE_ATTR = "rmp_dtype"

#: provenance keys stored verbatim as text; every other key is stored as JSON
_TEXT_PROVENANCE_KEYS = frozenset({"config_yaml"})


@dataclass
class Artifact:
    """One stage output.

    Attributes:
        kind: one of :data:`SCHEMA_VERSION`'s keys.
        schema_version: layout version of ``data`` for this kind (normally
            ``SCHEMA_VERSION[kind]``).
        attrs: root-level metadata; JSON-serialisable values (numpy scalars/arrays are
            converted to Python numbers/lists when written).
        data: nested ``str -> np.ndarray | str | dict`` tree. Python and numpy scalars
            (bool/int/float/complex) are accepted and stored as 0-d arrays; they read back
            as 0-d ``np.ndarray``. Shapes and units of the arrays are each stage's contract
            (``docs/artifacts.md``).
        provenance: see :func:`rmpcli.io.make_provenance`.
        path: the file it was read from (set by :func:`read_artifact`), else ``None``.

    The on-disk layout (``docs/artifacts.md``):

    * root attributes ``kind`` (str), ``schema_version`` (int64), ``rmpcli_version`` (str) and
      ``attrs_json`` (str: ``json.dumps(Artifact.attrs)``);
    * group ``/provenance``: one variable-length UTF-8 string dataset per provenance key, with
      dataset attribute ``encoding`` = ``"text"`` (``config_yaml``, stored verbatim) or ``"json"``
      (every other key, stored as ``json.dumps(value)``);
    * group ``/data``: mirrors ``Artifact.data``; dict -> group (insertion order kept),
      ``np.ndarray`` -> dataset (same dtype and shape, contiguous, uncompressed),
      ``str`` -> scalar variable-length UTF-8 string dataset, ``str`` array (numpy ``U``) ->
      variable-length UTF-8 string dataset with attribute ``rmp_dtype`` (e.g. ``"<U12"``).

    All writes are atomic (temporary file in the same folder, fsync, ``os.replace``, fsync of
    the folder): a reader sees either the previous file or the complete new one, even if the
    writer is killed.
    """

    kind: str
    schema_version: int
    attrs: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


# --------------------------------------------------------------------------- h5py access


def _h5py() -> Any:
    """The h5py module, imported on first use (~0.1 s)."""
    import h5py

    return h5py


def _open_h5(path: Path, mode: str) -> h5py.File:
    """``h5py.File`` without HDF5 file locking: artifacts are replaced atomically, so locks
    add nothing, and they fail on some network file systems ("unable to lock file")."""
    h5py = _h5py()
    try:
        return h5py.File(path, mode, locking=False, track_order=True if mode == "w" else None)
    except TypeError:  # pragma: no cover - h5py/HDF5 without the locking option
        return h5py.File(path, mode, track_order=True if mode == "w" else None)


# ------------------------------------------------------------------------------ reading


def _attr_str(value: Any) -> str | None:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, str):
        return value
    return None


class _Untrusted(ArtifactError):
    """What rmp never writes, found in a file: the message names the object; the reader adds the file."""


#: bytes: the largest dataset read from a file (every artifact of this project is far smaller; a crafted
#: file whose dataset claims more is refused before anything is allocated)
MAX_DATASET_BYTES = 1 << 30


def _check_dataset(ds: h5py.Dataset) -> None:
    """Refuse what rmp never writes, before reading: a virtual dataset (its data lives in other
    files), any filter (compression or a user-defined one: rmp writes contiguous, unfiltered data),
    a dataset claiming more than :data:`MAX_DATASET_BYTES`."""
    if ds.is_virtual:
        raise _Untrusted(f"dataset {ds.name} is a virtual dataset (its data is in other files); rmp writes "
                            "none: refused")
    filters = list(ds._filters) if hasattr(ds, "_filters") else []
    if filters or ds.compression is not None:
        raise _Untrusted(f"dataset {ds.name} is filtered ({', '.join(map(str, filters)) or ds.compression}); rmp "
                            "writes unfiltered data: refused")
    size = int(np.prod(ds.shape, dtype=np.float64)) * max(int(ds.dtype.itemsize), 1) if ds.shape else 0
    if size > MAX_DATASET_BYTES:
        raise _Untrusted(f"dataset {ds.name} claims {size / 2**30:.1f} GiB (shape {ds.shape}); over the "
                            f"{MAX_DATASET_BYTES / 2**30:.0f} GiB an artifact may hold: refused")


def _read_dataset(ds: h5py.Dataset) -> np.ndarray | str:
    h5py = _h5py()
    if ds.shape is None:
        raise ArtifactError(f"dataset {ds.name} has an empty (null) dataspace")
    _check_dataset(ds)
    info = h5py.check_string_dtype(ds.dtype)
    if info is not None and info.length is None:  # variable-length strings
        values = ds.asstr()[()]
        u_dtype = _attr_str(ds.attrs.get(_U_DTYPE_ATTR))
        if u_dtype is not None and np.dtype(u_dtype).kind == "U":
            return np.asarray(values, dtype=np.dtype(u_dtype))
        if ds.shape == ():
            return str(values)
        return np.asarray(values, dtype=str)
    return np.asarray(ds[...])  # `[...]` keeps 0-d arrays 0-d (`[()]` gives numpy scalars)


def _refuse_links(group: h5py.Group) -> None:
    """rmp writes no links: an external link (a door to another file on the machine) or a soft link
    in a file from someone else is refused, never followed."""
    h5py = _h5py()
    for key in group:
        link = group.get(key, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            raise _Untrusted(f"{group.name.rstrip('/')}/{key} is an external link to {link.filename}:"
                                f"{link.path}; rmp writes none and follows none: refused")
        if isinstance(link, h5py.SoftLink):
            raise _Untrusted(f"{group.name.rstrip('/')}/{key} is a soft link to {link.path}; rmp writes none "
                                "and follows none: refused")


def _read_tree(group: h5py.Group) -> dict[str, Any]:
    h5py = _h5py()
    out: dict[str, Any] = {}
    _refuse_links(group)
    for key, obj in group.items():
        if isinstance(obj, h5py.Group):
            out[key] = _read_tree(obj)
        elif isinstance(obj, h5py.Dataset):
            out[key] = _read_dataset(obj)
        else:
            raise ArtifactError(f"unexpected HDF5 object {obj.name}")
    return out


def _read_provenance(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {}
    _refuse_links(group)
    for key, ds in group.items():
        text = _read_dataset(ds)
        if not isinstance(text, str):
            raise ArtifactError(f"provenance/{key} is not a string dataset")
        encoding = _attr_str(ds.attrs.get("encoding")) or "text"
        out[key] = json.loads(text) if encoding == "json" else text
    return out


def _expected(kinds: tuple[str, ...]) -> str:
    if len(kinds) == 1:
        return repr(kinds[0])
    return "one of " + ", ".join(repr(k) for k in kinds)


def _producers(kinds: tuple[str, ...]) -> str:
    cmds = [f"`{KIND_PRODUCER[k]}`" for k in kinds if k in KIND_PRODUCER]
    return " or ".join(dict.fromkeys(cmds))


def read_artifact(path: Path, kind: str | tuple[str, ...], *, layout: bool = True) -> Artifact:
    """Read an artifact of the given kind(s) eagerly into numpy arrays and str.

    Raises :class:`ArtifactError` with a one-line message if the file is missing, is not
    HDF5 or is truncated, is not an rmp artifact, is of another kind, has a schema
    version outside ``[MIN_SCHEMA_VERSION[kind], SCHEMA_VERSION[kind]]``, or (``layout``) lacks
    a dataset its kind documents or holds one of another dtype or shape
    (:func:`rmpcli.io.kinds.layout_error`; ``layout=False`` reads any tree: the container tests).
    """
    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    for k in kinds:
        if k not in SCHEMA_VERSION:
            raise ValueError(f"unknown artifact kind {k!r}; known: {', '.join(SCHEMA_VERSION)}")
    if not kinds:
        raise ValueError("kind must name at least one artifact kind")

    if not path.exists():
        hint = _producers(kinds)
        what = _expected(kinds)
        raise ArtifactError(
            f"{path} does not exist (a {what} artifact" + (f", produced by {hint})" if hint else ")")
        )
    if path.is_dir():
        raise ArtifactError(f"{path} is a directory, not an rmp artifact file")
    try:
        fh = _open_h5(path, "r")
    except PermissionError:
        raise ArtifactError(f"cannot read {path}: permission denied") from None
    except OSError as exc:
        detail = str(exc).split("(", 1)[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise ArtifactError(f"{path} is truncated or not an HDF5 file ({detail})") from None

    try:
        with fh as f:
            found_kind = _attr_str(f.attrs.get("kind"))
            if found_kind is None:
                raise ArtifactError(f"{path} is not an rmp artifact (no 'kind' attribute)")
            if found_kind not in kinds:
                raise ArtifactError(f"{path} is a {found_kind!r} artifact; expected {_expected(kinds)}")
            raw_version = f.attrs.get("schema_version")
            try:
                version = int(raw_version)
            except (TypeError, ValueError):
                raise ArtifactError(f"{path} is not an rmp artifact (no valid 'schema_version')") from None
            newest = SCHEMA_VERSION[found_kind]
            oldest = MIN_SCHEMA_VERSION.get(found_kind, newest)
            writer = _attr_str(f.attrs.get("rmpcli_version")) or "unknown"
            if version > newest:
                raise ArtifactError(
                    f"{path} was written by a newer rmpcli ({writer}; {found_kind} schema v{version} > "
                    f"v{newest}); upgrade rmpcli"
                )
            if version < oldest:
                raise ArtifactError(
                    f"{path} was written by an older rmpcli ({writer}; {found_kind} schema v{version} < "
                    f"v{oldest}, no longer supported); re-run `{KIND_PRODUCER.get(found_kind, 'its stage')}`"
                )
            attrs_text = _attr_str(f.attrs.get("attrs_json"))
            attrs = json.loads(attrs_text) if attrs_text else {}
            _refuse_links(f)
            provenance = _read_provenance(f["provenance"]) if "provenance" in f else {}
            data = _read_tree(f["data"]) if "data" in f else {}
    except _Untrusted as exc:
        raise ArtifactError(f"{path}: {exc}") from None
    except RmpError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:  # incl. JSON/Unicode errors
        raise ArtifactError(f"{path} is truncated or corrupt ({type(exc).__name__}: {exc})") from None
    if not isinstance(attrs, dict):
        raise ArtifactError(f"{path} is corrupt: attrs_json is not a JSON object")
    wrong = layout_error(KINDS[found_kind], data, attrs) if layout else None
    if wrong is not None:
        raise ArtifactError(f"{path}: {wrong} (docs/artifacts.md); it was not written by this rmpcli, or is damaged: "
                            f"rerun `{KIND_PRODUCER[found_kind]} --force`")
    return Artifact(
        kind=found_kind, schema_version=version, attrs=attrs, data=data, provenance=provenance, path=path
    )


# ------------------------------------------------------------------------------- digest


def _walk(tree: Mapping[str, Any], prefix: str) -> Iterator[tuple[str, Any]]:
    for key, value in tree.items():
        p = f"{prefix}/{key}"
        if isinstance(value, Mapping):
            yield p, None  # the group itself: an empty group is part of the content
            yield from _walk(value, p)
        else:
            yield p, value


def array_digest(art: Artifact) -> str:
    """Hex SHA-256 of ``art.data``: over every entry in sorted path order, its type, dtype,
    shape and raw bytes (strings: UTF-8). Equal for equal data, whatever the dict order,
    write time or provenance; a written and re-read artifact has the same digest."""
    h = hashlib.sha256()
    for p, value in sorted(_walk(art.data, ""), key=lambda item: item[0]):
        if value is None:
            h.update(f"G\0{p}\0".encode())
        elif isinstance(value, str):
            b = value.encode("utf-8", "surrogatepass")
            h.update(f"S\0{p}\0{len(b)}\0".encode() + b)
        else:
            a = np.ascontiguousarray(np.asarray(value))
            if a.dtype.kind == "O":
                raise ArtifactError(f"data{p}: object arrays have no digest")
            b = a.tobytes()
            h.update(f"A\0{p}\0{a.dtype.str}\0{a.shape}\0{len(b)}\0".encode() + b)
    return h.hexdigest()


def non_finite_path(tree: Mapping[str, Any], prefix: str = "") -> str | None:
    """The path of the first float array of ``tree`` (an artifact's data) holding NaN or inf, or None."""
    for key, v in tree.items():
        p = f"{prefix}{key}"
        if isinstance(v, Mapping):
            found = non_finite_path(v, p + "/")
            if found is not None:
                return found
        elif isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.isfinite(v).all():
            return p
    return None


def read_provenance(path: Path) -> dict[str, Any]:
    """The provenance record of an artifact alone (no data read): the ``/provenance`` group of an
    HDF5 artifact, or the ``provenance`` key of a JSON output (``metrics.json``); ``{}`` if it
    has none. Raises :class:`ArtifactError` (one line) if the file cannot be read."""
    path = Path(path)
    if path.suffix == ".json":
        try:
            obj = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ArtifactError(f"cannot read {path}: {exc}") from None
        prov = obj.get("provenance") if isinstance(obj, dict) else None
        return prov if isinstance(prov, dict) else {}
    try:
        fh = _open_h5(path, "r")
    except OSError as exc:
        raise ArtifactError(f"cannot read {path}: {exc}") from None
    with fh as f:
        try:
            _refuse_links(f)
            return _read_provenance(f["provenance"]) if "provenance" in f else {}
        except _Untrusted as exc:
            raise ArtifactError(f"{path}: {exc}") from None
