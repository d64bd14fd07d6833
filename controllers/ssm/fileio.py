"""One file format for data sets and models: an npz with a JSON header and a content hash.

Every file holds ``__meta__`` (JSON: ``kind``, ``format_version``, settings ...) and
``__hash__`` (sha256 over the header but its ``info`` entry, and every array: the same
data and parameters give the same hash), is written atomically (a
temporary file in the same folder, then ``os.replace``) and is checked on load: a
missing, truncated or altered file, a file of another kind or an unknown format
version raises :class:`SSMFileError` with a message saying which.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np


class SSMFileError(ValueError):
    """A data-set or model file that cannot be used (wrong kind, version, corrupted)."""


def content_hash(meta: dict, arrays: dict) -> str:
    """sha256 of the JSON header (sorted keys, without its ``info`` entry: wall times and
    the like) and every array (name, dtype, shape, bytes)."""
    h = hashlib.sha256()
    h.update(json.dumps({k: v for k, v in meta.items() if k != "info"}, sort_keys=True).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def atomic_write_npz(path, meta: dict, arrays: dict, compress: bool = True) -> str:
    """Write ``arrays`` and the header ``meta`` to ``path`` atomically; return the hash."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for k in arrays:
        if k.startswith("__"):
            raise ValueError(f"array name {k!r} is reserved")
    digest = content_hash(meta, arrays)
    payload = dict(arrays)
    payload["__meta__"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    payload["__hash__"] = np.frombuffer(digest.encode(), dtype=np.uint8)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            (np.savez_compressed if compress else np.savez)(f, **payload)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return digest


def read_npz(path, kind: str | tuple[str, ...], versions: tuple[int, ...]) -> tuple[dict, dict]:
    """Load and check a file written by :func:`atomic_write_npz`; return (meta, arrays)."""
    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    if not path.is_file():
        raise SSMFileError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError, zipfile.LargeZipFile) as e:
        raise SSMFileError(f"{path}: not a readable npz file ({type(e).__name__}: {e}); "
                           "the file is corrupted or of another format") from None
    except Exception as e:  # zlib errors, CRC mismatches ...
        raise SSMFileError(f"{path}: corrupted npz file ({type(e).__name__}: {e})") from None
    if "__meta__" not in arrays or "__hash__" not in arrays:
        raise SSMFileError(f"{path}: an npz file without the assm-gym header; "
                           f"expected a {' or '.join(kinds)} file")
    try:
        meta = json.loads(arrays.pop("__meta__").tobytes().decode())
        stored = arrays.pop("__hash__").tobytes().decode()
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SSMFileError(f"{path}: corrupted header ({e})") from None
    got = meta.get("kind")
    if got not in kinds:
        raise SSMFileError(f"{path}: is a {got!r} file, expected {' or '.join(map(repr, kinds))}")
    if meta.get("format_version") not in versions:
        raise SSMFileError(f"{path}: format version {meta.get('format_version')!r} of a {got} "
                           f"file; this code reads versions {list(versions)}")
    if content_hash(meta, arrays) != stored:
        raise SSMFileError(f"{path}: content hash mismatch; the file is corrupted or was "
                           "edited after it was written")
    meta["hash"] = stored
    return meta, arrays


def to_jsonable(x):
    """Recursively turn numpy scalars/arrays into plain Python for a JSON header."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


__all__ = ["SSMFileError", "atomic_write_npz", "read_npz", "content_hash", "to_jsonable"]
