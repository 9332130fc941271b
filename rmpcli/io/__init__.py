"""Artifact I/O: HDF5 stage outputs (layout: ``docs/artifacts.md``), provenance records and atomic text/JSON writes.
Only :mod:`rmpcli.io.artifacts` (reading) and :mod:`rmpcli.io.h5write` (writing) touch h5py, on first read/write.
"""

from rmpcli.io.artifacts import (
    KIND_PRODUCER,
    MIN_SCHEMA_VERSION,
    SCHEMA_VERSION,
    Artifact,
    array_digest,
    ensure_outputs_free,
    non_finite_path,
    read_artifact,
    read_provenance,
    write_json_atomic,
    write_text_atomic,
)
from rmpcli.io.h5write import write_artifact
from rmpcli.io.provenance import git_commit, make_provenance, sha256_file, sha256_tree

__all__ = [
    "KIND_PRODUCER",
    "MIN_SCHEMA_VERSION",
    "SCHEMA_VERSION",
    "Artifact",
    "array_digest",
    "ensure_outputs_free",
    "git_commit",
    "make_provenance",
    "non_finite_path",
    "read_artifact",
    "read_provenance",
    "sha256_file",
    "sha256_tree",
    "write_artifact",
    "write_json_atomic",
    "write_text_atomic",
]
