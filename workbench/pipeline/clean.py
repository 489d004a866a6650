"""``wb clean``: delete what the pipeline built, and only that.

Only files the engine itself wrote are removed:

- the artifacts and tracked files that the (validated) manifest lists: entries refused on
  load (see :mod:`.manifest`) are dropped from the manifest, but nothing they name is deleted;
- the declared stages' artifacts at the store's own paths
  ``<data_dir>/<stage>/<artifact>.parquet``, which the engine alone writes (this is what
  cleans a store whose manifest is unusable or has lost an entry; the tracked files of such a
  stage are then unknown and are left alone, with one line saying so);
- for the whole store (``wb clean --all``): also the manifest, the sweep variants (each
  cleaned through its own manifest), the sweep tables, the local run cache
  (``<data_dir>/.store``: its entry directories) and leftovers of interrupted runs.

A directory is removed only when it became empty that way; any other file in it (a user's
notes in a stage directory, a ``data_dir = "."`` project's own files) is never touched.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

from .cache_store import ENTRIES
from .manifest import Manifest, inside
from .monte_carlo import CASES_DIR
from .progress import Reporter
from .runner import RUN_CACHE_DIR, Runner
from .spec import Pipeline
from .store import read_metadata

#: Metadata key that marks a table written by a sweep (see :mod:`.sweep`).
SWEEP_MARK = "sweep"


def _remove(path: Path, stop: Path, removed: list[Path]) -> None:
    """Delete ``path`` if it is a file (or a link), then its parents while they are empty,
    up to but not including ``stop``."""
    if path.is_symlink() or path.is_file():
        path.unlink()
        removed.append(path)
    _prune(path.parent, stop)


def _prune(directory: Path, stop: Path) -> None:
    """Remove ``directory`` and its parents while they are empty, up to but not ``stop``."""
    while directory != stop and inside(directory, stop):
        try:
            directory.rmdir()
        except OSError:  # not empty (or not ours to remove)
            return
        directory = directory.parent


def _prune_tree(top: Path, stop: Path) -> None:
    """Remove the empty directories under ``top`` (bottom up), then ``top`` if it emptied."""
    for d in sorted((p for p in top.rglob("*") if p.is_dir() and not p.is_symlink()),
                    key=lambda p: len(p.parts), reverse=True):  # fmt: skip
        try:
            d.rmdir()
        except OSError:
            pass
    _prune(top, stop)


def _clean_entries(runner: Runner, manifest: Manifest, names: Iterable[str],
                   removed: list[Path]) -> None:  # fmt: skip
    root, data_dir = runner.pipeline.root, runner.store.data_dir
    for name in names:
        entry = manifest.stages.pop(name, None)
        if entry is None:
            continue
        spec = runner.pipeline.stages.get(name)
        fdir = runner.files_dir(spec) if spec is not None else None
        for rel in entry.files:
            _remove(root / rel, fdir or data_dir, removed)
        for o in entry.outputs.values():
            _remove(root / o.path, data_dir, removed)


def _clean_declared_artifacts(runner: Runner, names: Iterable[str], removed: list[Path]) -> None:
    for name in names:
        spec = runner.pipeline.stages.get(name)
        for out in spec.output_names if spec is not None else ():
            _remove(runner.store.artifact_path(name, out), runner.store.data_dir, removed)


def _remove_own_files(runner: Runner, removed: list[Path]) -> None:
    """The store's manifest and scan memo, and what interrupted runs left."""
    for own in (runner.store.manifest_path, runner.store.scan_memo_path):
        if own.is_file():
            own.unlink()
            removed.append(own)
    runner.store.tidy()


def _clean_run_cache(store: Path, removed: list[Path]) -> None:
    """The run cache's entries (directories named by their key, and push leftovers)."""
    entries = store / ENTRIES
    if not entries.is_dir():
        return
    for d in sorted(entries.glob("*/*")):
        if d.is_dir() and not d.is_symlink() and (len(d.name) == 64 or d.name.startswith(".")):
            files = [p for p in d.rglob("*") if p.is_file()]
            shutil.rmtree(d)
            removed.extend(files)
    _prune_tree(entries, store.parent)
    _prune(store, store.parent)


def _clean_sweeps(pipeline: Pipeline, sweeps: Path, removed: list[Path]) -> None:
    """Each variant store through its own manifest; the stacked tables by their mark."""
    if not sweeps.is_dir():
        return
    for vdir in sorted(p for p in sweeps.iterdir() if p.is_dir()):
        if (vdir / "wb.lock.json").is_file():
            variant = Runner(pipeline, data_dir=vdir, files_root=vdir / "files", use_lock=False)
            manifest = variant.load_manifest()
            _clean_entries(variant, manifest, list(manifest.stages), removed)
            _clean_declared_artifacts(variant, pipeline.stages, removed)
            _remove_own_files(variant, removed)
        for table in sorted([*vdir.glob("*.parquet"), *vdir.glob(f"{CASES_DIR}/*.parquet")]):
            try:
                marked = SWEEP_MARK in read_metadata(table)
            except Exception:  # not a Parquet file the sweep wrote
                marked = False
            if marked:
                _remove(table, sweeps, removed)
        _prune_tree(vdir, sweeps)
    _prune(sweeps, sweeps.parent)


def clean_pipeline(
    pipeline: Pipeline,
    stages: Iterable[str] = (),
    reporter: Reporter | None = None,
    lock_timeout_s: float = 60.0,
) -> list[str]:
    """Delete built artifacts, tracked files and manifest entries (under the run lock).

    Parameters
    ----------
    stages : iterable of str
        Stages to clean; empty means the whole store (including sweeps).

    Returns
    -------
    list of str
        Paths removed, relative to the project root.
    """
    reporter = reporter or Reporter()
    runner = Runner(pipeline, reporter=reporter, lock_timeout_s=lock_timeout_s)
    stages = list(stages)
    pipeline.check_stages(stages, "stage")
    removed: list[Path] = []
    data_dir = runner.store.data_dir
    with runner.lock():
        manifest = runner.load_manifest()
        for w in manifest.warnings:
            reporter.message(w)
        names = stages or sorted(set(manifest.stages) | set(pipeline.stages))
        untracked = [n for n in names if n not in manifest.stages]
        _clean_entries(runner, manifest, names, removed)
        _clean_declared_artifacts(runner, names, removed)
        lost = [n for n in untracked if n in pipeline.stages and pipeline.stages[n].files_dir]
        if lost and manifest.warnings:
            reporter.message(
                f"without a trusted manifest entry, the tracked files of {', '.join(lost)} are"
                " unknown and were left in place"
            )
        if stages:
            if manifest.readable:
                manifest.save()
        else:
            _clean_sweeps(pipeline, data_dir / "sweeps", removed)
            _clean_run_cache(data_dir / RUN_CACHE_DIR, removed)
            _remove_own_files(runner, removed)
    return sorted({Path(os.path.relpath(p, pipeline.root)).as_posix() for p in removed})
