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

The comparison tables (Table 6.1 and §4.4 beside the thesis) are the metrics stage's:
:mod:`workbench.comparison`.
"""

from workbench.campaign.cases import CampaignCase, thesis_campaign
from workbench.campaign.runner import run_case
from workbench.campaign.variants import BuildContext, Knobs, build_controller

__all__ = [
    "BuildContext",
    "CampaignCase",
    "Knobs",
    "build_controller",
    "run_case",
    "thesis_campaign",
]
