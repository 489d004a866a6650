"""Provenance of a report: what built it, from what, when. One record, three places.

:class:`RunRecord` holds the package version, the git commit of the code (and whether its
checkout had uncommitted changes), the date, the rig file(s) with their SHA-256, the run's
``--set`` overrides, the executor and the stages' seeds. The report stage gathers it
(:func:`gather_run_record`) and :func:`workbench.report.write.write_report` puts it in three
places: the provenance block at the top of ``index.{md,html}``, ``reports/<run>/run.json``
(:func:`write_run_record`, read back by :func:`read_run_record`) and the rerun recording's
properties. It never goes into a stage artifact: the Parquet files and their metadata stay
byte-identical across clones and dates.

The record describes the run of the **report stage** that wrote the report. The stage is
cached: a rerun with nothing changed does not rewrite the report, so ``run.json`` keeps the
date, commit and executor of the run that built it. That run's commit produces these
artifacts: every upstream artifact it read was either built then or cached under a key that
includes the code hashes of its stage, so the same code would rebuild it unchanged. A commit
that changes no code the report depends on leaves the report (and its record) as it was.
The rig files and seeds are read from the artifacts' own metadata (``deps``, ``seed``): the
facts of the stages that made them, not of the report stage.

Schema of ``run.json`` (``schema`` 1; docs/CONTRACTS.md): ``run`` (str), ``package_version``
(str), ``git_commit`` (str or null: not a git checkout), ``git_dirty`` (bool or null),
``date_utc`` (ISO 8601, seconds), ``rig_files`` ({path: sha256}), ``overrides`` ({key: value}),
``executor`` (str), ``seeds`` ({stage: int}).
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

#: File name of the run record beside the report.
RUN_RECORD_NAME = "run.json"
#: Version of the run.json schema.
SCHEMA = 1
_GIT_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class RunRecord:
    """The provenance of one report (the fields of ``run.json``)."""

    run: str
    package_version: str
    git_commit: str | None
    git_dirty: bool | None
    date_utc: str
    rig_files: dict[str, str] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    executor: str = ""
    seeds: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with ``schema`` first."""
        return {"schema": SCHEMA, **asdict(self)}

    def commit_text(self) -> str:
        """``"<sha>"``, ``"<sha> (dirty)"`` or ``"unknown (not a git checkout)"``."""
        if self.git_commit is None:
            return "unknown (not a git checkout)"
        return self.git_commit + (" (dirty: uncommitted changes)" if self.git_dirty else "")

    def seeds_text(self) -> str:
        """``"0 (every stage)"`` when the stages share one seed, else ``"stage seed, ..."``."""
        values = set(self.seeds.values())
        if len(values) == 1:
            return f"{values.pop()} (every stage)"
        return ", ".join(f"{s} {v}" for s, v in self.seeds.items()) or "none recorded"

    def rows(self) -> list[tuple[str, str]]:
        """The record as (fact, text) rows for the provenance block."""
        rigs = [f"{p} (sha256 {h})" for p, h in self.rig_files.items()]
        sets = [f"{k}={json.dumps(v)}" for k, v in self.overrides.items()]
        return [
            ("package version", self.package_version),
            ("git commit", self.commit_text()),
            ("date (UTC)", self.date_utc),
            ("rig file", "; ".join(rigs) or "none recorded"),
            ("--set overrides", "; ".join(sets) or "none"),
            ("executor", self.executor or "unknown"),
            ("seed", self.seeds_text()),
        ]

    def properties(self) -> dict[str, str | bool]:
        """Flat ``name -> value`` for the recording's properties (strings and a flag)."""
        return {
            "run": self.run,
            "package_version": self.package_version,
            "git_commit": self.git_commit or "unknown",
            "git_dirty": bool(self.git_dirty),
            "date_utc": self.date_utc,
            "rig_files": json.dumps(self.rig_files, sort_keys=True),
            "overrides": json.dumps(self.overrides, sort_keys=True),
            "executor": self.executor,
            "seeds": json.dumps(self.seeds, sort_keys=True),
        }


def git_state(path: str | Path) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the git checkout holding ``path``; ``(None, None)`` when it is
    not in one, ``path`` holds no file that checkout tracks (an installed package inside some
    other project's ignored virtualenv), or git is not installed. ``dirty`` is True when
    ``git status --porcelain`` lists anything (tracked changes or untracked files not
    ignored)."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(path), *args],
                capture_output=True,
                text=True,
                timeout=_GIT_TIMEOUT_S,
                check=False,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None or not (git("ls-files", "--", ".") or "").strip():
        return None, None
    status = git("status", "--porcelain")
    return commit.strip(), (None if status is None else bool(status.strip()))


def rig_files(artifacts: Iterable[pd.DataFrame]) -> dict[str, str]:
    """``{rig file: sha256}`` from the artifacts' metadata: each stage's ``rig`` parameter
    looked up in its hashed ``deps``, in the order first met."""
    out: dict[str, str] = {}
    for df in artifacts:
        wb = df.attrs.get("workbench", {})
        rig = wb.get("params", {}).get("rig")
        sha = wb.get("deps", {}).get(rig) if isinstance(rig, str) else None
        if sha is not None:
            out.setdefault(rig, sha)
    return out


def stage_seeds(artifacts: Iterable[pd.DataFrame]) -> dict[str, int]:
    """``{stage: seed}`` from the artifacts' metadata, in the order first met."""
    out: dict[str, int] = {}
    for df in artifacts:
        wb = df.attrs.get("workbench", {})
        if "stage" in wb and "seed" in wb:
            out.setdefault(str(wb["stage"]), int(wb["seed"]))
    return out


def gather_run_record(
    *,
    run: str,
    artifacts: Mapping[str, pd.DataFrame],
    overrides: Mapping[str, Any],
    executor: str,
    code_dir: str | Path | None = None,
    now: datetime | None = None,
) -> RunRecord:
    """The record of a report built now from ``artifacts`` (the report stage's inputs).

    Parameters
    ----------
    run : str
        The run's (pipeline's) name.
    artifacts : mapping
        Artifact name -> frame as read by the store (``attrs["workbench"]`` is the metadata).
    overrides : mapping
        The run's ``--set`` overrides.
    executor : str
        The executor's description (``Executor.describe()``).
    code_dir : path, optional
        Where the code that ran lives; default the ``workbench`` package's directory (its
        git checkout is the commit recorded).
    now : datetime, optional
        The date to record (default: now, UTC).
    """
    from workbench import __version__

    here = Path(code_dir) if code_dir is not None else Path(__file__).resolve().parents[1]
    commit, dirty = git_state(here)
    when = (now or datetime.now(UTC)).astimezone(UTC).isoformat(timespec="seconds")
    frames = list(artifacts.values())
    return RunRecord(
        run=str(run),
        package_version=str(__version__),
        git_commit=commit,
        git_dirty=dirty,
        date_utc=when,
        rig_files=rig_files(frames),
        overrides=dict(overrides),
        executor=str(executor),
        seeds=stage_seeds(frames),
    )


def write_run_record(path: str | Path, record: RunRecord) -> Path:
    """Write ``record`` as JSON (``run.json``) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(record.to_dict(), indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return p


def read_run_record(path: str | Path) -> RunRecord:
    """Read ``run.json`` (a file, or a report directory holding one) back into a
    :class:`RunRecord`; ``ValueError`` naming the path when it is missing or not schema 1."""
    p = Path(path)
    if p.is_dir():
        p = p / RUN_RECORD_NAME
    if not p.is_file():
        raise ValueError(f"run record: no {p.as_posix()}")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"run record: {p.as_posix()} is not JSON ({exc.msg})") from None
    if not isinstance(d, dict) or d.get("schema") != SCHEMA:
        raise ValueError(f"run record: {p.as_posix()} is not a schema {SCHEMA} run record")
    names = [f for f in RunRecord.__dataclass_fields__]
    missing = [n for n in names if n not in d]
    if missing:
        raise ValueError(f"run record: {p.as_posix()} lacks {missing}")
    return RunRecord(**{n: d[n] for n in names})


__all__ = [
    "RUN_RECORD_NAME",
    "SCHEMA",
    "RunRecord",
    "gather_run_record",
    "git_state",
    "read_run_record",
    "rig_files",
    "stage_seeds",
    "write_run_record",
]
