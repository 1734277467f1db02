"""Versioned ``.npz`` artefact files shared by the DMDc model and the steady-state MLP.

Every file holds a ``kind`` string, an integer ``format_version`` and a JSON ``metadata`` string
beside its arrays, so that a wrong or stale file is refused with a message naming the file, the
problem and what to do, rather than failing later with a shape error deep in the adapter.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Mapping

import numpy as np

KIND_KEY = "kind"
FORMAT_VERSION_KEY = "format_version"
METADATA_KEY = "metadata_json"
RESERVED_KEYS = (KIND_KEY, FORMAT_VERSION_KEY, METADATA_KEY)


class ArtifactFileError(ValueError):
    """An artefact file is missing, of the wrong kind or version, or has arrays of the wrong shape."""


def write_artifact(
    path: str | pathlib.Path,
    kind: str,
    format_version: int,
    arrays: Mapping[str, np.ndarray],
    metadata: Mapping[str, object],
) -> pathlib.Path:
    """Write ``arrays`` plus kind, version and JSON metadata to ``path`` (``.npz``) and return the path."""
    path = pathlib.Path(path)
    clash = sorted(set(arrays) & set(RESERVED_KEYS))
    if clash:
        raise ValueError(f"array name '{clash[0]}' is reserved in artefact files")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as handle:
        np.savez(
            handle,
            **{KIND_KEY: np.array(kind), FORMAT_VERSION_KEY: np.array(format_version)},
            **{METADATA_KEY: np.array(json.dumps(dict(metadata), sort_keys=True, default=_to_json))},
            **{name: np.asarray(value) for name, value in arrays.items()},
        )
    return path


def _to_json(value: object) -> object:
    """JSON form of numpy scalars and arrays found in metadata."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"metadata value {value!r} of type {type(value).__name__} is not JSON-serialisable")


def read_artifact(
    path: str | pathlib.Path, kind: str, format_version: int, remedy: str
) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read an artefact of ``kind`` and ``format_version``; raise ArtifactFileError ending with ``remedy``."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ArtifactFileError(f"{path}: file not found; {remedy}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            contents = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as error:
        raise ArtifactFileError(f"{path}: not a readable .npz file ({error}); {remedy}") from error
    found_kind = str(contents.get(KIND_KEY, "<none>"))
    if found_kind != kind:
        raise ArtifactFileError(f"{path}: holds a '{found_kind}', expected a '{kind}'; {remedy}")
    found_version = int(contents.get(FORMAT_VERSION_KEY, -1))
    if found_version != format_version:
        raise ArtifactFileError(
            f"{path}: format version {found_version}, this code reads version {format_version}; {remedy}"
        )
    metadata = json.loads(str(contents.get(METADATA_KEY, "{}")))
    arrays = {name: value for name, value in contents.items() if name not in RESERVED_KEYS}
    return arrays, metadata


def require_array(
    path: str | pathlib.Path,
    arrays: Mapping[str, np.ndarray],
    name: str,
    shape: tuple[int, ...],
    remedy: str,
) -> np.ndarray:
    """Return ``arrays[name]`` as float64 if it has ``shape``; otherwise raise ArtifactFileError."""
    if name not in arrays:
        raise ArtifactFileError(f"{path}: array '{name}' is missing; {remedy}")
    value = arrays[name]
    if value.shape != shape:
        raise ArtifactFileError(
            f"{path}: array '{name}' has shape {value.shape}, expected {shape}; {remedy}"
        )
    if not np.all(np.isfinite(value)):
        raise ArtifactFileError(f"{path}: array '{name}' holds non-finite values; {remedy}")
    return np.asarray(value, dtype=np.float64)
