"""Trace sinks. :mod:`workbench.trace.rerun_sink` is the only module that imports rerun.

:mod:`workbench.trace.columns` holds the rerun-free helpers shared by the sink and the report
(:func:`normalise_trials`, :func:`model_columns`); the sink's names are re-exported lazily so
that ``import workbench.trace`` does not load rerun. The sink imports the helpers from
:mod:`workbench.trace.columns`, never from this package module, so the two do not import each
other.
"""

from __future__ import annotations

import importlib
from typing import Any

from workbench.trace.columns import (
    PART_RE,
    model_columns,
    normalise_trials,
    trial_controller_part,
)

_LAZY = {
    "RerunSink",
    "build_recording",
    "open_viewer",
    "read_recording_loop",
    "read_recording_properties",
    "read_recording_series",
    "read_recording_summary",
    "read_recording_trials",
    "reference_entity",
    "trial_path",
    "ident_entity",
}

__all__ = [
    "PART_RE",
    "RerunSink",
    "build_recording",
    "ident_entity",
    "model_columns",
    "normalise_trials",
    "open_viewer",
    "read_recording_loop",
    "read_recording_properties",
    "read_recording_series",
    "read_recording_summary",
    "read_recording_trials",
    "reference_entity",
    "trial_controller_part",
    "trial_path",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("workbench.trace.rerun_sink"), name)
    raise AttributeError(f"module 'workbench.trace' has no attribute {name!r}")
