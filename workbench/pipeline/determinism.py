"""Determinism check: build a pipeline twice from cold and compare the Parquet bytes.

Artifacts declared ``deterministic = false`` are skipped (reported as such); every other
artifact must come out byte-identical. Both builds go to temporary stores, so the project's
``data/`` and ``reports/`` are not touched, and neither uses the run cache (both are cold).
"""

from __future__ import annotations

import io
import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .executors import Executor, SerialExecutor
from .progress import Reporter
from .runner import Runner
from .spec import Pipeline
from .store import META_KEY


@dataclass
class DeterminismReport:
    """Artifact names by outcome, and the log of both builds."""

    identical: list[str] = field(default_factory=list)
    differing: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    #: artifact -> why its bytes differ: "data in columns: ..." and/or "metadata: <keys>"
    #: (e.g. "code" when the source was edited between the two builds)
    details: dict[str, str] = field(default_factory=dict)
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
                    run_cache=False,
                ).run(targets)
            built.append({a: p.read_bytes() for a, p in res.artifacts.items()})
        for name in sorted(built[0]):
            if not pipeline.output_spec(name).deterministic:
                report.skipped.append(name)
            elif built[0][name] == built[1].get(name):
                report.identical.append(name)
            else:
                report.differing.append(name)
                report.details[name] = _explain(built[0][name], built[1][name])
    report.log = log.getvalue()
    return report


def _explain(a: bytes, b: bytes | None) -> str:
    """Say whether two Parquet files differ in their data, their metadata, or both."""
    if b is None:
        return "missing in the second build"
    ta, tb = (pq.read_table(pa.BufferReader(x)) for x in (a, b))
    parts = []
    if not ta.replace_schema_metadata(None).equals(tb.replace_schema_metadata(None)):
        if ta.column_names == tb.column_names and ta.num_rows == tb.num_rows:
            cols = [c for c in ta.column_names if not ta[c].equals(tb[c])]
            parts.append(f"data in columns: {', '.join(cols)}")
        else:
            parts.append("data (columns or row count)")
    ma, mb = (json.loads((t.schema.metadata or {}).get(META_KEY, b"{}")) for t in (ta, tb))
    keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
    if keys:
        parts.append(f"metadata: {', '.join(keys)}")
    return "; ".join(parts) or "encoding only"
