"""Which trials of the campaign get the §4.4 timing pass (issue 15, item 1: per variant).

The fused compiled loop (:mod:`workbench.fused_loop`) times no step; ``compute_ns`` comes
from a replay pass that calls ``controller.step`` in Python once per sample
(:func:`workbench.trials.run_trial`, ``timing``), as slow as the step loop. The campaign runs
that pass where the thesis and the report show compute times, not for every case:

- **every variant on one reference** (``timing_reference``, default ``"yd1"``; the first
  reference the stage runs when it does not run that one): the §4.4 compute-time table, one
  row per controller; MRAC's Fig. 5.8 is on y_d1 (§5.5);
- **the ``timing_controllers`` on every reference** (default AMPC N_p = 3 and N_p = 5): the
  thesis's compute-time figures per reference, Figs. 4.14, 4.19, 4.24, 4.29 (N_p = 3) and
  Figs. 4.31, 4.33, 4.35, 4.37 (N_p = 5), and §4.4's means per frequency
  (:func:`workbench.reference.catalogue.thesis_compute_ms`).

Labelled extra cases (the sensitivity runs beside the campaign) are not timed. A case that is
not timed has no rows in the ``compute_times`` artifact and no row in the metrics stage's
``compute_time`` table: its compute time is "not measured", never a number. On a bench on
the network every trial runs the step loop, which times every step whatever this says.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from workbench.campaign.cases import CampaignCase

__all__ = ["is_timed", "select_timed"]


def is_timed(case: CampaignCase, reference: str, controllers: Sequence[str]) -> bool:
    """Whether ``case`` gets the timing pass: unlabelled, and on ``reference`` or of one of
    ``controllers`` (module docstring)."""
    return not case.label and (case.reference == reference or case.controller in controllers)


def select_timed(
    cases: Sequence[CampaignCase],
    reference: str,
    controllers: Sequence[str],
    *,
    references: Sequence[str],
    variants: Sequence[str],
) -> list[CampaignCase]:
    """``cases`` with ``timed`` set by :func:`is_timed`.

    Parameters
    ----------
    cases : sequence of CampaignCase
        The stage's cases.
    reference : str
        Every variant is timed on it (the stage's ``timing_reference``; a name of
        :data:`~workbench.reference.catalogue.REFERENCES`); when the stage does not run it
        (``--set trials.references=...``), on the first of ``references`` instead, so that the
        §4.4 table keeps one row per controller; ``""`` = on none.
    controllers : sequence of str
        Variants timed on every reference (the stage's ``timing_controllers``): keys of the
        catalogue or of the stage's ``variants``; one the stage does not run times nothing.
    references, variants : sequence of str
        The stage's references and variant keys.
    """
    from workbench.reference.catalogue import REFERENCES, VARIANTS

    if not isinstance(reference, str) or (reference and reference not in REFERENCES):
        raise ValueError(
            f"trials.timing_reference: {reference!r} is not a reference {sorted(REFERENCES)} "
            "(or '' for none)"
        )
    if isinstance(controllers, str) or not isinstance(controllers, Sequence):
        raise ValueError(
            f"trials.timing_controllers: must be a list of variant keys, got {controllers!r}"
        )
    unknown = [c for c in controllers if c not in VARIANTS and c not in variants]
    if unknown:
        raise ValueError(f"trials.timing_controllers: {unknown} are not variant keys")
    if reference and reference not in references:
        reference = references[0] if references else ""
    return [dataclasses.replace(c, timed=is_timed(c, reference, controllers)) for c in cases]
