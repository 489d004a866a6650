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
import time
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


def hash_bytes(data: bytes | memoryview) -> str:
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


#: Entries of files changed less than this before :meth:`FileHashCache.save` are not kept.
RACY_NS = 2_000_000_000


def _stat_key(path: str | os.PathLike) -> tuple | None:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (os.fspath(path), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev)


class FileHashCache:
    """Memoise file hashes, keyed by (path, size, mtime_ns, ctime_ns, inode, device).

    The key changes whenever the file is written, replaced or touched (any write sets its
    ctime, which no user call can set back), so a stale entry is never used. Without
    ``memo_path`` the memo lives for one command; with it, :meth:`save` keeps the entries of
    files that still exist in that JSON file and the next command starts from them (as DVC's
    state database does), so a cached run re-hashes only files that changed since.
    """

    def __init__(self, memo_path: str | os.PathLike | None = None) -> None:
        self._memo: dict[tuple, str] = {}
        self._path = Path(memo_path) if memo_path is not None else None
        if self._path is not None:
            try:
                rows = json.loads(self._path.read_text())
                self._memo = {tuple(r[:-1]): str(r[-1]) for r in rows if len(r) == 7}
            except (OSError, ValueError, TypeError):
                self._memo = {}  # absent or damaged: hash everything again

    def get(self, path: str | os.PathLike) -> str | None:
        """Hash of ``path``, or None when the file does not exist."""
        key = _stat_key(path)
        if key is None:
            return None
        h = self._memo.get(key)
        if h is None:
            h = hash_file(path)
            if _stat_key(path) == key:  # not changed while it was read
                self._memo[key] = h
        return h

    def record(self, path: str | os.PathLike, sha256: str) -> None:
        """Remember ``sha256`` for ``path`` as it is now (a file the caller just wrote)."""
        key = _stat_key(path)
        if key is not None:
            self._memo[key] = sha256

    def save(self) -> None:
        """Write the entries of files that are still as they were to ``memo_path`` (atomic;
        a failure only means hashing again next time)."""
        if self._path is None:
            return
        # "racy" entries (written less than RACY_NS before now) are not kept: a same-size
        # rewrite within the file system's timestamp tick would leave their key unchanged
        # (git's racy-index rule); the next command hashes them again
        recent = time.time_ns() - RACY_NS
        rows = [
            [*k, h]
            for k, h in self._memo.items()
            if _stat_key(k[0]) == k and max(k[2], k[3]) < recent
        ]
        tmp = self._path.with_name(f".{self._path.name}.tmp-{os.getpid()}")
        try:
            tmp.write_text(json.dumps(rows, separators=(",", ":")))
            os.replace(tmp, self._path)
        except OSError:
            tmp.unlink(missing_ok=True)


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
