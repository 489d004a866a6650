"""Determinism check: build a pipeline twice from cold and compare the Parquet bytes.

Artifacts declared ``deterministic = false`` are skipped (reported as such); every other
artifact must come out byte-identical. Both builds go to temporary stores, so the project's
``data/`` and ``reports/`` are not touched.
"""

from __future__ import annotations

import io
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .declaration import Pipeline
from .executors import Executor, SerialExecutor
from .progress import Reporter
from .runner import Runner


@dataclass
class DeterminismReport:
    """Artifact names by outcome, and the log of both builds."""

    identical: list[str] = field(default_factory=list)
    differing: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    log: str = ""

    @property
    def ok(self) -> bool:
        return not self.differing


def check_determinism(
    pipeline: Pipeline,
    make_executor: Callable[[], Executor] = SerialExecutor,
    targets: tuple[str, ...] = ("all",),
    tmp_dir: str | Path | None = None,
) -> DeterminismReport:
    """Build ``targets`` twice from cold and compare every deterministic artifact's bytes.

    Parameters
    ----------
    pipeline : Pipeline
    make_executor : callable
        Returns a fresh executor for each build (e.g. ``lambda: LocalPoolExecutor(2)``), so
        that the comparison also covers serial versus parallel when the two differ.
    targets : tuple of str
    tmp_dir : path, optional
        Parent of the two temporary stores (default: the system temp dir).

    Returns
    -------
    DeterminismReport
    """
    report = DeterminismReport()
    log = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="wb-determinism-", dir=tmp_dir) as tmp:
        built = []
        for i in range(2):
            root = Path(tmp) / f"run{i}"
            with make_executor() as ex:
                res = Runner(
                    pipeline,
                    ex,
                    Reporter(stream=log, live=False),
                    data_dir=root / "data",
                    files_root=root / "files",
                ).run(targets)
            built.append({a: p.read_bytes() for a, p in res.artifacts.items()})
        for name in sorted(built[0]):
            if not pipeline.output_spec(name).deterministic:
                report.skipped.append(name)
            elif built[0][name] == built[1].get(name):
                report.identical.append(name)
            else:
                report.differing.append(name)
    report.log = log.getvalue()
    return report
