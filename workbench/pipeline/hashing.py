"""Content hashes used by the cache: parameters, files (artifacts and dependencies), code.

Every hash is a hex SHA-256. They are content hashes in the DVC sense: a stage is fresh when
the hashes of its code, its parameters and its inputs equal the ones recorded when it was
last built, whatever the file times say.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
from pathlib import Path
from typing import Any

_CHUNK = 1 << 20


def _canonical(obj: Any) -> Any:
    """Return ``obj`` with every float made JSON-stable (NaN/inf as tagged strings)."""
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return {"__float__": repr(obj)}
    if hasattr(obj, "isoformat"):  # TOML dates and times
        return {"__time__": obj.isoformat()}
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):  # numpy scalars and arrays
        return _canonical(obj.tolist())
    return obj


def canonical_json(obj: Any) -> str:
    """Serialise ``obj`` to canonical JSON: sorted keys, no spaces, floats by ``repr``.

    Parameters
    ----------
    obj : Any
        Nested dicts, lists, str, int, float, bool, None (what a TOML table holds).

    Returns
    -------
    str
        The same text for equal values, on every run and every machine.
    """
    return json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def hash_bytes(data: bytes) -> str:
    """SHA-256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def hash_params(params: dict, seed: int | None) -> str:
    """Hash of a stage's parameter table and seed (canonical JSON, Eq.-free: pure bookkeeping)."""
    return hash_bytes(canonical_json({"params": params, "seed": seed}).encode())


def hash_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file's content, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


class FileHashCache:
    """Memoise file hashes within one run, keyed by (path, size, mtime_ns, inode).

    The key changes whenever the file is rewritten or replaced, so a stale entry is never used;
    the cache only avoids hashing the same unchanged artifact twice in one command.
    """

    def __init__(self) -> None:
        self._memo: dict[tuple, str] = {}

    def get(self, path: str | os.PathLike) -> str | None:
        """Hash of ``path``, or None when the file does not exist."""
        try:
            st = os.stat(path)
        except FileNotFoundError:
            return None
        key = (os.fspath(path), st.st_size, st.st_mtime_ns, st.st_ino)
        h = self._memo.get(key)
        if h is None:
            h = hash_file(path)
            self._memo[key] = h
        return h


#: Data files of a package named in ``code = [...]`` (e.g. the thesis tables in
#: ``workbench/reference/*.csv``): editing one re-runs the stages that declare the package.
PACKAGE_DATA_SUFFIXES = (".csv", ".toml", ".json")


def hash_package_data(package_dir: Path) -> str:
    """Hash of a package's data files (:data:`PACKAGE_DATA_SUFFIXES`, recursive), each with
    its path relative to the package, so the hash does not depend on where the checkout is."""
    files = sorted(
        p
        for p in package_dir.rglob("*")
        if p.suffix in PACKAGE_DATA_SUFFIXES and "__pycache__" not in p.parts and p.is_file()
    )
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(package_dir).as_posix().encode() + b"\0")
        h.update(hash_file(f).encode() + b"\n")
    return h.hexdigest()


def import_object(ref: str) -> Any:
    """Import ``"package.module:attribute"`` and return the attribute.

    Raises
    ------
    ValueError
        ``fn: ...`` naming the reference when the module or the attribute is missing.
    """
    if ref.count(":") != 1:
        raise ValueError(f"fn: {ref!r} must look like 'package.module:function'")
    mod_name, attr = ref.split(":")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ValueError(f"fn: cannot import module {mod_name!r} ({exc})") from None
    try:
        obj = module
        for part in attr.split("."):
            obj = getattr(obj, part)
    except AttributeError:
        raise ValueError(f"fn: module {mod_name!r} has no attribute {attr!r}") from None
    return obj
