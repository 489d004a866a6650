"""Artifact store: one Parquet file per stage output, written atomically and reproducibly.

Layout under the pipeline's data directory (``data/<pipeline>/`` by default)::

    <stage>/<artifact>.parquet     one file per declared output
    wb.lock.json                   the manifest: what was built from what (see manifest.py)
    .code-scan.json                what each source file imports, by content (see closure.py)
    .file-hashes.json              sha256 of each hashed file by its stat (hashing.FileHashCache)
    .run.lock                      the run lock (see lock.py)
    .staging/                      per-run scratch space for non-Parquet files

Each Parquet file's schema metadata holds, under the key ``b"workbench"``, canonical JSON
with the stage name, artifact name, parameter values, seed, input hashes, code hashes,
package version, column units and any ``df.attrs["meta"]`` the stage attached.

Writes are atomic: a temporary file in the same directory, ``fsync``, ``os.replace``, then an
``fsync`` of the directory. The file gets the usual mode for a new file (``0666`` less the
umask). A crash leaves either the old file or the new one, plus at worst a
``.*.tmp-*`` file that nothing reads and the next run deletes.

Writer options are fixed so that equal data give byte-identical files: no timestamps, LZ4,
float columns byte-stream-split and the others dictionary-encoded, statistics on, format 2.6,
sorted metadata keys, pandas ``attrs`` stripped (they live in the ``workbench`` metadata
instead), and the index written only when it is not the default ``RangeIndex``.
"""

from __future__ import annotations

import contextvars
import copy
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import StoreError
from .hashing import canonical_json

if TYPE_CHECKING:  # pandas and pyarrow load on first use: a cached run needs neither
    import pandas as pd
    import pyarrow as pa

META_KEY = b"workbench"

#: pyarrow.parquet.write_table options (fixed for byte-identical output). The per-column
#: encodings come from :func:`column_encodings`. LZ4 (LZ4_RAW in the file): for the 1.2 M-row
#: trial traces it wrote in about two thirds and read in about a third of zstd level 3's time,
#: in a file 7 % larger (64.1 against 60.1 MB; ``benchmarks/bench_pipeline.py`` measures the
#: stages that write and read it).
WRITE_OPTIONS: dict[str, Any] = {
    "compression": "lz4",
    "write_statistics": True,
    "version": "2.6",
    "data_page_version": "1.0",
    "store_schema": True,
}


def column_encodings(table: pa.Table) -> dict[str, Any]:
    """The per-column encodings of ``table``: floating-point columns byte-stream-split
    (measured samples have nearly every value distinct, so a dictionary only costs time: for
    the 1.2 M-row trial traces, 2.2 s to write and 1.5 s to read with dictionaries against
    0.5 s and 0.13 s split, and a smaller file), every other column dictionary-encoded."""
    import pyarrow as pa

    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    others = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
    return {"use_dictionary": others, "use_byte_stream_split": floats or False}


#: Directories whose ``fsync`` :func:`synced_once` defers (None: none deferred, sync now).
_DEFERRED_DIRS: contextvars.ContextVar[set[str] | None] = contextvars.ContextVar(
    "wb_deferred_dir_syncs", default=None
)


@contextmanager
def synced_once() -> Iterator[None]:
    """Within the block, :func:`fsync_dir` notes each directory instead of syncing it, and
    syncs each once when the block ends normally: a stage that commits a hundred figures into
    one directory syncs it once, before the manifest that records them is written (an error
    leaves the renames unsynced, and the manifest, not updated, does not trust them)."""
    dirs: set[str] = set()
    token = _DEFERRED_DIRS.set(dirs)
    try:
        yield
    finally:
        _DEFERRED_DIRS.reset(token)
    for d in sorted(dirs):
        fsync_dir(d)


def fsync_dir(path: str | os.PathLike) -> None:
    """``fsync`` a directory so a rename in it is durable (no-op where unsupported; inside
    :func:`synced_once`, once at the end of the block)."""
    deferred = _DEFERRED_DIRS.get()
    if deferred is not None:
        deferred.add(os.fspath(path))
        return
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None]) -> None:
    """Write ``path`` atomically: ``write(fileobj)`` into a temp file, fsync, rename.

    Parameters
    ----------
    path : path-like
        Final location. Its directory is created if needed.
    write : callable
        Called with a binary file object open on the temporary file. If it raises, the
        temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it 0600; a file should honour the umask
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    fsync_dir(path.parent)


@contextmanager
def writing(path: Path, root: Path) -> Iterator[None]:
    """Turn an ``OSError`` while writing ``path`` (a full disk, a read-only directory, a file
    size limit) into a one-line :class:`StoreError` naming the file."""
    try:
        yield
    except OSError as exc:
        why = exc.strerror or str(exc)
        raise StoreError(
            f"cannot write {os.path.relpath(path, root)}: {why} [errno {exc.errno}]; the"
            " previous state is kept and the stage rebuilds next run"
        ) from exc


def atomic_write_bytes(path: str | os.PathLike, data: bytes | memoryview) -> None:
    """:func:`atomic_write` of a bytes-like object."""
    atomic_write(path, lambda f: f.write(data))


def atomic_move(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Move a finished file into place atomically (copy to a temp file first across devices)."""
    src, dst = Path(src), Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open(src, "rb") as f:
        os.fsync(f.fileno())
    try:
        os.replace(src, dst)
    except OSError:  # different filesystem: copy into a temp next to dst, then rename

        def copy(f: Any) -> None:
            with open(src, "rb") as s:
                shutil.copyfileobj(s, f)

        atomic_write(dst, copy)
        os.unlink(src)
        return
    fsync_dir(dst.parent)


def remove_temp_files(directory: str | os.PathLike) -> int:
    """Delete leftover ``.*.tmp-*`` files below ``directory`` (from a crashed write)."""
    n = 0
    directory = Path(directory)
    if not directory.is_dir():
        return 0
    for p in directory.rglob(".*.tmp-*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    return n


def _has_default_index(df: pd.DataFrame) -> bool:
    import pandas as pd

    idx = df.index
    return (
        isinstance(idx, pd.RangeIndex)
        and idx.start == 0
        and idx.step == 1
        and idx.name is None
        and idx.stop == len(df)
    )


def frame_to_table(df: pd.DataFrame, metadata: dict[str, Any]) -> pa.Table:
    """Convert ``df`` to an Arrow table with the workbench metadata (sorted keys).

    ``df.attrs["units"]`` (column -> unit) and ``df.attrs["meta"]`` (free dict) are merged into
    ``metadata`` under ``"units"`` and ``"meta"``; other attrs are ignored.
    """
    import pandas as pd
    import pyarrow as pa

    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"artifact must be a pandas DataFrame, got {type(df).__name__}")
    attrs = dict(df.attrs)
    meta = dict(metadata)
    units = attrs.get("units") or {}
    if not isinstance(units, dict):
        raise TypeError("df.attrs['units'] must be a dict column -> unit")
    unknown = [c for c in units if c not in df.columns]
    if unknown:
        raise TypeError(f"df.attrs['units'] names columns not in the frame: {unknown}")
    meta["units"] = {str(k): str(v) for k, v in units.items()}
    meta["meta"] = attrs.get("meta") or {}
    plain = df.copy(deep=False)
    plain.attrs = {}
    if any(not isinstance(c, str) for c in plain.columns):
        raise TypeError("artifact column names must be strings")
    table = pa.Table.from_pandas(plain, preserve_index=not _has_default_index(plain))
    existing = dict(table.schema.metadata or {})
    existing.pop(META_KEY, None)
    existing[META_KEY] = canonical_json(meta).encode()
    ordered = {k: existing[k] for k in sorted(existing)}
    return table.replace_schema_metadata(ordered)


def table_bytes(table: pa.Table) -> memoryview:
    """The Parquet file for ``table``, with the fixed writer options: a read-only bytes-like
    view of the writer's buffer (``bytes(...)`` copies it; the trial traces' 64 MB copy took
    as long as encoding them)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **WRITE_OPTIONS, **column_encodings(table))
    return memoryview(sink.getvalue()).cast("B").toreadonly()


def write_frame(path: str | os.PathLike, df: pd.DataFrame, metadata: dict[str, Any]) -> memoryview:
    """Write ``df`` to Parquet at ``path`` atomically; returns the bytes written
    (:func:`table_bytes`)."""
    data = table_bytes(frame_to_table(df, metadata))
    atomic_write_bytes(path, data)
    return data


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The ``workbench`` metadata dict of a Parquet artifact (``{}`` if it has none)."""
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    raw = (schema.metadata or {}).get(META_KEY)
    return json.loads(raw) if raw else {}


def read_artifact(path: str | os.PathLike) -> pd.DataFrame:
    """Read a Parquet artifact; ``df.attrs`` gets ``units``, ``meta`` and ``workbench``.

    Parameters
    ----------
    path : path-like
        A file written by the store.

    Returns
    -------
    pandas.DataFrame
        ``attrs["units"]`` (column -> unit), ``attrs["meta"]`` (what the stage attached) and
        ``attrs["workbench"]`` (the full provenance metadata).
    """
    import pyarrow.parquet as pq

    return frame_from_table(pq.read_table(path))


def shared_frame(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` that shares its data (pandas' copy-on-write: a write to either copies
    the written column first) and owns its ``attrs``."""
    out = df.copy(deep=False)
    out.attrs = copy.deepcopy(df.attrs)
    return out


class _ReadOnly:
    """What :class:`FrozenRecord` and :class:`FrozenList` share: every mutator refuses, a
    copy is the object itself, and a pickle rebuilds it from its plain contents."""

    __slots__ = ()

    def _refuse(self, *args, **kwargs):
        raise TypeError("attrs['workbench'] (an artifact's provenance) is read-only")

    def __copy__(self):
        return self

    def __deepcopy__(self, memo: dict):
        return self

    def __reduce__(self):
        return (type(self), (_thawed(self),))


class FrozenRecord(_ReadOnly, dict):
    """A read-only dict (nested dicts and lists read-only too) that copies as itself.

    ``attrs["workbench"]``, an artifact's provenance, is one: pandas deep-copies a frame's
    ``attrs`` into every Series and frame derived from it, and for the trial traces (9 kB of
    provenance: the code hash of every module) that was 0.6 ms per column access. Equal to
    the plain dict it holds; JSON, pickle and ``==`` treat it as one.
    """

    __slots__ = ()

    def __init__(self, data: dict = ()) -> None:
        super().__init__((k, _frozen(v)) for k, v in dict(data).items())

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _ReadOnly._refuse
    __ior__ = _ReadOnly._refuse


class FrozenList(_ReadOnly, list):
    """The read-only list inside a :class:`FrozenRecord`."""

    __slots__ = ()

    def __init__(self, data=()) -> None:
        super().__init__(_frozen(v) for v in data)

    __setitem__ = __delitem__ = append = extend = insert = pop = remove = clear = _ReadOnly._refuse
    sort = reverse = __iadd__ = __imul__ = _ReadOnly._refuse


def _frozen(value: Any) -> Any:
    if isinstance(value, dict) and not isinstance(value, FrozenRecord):
        return FrozenRecord(value)
    if isinstance(value, list) and not isinstance(value, FrozenList):
        return FrozenList(value)
    return value


def _thawed(value: Any) -> Any:
    """Plain dicts and lists again (what pickling stores)."""
    if isinstance(value, dict):
        return {k: _thawed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_thawed(v) for v in value]
    return value


def table_attrs(table: pa.Table) -> dict[str, Any]:
    """The ``attrs`` of the frame :func:`frame_from_table` returns for ``table``: ``units``,
    ``meta`` and ``workbench`` (a :class:`FrozenRecord`) from its ``workbench`` metadata."""
    raw = (table.schema.metadata or {}).get(META_KEY)
    meta = json.loads(raw) if raw else {}
    return {
        "units": dict(meta.get("units", {})),
        "meta": dict(meta.get("meta", {})),
        "workbench": FrozenRecord(meta),
    }


def frame_from_table(table: pa.Table) -> pd.DataFrame:
    """The frame :func:`read_artifact` returns for ``table`` (a table :func:`frame_to_table`
    built, or one read from its Parquet file: the same frame either way). Its
    ``attrs["workbench"]`` is a :class:`FrozenRecord`. (Not ``split_blocks``: its columns
    would be Arrow's read-only memory, and a stage writing into its frame would fail.)
    """
    df = table.to_pandas()
    df.attrs = table_attrs(table)
    return df


def round_trips(df: pd.DataFrame) -> bool:
    """Whether :func:`frame_from_table` of :func:`frame_to_table` of ``df`` is ``df`` again
    (values, dtypes, columns and index, NaN bit patterns aside (:func:`canonical_nans`); the
    ``attrs`` aside): a plain DataFrame with a default index, at least one column, unique
    unnamed column labels of pandas' default string dtype, and only columns of numpy bool,
    integer or float dtype or of that string dtype. Other dtypes (object, categorical,
    nullable, datetime) and column axes may come back as others, so such a frame is not
    known to round-trip."""
    import numpy as np
    import pandas as pd

    text = pd.StringDtype(na_value=np.nan)
    if type(df) is not pd.DataFrame or not _has_default_index(df) or len(df.columns) == 0:
        return False
    cols = df.columns
    if not cols.is_unique or cols.name is not None or cols.dtype != text:
        return False
    if not df.flags.allows_duplicate_labels:
        return False
    return all((isinstance(t, np.dtype) and t.kind in "biuf") or t == text for t in df.dtypes)


def canonical_nans(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with every NaN of its float columns the one NaN that reading a Parquet file
    gives (the file stores NaN as null, and pandas fills a null with ``np.nan``): a NaN a
    computation made (``0/0`` on x86 is the negative NaN) is another bit pattern, which
    would reach anything that hashes or encodes the raw values. Only columns holding such a
    NaN are copied; ``df`` itself is not changed."""
    import numpy as np

    out = df
    for name in df.columns:
        values = df[name].to_numpy()
        if values.dtype.kind != "f":
            continue
        nan = np.isnan(values)
        n_nan = np.count_nonzero(nan)
        if n_nan == 0:
            continue
        bits = f"u{values.dtype.itemsize}"
        canonical = np.array(np.nan, dtype=values.dtype).view(bits)
        if np.count_nonzero(values.view(bits) == canonical) == n_nan:
            continue
        fixed = values.copy()
        fixed[nan] = np.nan
        if out is df:
            out = df.copy(deep=False)
        out[name] = fixed
    return out


class ArtifactStore:
    """Paths of a pipeline's artifacts and scratch space under one data directory."""

    def __init__(self, data_dir: str | os.PathLike):
        self.data_dir = Path(data_dir)

    @property
    def manifest_path(self) -> Path:
        return self.data_dir / "wb.lock.json"

    @property
    def scan_memo_path(self) -> Path:
        return self.data_dir / ".code-scan.json"

    @property
    def hash_memo_path(self) -> Path:
        return self.data_dir / ".file-hashes.json"

    @property
    def lock_path(self) -> Path:
        return self.data_dir / ".run.lock"

    @property
    def staging_dir(self) -> Path:
        return self.data_dir / ".staging"

    def artifact_path(self, stage: str, artifact: str) -> Path:
        """``<data_dir>/<stage>/<artifact>.parquet``."""
        return self.data_dir / stage / f"{artifact}.parquet"

    def new_staging(self, stage: str) -> Path:
        """A fresh empty directory for a stage's non-Parquet files during one run."""
        self.staging_dir.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f"{stage}-", dir=self.staging_dir))

    def tidy(self) -> None:
        """Remove leftovers of interrupted runs (temp files, staging dirs). Hold the run lock."""
        remove_temp_files(self.data_dir)
        if self.data_dir.is_dir():
            for d in list(self.data_dir.rglob(".staging")):
                shutil.rmtree(d, ignore_errors=True)
