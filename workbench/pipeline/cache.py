"""The run-or-cache decision: what a stage would be built from now, against its last build.

A :class:`StageKey` holds the hashes of everything a stage's result depends on: its function
reference, the source of every module in its import closure (:mod:`.closure`), the data
packages it declares in ``code``, its parameters and seed, its input artifacts and its
dependency files. :func:`decide` compares it with the stage's
:class:`~workbench.pipeline.manifest.ManifestEntry` and says whether to run, and why.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from workbench.nested import flatten

from .closure import ImportClosure, ScanMemo, module_ref_target
from .environment import environment
from .errors import ConfigError, MissingInputError
from .hashing import (
    FileHashCache,
    canonical_json,
    hash_bytes,
    hash_file,
    hash_package_data,
    hash_params,
)

if TYPE_CHECKING:
    from .manifest import ManifestEntry
    from .spec import StageSpec

#: Bump when the engine changes how artifacts are written: every stage then rebuilds.
#: 2: a non-deterministic artifact's metadata names the machine that measured it.
#: 3: float columns byte-stream-split and the others dictionary-encoded (store.column_encodings).
#: 4: LZ4 instead of zstd (store.WRITE_OPTIONS).
ENGINE_VERSION = 4
#: Suffix of the code-hash key of a declared data package (``"workbench.reference[data]"``).
DATA_SUFFIX = "[data]"
#: The hash recorded for an ``optional_path_params`` file that does not exist (a sha256, as
#: the manifest requires, of a text no file of the store can be confused with).
ABSENT = hash_bytes(b"workbench: optional dependency absent")


def _changed_keys(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    fo, fn = flatten(old), flatten(new)
    keys = sorted(set(fo) | set(fn))
    return [
        k
        for k in keys
        if canonical_json(fo.get(k, "<absent>")) != canonical_json(fn.get(k, "<absent>"))
    ]


@dataclass(frozen=True)
class StageKey:
    """Everything a stage's result depends on, computed before deciding to run it.

    ``code`` maps each module of the stage's import closure to the sha256 of its source (and
    each declared data package, as ``"<package>[data]"``, to the hash of its data files);
    ``deps`` maps each dependency file, relative to the project root, to its sha256; ``env``
    holds the versions the bytes depend on (:func:`.environment.environment`).
    """

    fn: str
    code: dict[str, str]
    params: dict[str, Any]
    seed: int | None
    params_hash: str
    inputs: dict[str, str]
    deps: dict[str, str]
    engine: int = ENGINE_VERSION
    env: dict[str, str] = field(default_factory=lambda: dict(environment()))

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
            "env": self.env,
        }


@dataclass
class Decision:
    """Whether a stage must run, and why (empty ``reasons`` means cached)."""

    run: bool
    reasons: list[str] = field(default_factory=list)

    def describe(self) -> str:
        return f"ran ({'; '.join(self.reasons)})" if self.run else "cached"


def decide(
    entry: ManifestEntry | None,
    key: StageKey,
    outputs: dict[str, Path],
    root: Path,
    hashes: FileHashCache,
    force: bool = False,
) -> Decision:
    """Run-or-cache decision for one stage.

    Parameters
    ----------
    entry : ManifestEntry or None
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
    old = entry.key
    reasons: list[str] = []
    if old.engine != key.engine:
        reasons.append("engine version changed")
    env_diff = [
        f"{k} {old.env.get(k, '-')} -> {key.env.get(k, '-')}" for k in _diff(old.env, key.env)
    ]
    if env_diff:
        reasons.append(f"environment changed: {', '.join(env_diff)}")
    if old.fn != key.fn:
        reasons.append(f"function changed: {old.fn} -> {key.fn}")
    code_diff = _diff(old.code, key.code)
    if code_diff:
        reasons.append(f"code changed: {', '.join(code_diff)}")
    if old.params_hash != key.params_hash:
        changed = _changed_keys(old.params, key.params)
        if old.seed != key.seed:
            changed.append("seed")
        reasons.append(f"params changed: {', '.join(changed) or '(representation)'}")
    in_diff = _diff(old.inputs, key.inputs)
    if in_diff:
        reasons.append(f"input changed: {', '.join(in_diff)}")
    dep_diff = _diff(old.deps, key.deps)
    if dep_diff:
        reasons.append(f"dependency changed: {', '.join(dep_diff)}")
    if set(entry.outputs) != set(outputs):
        reasons.append("declared outputs changed")
    else:
        for name, path in outputs.items():
            h = hashes.get(path)
            if h is None:
                reasons.append(f"output missing: {name}")
            elif h != entry.outputs[name].sha256:
                reasons.append(f"output modified or corrupted: {name}")
    missing, modified = [], []
    for rel, sha in sorted(entry.files.items()):
        h = hashes.get(root / rel)
        if h is None:
            missing.append(rel)
        elif h != sha:
            modified.append(rel)
    reasons += _files_reason("file missing", missing) + _files_reason("file modified", modified)
    return Decision(bool(reasons), reasons)


def _files_reason(what: str, rels: list[str]) -> list[str]:
    """``["<what>: <first>"]``, with `` and N more`` when there are others (a deleted
    ``reports/`` is one line, not a hundred); ``[]`` for none."""
    if not rels:
        return []
    more = f" and {len(rels) - 1} more" if len(rels) > 1 else ""
    return [f"{what}: {rels[0]}{more}"]


def _diff(old: dict[str, str], new: dict[str, str]) -> list[str]:
    return [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def _param_module_refs(value: Any) -> list[str]:
    """Modules named by ``"module:attribute"`` strings anywhere in a parameter table."""
    if isinstance(value, dict):
        return [m for v in value.values() for m in _param_module_refs(v)]
    if isinstance(value, list):
        return [m for v in value for m in _param_module_refs(v)]
    if isinstance(value, str):
        target = module_ref_target(value, require_colon=True)
        return [target] if target else []
    return []


class KeyBuilder:
    """Computes :class:`StageKey` s for one run, sharing one source scan and one file-hash memo.

    Parameters
    ----------
    root : Path
        Project root (``deps`` are relative to it).
    hashes : FileHashCache
        File-hash memo shared with the run.
    scan_memo : Path, optional
        Where the source-scan memo lives (:class:`.closure.ScanMemo`); None: in memory.
    """

    def __init__(self, root: Path, hashes: FileHashCache, scan_memo: Path | None = None):
        self.root = root
        self.hashes = hashes
        self.closure = ImportClosure(memo=ScanMemo(scan_memo), hash_file=hashes.get)
        self._data: dict[str, str] = {}

    def save(self) -> None:
        """Keep what was parsed for the next run (see :class:`.closure.ScanMemo`)."""
        self.closure.memo.save()

    def code(self, spec: StageSpec) -> dict[str, str]:
        """Module -> sha256 of its source, over the stage's import closure (and declared data).

        The roots are the stage function's module, the modules declared in ``code``, and the
        modules that ``"module:attribute"`` parameter values name (a controller factory given
        with ``--set``), when the engine follows them (see :mod:`.closure`).
        """
        where = f"stages.{spec.name}"
        finder = self.closure.finder
        stage_top = spec.module.partition(".")[0]
        refs = [
            m
            for m in _param_module_refs(spec.params)
            if finder.followed(m, stage_top) and finder.find(m) is not None
        ]
        try:
            files = self.closure.modules([spec.module, *spec.code, *refs], stage_top)
        except ValueError as exc:
            raise ConfigError(f"{where}.code: {exc}") from None
        code = {name: self.hashes.get(path) or hash_file(path) for name, path in files.items()}
        for name in spec.code:
            src = finder.find(name)
            if src is not None and src.is_package:
                if name not in self._data:
                    self._data[name] = hash_package_data(src.path.parent)
                code[f"{name}{DATA_SUFFIX}"] = self._data[name]
        return dict(sorted(code.items()))

    def key(self, spec: StageSpec, input_hashes: dict[str, str]) -> StageKey:
        """Hashes of everything ``spec``'s result depends on."""
        deps = {}
        for d in spec.deps:
            h = self.hashes.get(self.root / d)
            if h is None:
                raise ConfigError(f"stages.{spec.name}.deps: file {d!r} not found")
            deps[d] = h
        for d in spec.optional_deps:
            deps[d] = self.hashes.get(self.root / d) or ABSENT
        missing = [a for a in spec.inputs if a not in input_hashes]
        if missing:  # pragma: no cover - guarded by closure()
            raise MissingInputError(f"stage '{spec.name}': inputs not available: {missing}")
        params = spec.params if spec.overrides is None else {**spec.params, "--set": spec.overrides}
        return StageKey(
            fn=spec.fn_ref,
            code=self.code(spec),
            params=copy.deepcopy(params),
            seed=spec.seed,
            params_hash=hash_params(params, spec.seed),
            inputs={a: input_hashes[a] for a in spec.inputs},
            deps=deps,
        )
