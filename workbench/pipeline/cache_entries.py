"""A built stage in and out of a cache store: manifest entry <-> store record.

:func:`push_stage` turns a stage's :class:`~workbench.pipeline.manifest.ManifestEntry` and its
files into a :class:`~workbench.pipeline.cache_store.StoreRecord` and pushes it;
:func:`fetch_stage` looks a stage key up, checks and installs the entry's artifacts at the
store's paths and its files in the stage's files directory, and returns the manifest entry
the runner then commits. Tracked files are stored relative to the stage's files directory,
so an entry installs into any checkout (and into a sweep variant's files root).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from .cache import StageKey
from .cache_store import CacheStore, EntryRefused, ObjectRecord, StoreRecord, store_key
from .hashing import canonical_json
from .manifest import ManifestEntry, OutputRecord, inside
from .spec import Pipeline, StageSpec
from .store import read_metadata


def entry_key(pipeline: Pipeline, spec: StageSpec, key: StageKey) -> str:
    """The store key of ``spec`` built from ``key`` (:func:`.cache_store.store_key`)."""
    outputs = [(o.name, o.deterministic) for o in spec.outputs]
    return store_key(pipeline.name, spec.name, outputs, key.as_dict())


def _rel(path: Path, root: Path) -> str:
    return Path(os.path.relpath(path, root)).as_posix()


def push_stage(
    store: CacheStore,
    pipeline: Pipeline,
    spec: StageSpec,
    entry: ManifestEntry,
    files_dir: Path | None,
) -> str:
    """Push a built stage: ``"pushed"`` or ``"exists"``.

    Raises
    ------
    EntryRefused
        A local artifact or file no longer has the hash its manifest entry records (it was
        edited or damaged): nothing is pushed.
    StoreError
    """
    root = pipeline.root
    sources: dict[str, tuple[str, Path]] = {}
    outputs: dict[str, ObjectRecord] = {}
    machine = None
    for name, o in entry.outputs.items():
        path = root / o.path
        size = _size(path, name)
        outputs[name] = ObjectRecord(o.sha256, size, o.rows, o.columns, o.deterministic)
        sources[f"{name}.parquet"] = (o.sha256, path)
        if not o.deterministic and machine is None:
            try:
                machine = read_metadata(path).get("measured_on")
            except Exception:  # noqa: BLE001 - a damaged file is refused by its hash below
                machine = None
    files: dict[str, ObjectRecord] = {}
    for rel, sha in entry.files.items():
        path = root / rel
        if files_dir is None or not inside(path, files_dir):
            raise EntryRefused(f"{rel} is outside the stage's files directory")
        files[_rel(path, files_dir)] = ObjectRecord(sha, _size(path, rel))
        sources[rel] = (sha, path)
    record = StoreRecord(
        key=entry_key(pipeline, spec, entry.key),
        pipeline=pipeline.name,
        stage=spec.name,
        stage_key=entry.key.as_dict(),
        outputs=outputs,
        files=files,
        build={
            "elapsed_s": entry.elapsed_s,
            "built_at": entry.built_at,
            "package_version": entry.package_version,
            "executor": entry.executor,
        },
        measured_on=machine if isinstance(machine, dict) else None,
    )
    return store.push(record, sources)


def _size(path: Path, label: str) -> int:
    try:
        return path.stat().st_size
    except FileNotFoundError:
        raise EntryRefused(f"{label} is missing locally") from None


def fetch_stage(
    store: CacheStore,
    pipeline: Pipeline,
    spec: StageSpec,
    key: StageKey,
    artifact_path: Callable[[str, str], Path],
    files_dir: Path | None,
    old_entry: ManifestEntry | None,
) -> ManifestEntry | None:
    """Install ``spec``'s entry for ``key`` from ``store``; None when the store lacks it.

    Every object is checked (size, sha256) before anything is put in place. Tracked files of
    ``old_entry`` that the fetched entry does not have are removed afterwards (they lie in
    the stage's files directory: the manifest was validated on load).

    Raises
    ------
    EntryRefused
        The entry does not fit this stage (other outputs, files without a files directory),
        or an object is missing, truncated or corrupted. Nothing was installed.
    EntrySkipped
        The record has an unknown schema version.
    """
    k = entry_key(pipeline, spec, key)
    record = store.lookup(k)
    if record is None:
        return None
    if (record.pipeline, record.stage) != (pipeline.name, spec.name):
        raise EntryRefused(f"record is for {record.pipeline}.{record.stage}")
    if canonical_json(record.stage_key) != canonical_json(key.as_dict()):
        raise EntryRefused("record's stage key does not match its entry key")
    declared = {o.name: o.deterministic for o in spec.outputs}
    if {n: o.deterministic for n, o in record.outputs.items()} != declared:
        raise EntryRefused("record's outputs are not the stage's declared outputs")
    if record.files and files_dir is None:
        raise EntryRefused("record has files, the stage declares no files_dir")
    targets: dict[str, tuple[ObjectRecord, Path]] = {}
    for name, obj in record.outputs.items():
        targets[f"{name}.parquet"] = (obj, artifact_path(spec.name, name))
    for rel, obj in record.files.items():
        dest = files_dir / rel  # type: ignore[operator]
        if not inside(dest, files_dir):  # type: ignore[arg-type]
            raise EntryRefused(f"file {rel!r} leaves the files directory")
        targets[rel] = (obj, dest)
    store.fetch(record, targets)
    root = pipeline.root
    files = {_rel(files_dir / rel, root): o.sha256 for rel, o in record.files.items()}  # type: ignore[operator]
    for rel in old_entry.files if old_entry else {}:
        if rel not in files:
            (root / rel).unlink(missing_ok=True)
    b = record.build
    return ManifestEntry(
        key=key,
        outputs={
            n: OutputRecord(
                _rel(artifact_path(spec.name, n), root),
                o.sha256,
                int(o.rows or 0),
                o.columns,
                o.deterministic,
            )  # fmt: skip
            for n, o in record.outputs.items()
        },
        files=files,
        elapsed_s=float(b.get("elapsed_s", 0.0)),
        built_at=str(b.get("built_at", "")),
        package_version=str(b.get("package_version", "")),
        executor=str(b.get("executor", "")),
    )
