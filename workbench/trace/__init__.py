"""Trace sinks. :mod:`workbench.trace.rerun_sink` is the only module that imports rerun.

Names are re-exported lazily so that ``import workbench.trace`` does not load rerun.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "RerunSink",
    "build_recording",
    "normalise_trials",
    "open_viewer",
    "read_recording_series",
    "read_recording_summary",
    "trial_entity",
    "ident_entity",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("workbench.trace.rerun_sink"), name)
    raise AttributeError(f"module 'workbench.trace' has no attribute {name!r}")
