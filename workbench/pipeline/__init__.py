"""Staged pipeline engine: Parquet artifacts, content-hash caching, local and Dask fan-out.

The engine knows nothing about piezo actuators: it runs stage functions named in a TOML
declaration (``pipelines/*.toml``), each a pure function of named input artifacts and
parameters::

    def stage(inputs: dict[str, pd.DataFrame], params: dict, ctx: StageContext)
        -> dict[str, pd.DataFrame]

See ``docs/pipeline.md`` for the declaration format and the caching rules.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Public name -> the submodule that defines it. Submodules load on first use (PEP 562), so
#: ``import workbench.pipeline`` costs little and a cached ``wb pipeline`` run never imports
#: pandas, pyarrow or numpy (the sweep and determinism modules need them; a run does not).
_EXPORTS: dict[str, str] = {
    "clean_pipeline": "clean",
    **dict.fromkeys(["RunResult", "StageContext", "StageResult", "StageStatus"], "context"),
    "load_pipeline": "declaration",
    **dict.fromkeys(["DeterminismReport", "check_determinism"], "determinism"),
    **dict.fromkeys(
        [
            "ConfigError",
            "LockTimeout",
            "MissingInputError",
            "PipelineError",
            "StageError",
            "StoreError",
            "Terminated",
        ],
        "errors",
    ),
    **dict.fromkeys(
        [
            "DaskExecutor",
            "Executor",
            "LocalPoolExecutor",
            "SerialExecutor",
            "default_jobs",
            "make_executor",
        ],
        "executors",
    ),
    **dict.fromkeys(["Manifest", "ManifestEntry", "ManifestError", "OutputRecord"], "manifest"),
    "Reporter": "progress",
    **dict.fromkeys(["Runner", "artifact_path", "load_artifact", "run_pipeline"], "runner"),
    **dict.fromkeys(["CheckSpec", "OutputSpec", "Pipeline", "StageSpec", "stage"], "spec"),
    **dict.fromkeys(["read_artifact", "read_metadata"], "store"),
    **dict.fromkeys(["SweepResult", "run_sweep"], "sweep"),
}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:
    from .clean import clean_pipeline
    from .context import RunResult, StageContext, StageResult, StageStatus
    from .declaration import load_pipeline
    from .determinism import DeterminismReport, check_determinism
    from .errors import (
        ConfigError,
        LockTimeout,
        MissingInputError,
        PipelineError,
        StageError,
        StoreError,
        Terminated,
    )
    from .executors import (
        DaskExecutor,
        Executor,
        LocalPoolExecutor,
        SerialExecutor,
        default_jobs,
        make_executor,
    )
    from .manifest import Manifest, ManifestEntry, ManifestError, OutputRecord
    from .progress import Reporter
    from .runner import Runner, artifact_path, load_artifact, run_pipeline
    from .spec import CheckSpec, OutputSpec, Pipeline, StageSpec, stage
    from .store import read_artifact, read_metadata
    from .sweep import SweepResult, run_sweep

__all__ = [
    "CheckSpec",
    "ConfigError",
    "DaskExecutor",
    "DeterminismReport",
    "Executor",
    "LocalPoolExecutor",
    "LockTimeout",
    "Manifest",
    "ManifestEntry",
    "ManifestError",
    "MissingInputError",
    "OutputRecord",
    "OutputSpec",
    "Pipeline",
    "PipelineError",
    "Reporter",
    "RunResult",
    "Runner",
    "SerialExecutor",
    "StageContext",
    "StageError",
    "StageResult",
    "StageSpec",
    "StageStatus",
    "StoreError",
    "SweepResult",
    "Terminated",
    "artifact_path",
    "check_determinism",
    "clean_pipeline",
    "default_jobs",
    "load_artifact",
    "load_pipeline",
    "make_executor",
    "read_artifact",
    "read_metadata",
    "run_pipeline",
    "run_sweep",
    "stage",
]
