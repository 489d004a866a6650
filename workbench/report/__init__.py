"""The generated report: figures (matplotlib), tables (CSV + Markdown) and the index.

- :mod:`workbench.report.write` -- :func:`write_report(run_dir, inputs, options)`, the one
  call of the pipeline's ``report`` stage;
- :mod:`workbench.report.inputs` -- :class:`ReportInputs`, the artifacts it renders;
- :mod:`workbench.report.figure_specs` -- the registry of the thesis's data figures;
- :mod:`workbench.report.plots` -- one plotting function per figure kind (:data:`PLOTS`);
- :mod:`workbench.report.render` -- the figures drawn as tasks through an executor's ``map``;
- :mod:`workbench.report.tables`, :mod:`~workbench.report.campaign_tables` -- Tables 2.1,
  2.2, 3.1, 5.1, 6.1 and §4.4's, ours beside the thesis's (:mod:`~workbench.report.
  table_files` writes them);
- :mod:`workbench.report.grid_tables` -- Tables 6.1 and 5.1 as the thesis's grids, each
  cell coloured by one stated rule;
- :mod:`workbench.report.claims` -- the "Does it reproduce?" rows;
- :mod:`workbench.report.document` -- the document model and its Markdown and HTML renderers;
- :mod:`workbench.report.navigation` -- chapters and the stable anchors (``#fig-4-12``);
- :mod:`workbench.report.captions` -- figure captions: what ran, where, the headline number;
- :mod:`workbench.report.provenance` -- the run record (``run.json``, the provenance block);
- :mod:`workbench.report.index` -- ``index.md`` / ``index.html``;
- :mod:`workbench.report.vocabulary` -- case labels (from the catalogue) and order.

Submodules are imported on first use so that ``import workbench.report`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "Claim": "claims",
    "FIGURES": "figure_specs",
    "PLOTS": "plots",
    "ReportInputs": "inputs",
    "ReportOptions": "write",
    "RunRecord": "provenance",
    "read_run_record": "provenance",
    "registry_frame": "figure_specs",
    "resolve_recording": "index",
    "trials_from_artifacts": "inputs",
    "write_figures": "render",
    "write_report": "write",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'workbench.report' has no attribute {name!r}")
    return getattr(importlib.import_module(f"workbench.report.{mod}"), name)
