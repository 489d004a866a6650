"""The manifest (``data/<pipeline>/wb.lock.json``) and the run-or-cache decision.

The manifest records, per stage, what it was last built from (function reference, code
hashes, parameters and seed, input artifact hashes, dependency file hashes) and what it
produced (artifact paths and content hashes, tracked non-Parquet files and their hashes).
It is rewritten atomically after each stage has put all of its outputs in place, so an
interrupted run can only leave it describing the *previous* state; any artifact that no
longer matches its recorded hash is treated as stale and rebuilt.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .hashing import FileHashCache, canonical_json
from .store import atomic_write_bytes

MANIFEST_FORMAT = 1
#: Bump when the engine changes how artifacts are written: every stage then rebuilds.
ENGINE_VERSION = 1


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}} -> {"a.b": 1}`` (lists are leaves)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _changed_keys(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    fo, fn = flatten(old), flatten(new)
    keys = sorted(set(fo) | set(fn))
    return [
        k
        for k in keys
        if canonical_json(fo.get(k, "<absent>")) != canonical_json(fn.get(k, "<absent>"))
    ]


@dataclass
class StageKey:
    """Everything a stage's result depends on, computed before deciding to run it."""

    fn: str
    code: dict[str, str]
    params: dict[str, Any]
    seed: int | None
    params_hash: str
    inputs: dict[str, str]
    deps: dict[str, str]
    engine: int = ENGINE_VERSION

    def as_dict(self) -> dict[str, Any]:
        return {
            "fn": self.fn,
            "code": self.code,
            "params": self.params,
            "seed": self.seed,
            "params_hash": self.params_hash,
            "inputs": self.inputs,
            "deps": self.deps,
            "engine": self.engine,
        }


@dataclass
class Decision:
    """Whether a stage must run, and why (empty ``reasons`` means cached)."""

    run: bool
    reasons: list[str] = field(default_factory=list)

    def describe(self) -> str:
        return f"ran ({'; '.join(self.reasons)})" if self.run else "cached"


class Manifest:
    """In-memory view of ``wb.lock.json`` with atomic save."""

    def __init__(self, path: str | os.PathLike, pipeline: str):
        self.path = Path(path)
        self.pipeline = pipeline
        self.stages: dict[str, dict[str, Any]] = {}
        self.warning: str | None = None

    @classmethod
    def load(cls, path: str | os.PathLike, pipeline: str) -> Manifest:
        """Read the manifest; a missing or unreadable one is empty (everything rebuilds)."""
        m = cls(path, pipeline)
        try:
            data = json.loads(m.path.read_text())
            if data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("stages"), dict):
                raise ValueError("unknown manifest format")
            m.stages = data["stages"]
        except FileNotFoundError:
            pass
        except (OSError, ValueError) as exc:
            m.warning = f"manifest {m.path} unreadable ({exc}); rebuilding everything"
        return m

    def save(self) -> None:
        """Write the manifest atomically (sorted keys, indented for people reading it)."""
        data = {"format": MANIFEST_FORMAT, "pipeline": self.pipeline, "stages": self.stages}
        text = json.dumps(data, sort_keys=True, indent=1, default=str) + "\n"
        atomic_write_bytes(self.path, text.encode())

    def output_hash(self, stage: str, artifact: str) -> str | None:
        entry = self.stages.get(stage)
        if not entry:
            return None
        out = entry.get("outputs", {}).get(artifact)
        return out.get("sha256") if out else None


def decide(
    entry: dict[str, Any] | None,
    key: StageKey,
    outputs: dict[str, Path],
    root: Path,
    hashes: FileHashCache,
    force: bool = False,
) -> Decision:
    """Run-or-cache decision for one stage.

    Parameters
    ----------
    entry : dict or None
        The stage's manifest entry from the last successful build.
    key : StageKey
        What the stage would be built from now.
    outputs : dict
        Artifact name -> expected Parquet path.
    root : Path
        Project root (tracked file paths in the manifest are relative to it).
    hashes : FileHashCache
        Shared file-hash memo.
    force : bool
        Run regardless (reason "forced").

    Returns
    -------
    Decision
        ``run`` with human-readable ``reasons`` (all that apply), e.g.
        ``["params changed: gain, seed"]``.
    """
    if force:
        return Decision(True, ["forced"])
    if entry is None:
        return Decision(True, ["never built"])
    reasons: list[str] = []
    if entry.get("engine") != key.engine:
        reasons.append("engine version changed")
    if entry.get("fn") != key.fn:
        reasons.append(f"function changed: {entry.get('fn')} -> {key.fn}")
    old_code = entry.get("code", {})
    code_diff = [
        m for m in sorted(set(old_code) | set(key.code)) if old_code.get(m) != key.code.get(m)
    ]
    if code_diff:
        reasons.append(f"code changed: {', '.join(code_diff)}")
    if entry.get("params_hash") != key.params_hash:
        changed = _changed_keys(entry.get("params", {}), key.params)
        if entry.get("seed") != key.seed:
            changed.append("seed")
        reasons.append(f"params changed: {', '.join(changed) or '(representation)'}")
    old_in = entry.get("inputs", {})
    in_diff = [
        a for a in sorted(set(old_in) | set(key.inputs)) if old_in.get(a) != key.inputs.get(a)
    ]
    if in_diff:
        reasons.append(f"input changed: {', '.join(in_diff)}")
    old_deps = entry.get("deps", {})
    dep_diff = [
        d for d in sorted(set(old_deps) | set(key.deps)) if old_deps.get(d) != key.deps.get(d)
    ]
    if dep_diff:
        reasons.append(f"dependency changed: {', '.join(dep_diff)}")
    recorded = entry.get("outputs", {})
    if set(recorded) != set(outputs):
        reasons.append("declared outputs changed")
    else:
        for name, path in outputs.items():
            h = hashes.get(path)
            if h is None:
                reasons.append(f"output missing: {name}")
            elif h != recorded[name].get("sha256"):
                reasons.append(f"output modified or corrupted: {name}")
    for rel, sha in sorted(entry.get("files", {}).items()):
        h = hashes.get(root / rel)
        if h is None:
            reasons.append(f"file missing: {rel}")
        elif h != sha:
            reasons.append(f"file modified: {rel}")
    return Decision(bool(reasons), reasons)
