"""Writing an :class:`~rmpcli.io.artifacts.Artifact` to its HDF5 file, atomically (the layout: its class doc and
``docs/artifacts.md``): every key, string and array checked first, so a bad value names its path in the tree and
nothing is written.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rmpcli._version import __version__
from rmpcli.errors import ArtifactError
from rmpcli.io.artifacts import (
    _STORABLE_KINDS,
    _TEXT_PROVENANCE_KEYS,
    _U_DTYPE_ATTR,
    SCHEMA_VERSION,
    Artifact,
    _h5py,
)
from rmpcli.io.atomic import atomic_write, refuse_existing, write_bytes
from rmpcli.io.kind_tables import KINDS
from rmpcli.io.kinds import layout_error

if TYPE_CHECKING:  # pragma: no cover
    import h5py


# ------------------------------------------------------------------- validation helpers


def _check_key(key: object, where: str) -> str:
    if not isinstance(key, str):
        raise ArtifactError(f"{where}: keys must be str, got {type(key).__name__} {key!r}")
    if not key or "/" in key or key in (".", "..") or "\0" in key:
        raise ArtifactError(f"{where}: invalid key {key!r} (non-empty, no '/', not '.' or '..')")
    return key


def _check_str(value: str, where: str) -> str:
    if "\0" in value:
        raise ArtifactError(f"{where}: strings cannot contain NUL characters (HDF5 limitation)")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ArtifactError(f"{where}: string is not encodable as UTF-8 ({exc.reason})") from None
    return value


def _normalize_data(value: Any, where: str) -> Any:
    """Validate a data tree and return it with scalars turned into 0-d arrays.

    Runs before any file is touched, so an unsupported value never leaves debris behind."""
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            key = _check_key(k, where)
            out[key] = _normalize_data(v, f"{where}/{key}")
        return out
    if isinstance(value, str):
        return _check_str(str(value), where)
    if isinstance(value, (bool, int, float, complex, np.generic)):
        value = np.asarray(value)
    if not isinstance(value, np.ndarray):
        raise ArtifactError(
            f"{where}: unsupported value of type {type(value).__name__} "
            "(expected numpy array, str, bool/int/float scalar or dict; convert lists with np.asarray)"
        )
    if isinstance(value, np.ma.MaskedArray):
        raise ArtifactError(f"{where}: masked arrays cannot be stored; store data and mask as two arrays")
    if type(value) is not np.ndarray:  # np.matrix, np.memmap, ...: plain array of the same values
        value = np.asarray(value)
    if value.dtype.kind == "O":
        raise ArtifactError(
            f"{where}: object arrays (dtype=object) cannot be stored; use a numeric or str array"
        )
    if value.dtype.kind not in _STORABLE_KINDS or value.dtype.fields is not None:
        raise ArtifactError(f"{where}: arrays of dtype {value.dtype} cannot be stored")
    if value.dtype.kind == "U":
        for s in value.ravel().tolist():
            _check_str(s, where)
    return value


def _jsonable(obj: Any) -> Any:
    """``json.dumps`` default hook: numpy scalars/arrays and paths -> Python values."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def _dumps(obj: Any, where: str) -> str:
    try:
        return json.dumps(obj, default=_jsonable, ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"{where} is not JSON-serialisable: {exc}") from None


def _encode_provenance(prov: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """``[(key, text, encoding)]`` for the ``/provenance`` group."""
    if not isinstance(prov, Mapping):
        raise ArtifactError(f"provenance must be a dict, got {type(prov).__name__}")
    out = []
    for k, v in prov.items():
        key = _check_key(k, "provenance")
        if key in _TEXT_PROVENANCE_KEYS:
            if not isinstance(v, str):
                raise ArtifactError(f"provenance/{key} must be a str, got {type(v).__name__}")
            out.append((key, _check_str(v, f"provenance/{key}"), "text"))
        else:
            out.append((key, _check_str(_dumps(v, f"provenance/{key}"), f"provenance/{key}"), "json"))
    return out


# ------------------------------------------------------------------------------ writing


def _write_dataset(group: h5py.Group, name: str, value: np.ndarray | str) -> None:
    """Create one dataset (contiguous, uncompressed, no timestamps)."""
    h5py = _h5py()
    if isinstance(value, str):
        group.create_dataset(name, data=value, dtype=h5py.string_dtype("utf-8"), track_times=False)
    elif value.dtype.kind == "U":
        ds = group.create_dataset(
            name, data=value.astype(object), dtype=h5py.string_dtype("utf-8"), track_times=False
        )
        ds.attrs[_U_DTYPE_ATTR] = value.dtype.str
    else:
        group.create_dataset(name, data=value, track_times=False)


def _write_tree(group: h5py.Group, tree: Mapping[str, Any], where: str) -> None:
    for key, value in tree.items():
        if isinstance(value, Mapping):
            _write_tree(group.create_group(key, track_order=True), value, f"{where}/{key}")
        else:
            try:
                _write_dataset(group, key, value)
            except (TypeError, ValueError) as exc:  # h5py refuses the dtype / value
                raise ArtifactError(f"{where}/{key}: cannot be stored in HDF5 ({exc})") from None


def write_artifact(path: Path, art: Artifact, *, force: bool = False, layout: bool = True) -> Path:
    """Write ``art`` to ``path`` (one HDF5 file) atomically and return ``path``.

    Raises :class:`OutputExistsError` if ``path`` exists and ``force`` is false, and
    :class:`ArtifactError` for unsupported values (object arrays, lists, datetimes, NUL in
    strings, ...) before anything is written. Any failure leaves an existing ``path``
    byte-identical and removes the temp file. After a successful write, temp files left by
    dead writers of the same path are removed. Files are byte-identical for identical
    ``Artifact`` contents (no HDF5 timestamps).

    ``layout``: the tree must have its kind's documented layout, and nothing undocumented
    (:func:`rmpcli.io.kinds.layout_error`, strict); a stage that breaks it has a bug, so this is a
    ValueError before anything is written. ``layout=False`` writes any tree (the container tests).
    """
    path = Path(path)
    if art.kind not in SCHEMA_VERSION:
        raise ValueError(f"unknown artifact kind {art.kind!r}; known: {', '.join(SCHEMA_VERSION)}")
    if isinstance(art.schema_version, bool) or not isinstance(art.schema_version, (int, np.integer)):
        raise ValueError(f"schema_version must be an int, got {art.schema_version!r}")
    if int(art.schema_version) < 1:
        raise ValueError(f"schema_version must be >= 1, got {art.schema_version}")
    refuse_existing(path, force)  # cheap check before validating big trees
    attrs_json = _dumps(dict(art.attrs), "attrs")
    prov = _encode_provenance(art.provenance)
    if not isinstance(art.data, Mapping):
        raise ArtifactError(f"data must be a dict, got {type(art.data).__name__}")
    data = _normalize_data(art.data, "data")
    wrong = layout_error(KINDS[art.kind], data, art.attrs, strict=True) if layout else None
    if wrong is not None:
        raise ValueError(f"{path}: the {art.kind!r} artifact being written breaks its layout: {wrong}")

    def write(tmp: Path) -> None:
        # The file is built in memory (HDF5's core driver, no backing store) and its image written with
        # plain file I/O: a full disk or a file-size limit then fails in one os.write with its errno,
        # never inside HDF5 (whose failed flushes left half-closed handles that crashed the process).
        h5py = _h5py()
        with h5py.File(f"rmp-{os.getpid()}-{id(art)}.h5", "w", driver="core", backing_store=False,
                       track_order=True) as f:
            f.attrs["kind"] = art.kind
            f.attrs["schema_version"] = np.int64(art.schema_version)
            f.attrs["rmpcli_version"] = __version__
            f.attrs["attrs_json"] = attrs_json
            pg = f.create_group("provenance", track_order=True)
            for key, text, encoding in prov:
                ds = pg.create_dataset(key, data=text, dtype=h5py.string_dtype("utf-8"), track_times=False)
                ds.attrs["encoding"] = encoding
            _write_tree(f.create_group("data", track_order=True), data, "data")
            f.flush()
            image = f.id.get_file_image()
        write_bytes(tmp, image)

    return atomic_write(path, force, write)


