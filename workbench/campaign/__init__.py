"""The controller campaign of Chapter 6 (Table 6.1, §4.4): cases, variants, the one-case runner.

- :mod:`workbench.campaign.cases`: :class:`CampaignCase`, one (variant, reference) trial as
  picklable data, and :func:`thesis_campaign`;
- :mod:`workbench.campaign.variants`: how each variant is built (:class:`BuildContext`,
  :func:`build_controller`, the ``build_*`` functions the catalogue names, and the contract
  of an external ``package.module:Factory``);
- :mod:`workbench.campaign.runner`: :func:`run_case`. The pipeline's executors run many.

The models a case carries are decoded from the identify stage's artifacts by
:mod:`workbench.artifact_models` (outside this package, so that the invert stage can use it
without depending on the controllers).

The comparison tables (:func:`table_6_1`, :func:`compute_time_table`,
:func:`table_6_1_markdown`, :func:`frame_markdown`) are re-exported from a temporary bridge
(:mod:`workbench.campaign._bridge_tables`) until the metrics stage and the report own them.
"""

from workbench.campaign._bridge_tables import (
    CONTROLLER_VARIANTS,
    REFERENCES,
    THESIS_COMPUTE_MS,
    THESIS_TEXT_PERCENT,
    THESIS_VARIANTS,
    compute_time_table,
    frame_markdown,
    table_6_1,
    table_6_1_markdown,
)
from workbench.campaign.cases import CampaignCase, thesis_campaign
from workbench.campaign.runner import run_case
from workbench.campaign.variants import BuildContext, Knobs, build_controller

__all__ = [
    "CONTROLLER_VARIANTS",
    "REFERENCES",
    "THESIS_COMPUTE_MS",
    "THESIS_TEXT_PERCENT",
    "THESIS_VARIANTS",
    "BuildContext",
    "CampaignCase",
    "Knobs",
    "build_controller",
    "compute_time_table",
    "frame_markdown",
    "run_case",
    "table_6_1",
    "table_6_1_markdown",
    "thesis_campaign",
]
