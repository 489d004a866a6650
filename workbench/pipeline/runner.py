"""Run a pipeline: topological order, run-or-cache per stage, atomic commit, timings.

A stage runs only when its code, its parameters (and seed), an input artifact, a declared
dependency file, or one of its own outputs (missing or edited) differs from what the
manifest recorded at its last successful build; otherwise it is ``cached``. Inputs are
compared by content hash, so a re-run upstream stage that produces identical bytes does not
make its readers run again.

A stage's outputs are all converted and validated in memory first, then each is written
atomically, then its tracked files are moved into place, and only then is the manifest
updated. A failure or an interruption at any point leaves the previous state or a state the
next run recognises as stale; never a half-written file it would trust.

A stage whose key the manifest does not hold (never built, or built from other code,
parameters or inputs) is first looked up in the cache stores (:mod:`.cache_store`): the
local run cache ``<data_dir>/.store``, where every stage this checkout builds is kept, then
each ``cache_from`` location. A checked entry is installed and the stage says ``fetched``.
"""

from __future__ import annotations

import copy
import os
import shutil
import time
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from .cache import Decision, KeyBuilder, StageKey, decide
from .cache_entries import entry_key, fetch_stage, push_stage
from .cache_store import EntryRefused, EntrySkipped, open_store
from .context import RunResult, StageContext, StageResult, StageStatus
from .errors import ConfigError, MissingInputError, StageError, StoreError
from .executors import Executor, SerialExecutor
from .hashing import FileHashCache, hash_bytes, hash_file
from .lock import RunLock
from .manifest import Manifest, ManifestEntry, OutputRecord, PathPolicy
from .measurement import MeasurementPolicy, bench_stage, record_measurement, status_note
from .outputs import measured_on, package_version, serialise_outputs
from .progress import Reporter
from .spec import Pipeline, StageSpec
from .store import (
    ArtifactStore,
    atomic_move,
    atomic_write_bytes,
    canonical_nans,
    frame_from_table,
    read_artifact,
    round_trips,
    shared_frame,
    synced_once,
    table_attrs,
    writing,
)

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

#: The local run cache's directory inside a pipeline's data directory.
RUN_CACHE_DIR = ".store"


class Runner:
    """Runs a :class:`~workbench.pipeline.declaration.Pipeline` against its artifact store.

    Parameters
    ----------
    pipeline : Pipeline
    executor : Executor, optional
        Given to stages as ``ctx.executor`` (default serial). The caller closes it.
    reporter : Reporter, optional
        Where progress goes (default: stdout, live on a TTY).
    lock_timeout_s : float
        Wait this long for a concurrent run's lock (0 refuses at once, < 0 waits forever).
    data_dir : Path, optional
        Store location (default ``pipeline.data_dir``); sweeps use one per variant.
    base : Runner or list of Runner, optional
        Read-only stores to reuse artifacts from when a stage's key matches there (sweeps:
        variants share what their overrides do not touch, with the main store and with each
        other). A match is reported as ``cached (shared with <store>)``.
    files_root : Path, optional
        Put every stage's tracked files under ``files_root/<stage>/`` instead of its
        ``files_dir`` (sweep variants must not overwrite the main report).
    use_lock : bool
        Take the run lock (False when the caller already holds it).
    rerun_connect : str, optional
        Passed to stages as ``ctx.rerun_connect`` (a live viewer address; not hashed).
    cache_from : list of str, optional
        Cache store locations (directories or fsspec URLs) to fetch stages from, in order,
        after the run cache (``wb pipeline --cache-from``).
    run_cache : bool or Path
        Keep every built stage in, and fetch from, a local run cache: True,
        ``<data_dir>/.store`` (this runner's store); a path, that directory (sweep variants
        share the pipeline's); False, none (builds that must be cold, such as the
        determinism check).
    fetch_only : bool
        Never run a stage: one that is neither cached nor in a store is reported ``missing``
        and what depends on it is skipped (``wb cache pull``).
    measurements : MeasurementPolicy, optional
        ``--remeasure`` / ``--yes`` / the prompt for stages that drive a bench
        (:mod:`.measurement`); default: nothing asked.
    """

    def __init__(
        self,
        pipeline: Pipeline,
        executor: Executor | None = None,
        reporter: Reporter | None = None,
        lock_timeout_s: float = 60.0,
        data_dir: Path | None = None,
        base: Runner | list[Runner] | None = None,
        files_root: Path | None = None,
        use_lock: bool = True,
        rerun_connect: str | None = None,
        cache_from: list[str] | tuple[str, ...] = (),
        run_cache: bool | Path = True,
        fetch_only: bool = False,
        measurements: MeasurementPolicy | None = None,
    ):
        self.pipeline = pipeline
        self.executor = executor or SerialExecutor()
        self.reporter = reporter or Reporter()
        self.lock_timeout_s = lock_timeout_s
        self.store = ArtifactStore(data_dir or pipeline.data_dir)
        self.bases = [] if base is None else ([base] if isinstance(base, Runner) else list(base))
        self.files_root = files_root
        self.use_lock = use_lock
        self.rerun_connect = rerun_connect
        self.run_cache = None
        if run_cache is not False:
            where = self.store.data_dir / RUN_CACHE_DIR if run_cache is True else run_cache
            self.run_cache = open_store(where, link=True)
            self.run_cache.label = "the run cache"
        self.remotes = [open_store(loc) for loc in cache_from]
        self.fetch_only = fetch_only
        self.measurements = measurements or MeasurementPolicy()
        self.hashes = FileHashCache(self.store.hash_memo_path)
        self._keys = KeyBuilder(pipeline.root, self.hashes, self.store.scan_memo_path)
        #: sha256 -> an artifact this runner wrote (:class:`_Held`): a later stage of the same
        #: run gets a copy-on-write copy of the frame :func:`read_artifact` would give,
        #: without decoding the Parquet file again.
        self._written: dict[str, _Held] = {}

    # ------------------------------------------------------------------ helpers
    def lock(self) -> RunLock:
        """The run lock of this store."""
        return RunLock(self.store.lock_path, self.lock_timeout_s, notify=self.reporter.message)

    def _rel(self, path: Path) -> str:
        try:
            return Path(os.path.relpath(path, self.pipeline.root)).as_posix()
        except ValueError:  # pragma: no cover - different drive
            return str(path)

    def _abs(self, rel: str) -> Path:
        return self.pipeline.root / rel

    def files_dir(self, spec: StageSpec) -> Path | None:
        """Where a stage's tracked files go (None: the stage has none)."""
        if spec.files_dir is None:
            return None
        if self.files_root is not None:
            return self.files_root / spec.name
        return self.pipeline.root / spec.files_dir

    def path_policy(self) -> PathPolicy:
        """Where this store's manifest entries may point (see :mod:`.manifest`)."""
        stages = self.pipeline.stages
        return PathPolicy(
            self.pipeline.root,
            self.store.artifact_path,
            lambda s: self.files_dir(stages[s]) if s in stages else None,
        )

    def load_manifest(self) -> Manifest:
        """This store's manifest, validated: refused entries are left out, with a warning each."""
        return Manifest.load(self.store.manifest_path, self.pipeline.name, self.path_policy())

    def stage_key(self, spec: StageSpec, input_hashes: dict[str, str]) -> StageKey:
        """Hashes of everything ``spec``'s result depends on (see :class:`.cache.KeyBuilder`)."""
        return self._keys.key(spec, input_hashes)

    def _fresh_keys(self) -> None:
        """Start from the stored file hashes: a file edited since has a new stat key."""
        self.hashes = FileHashCache(self.store.hash_memo_path)
        self._keys = KeyBuilder(self.pipeline.root, self.hashes, self.store.scan_memo_path)

    def _decide(self, manifest: Manifest, spec: StageSpec, key: StageKey, force: bool) -> Decision:
        if not force and spec.name in manifest.refused:
            return Decision(True, ["manifest entry refused"])
        outputs = {o.name: self.store.artifact_path(spec.name, o.name) for o in spec.outputs}
        return decide(manifest.get(spec.name), key, outputs, self.pipeline.root, self.hashes, force)

    def _from_base(
        self, bases: list[tuple[Runner, Manifest]], spec: StageSpec, key: StageKey
    ) -> tuple[ManifestEntry, str] | None:
        """(entry, store label) from the first base store whose entry matches ``key``."""
        for base, manifest in bases:
            entry = manifest.get(spec.name)
            if entry is None or entry.files:
                continue
            outputs = {n: self._abs(o.path) for n, o in entry.outputs.items()}
            if set(outputs) != set(spec.output_names):
                continue
            d = decide(entry, key, outputs, self.pipeline.root, self.hashes)
            if not d.run:
                return entry, self._rel(base.store.data_dir)
        return None

    def _fetch(
        self, spec: StageSpec, key: StageKey, old: ManifestEntry | None
    ) -> tuple[ManifestEntry, str] | None:
        """(entry, store label) of the first store holding ``key``'s checked entry.

        A refused or skipped entry is one line each, and the next store is tried; a refused
        entry of the run cache is also removed (it is this checkout's own, and would be
        refused again).
        """
        stores = [self.run_cache] if self.run_cache is not None else []
        for store in [*stores, *self.remotes]:
            try:
                entry = fetch_stage(
                    store, self.pipeline, spec, key, self.store.artifact_path,
                    self.files_dir(spec), old,
                )  # fmt: skip
            except EntrySkipped as exc:
                self.reporter.message(
                    f"cache store {store.label}: skipped the entry of '{spec.name}': {exc}"
                )
                continue
            except EntryRefused as exc:
                gone = ""
                if store is self.run_cache:
                    store.remove(entry_key(self.pipeline, spec, key))
                    gone = " (removed)"
                self.reporter.message(
                    f"cache store {store.label}: refused the entry of '{spec.name}'{gone}:"
                    f" {exc}; not used"
                )
                continue
            except OSError as exc:  # reading the store or writing here failed, not the entry
                self.reporter.message(
                    f"cache store {store.label}: could not fetch '{spec.name}':"
                    f" {exc.strerror or exc} [errno {exc.errno}]; not used"
                )
                continue
            if entry is not None:
                return entry, store.label
        return None

    def _keep(self, spec: StageSpec, entry: ManifestEntry) -> None:
        """Put a freshly built stage into the run cache (a failure is a note, not an error)."""
        if self.run_cache is None:
            return
        try:
            push_stage(self.run_cache, self.pipeline, spec, entry, self.files_dir(spec))
        except (EntryRefused, StoreError, OSError) as exc:
            self.reporter.message(f"run cache: '{spec.name}' not kept: {exc}")

    def push(self, location: str, targets: Iterable[str] = ("all",)) -> list[tuple[str, str]]:
        """Push every fresh stage of ``targets`` to the store at ``location``.

        Returns
        -------
        list of (stage, outcome)
            outcome: ``pushed``, ``exists``, ``stale (...)`` (not pushed: build it first) or
            ``refused (...)`` (a local file does not match its manifest record).
        """
        store = open_store(location)
        manifest = self.load_manifest()
        for w in manifest.warnings:
            self.reporter.message(w)
        out = []
        for st in self._status(manifest, targets):
            if not st.fresh:
                out.append((st.name, f"stale, not pushed ({'; '.join(st.reasons)})"))
                continue
            spec = self.pipeline.stages[st.name]
            try:
                res = push_stage(
                    store, self.pipeline, spec, manifest.stages[st.name], self.files_dir(spec)
                )
            except EntryRefused as exc:
                res = f"refused ({exc})"
            out.append((st.name, res))
        return out

    # ------------------------------------------------------------------ status
    def status(self, targets: Iterable[str] = ("all",)) -> list[StageStatus]:
        """Which stages would run, and why (no lock, nothing written, no stage imported)."""
        manifest = self.load_manifest()
        for w in manifest.warnings:
            self.reporter.message(w)
        return self._status(manifest, targets)

    def _status(self, manifest: Manifest, targets: Iterable[str]) -> list[StageStatus]:
        order = self.pipeline.resolve_targets(targets)
        self._fresh_keys()
        hashes: dict[str, str] = {}
        stale: set[str] = set()
        out = []
        for name in order:
            spec = self.pipeline.stages[name]
            entry = manifest.get(name)
            for a in spec.inputs:
                h = manifest.output_hash(self.pipeline.producer[a], a)
                hashes[a] = h if h is not None else "<not built>"
            key = self.stage_key(spec, hashes)
            d = self._decide(manifest, spec, key, False)
            reasons = list(d.reasons)
            up = [u for u in self.pipeline.upstream(name) if u in stale]
            if up and entry is not None:
                reasons = [r for r in reasons if not r.startswith("input changed")]
                reasons.append(f"upstream will re-run: {', '.join(up)}")
            fresh, reasons, note = status_note(
                bench_stage(spec, self.pipeline.root), not reasons, reasons, entry
            )
            if not fresh:
                stale.add(name)
            out.append(StageStatus(name, fresh, reasons, note))
        return out

    # ------------------------------------------------------------------ run
    def run(
        self,
        targets: Iterable[str] = ("all",),
        force: Iterable[str] | bool = (),
        only: bool = False,
    ) -> RunResult:
        """Build ``targets`` (stage names or ``"all"``) and what they need.

        The pipeline's ``[[pipeline.checks]]`` run first: a failing check raises before the
        lock is taken or any stage runs.

        Parameters
        ----------
        targets : iterable of str
            Stages to bring up to date; their upstream stages are included.
        force : iterable of str or bool
            Stages to run even if cached (``True`` or ``"all"``: every stage considered).
        only : bool
            Run just ``targets`` from the artifacts already in the store; upstream stages are
            neither checked for staleness nor run (used by ``wb report``). Missing or damaged
            inputs raise :class:`MissingInputError`.

        Returns
        -------
        RunResult

        Raises
        ------
        StageError
            A stage function raised; stages before it are committed, it and later ones are not.
        ConfigError, MissingInputError, LockTimeout, StoreError
        """
        targets = list(targets) or ["all"]
        if only:
            order = [
                t
                for t in self.pipeline.resolve_targets(targets)
                if t in targets or "all" in targets
            ]
        else:
            order = self.pipeline.resolve_targets(targets)
        if force is True:
            forced = set(order)
        else:
            forced = set(force or ())
            if "all" in forced:
                forced = set(order)
            self.pipeline.check_stages(sorted(forced), "--force")
        self.pipeline.run_checks()
        self.measurements.validate(self.pipeline, order)
        lock = self.lock() if self.use_lock else None
        if lock is not None:
            lock.acquire()
        try:
            return self._run(order, forced, only)
        finally:
            self._written.clear()  # the in-memory hand-off serves one run (a sweep keeps runners)
            if lock is not None:
                lock.release()

    def _cached(self, name: str, reasons: list[str], t0: float, entry: ManifestEntry,
                paths: dict[str, Path], hashes: dict[str, str],
                status: str = "cached") -> StageResult:  # fmt: skip
        for a, o in entry.outputs.items():
            paths[a] = self._abs(o.path)
            hashes[a] = o.sha256
        res = StageResult(
            name,
            status,
            reasons,
            time.perf_counter() - t0,
            {a: paths[a] for a in self.pipeline.stages[name].output_names},
        )
        self.reporter.stage_end(name, res.describe(), res.seconds)
        return res

    def _run(self, order: list[str], forced: set[str], only: bool) -> RunResult:
        t_run = time.perf_counter()
        self._fresh_keys()
        if self.use_lock:
            self.store.tidy()
        manifest = self.load_manifest()
        bases = [(b, b.load_manifest()) for b in self.bases]
        for w in manifest.warnings:
            self.reporter.message(w)
        self.reporter.begin(self.pipeline.name, order, self.executor.describe())
        hashes: dict[str, str] = {}
        paths: dict[str, Path] = {}
        if only:
            self._load_cached_inputs(manifest, order, hashes, paths)
        results: list[StageResult] = []
        try:
            self._stages(order, forced, manifest, bases, hashes, paths, results, t_run)
        finally:
            self._keys.save()
            if self.store.data_dir.is_dir():
                self.hashes.save()
        total = time.perf_counter() - t_run
        self.reporter.summary(
            sum(r.status == "ran" for r in results),
            sum(r.status == "cached" for r in results),
            total,
            fetched=sum(r.status == "fetched" for r in results),
            missing=sum(r.status in ("missing", "skipped") for r in results),
        )
        return RunResult(results, total, dict(paths))

    def _stages(self, order: list[str], forced: set[str], manifest: Manifest,
                bases: list[tuple[Runner, Manifest]], hashes: dict[str, str],
                paths: dict[str, Path], results: list[StageResult],
                t_run: float) -> None:  # fmt: skip
        """Bring each stage of ``order`` up to date, appending to ``results``."""
        prestarted = False
        for i, name in enumerate(order):
            spec = self.pipeline.stages[name]
            t0 = time.perf_counter()
            lacking = [a for a in spec.inputs if a not in hashes]
            if self.fetch_only and lacking:  # an upstream stage is in no store
                res = StageResult(name, "skipped", [f"needs {', '.join(lacking)}"])
                results.append(res)
                self.reporter.stage_end(name, res.describe(), 0.0)
                continue
            key = self.stage_key(spec, hashes)
            decision = self._decide(manifest, spec, key, name in forced)
            bench = bench_stage(spec, self.pipeline.root)
            if bench is not None and bench.measures and name in forced:
                # --force keeps a measurement (settle() says so), unless its outputs are gone:
                # judge that on the unforced decision's reasons
                unforced = self._decide(manifest, spec, key, False)
                decision = Decision(True, ["forced", *unforced.reasons])
            again = forced | self.measurements.remeasure  # never from a base store or a fetch
            if decision.run and name not in again:
                shared = self._from_base(bases, spec, key)
                if shared is not None:
                    entry, label = shared
                    results.append(
                        self._cached(name, [f"shared with {label}"], t0, entry, paths, hashes)
                    )
                    continue
            decision = self.measurements.settle(bench, decision, manifest.get(name))
            if not decision.run:
                entry = manifest.stages[name]
                results.append(self._cached(name, decision.reasons, t0, entry, paths, hashes))
                continue
            old = manifest.get(name)
            # a stage that drives a bench runs on the bench when it runs (.measurement): it is
            # never taken from a store instead
            if name not in again and bench is None and (old is None or old.key != key):
                fetched = self._fetch(spec, key, old)
                if fetched is not None:
                    entry, label = fetched
                    manifest.stages[name] = entry
                    manifest.refused.discard(name)
                    with writing(manifest.path, self.pipeline.root):
                        manifest.save()
                    reasons = [*decision.reasons, f"from {label}"]
                    results.append(self._cached(name, reasons, t0, entry, paths, hashes, "fetched"))
                    continue
            if self.fetch_only:
                res = StageResult(name, "missing", decision.reasons)
                results.append(res)
                self.reporter.stage_end(name, res.describe(), time.perf_counter() - t0)
                continue
            decision = self.measurements.consent(bench, decision, old)  # may ask; may raise
            if not decision.run:
                results.append(self._cached(name, decision.reasons, t0, old, paths, hashes))
                continue
            reason = "; ".join(decision.reasons)
            if not prestarted and i + 1 < len(order):
                # stages follow one that runs: let the executor start its workers (in the
                # background) while this one runs, with the later stages' modules imported
                self.executor.prestart(self.pipeline.stages[s].module for s in order[i + 1 :])
                prestarted = True
            self.reporter.stage_start(name, reason)
            try:
                entry = self._execute(spec, key, manifest.get(name), paths)
                if bench is not None:
                    entry = record_measurement(
                        entry, (self._abs(o.path) for o in entry.outputs.values())
                    )
                manifest.stages[name] = entry
                with writing(manifest.path, self.pipeline.root):
                    manifest.save()
            except BaseException:
                elapsed = time.perf_counter() - t0
                self.reporter.stage_end(name, f"FAILED ({reason})", elapsed)
                self.reporter.summary(
                    sum(r.status == "ran" for r in results),
                    sum(r.status == "cached" for r in results),
                    time.perf_counter() - t_run,
                    failed=name,
                    fetched=sum(r.status == "fetched" for r in results),
                )
                raise
            self._keep(spec, entry)
            for a, o in entry.outputs.items():
                paths[a] = self._abs(o.path)
                hashes[a] = o.sha256
            res = StageResult(
                name,
                "ran",
                decision.reasons,
                entry.elapsed_s,
                {a: paths[a] for a in spec.output_names},
            )
            results.append(res)
            self.reporter.stage_end(name, res.describe(), time.perf_counter() - t0)

    def _load_cached_inputs(
        self, manifest: Manifest, order: list[str], hashes: dict[str, str], paths: dict[str, Path]
    ) -> None:
        """For ``only`` runs: take upstream artifacts from the manifest, verifying each file."""
        needed = {a for s in order for a in self.pipeline.stages[s].inputs}
        produced_here = {o for s in order for o in self.pipeline.stages[s].output_names}
        for a in sorted(needed - produced_here):
            stage = self.pipeline.producer[a]
            entry = manifest.get(stage)
            record = entry.outputs.get(a) if entry else None
            if record is None:
                raise MissingInputError(
                    f"input '{a}' (from stage '{stage}') has not been built;"
                    f" run `wb pipeline {stage}`"
                )
            path = self._abs(record.path)
            h = self.hashes.get(path)
            if h != record.sha256:
                what = "missing" if h is None else "modified or corrupted"
                raise MissingInputError(
                    f"input '{a}' ({self._rel(path)}) is {what}; run `wb pipeline {stage}`"
                )
            hashes[a] = h
            paths[a] = path
        stale = [st for st in self._status(manifest, order) if st.name not in order]
        for st in (st for st in stale if not st.fresh):
            self.reporter.message(
                f"upstream stage '{st.name}' is stale ({'; '.join(st.reasons)}); using its"
                " cached artifacts"
            )

    def _read_input(self, path: Path, sha: str) -> pd.DataFrame:
        """The input artifact at ``path`` (content ``sha``): from memory when this runner
        wrote it (the frame, shared copy-on-write), else read from its file."""
        held = self._written.get(sha)
        if held is None:
            return read_artifact(path)
        return shared_frame(held.frame())

    def _execute(
        self,
        spec: StageSpec,
        key: StageKey,
        old_entry: ManifestEntry | None,
        paths: dict[str, Path],
    ) -> ManifestEntry:
        """Run one stage and commit its outputs; returns its new manifest entry."""
        fn = spec.load_function(str(self.pipeline.path))
        inputs = {}
        for a in spec.inputs:
            p = paths[a]
            if self.hashes.get(p) != key.inputs[a]:
                raise MissingInputError(f"input '{a}' ({self._rel(p)}) changed during the run")
            inputs[a] = self._read_input(p, key.inputs[a])
        with writing(self.store.staging_dir, self.pipeline.root):
            staging = self.store.new_staging(spec.name)
        try:
            ctx = StageContext(
                stage=spec.name,
                seed=int(spec.seed if spec.seed is not None else self.pipeline.seed),
                executor=self.executor,
                output_dir=staging,
                pipeline=self.pipeline.name,
                root=self.pipeline.root,
                reporter=self.reporter,
                rerun_connect=self.rerun_connect,
                cache_dir=Path(self.pipeline.data_dir) / spec.name,
                overrides=copy.deepcopy(spec.overrides or {}),
            )
            t0 = time.perf_counter()
            try:
                result = fn(inputs, copy.deepcopy(spec.params), ctx)
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:
                raise StageError(spec.name, exc) from exc
            elapsed = time.perf_counter() - t0
            machine = measured_on(self.pipeline, spec, inputs)
            blobs = serialise_outputs(self.pipeline, spec, key, result, machine)
            files = sorted(p for p in staging.rglob("*") if p.is_file())
            fdir = self.files_dir(spec)
            if files and fdir is None:
                raise StageError(
                    spec.name,
                    TypeError(
                        f"wrote {len(files)} file(s) to ctx.output_dir but declares no files_dir"
                    ),
                )
            # ---- commit: artifacts, then files, then (by the caller) the manifest
            with synced_once():  # each directory synced once, before the manifest
                outputs: dict[str, OutputRecord] = {}
                for o in spec.outputs:
                    data, rows, cols, table = blobs[o.name]
                    path = self.store.artifact_path(spec.name, o.name)
                    with writing(path, self.pipeline.root):
                        atomic_write_bytes(path, data)
                    sha = hash_bytes(data)
                    self.hashes.record(path, sha)
                    outputs[o.name] = OutputRecord(
                        self._rel(path), sha, rows, tuple(cols), o.deterministic
                    )
                    self._written[sha] = _Held(table, result[o.name])
                tracked: dict[str, str] = {}
                for f in files:
                    dst = fdir / f.relative_to(staging)
                    sha = hash_file(f)
                    with writing(dst, self.pipeline.root):
                        atomic_move(f, dst)
                    self.hashes.record(dst, sha)
                    tracked[self._rel(dst)] = sha
                for rel in old_entry.files if old_entry else {}:
                    if rel not in tracked:  # validated on load: inside this stage's files_dir
                        (self.pipeline.root / rel).unlink(missing_ok=True)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            try:
                staging.parent.rmdir()  # .staging, if no other stage's scratch is in it
            except OSError:
                pass
        return ManifestEntry(
            key=key,
            outputs=outputs,
            files=tracked,
            elapsed_s=round(elapsed, 6),
            built_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            package_version=package_version(),
            executor=self.executor.describe(),
        )


class _Held:
    """An artifact this runner wrote (see ``Runner._written``). :meth:`frame` is the frame
    :func:`read_artifact` of its file would give: the frame the stage returned, with the
    table's ``attrs`` and the file's NaN (:func:`~.store.canonical_nans`), where that frame
    round-trips through Arrow (:func:`~.store.round_trips`: no conversion, no copy of the
    1.2 M-row traces); else the Arrow table the runner encoded, converted (once)."""

    __slots__ = ("_df", "_returned", "_table")

    def __init__(self, table: pa.Table, returned: pd.DataFrame) -> None:
        self._table: pa.Table | None = table
        self._returned = returned if round_trips(returned) else None
        self._df: pd.DataFrame | None = None

    def frame(self) -> pd.DataFrame:
        if self._df is None:
            if self._returned is not None:
                df = canonical_nans(self._returned.copy(deep=False))
                df.attrs = table_attrs(self._table)
            else:
                df = frame_from_table(self._table)
            self._df, self._returned, self._table = df, None, None
        return self._df


def run_pipeline(
    pipeline: Pipeline,
    targets: Iterable[str] = ("all",),
    force: Iterable[str] | bool = (),
    executor: Executor | None = None,
    reporter: Reporter | None = None,
    only: bool = False,
    lock_timeout_s: float = 60.0,
) -> RunResult:
    """Convenience wrapper: ``Runner(pipeline, executor, reporter).run(targets, force, only)``."""
    return Runner(pipeline, executor, reporter, lock_timeout_s).run(targets, force, only)


def artifact_path(pipeline: Pipeline, artifact: str) -> Path:
    """Where ``artifact`` of ``pipeline`` is stored (whether or not it exists yet)."""
    if artifact not in pipeline.producer:
        raise ConfigError(f"artifact: unknown artifact {artifact!r}")
    return ArtifactStore(pipeline.data_dir).artifact_path(pipeline.producer[artifact], artifact)


def load_artifact(pipeline: Pipeline, artifact: str) -> pd.DataFrame:
    """Read an artifact of ``pipeline`` from its store (see :func:`store.read_artifact`)."""
    path = artifact_path(pipeline, artifact)
    if not path.is_file():
        raise MissingInputError(f"artifact '{artifact}' not built yet ({path})")
    return read_artifact(path)
