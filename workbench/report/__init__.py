"""The generated report: figures (matplotlib), tables (CSV + Markdown) and the index.

- :mod:`workbench.report.figures` -- the thesis-figure registry and the plotting functions;
- :mod:`workbench.report.tables` -- Tables 2.1, 2.2, 3.1, 5.1, 6.1, ours beside the thesis's;
- :mod:`workbench.report.index` -- ``index.md`` / ``index.html`` and :func:`write_report`,
  the one call the pipeline's ``report`` stage makes.

Submodules are imported on first use so that ``import workbench.report`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "write_figures": "figures",
    "FIGURES": "figures",
    "registry_frame": "figures",
    "table_2_1": "tables",
    "table_2_2": "tables",
    "table_3_1": "tables",
    "table_5_1": "tables",
    "table_6_1": "tables",
    "compute_time_table": "tables",
    "Claim": "index",
    "write_index": "index",
    "write_report": "index",
    "resolve_recording": "index",
    "trials_from_artifacts": "index",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'workbench.report' has no attribute {name!r}")
    return getattr(importlib.import_module(f"workbench.report.{mod}"), name)
