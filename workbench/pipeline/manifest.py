"""The manifest (``data/<pipeline>/wb.lock.json``): a validated record of what was built.

Per stage, one :class:`ManifestEntry`: what the stage was built from (its
:class:`~workbench.pipeline.cache.StageKey`), what it produced (artifact paths and content
hashes, tracked non-Parquet files and their hashes) and how (time taken, date, package
version, executor). The file is rewritten atomically after each stage has put all of its
outputs in place, so an interrupted run can only leave it describing the *previous* state.

The engine trusts the manifest no further than it can check it. On load:

- a file that is not the expected JSON shape (another format, a list, a string) is set aside
  with one line, and every stage rebuilds;
- each entry is checked field by field against the schema below (DVC's ``schema.py`` is the
  model), and every path in it must be one the engine itself writes: an artifact exactly at
  ``<data_dir>/<stage>/<artifact>.parquet``, a tracked file inside the stage's ``files_dir``.
  An entry that fails is refused with one line naming the stage and the problem; that stage
  rebuilds, and nothing the entry names is ever read or deleted.

So an edited or hostile ``wb.lock.json`` cannot make ``wb pipeline`` or ``wb clean`` touch a
file outside the pipeline's own directories.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .cache import StageKey
from .store import atomic_write_bytes

#: 2: each stage key records its environment (``env``, :mod:`.environment`).
MANIFEST_FORMAT = 2


class ManifestError(ValueError):
    """A manifest or one of its entries does not have the expected shape (one-line message)."""


# ---------------------------------------------------------------- field checks (the schema)
def _str(v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise ManifestError(f"{where}: expected a string, got {type(v).__name__}")
    return v


def _sha256(v: Any, where: str) -> str:
    v = _str(v, where)
    if len(v) != 64 or any(c not in "0123456789abcdef" for c in v):
        raise ManifestError(f"{where}: expected a sha256 hex digest, got {v[:20]!r}")
    return v


def _int(v: Any, where: str) -> int:
    if not isinstance(v, int) or isinstance(v, bool):
        raise ManifestError(f"{where}: expected an integer, got {type(v).__name__}")
    return v


def _opt_int(v: Any, where: str) -> int | None:
    return None if v is None else _int(v, where)


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ManifestError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _bool(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        raise ManifestError(f"{where}: expected true or false, got {v!r}")
    return v


def _table(v: Any, where: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ManifestError(f"{where}: expected an object, got {type(v).__name__}")
    return v


def _map(value_check: Callable[[Any, str], Any]) -> Callable[[Any, str], dict[str, Any]]:
    def check(v: Any, where: str) -> dict[str, Any]:
        return {k: value_check(x, f"{where}.{k}") for k, x in _table(v, where).items()}

    return check


def _str_list(v: Any, where: str) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ManifestError(f"{where}: expected a list of strings")
    return tuple(v)


def _fields(d: dict[str, Any], schema: Mapping[str, Callable], where: str) -> dict[str, Any]:
    missing = sorted(set(schema) - set(d))
    unknown = sorted(set(d) - set(schema))
    if missing:
        raise ManifestError(f"{where}: missing field(s) {missing}")
    if unknown:
        raise ManifestError(f"{where}: unknown field(s) {unknown}")
    return {k: check(d[k], f"{where}.{k}") for k, check in schema.items()}


@dataclass(frozen=True)
class OutputRecord:
    """One built artifact: where it is (relative to the project root) and its content hash."""

    path: str
    sha256: str
    rows: int
    columns: tuple[str, ...]
    deterministic: bool

    SCHEMA = {
        "path": _str,
        "sha256": _sha256,
        "rows": _int,
        "columns": _str_list,
        "deterministic": _bool,
    }

    @classmethod
    def from_dict(cls, d: Any, where: str) -> OutputRecord:
        return cls(**_fields(_table(d, where), cls.SCHEMA, where))

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "sha256": self.sha256,
            "rows": self.rows,
            "columns": list(self.columns),
            "deterministic": self.deterministic,
        }


_KEY_SCHEMA: dict[str, Callable] = {
    "fn": _str,
    "code": _map(_sha256),
    "params": _table,
    "seed": _opt_int,
    "params_hash": _sha256,
    "inputs": _map(_sha256),
    "deps": _map(_sha256),
    "engine": _int,
    "env": _map(_str),
}


@dataclass(frozen=True)
class ManifestEntry:
    """A stage's last successful build (see the module docstring).

    Attributes
    ----------
    key : StageKey
        What it was built from.
    outputs : dict[str, OutputRecord]
        Artifact name -> record.
    files : dict[str, str]
        Tracked non-Parquet file (path relative to the project root) -> sha256.
    elapsed_s, built_at, package_version, executor
        How it was built (informative; not part of the cache decision).
    measurement : dict or None
        A stage that measured a bench: its measurement's ``id`` and ``measured_at``
        (:mod:`.measurement`); an optional field, absent otherwise.
    """

    key: StageKey
    outputs: Mapping[str, OutputRecord]
    files: Mapping[str, str]
    elapsed_s: float
    built_at: str
    package_version: str
    executor: str
    measurement: Mapping[str, str] | None = None

    SCHEMA = {
        **_KEY_SCHEMA,
        "outputs": _table,
        "files": _map(_sha256),
        "elapsed_s": _number,
        "built_at": _str,
        "package_version": _str,
        "executor": _str,
    }

    @classmethod
    def from_dict(cls, d: Any, where: str) -> ManifestEntry:
        """Check ``d`` against :attr:`SCHEMA`; raise :class:`ManifestError` naming the field."""
        d = dict(_table(d, where))
        measurement = d.pop("measurement", None)  # optional: only a measured stage has it
        if measurement is not None:
            measurement = _map(_str)(measurement, f"{where}.measurement")
        f = _fields(d, cls.SCHEMA, where)
        outputs = {
            name: OutputRecord.from_dict(o, f"{where}.outputs.{name}")
            for name, o in f["outputs"].items()
        }
        key = StageKey(**{k: f[k] for k in _KEY_SCHEMA})
        return cls(
            key, outputs, f["files"], f["elapsed_s"], f["built_at"], f["package_version"],
            f["executor"], measurement,
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        extra = {} if self.measurement is None else {"measurement": dict(self.measurement)}
        return extra | {
            **self.key.as_dict(),
            "outputs": {n: o.to_dict() for n, o in self.outputs.items()},
            "files": dict(self.files),
            "elapsed_s": self.elapsed_s,
            "built_at": self.built_at,
            "package_version": self.package_version,
            "executor": self.executor,
        }

    def output_hashes(self) -> dict[str, str]:
        return {n: o.sha256 for n, o in self.outputs.items()}


def inside(path: Path, directory: Path) -> bool:
    """Whether ``path`` lies strictly inside ``directory``, both lexically and once symlinks in
    its parent directories are resolved (a symlinked ``data_dir`` itself is fine)."""
    path, directory = Path(os.path.normpath(path)), Path(os.path.normpath(directory))
    if path == directory or directory not in path.parents:
        return False
    real_dir = Path(os.path.realpath(directory))
    real_parent = Path(os.path.realpath(path.parent))
    return real_parent == real_dir or real_dir in real_parent.parents


@dataclass(frozen=True)
class PathPolicy:
    """Where a store's entries may point (relative paths are from ``root``).

    Attributes
    ----------
    root : Path
        Project root.
    artifact_path : callable
        ``(stage, artifact) -> Path``: the one place the engine writes that artifact.
    files_dir : callable
        ``stage -> Path | None``: the directory a stage's tracked files must lie in (None:
        the stage is not declared, or has no ``files_dir``; then it may track no files).
    """

    root: Path
    artifact_path: Callable[[str, str], Path]
    files_dir: Callable[[str], Path | None]

    def check(self, stage: str, entry: ManifestEntry, where: str) -> None:
        """Raise :class:`ManifestError` when a path in ``entry`` is not one the engine writes."""
        for name, o in entry.outputs.items():
            expected = self.artifact_path(stage, name)
            given = self.root / o.path
            if Path(o.path).is_absolute() or os.path.normpath(given) != os.path.normpath(expected):
                raise ManifestError(
                    f"{where}.outputs.{name}: path {o.path!r} is not the store's"
                    f" {os.path.relpath(expected, self.root)!r}"
                )
        fdir = self.files_dir(stage)
        for rel in entry.files:
            if Path(rel).is_absolute() or fdir is None or not inside(self.root / rel, fdir):
                allowed = "no files_dir" if fdir is None else os.path.relpath(fdir, self.root)
                raise ManifestError(
                    f"{where}.files: {rel!r} is outside the stage's files_dir ({allowed})"
                )


@dataclass
class Manifest:
    """In-memory, validated view of ``wb.lock.json`` with atomic save.

    Attributes
    ----------
    path : Path
    pipeline : str
    stages : dict[str, ManifestEntry]
        Entries that passed validation.
    warnings : list[str]
        One line per problem found on load (a wrong-shaped file, each refused entry).
    refused : set[str]
        Stages whose entry was refused (they rebuild, with the reason "manifest entry
        refused").
    readable : bool
        False when the file existed but could not be used at all (then ``stages`` is empty
        and the caller cannot know which files the pipeline wrote).
    """

    path: Path
    pipeline: str
    stages: dict[str, ManifestEntry] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    refused: set[str] = field(default_factory=set)
    readable: bool = True

    @classmethod
    def load(cls, path: str | os.PathLike, pipeline: str, policy: PathPolicy) -> Manifest:
        """Read and validate the manifest; a missing one is empty (everything rebuilds)."""
        m = cls(Path(path), pipeline)
        try:
            text = m.path.read_text()
        except FileNotFoundError:
            return m
        except (OSError, UnicodeDecodeError) as exc:
            return m._unusable(f"unreadable ({exc})")
        try:
            data = json.loads(text)
        except ValueError as exc:
            return m._unusable(f"is not valid JSON ({exc})")
        if not isinstance(data, dict) or not isinstance(data.get("stages"), dict):
            return m._unusable("has the wrong shape (expected an object with a 'stages' object)")
        if data.get("format") != MANIFEST_FORMAT:
            return m._unusable(f"has format {data.get('format')!r}, expected {MANIFEST_FORMAT}")
        for stage, raw in data["stages"].items():
            where = f"stages.{stage}"
            try:
                entry = ManifestEntry.from_dict(raw, where)
                policy.check(stage, entry, where)
            except ManifestError as exc:
                m.warnings.append(f"manifest {m.path.name}: refused {exc}; '{stage}' rebuilds")
                m.refused.add(stage)
                continue
            m.stages[stage] = entry
        return m

    def _unusable(self, why: str) -> Manifest:
        self.readable = False
        self.warnings.append(f"manifest {self.path} {why}; every stage rebuilds")
        return self

    def save(self) -> None:
        """Write the manifest atomically (sorted keys, indented for people reading it)."""
        data = {
            "format": MANIFEST_FORMAT,
            "pipeline": self.pipeline,
            "stages": {n: e.to_dict() for n, e in self.stages.items()},
        }
        text = json.dumps(data, sort_keys=True, indent=1, default=str) + "\n"
        atomic_write_bytes(self.path, text.encode())

    def get(self, stage: str) -> ManifestEntry | None:
        return self.stages.get(stage)

    def output_hash(self, stage: str, artifact: str) -> str | None:
        entry = self.stages.get(stage)
        out = entry.outputs.get(artifact) if entry else None
        return out.sha256 if out else None
