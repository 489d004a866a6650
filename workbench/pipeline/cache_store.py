"""The cache store: built stages kept under their stage key, shared between clones and machines.

A store is a directory (a local path or a shared mount) or, with the ``cache`` extra
(``fsspec``), any fsspec URL (``s3://bucket/wb``, ``memory://x``, ``file:///mnt/x``). Both
hold the same tree::

    <location>/entries/<k[:2]>/<key>/record.json         the entry: what it holds, by hash
    <location>/entries/<k[:2]>/<key>/objects/<sha256>    each artifact and file, by content

``<key>`` is :func:`store_key`: the sha256 of the pipeline and stage names, the declared
outputs and the stage's :class:`~workbench.pipeline.cache.StageKey` (code, parameters and
seed, input hashes, dependency files, engine version, and the environment: Python, numpy,
numba, pyarrow, the workbench and the CPU architecture). The record (:class:`StoreRecord`)
carries its schema version, the stage key, each output's and file's sha256 and size, the
stage's manifest information (time taken, date, version, executor) and, for a stage with a
non-deterministic output, the machine that measured it.

**Integrity.** Nothing fetched is trusted before it is checked: the record must parse, have a
known schema, name this key, pipeline and stage and the declared outputs, and every object
must be present and have the record's size and sha256. Any failure refuses that entry with
one line (:class:`EntryRefused`), and the stage runs; an unknown schema skips the entry with
one line (:class:`EntrySkipped`). This detects corruption, truncation and partial uploads,
not a writer who rewrites both an object and its record: whoever can write to the store is
trusted.

**Atomic writes.** A directory store builds an entry in a temporary directory
(``.<key>.tmp-*`` beside it: objects, then the record, each ``fsync``ed) and renames the
directory into place last, so a push killed at any point leaves no directory a pull reads.
An fsspec store uploads the objects first and the record last (one object write): an
interrupted push leaves objects without a record, which no pull trusts. **Concurrent pushes**
of one key are safe: on a directory store the second rename fails and that push says
``exists``; on an fsspec store both records describe complete, content-addressed objects,
and either one is valid.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import IO, Any

from .errors import StoreError
from .hashing import canonical_json, hash_bytes
from .store import fsync_dir

#: Version of :class:`StoreRecord`'s format. A record of another version is skipped.
RECORD_SCHEMA = 1
RECORD = "record.json"
OBJECTS = "objects"
ENTRIES = "entries"
#: A temporary entry directory older than this is a killed push's leftover (``wb cache gc``).
LEFTOVER_AGE_S = 3600.0
_CHUNK = 1 << 20


class CacheStoreError(StoreError):
    """A cache store cannot be opened or written (one-line message; exit code 1)."""


class EntryRefused(Exception):
    """An entry failed a check: it is not used, and the stage runs (one-line message)."""


class EntrySkipped(Exception):
    """An entry of an unknown schema version: left alone (one-line message)."""


def store_key(pipeline: str, stage: str, outputs: list[tuple[str, bool]], key_dict: dict) -> str:
    """The entry key of a stage: sha256 of everything its artifacts' bytes depend on.

    Parameters
    ----------
    pipeline, stage : str
        Names (they are in every artifact's metadata).
    outputs : list of (name, deterministic)
        The declared outputs.
    key_dict : dict
        :meth:`StageKey.as_dict` (code, params, seed, inputs, deps, engine, environment).
    """
    material = {"pipeline": pipeline, "stage": stage, "outputs": outputs, "key": key_dict}
    return hash_bytes(canonical_json(material).encode())


# ------------------------------------------------------------------ the record
def _is_sha(v: Any) -> bool:
    return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)


def _safe_relpath(rel: Any) -> bool:
    """A relative ``/`` path with no ``..``, ``.`` or empty parts (a file under files_dir)."""
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel:
        return False
    return all(p not in ("", ".", "..") for p in rel.split("/"))


@dataclass(frozen=True)
class ObjectRecord:
    """One stored object: its sha256 and size (bytes), plus the artifact's shape if any."""

    sha256: str
    size: int
    rows: int | None = None
    columns: tuple[str, ...] = ()
    deterministic: bool = True

    def to_dict(self, artifact: bool) -> dict[str, Any]:
        d: dict[str, Any] = {"sha256": self.sha256, "size": self.size}
        if artifact:
            d.update(rows=self.rows, columns=list(self.columns), deterministic=self.deterministic)
        return d


@dataclass(frozen=True)
class StoreRecord:
    """A stage entry in a store (``record.json``); see the module docstring."""

    key: str
    pipeline: str
    stage: str
    stage_key: dict[str, Any]
    outputs: dict[str, ObjectRecord]
    files: dict[str, ObjectRecord]
    build: dict[str, Any]
    measured_on: dict[str, Any] | None = None
    pushed_at: float = field(default_factory=time.time)

    def to_bytes(self) -> bytes:
        data = {
            "schema": RECORD_SCHEMA,
            "key": self.key,
            "pipeline": self.pipeline,
            "stage": self.stage,
            "stage_key": self.stage_key,
            "outputs": {n: o.to_dict(True) for n, o in self.outputs.items()},
            "files": {r: o.to_dict(False) for r, o in self.files.items()},
            "build": self.build,
            "measured_on": self.measured_on,
            "pushed_at": self.pushed_at,
        }
        return (json.dumps(data, sort_keys=True, indent=1) + "\n").encode()

    @property
    def size(self) -> int:
        return sum(o.size for o in (*self.outputs.values(), *self.files.values()))

    @classmethod
    def from_bytes(cls, raw: bytes, key: str) -> StoreRecord:
        """Parse and check a record read under ``key``.

        Raises
        ------
        EntrySkipped
            The schema version is not :data:`RECORD_SCHEMA`.
        EntryRefused
            Anything else is wrong (not JSON, a missing or mistyped field, another key).
        """
        try:
            d = json.loads(raw)
        except (ValueError, UnicodeDecodeError):
            raise EntryRefused("record is not valid JSON (a partial or corrupted upload)") from None
        if not isinstance(d, dict):
            raise EntryRefused("record is not a JSON object")
        if d.get("schema") != RECORD_SCHEMA:
            raise EntrySkipped(f"schema version {d.get('schema')!r} is unknown here")
        try:
            outputs = {n: _object(o, True, f"outputs.{n}") for n, o in d["outputs"].items()}
            files = {r: _object(o, False, f"files.{r}") for r, o in d["files"].items()}
            rec = cls(
                key=d["key"],
                pipeline=d["pipeline"],
                stage=d["stage"],
                stage_key=d["stage_key"],
                outputs=outputs,
                files=files,
                build=d["build"],
                measured_on=d["measured_on"],
                pushed_at=float(d["pushed_at"]),
            )
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise EntryRefused(f"record has a missing or mistyped field ({exc})") from None
        checks = [
            (rec.key == key, f"record names key {str(rec.key)[:12]}, not its own"),
            (isinstance(rec.pipeline, str) and isinstance(rec.stage, str), "bad names"),
            (isinstance(rec.stage_key, dict), "stage_key is not an object"),
            (isinstance(rec.build, dict), "build is not an object"),
            (all(_safe_relpath(r) for r in rec.files), "a file path is not a plain relative path"),
            (all(_safe_relpath(f"{n}.parquet") for n in rec.outputs), "a bad artifact name"),
        ]
        for ok, why in checks:
            if not ok:
                raise EntryRefused(why)
        return rec


def _object(o: Any, artifact: bool, where: str) -> ObjectRecord:
    if not isinstance(o, dict) or not _is_sha(o.get("sha256")):
        raise ValueError(f"{where}.sha256")
    size = o.get("size")
    if not isinstance(size, int) or isinstance(size, bool) or size < 0:
        raise ValueError(f"{where}.size")
    if not artifact:
        return ObjectRecord(o["sha256"], size)
    rows, cols, det = o.get("rows"), o.get("columns"), o.get("deterministic")
    if not isinstance(rows, int) or not isinstance(cols, list) or not isinstance(det, bool):
        raise ValueError(f"{where}.rows/columns/deterministic")
    return ObjectRecord(o["sha256"], size, rows, tuple(str(c) for c in cols), det)


# ------------------------------------------------------------------ copying with a hash
def copy_hashing(src: IO[bytes], dst: IO[bytes]) -> tuple[str, int]:
    """Copy ``src`` to ``dst`` in 1 MiB chunks; returns (sha256, size) of what was copied."""
    h, n = hashlib.sha256(), 0
    while chunk := src.read(_CHUNK):
        h.update(chunk)
        dst.write(chunk)
        n += len(chunk)
    return h.hexdigest(), n


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------ backends
class DirectoryBackend:
    """A store in a local directory (or a mounted share): entries appear by one rename.

    Parameters
    ----------
    root : Path
        The store's directory (created on the first push).
    link : bool
        Hard-link objects from the source files instead of copying them, where the store and
        the source share a file system (the local run cache: the engine only ever replaces
        an artifact, never edits it in place, and every fetch re-checks the sha256).
    """

    def __init__(self, root: Path, link: bool = False):
        self.root = Path(root)
        self.link = link

    def describe(self) -> str:
        return str(self.root)

    def _entry(self, key: str) -> Path:
        return self.root / ENTRIES / key[:2] / key

    def read_record(self, key: str) -> bytes | None:
        try:
            return (self._entry(key) / RECORD).read_bytes()
        except (FileNotFoundError, NotADirectoryError):
            return None

    def open_object(self, key: str, sha: str) -> IO[bytes]:
        return open(self._entry(key) / OBJECTS / sha, "rb")

    def object_path(self, key: str, sha: str) -> Path:
        return self._entry(key) / OBJECTS / sha

    def keys(self) -> list[str]:
        top = self.root / ENTRIES
        if not top.is_dir():
            return []
        return sorted(p.parent.name for p in top.glob(f"*/*/{RECORD}") if _is_sha(p.parent.name))

    @contextmanager
    def transaction(self, key: str) -> Iterator[_DirTxn]:
        parent = self._entry(key).parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{key}.tmp-", dir=parent))
            os.chmod(tmp, 0o777 & ~_umask())
        except OSError as exc:
            why = exc.strerror or exc
            raise CacheStoreError(f"cannot write to store {self.root}: {why}") from exc
        txn = _DirTxn(self, key, tmp)
        try:
            yield txn
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def remove(self, key: str) -> None:
        """Take the entry out of view with one rename, then delete it."""
        entry = self._entry(key)
        doomed = entry.with_name(f".{key}.gc-{os.getpid()}-{time.monotonic_ns()}")
        try:
            os.rename(entry, doomed)
        except FileNotFoundError:
            return
        shutil.rmtree(doomed, ignore_errors=True)

    def remove_leftovers(self, older_than_s: float = LEFTOVER_AGE_S) -> int:
        """Delete killed pushes' temporary directories (older than ``older_than_s``)."""
        top, n, now = self.root / ENTRIES, 0, time.time()
        if not top.is_dir():
            return 0
        for d in top.glob("*/.*"):
            tmp = ".tmp-" in d.name and now - d.stat().st_mtime > older_than_s
            if d.is_dir() and (tmp or ".gc-" in d.name):
                shutil.rmtree(d, ignore_errors=True)
                n += 1
        return n


class _DirTxn:
    """Objects then the record into a temporary directory; :meth:`commit` renames it."""

    def __init__(self, backend: DirectoryBackend, key: str, tmp: Path):
        self.backend, self.key, self.tmp = backend, key, tmp
        (tmp / OBJECTS).mkdir()
        self.mode = 0o666 & ~_umask()

    def put_object(self, src: Path, sha256: str) -> tuple[str, int]:
        """Store ``src``, expected to have ``sha256``; returns its (sha256, size) as stored.

        A copy is hashed as it is written. A hard link (the run cache, right after the
        engine wrote and hashed the file) is named by ``sha256`` unread: a file edited in
        place since would fail the fetch's check, which reads every object.
        """
        tmp = self.tmp / OBJECTS / f".incoming-{time.monotonic_ns()}"
        if self.backend.link:
            try:
                os.link(src, tmp)
                size = tmp.stat().st_size
                os.replace(tmp, tmp.with_name(sha256))
                return sha256, size
            except OSError:
                tmp.unlink(missing_ok=True)  # another file system: copy instead
        with open(src, "rb") as s, open(tmp, "wb") as d:
            sha, size = copy_hashing(s, d)
            d.flush()
            os.fsync(d.fileno())
        os.chmod(tmp, self.mode)
        os.replace(tmp, tmp.with_name(sha))
        return sha, size

    def commit(self, record: bytes) -> str:
        """Write the record and rename the entry into place: ``"pushed"`` or ``"exists"``."""
        with open(self.tmp / RECORD, "wb") as f:
            f.write(record)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(self.tmp / RECORD, self.mode)
        fsync_dir(self.tmp / OBJECTS)
        fsync_dir(self.tmp)
        final = self.backend._entry(self.key)
        if final.exists():
            return "exists"
        try:
            os.rename(self.tmp, final)
        except OSError as exc:
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
                return "exists"  # another push of this key won the rename
            raise
        fsync_dir(final.parent)
        return "pushed"


class _Null:
    def write(self, b: bytes) -> None:
        pass


class FsspecBackend:
    """A store at an fsspec URL: objects are uploaded first, the record last."""

    def __init__(self, url: str):
        try:
            import fsspec
        except ImportError:
            raise CacheStoreError(
                f"store {url}: a URL needs fsspec (pip install 'piezo-workbench[cache]')"
            ) from None
        self.url = url
        self.fs, self.root = fsspec.core.url_to_fs(url)
        self.root = self.root.rstrip("/")

    def describe(self) -> str:
        return self.url

    def _entry(self, key: str) -> str:
        return f"{self.root}/{ENTRIES}/{key[:2]}/{key}"

    def read_record(self, key: str) -> bytes | None:
        try:
            return self.fs.cat_file(f"{self._entry(key)}/{RECORD}")
        except FileNotFoundError:
            return None

    def open_object(self, key: str, sha: str) -> IO[bytes]:
        return self.fs.open(f"{self._entry(key)}/{OBJECTS}/{sha}", "rb")

    def object_path(self, key: str, sha: str) -> None:
        return None

    def keys(self) -> list[str]:
        found = self.fs.glob(f"{self.root}/{ENTRIES}/*/*/{RECORD}")
        return sorted(k for k in (PurePosixPath(p).parent.name for p in found) if _is_sha(k))

    @contextmanager
    def transaction(self, key: str) -> Iterator[_FsTxn]:
        yield _FsTxn(self, key)

    def remove(self, key: str) -> None:
        entry = self._entry(key)
        try:
            self.fs.rm_file(f"{entry}/{RECORD}")  # untrusted from here on
            self.fs.rm(entry, recursive=True)
        except FileNotFoundError:
            pass

    def remove_leftovers(self, older_than_s: float = LEFTOVER_AGE_S) -> int:
        """Delete killed pushes' objects: entry directories with no record whose newest
        object is older than ``older_than_s`` (a push in progress is younger). A store
        whose file system reports no modification time keeps them (nothing trusts them)."""
        n, now = 0, time.time()
        for entry in self.fs.glob(f"{self.root}/{ENTRIES}/*/*"):
            if not _is_sha(PurePosixPath(entry).name) or self.fs.exists(f"{entry}/{RECORD}"):
                continue
            times = [_mtime(self.fs.info(p)) for p in self.fs.find(entry)]
            if times and None not in times and now - max(times) > older_than_s:
                self.fs.rm(entry, recursive=True)
                n += 1
        return n


def _mtime(info: dict) -> float | None:
    """A file's modification time, s since the epoch, from an fsspec ``info()`` record
    (local and memory file systems say ``mtime`` or ``created``, object stores
    ``LastModified``), or None."""
    for k in ("mtime", "LastModified", "last_modified", "created"):
        v = info.get(k)
        if isinstance(v, int | float):
            return float(v)
        if hasattr(v, "timestamp"):
            return float(v.timestamp())
    return None


class _FsTxn:
    def __init__(self, backend: FsspecBackend, key: str):
        self.backend, self.key = backend, key
        self.dir = f"{backend._entry(key)}/{OBJECTS}"

    def put_object(self, src: Path, sha256: str) -> tuple[str, int]:
        fs = self.backend.fs
        with open(src, "rb") as s:
            sha, size = copy_hashing(s, _Null())
        target = f"{self.dir}/{sha}"
        if fs.exists(target) and fs.size(target) == size:
            return sha, size  # content-addressed: the same name is the same bytes
        fs.makedirs(self.dir, exist_ok=True)
        with open(src, "rb") as s, fs.open(target, "wb") as d:
            got, n = copy_hashing(s, d)
        if got != sha:
            raise EntryRefused(f"{src} changed while it was pushed")
        return sha, n

    def commit(self, record: bytes) -> str:
        path = f"{self.backend._entry(self.key)}/{RECORD}"
        if self.backend.fs.exists(path):
            return "exists"
        self.backend.fs.pipe_file(path, record)
        return "pushed"


# ------------------------------------------------------------------ the store
class CacheStore:
    """A cache store at ``location`` (see the module docstring)."""

    def __init__(self, backend: DirectoryBackend | FsspecBackend, label: str | None = None):
        self.backend = backend
        self.label = label or backend.describe()

    def lookup(self, key: str) -> StoreRecord | None:
        """The checked record of ``key``, or None when the store has no such entry.

        Raises
        ------
        EntryRefused, EntrySkipped
        """
        try:
            raw = self.backend.read_record(key)
        except OSError as exc:
            raise EntryRefused(f"record unreadable ({exc.strerror or exc})") from None
        return None if raw is None else StoreRecord.from_bytes(raw, key)

    def records(self) -> tuple[list[StoreRecord], list[tuple[str, str]]]:
        """Every entry: (records, [(key, why)] for the refused and skipped ones)."""
        good, bad = [], []
        for key in self.backend.keys():
            try:
                rec = self.lookup(key)
            except (EntryRefused, EntrySkipped) as exc:
                bad.append((key, str(exc)))
                continue
            if rec is not None:
                good.append(rec)
        return good, bad

    def fetch(self, record: StoreRecord, targets: dict[str, tuple[ObjectRecord, Path]]) -> None:
        """Copy and check every object, then put each in place (all or none is installed).

        Parameters
        ----------
        record : StoreRecord
        targets : dict
            What to fetch: label (an artifact or a file path) -> (its object record, the
            destination path).

        Raises
        ------
        EntryRefused
            An object is missing or its size or sha256 differs from the record; nothing is
            installed.

        Notes
        -----
        The fetched files are renamed into place without an ``fsync`` each (only their
        directories are synced): durability costs most of a fetch's time, and it is not what
        makes a fetch safe. Every run re-hashes each artifact and tracked file against the
        manifest, so a file that a crash left short is found, and its stage is fetched or
        built again.
        """
        staged: list[tuple[Path, Path]] = []
        try:
            for label, (obj, dest) in targets.items():
                dest.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.tmp-", dir=dest.parent)
                staged.append((Path(tmp), dest))
                try:
                    sha, size = self._fetch_object(record.key, obj.sha256, fd, Path(tmp))
                except FileNotFoundError:
                    raise EntryRefused(f"{label}: object missing (a partial upload?)") from None
                if size != obj.size:
                    raise EntryRefused(f"{label}: {size} bytes, the record says {obj.size}")
                if sha != obj.sha256:
                    raise EntryRefused(f"{label}: sha256 differs from the record (corrupted)")
            for tmp, dest in staged:
                os.replace(tmp, dest)
            for d in {dest.parent for _, dest in staged}:
                fsync_dir(d)
        finally:
            for tmp, _ in staged:
                tmp.unlink(missing_ok=True)

    def _fetch_object(self, key: str, sha: str, fd: int, tmp: Path) -> tuple[str, int]:
        """Fill ``tmp`` (open as ``fd``) with an object; (sha256, size) of what arrived.

        A linking directory store links the object instead of copying it; either way the
        bytes are hashed as they are read.
        """
        src = self.backend.object_path(key, sha)
        if src is not None and getattr(self.backend, "link", False):
            os.close(fd)
            try:
                tmp.unlink()
                os.link(src, tmp)
                with open(tmp, "rb") as f:
                    return copy_hashing(f, _Null())
            except FileNotFoundError:
                raise
            except OSError:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as d:  # not fsynced: see fetch()
            with self.backend.open_object(key, sha) as s:
                got = copy_hashing(s, d)
        return got

    def push(self, record: StoreRecord, sources: dict[str, tuple[str, Path]]) -> str:
        """Store an entry: ``"pushed"``, or ``"exists"`` when the key is already there.

        Parameters
        ----------
        record : StoreRecord
            Its object records are checked against what is actually stored.
        sources : dict
            label -> (expected sha256, local path) of every object the record names.

        Raises
        ------
        EntryRefused
            A local file does not have its expected sha256 (it changed, or it is damaged):
            nothing of this entry becomes visible.
        StoreError
            The store cannot be written.
        """
        try:
            if self.backend.read_record(record.key) is not None:
                return "exists"
        except OSError:
            pass
        try:
            with self.backend.transaction(record.key) as txn:
                for label, (sha, path) in sources.items():
                    got, _ = txn.put_object(path, sha)
                    if got != sha:
                        raise EntryRefused(f"{label} does not match its manifest record")
                return txn.commit(record.to_bytes())
        except OSError as exc:
            why = exc.strerror or exc
            raise CacheStoreError(f"cannot write to store {self.label}: {why}") from exc

    def remove(self, key: str) -> None:
        self.backend.remove(key)


def open_store(location: str | os.PathLike, link: bool = False) -> CacheStore:
    """The store at ``location``: a directory path, or an fsspec URL (``scheme://...``).

    ``link`` (directories only) hard-links objects from the pushed files (the local run
    cache).
    """
    loc = os.fspath(location)
    if "://" in loc:
        return CacheStore(FsspecBackend(loc))
    return CacheStore(DirectoryBackend(Path(loc).expanduser(), link=link))
