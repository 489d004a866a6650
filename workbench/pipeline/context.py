"""What a stage function gets besides its inputs and params, and what a run reports back."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .executors import Executor
from .progress import Reporter
from .spec import project_relative

if TYPE_CHECKING:
    import numpy as np


@dataclass
class StageContext:
    """What a stage function gets besides its inputs and params.

    Attributes
    ----------
    stage : str
        The stage's name.
    seed : int
        The stage's seed (``seed`` in its TOML table, else ``[pipeline].seed``). Use
        :meth:`rng` rather than global random state.
    executor : Executor
        For fan-out: ``ctx.map(fn, items)`` (or ``ctx.executor.map``). ``fn`` must be a
        module-level function; results come back in item order.
    output_dir : Path
        An empty scratch directory for non-Parquet files (figures, Markdown, ``.rrd``). Files
        left there when the stage returns are moved into the stage's ``files_dir`` and tracked
        in the manifest (a missing or edited file makes the stage stale).
    pipeline : str
        Pipeline name.
    root : Path
        Project root (for resolving declared ``deps`` paths). Never write it into an artifact:
        use :meth:`relative`.
    reporter : Reporter, optional
        Where :meth:`progress` and :meth:`log` go.
    rerun_connect : str, optional
        ``host:port`` of a running rerun viewer to stream to (``wb pipeline --rerun-connect``),
        or None. A live view only: it is not part of the stage's cache key.
    cache_dir : Path, optional
        ``<pipeline data_dir>/<stage>``: the stage's directory in the pipeline's own store,
        shared by every sweep variant, for a stage's per-item caches (the trials stage's
        ``cases/``); ``wb pipeline clean`` removes it with the stage's artifacts.
    overrides : dict
        The run's ``--set`` overrides, key (``"stage.param"``) -> type-checked value, for a
        stage that declares ``uses_overrides = true`` (they are then part of its cache key);
        empty for every other stage.
    """

    stage: str
    seed: int
    executor: Executor
    output_dir: Path
    pipeline: str
    root: Path
    reporter: Reporter | None = None
    rerun_connect: str | None = None
    cache_dir: Path | None = None
    overrides: dict[str, Any] = field(default_factory=dict)

    def rng(self, *extra: int) -> np.random.Generator:
        """``numpy.random.default_rng([seed, *extra])``: independent streams per ``extra``."""
        import numpy as np

        return np.random.default_rng([self.seed, *extra])

    def relative(self, path: str | os.PathLike) -> str:
        """``path`` relative to the project root, ``/``-separated, for artifact metadata.

        A relative ``path`` is read as relative to the root; an absolute one outside the
        project keeps ``..`` parts. Two checkouts at different places give the same string,
        so metadata (and every hash computed over it) does not depend on the checkout.

        Examples
        --------
        >>> ctx.relative(ctx.root / "hw" / "pft1110-sim.toml")  # doctest: +SKIP
        'hw/pft1110-sim.toml'
        """
        return project_relative(path, self.root)

    def progress(self, done: int, total: int, what: str = "items") -> None:
        """Report fan-out progress (shown live on a TTY, silent otherwise)."""
        if self.reporter is not None:
            self.reporter.progress(done, total, what)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any], what: str = "items") -> list:
        """``executor.map`` with progress reporting; results in item order."""
        return self.executor.map(fn, items, lambda d, t: self.progress(d, t, what))

    def log(self, text: str) -> None:
        """A note printed above the progress line."""
        if self.reporter is not None:
            self.reporter.message(f"[{self.stage}] {text}")


@dataclass
class StageResult:
    """Outcome of one stage in a run."""

    name: str
    status: str  # "ran" | "cached" | "fetched" | "failed"; wb cache pull: "missing" | "skipped"
    reasons: list[str] = field(default_factory=list)
    seconds: float = 0.0
    outputs: dict[str, Path] = field(default_factory=dict)

    def describe(self) -> str:
        if self.status == "cached":
            return "cached" + (f" ({'; '.join(self.reasons)})" if self.reasons else "")
        if self.status == "missing":
            return f"not in any store ({'; '.join(self.reasons)})"
        return f"{self.status} ({'; '.join(self.reasons)})"


@dataclass
class RunResult:
    """Outcome of a run: per-stage results in order, total wall time."""

    stages: list[StageResult]
    seconds: float
    artifacts: dict[str, Path] = field(default_factory=dict)

    @property
    def ran(self) -> list[str]:
        return [s.name for s in self.stages if s.status == "ran"]

    @property
    def cached(self) -> list[str]:
        return [s.name for s in self.stages if s.status == "cached"]

    @property
    def fetched(self) -> list[str]:
        return [s.name for s in self.stages if s.status == "fetched"]

    @property
    def missing(self) -> list[str]:
        """Stages ``wb cache pull`` found in no store, and those it skipped for them."""
        return [s.name for s in self.stages if s.status in ("missing", "skipped")]

    def __getitem__(self, stage: str) -> StageResult:
        return next(s for s in self.stages if s.name == stage)


@dataclass
class StageStatus:
    """``wb status`` line: fresh or stale, and why."""

    name: str
    fresh: bool
    reasons: list[str]
    #: Shown instead of "fresh" (a kept measurement: "measured at …, kept").
    note: str = ""
