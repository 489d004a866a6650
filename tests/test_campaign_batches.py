"""One executor task per controller variant, heaviest first (workbench.campaign.batches)."""

from __future__ import annotations

import dataclasses

from workbench.campaign.batches import TIMED_WEIGHT, by_variant
from workbench.campaign.cases import CampaignCase


def test_cases_are_grouped_by_variant_heaviest_first_each_in_case_order():
    cases = [CampaignCase(c, r, timed=False) for c in ("pi", "mpc", "mrac") for r in ("yd1", "yd2")]
    cases[3] = dataclasses.replace(cases[3], timed=True)  # mpc-yd2: the one timed case
    cases.append(CampaignCase("pi", "yd3", timed=False, label="x"))
    groups = by_variant(cases)
    assert [[cases[i].case_id for i in g] for g in groups] == [
        ["mpc-yd1", "mpc-yd2"],  # 1 + TIMED_WEIGHT
        ["pi-yd1", "pi-yd2", "pi-yd3-x"],  # 3
        ["mrac-yd1", "mrac-yd2"],  # 2
    ]
    assert TIMED_WEIGHT > 3
    assert sorted(i for g in groups for i in g) == list(range(len(cases)))
    assert by_variant([]) == []
