"""Executors for fan-out inside a stage: serial, a local process pool, a Dask cluster.

All three have one method that matters, ``map(fn, items) -> list``: results in the order of
``items``, exceptions re-raised in the caller (the first failing item's, in item order).
A long fan-out that keeps what it has, such as a Monte-Carlo sweep that stores each finished
chunk, uses ``map_unordered(fn, items, shared)``: ``(index, result)`` pairs as they finish,
each call ``fn(shared, item)``; ``shared`` (models, a rig spec) is sent to each worker once
(Dask: scattered, broadcast), not once per item.
``fn`` must be a module-level function (picklable by reference) and items must be picklable.
Results are identical across executors because each item is computed by the same pure
function; only where it runs differs. On Dask the items themselves are scattered before the
map, so no large item is embedded in the task graph (distributed warns about graphs over
10 MB: "Sending large graph").

A stage uses ``ctx.executor.map(run_one_case, cases)``; the pool or cluster is started on
the first ``map`` call, so stages that do not fan out cost nothing. The runner may ask for it
earlier, with :meth:`Executor.prestart` when a stage is about to run and others follow: the
local pool then starts in the background while the main process runs the early stages, its
forkserver importing the libraries and the pipeline's stage modules once for every worker
(forked workers inherit them instead of each importing them). A fully cached run starts
nothing.

No pool worker outlives the ``wb`` process (:mod:`.shutdown`): each worker watches it, and
the forkserver dies with it. Leaving the executor's ``with`` block on an exception (a stage
error, Ctrl-C, SIGTERM) stops the workers at once rather than waiting for their items.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, as_completed, wait
from typing import Any

from .shutdown import watch_parent

ProgressFn = Callable[[int, int], None]


def default_jobs() -> int:
    """Number of usable cores (CPU affinity aware)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


class Executor:
    """Interface: ``map(fn, items, progress=None) -> list`` in order, and ``close()``."""

    name = "base"
    jobs = 1

    def map(
        self, fn: Callable[[Any], Any], items: Iterable[Any], progress: ProgressFn | None = None
    ) -> list:
        raise NotImplementedError

    def map_unordered(
        self, fn: Callable[[Any, Any], Any], items: Iterable[Any], shared: Any = None
    ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(shared, item))`` for each item, in the order they finish; the first
        error is raised when it arrives (the items not started are cancelled)."""
        raise NotImplementedError

    def prestart(self, modules: Iterable[str] = ()) -> None:
        """Start the workers now, in the background, with ``modules`` imported in them where
        the executor can (a hint: the default does nothing)."""

    def close(self) -> None:
        """Release workers (idempotent)."""

    def describe(self) -> str:
        return self.name

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def abort(self) -> None:
        """Stop at once (after an error or an interrupt); default: :meth:`close`."""
        self.close()


class SerialExecutor(Executor):
    """Run items one after another in this process."""

    name = "serial"

    def map(self, fn, items, progress=None):
        items = list(items)
        out = []
        for i, item in enumerate(items):
            out.append(fn(item))
            if progress is not None:
                progress(i + 1, len(items))
        return out

    def map_unordered(self, fn, items, shared=None):
        for i, item in enumerate(items):
            yield i, fn(shared, item)


class LocalPoolExecutor(Executor):
    """A ``concurrent.futures.ProcessPoolExecutor`` with ``jobs`` workers.

    Workers start with the ``forkserver`` method (``spawn`` where unavailable): they inherit
    no threads or locks from the parent, and import ``fn``'s module unless the forkserver
    already has (:meth:`prestart`: :data:`PRELOAD` and the modules it is given, imported
    once in the forkserver, before it forks the workers, and the numba kernels they define
    loaded from numba's on-disk cache, :mod:`.warm`). Each exits within a second of the
    parent's death (:func:`.shutdown.watch_parent`).
    """

    name = "local"

    def __init__(self, jobs: int | None = None, start_method: str | None = None):
        self.jobs = default_jobs() if jobs is None else int(jobs)
        if self.jobs < 1:
            raise ValueError(f"jobs: must be >= 1, got {jobs}")
        methods = multiprocessing.get_all_start_methods()
        self.start_method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        self._pool: ProcessPoolExecutor | None = None
        self._starting: threading.Event | None = None

    def _ensure(self, preload: Iterable[str] = ()) -> ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method)
            if self.start_method == "forkserver":
                # the guard first: the forkserver dies with this process even while the rest
                # imports; an ImportError there is skipped (the worker imports what it needs)
                modules = ["__main__", _FORKSERVER_GUARD, *preload]
                if preload:
                    modules.append(_FORKSERVER_WARM)  # after the modules whose kernels it loads
                ctx.set_forkserver_preload(list(dict.fromkeys(modules)))
            self._pool = ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=ctx,
                initializer=_init_worker,
                initargs=(os.getpid(),),
            )
        return self._pool

    def prestart(self, modules: Iterable[str] = ()) -> None:
        """Start the pool's first worker in a background thread, the forkserver importing
        :data:`PRELOAD` and those of ``modules`` that are the workbench's first (no effect
        once the pool exists, or when this process's forkserver is already running: it keeps
        its preload)."""
        if self._pool is not None:
            return
        # only the workbench's own modules: another package's module failing at import in
        # the forkserver (with anything but ImportError) would take the pool down with it
        own = [m for m in modules if m.partition(".")[0] == _PACKAGE]
        pool = self._ensure([*PRELOAD, *own] if self.start_method == "forkserver" else ())
        self._starting = _start_in_background(pool)

    def _started(self) -> None:
        """Wait until :meth:`prestart`'s first worker is up (or failed to start)."""
        if self._starting is not None:
            self._starting.wait()
            self._starting = None

    def map(self, fn, items, progress=None):
        items = list(items)
        if not items:
            return []
        pool = self._ensure()
        futures = [pool.submit(fn, item) for item in items]
        return _collect(futures, progress, lambda f: f.result())

    def map_unordered(self, fn, items, shared=None):
        items = list(items)
        if not items:
            return
        pool = self._ensure()
        futures = {pool.submit(fn, shared, item): i for i, item in enumerate(items)}
        try:
            for f in as_completed(futures):
                yield futures[f], f.result()
        finally:
            for f in futures:
                f.cancel()

    def close(self):
        self._started()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self):
        """Kill the workers and shut the pool down without waiting for running items."""
        self._started()
        if self._pool is None:
            return
        # ProcessPoolExecutor has no public way to stop running work before Python 3.14
        # (terminate_workers); its worker table is the documented-in-source ``_processes``.
        for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
            proc.kill()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None

    def describe(self):
        return f"local process pool ({self.jobs} workers)"


_FORKSERVER_GUARD = "workbench.pipeline._forkserver_guard"
_FORKSERVER_WARM = "workbench.pipeline._forkserver_warm"
_PACKAGE = __name__.partition(".")[0]
#: Imported in the forkserver by :meth:`LocalPoolExecutor.prestart`, besides the stage
#: modules: the libraries every fan-out of the workbench's stages needs.
PRELOAD = ("numpy", "pandas", "pyarrow", "scipy.optimize", "numba")


def _ready() -> int:
    """A no-op task: submitting it makes the pool start a worker."""
    return os.getpid()


#: Pools to start, for the one starter thread: ``(pool, event set once its worker is up)``.
_TO_START: queue.SimpleQueue = queue.SimpleQueue()
_STARTER: list[threading.Thread] = []
_STARTER_LOCK = threading.Lock()


def _start_in_background(pool: ProcessPoolExecutor) -> threading.Event:
    """Have the starter thread start ``pool``'s first worker; the event is set when it is up.

    One thread per process, living as long as the process: the forkserver it starts dies
    with the thread that started it (``PR_SET_PDEATHSIG`` follows the creating thread,
    :func:`.shutdown.guard_forkserver`), and it must last as long as a forkserver started
    from the main thread does, since later pools of this process reuse it.
    """
    done = threading.Event()
    _TO_START.put((pool, done))
    with _STARTER_LOCK:
        if not _STARTER:
            t = threading.Thread(target=_starter_loop, name="wb-pool-starter", daemon=True)
            t.start()
            _STARTER.append(t)
    return done


def _starter_loop() -> None:
    while True:
        pool, done = _TO_START.get()
        try:
            pool.submit(_ready).result()
        except Exception:  # noqa: BLE001 - the map that needs the pool raises it
            pass
        finally:
            done.set()


def _init_worker(parent_pid: int) -> None:
    """Pool worker initialiser: Ctrl-C is handled by the parent (which shuts the pool down),
    and the worker exits by itself if the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent_pid)


def _collect(futures: list, progress: ProgressFn | None, result: Callable[[Any], Any]) -> list:
    """Wait for futures, reporting progress; raise the first error in item order."""
    total = len(futures)
    pending = set(futures)
    done_n = 0
    while pending:
        done, pending = wait(pending, return_when=FIRST_EXCEPTION, timeout=0.2)
        done_n += len(done)
        if progress is not None and done:
            progress(done_n, total)
        if any(f.exception() is not None for f in done):
            # Cancel what has not started; let what is running finish, so that the error
            # raised below is the first one in item order whatever the scheduling.
            running = [f for f in pending if not f.cancel()]
            wait(running)
            break
    for f in futures:  # first failure in item order, so the message is deterministic
        if f.done() and not f.cancelled() and f.exception() is not None:
            raise f.exception()
    return [result(f) for f in futures]


class DaskExecutor(Executor):
    """Fan out over a Dask distributed cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``). Without one, a
        ``LocalCluster`` with ``jobs`` single-threaded worker processes is started on first use
        and closed by :meth:`close`.
    jobs : int, optional
        Workers of the local cluster (default: all cores).
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, jobs: int | None = None):
        self.scheduler = scheduler
        self.jobs = default_jobs() if jobs is None else int(jobs)
        self._client = None
        self._cluster = None

    def _ensure(self):
        if self._client is None:
            try:
                from distributed import Client, LocalCluster
            except ImportError as exc:  # pragma: no cover - dask is a dev dependency
                raise RuntimeError(
                    "executor dask: needs dask[distributed] (pip install 'piezo-workbench[dask]')"
                ) from exc
            if self.scheduler:
                self._client = Client(self.scheduler)
            else:
                self._cluster = LocalCluster(
                    n_workers=self.jobs, threads_per_worker=1, dashboard_address=None
                )
                self._client = Client(self._cluster)
        return self._client

    def map(self, fn, items, progress=None):
        items = list(items)
        if not items:
            return []
        client = self._ensure()
        data = client.scatter(items, hash=False)  # to the workers, not into the graph
        futures = client.map(fn, data, pure=False)
        total = len(futures)
        try:
            from distributed import as_completed

            for n, _ in enumerate(as_completed(futures), start=1):
                if progress is not None:
                    progress(n, total)
            return client.gather(futures, errors="raise")
        finally:
            client.cancel([*futures, *data])

    def map_unordered(self, fn, items, shared=None):
        items = list(items)
        if not items:
            return
        from distributed import as_completed

        client = self._ensure()
        common = client.scatter(shared, broadcast=True, hash=False)
        data = client.scatter(items, hash=False)
        futures = [client.submit(fn, common, d, pure=False) for d in data]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in as_completed(futures):
                yield index[f.key], f.result()
        finally:
            client.cancel([*futures, *data, common])

    def close(self):
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def describe(self):
        where = self.scheduler or f"LocalCluster ({self.jobs} workers)"
        return f"dask ({where})"


def make_executor(
    kind: str = "local", jobs: int | None = None, scheduler: str | None = None
) -> Executor:
    """Build an executor by name: ``"serial"``, ``"local"`` (process pool) or ``"dask"``.

    ``local`` with ``jobs == 1`` is serial (no pool to start).
    """
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs: must be >= 1, got {jobs}")
    if kind == "serial":
        return SerialExecutor()
    if kind == "local":
        if jobs == 1:
            return SerialExecutor()
        return LocalPoolExecutor(jobs)
    if kind == "dask":
        return DaskExecutor(scheduler, jobs)
    raise ValueError(f"executor: must be serial, local or dask, got {kind!r}")
