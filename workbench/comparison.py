"""This run's numbers beside the thesis's: the Table 6.1 and §4.4 comparison frames.

The metrics stage computes both once, as the ``table_6_1`` and ``compute_time`` artifacts;
the report renders them and computes nothing of its own. The thesis's numbers come from the
catalogue (:mod:`workbench.reference.catalogue`), which reads them from the shipped CSVs.
"""

from __future__ import annotations

import math

import pandas as pd

from workbench.reference.catalogue import thesis_cell, thesis_compute_ms, thesis_text_percent


def _require(metrics: pd.DataFrame, cols: tuple[str, ...]) -> None:
    for col in cols:
        if col not in metrics.columns:
            raise ValueError(f"metrics: missing column {col!r}")


def table_6_1(metrics: pd.DataFrame) -> pd.DataFrame:
    """Table 6.1 in long form: the measured max steady-state error beside the thesis's.

    Parameters
    ----------
    metrics : pandas.DataFrame
        Per-case metrics of the main campaign (``catalogue.main_campaign``): ``controller``
        (variant key), ``reference``, ``status``, ``max_ss_error_percent`` [%].

    Returns
    -------
    pandas.DataFrame
        One row per (controller, reference), in the order given: ``status``,
        ``measured_percent``, ``thesis_percent`` (Table 6.1; NaN beyond the thesis), ``ratio``
        (measured / thesis), ``thesis_text_percent`` and ``thesis_text_where`` (the number the
        thesis's text gives, ERRATA 9; NaN and ``""`` where it gives none); on a bench
        (``bench_miss_fraction`` in ``metrics``) also ``deadline_flag``
        (:func:`deadline_flag`: why the trial is flagged, or ``""``).
    """
    _require(metrics, ("controller", "reference", "status", "max_ss_error_percent"))
    text = thesis_text_percent()
    rows = []
    for _, m in metrics.iterrows():
        flag = deadline_flag(m)
        variant, ref = m["controller"], m["reference"]
        th = thesis_cell(variant, ref)
        meas = float(m["max_ss_error_percent"])
        txt, where = text.get((variant, ref), (math.nan, ""))
        rows.append(
            {
                "controller": variant,
                "reference": ref,
                "status": m["status"],
                "measured_percent": meas,
                "thesis_percent": th,
                "ratio": meas / th if th and math.isfinite(th) else math.nan,
                "thesis_text_percent": txt,
                "thesis_text_where": where,
            }
            | ({"deadline_flag": flag} if "bench_miss_fraction" in metrics.columns else {})
        )
    return pd.DataFrame(rows)


def deadline_flag(case: pd.Series) -> str:
    """Why a trial on a bench is flagged in Table 6.1, or ``""``.

    A trial is flagged when its server missed more than the rig file's
    ``deadline_flag_fraction`` (``bench_flag_fraction``) of its ticks: the loop then did not
    run at the sample rate the table assumes (§2.4: 0.5 ms), so its error is not the
    controller's alone. Rows without bench statistics (a simulated rig) are never flagged.
    """
    frac = case.get("bench_miss_fraction", math.nan)
    limit = case.get("bench_flag_fraction", math.nan)
    try:
        frac, limit = float(frac), float(limit)
    except (TypeError, ValueError):
        return ""
    if math.isfinite(frac) and math.isfinite(limit) and frac > limit:
        return f"missed {100 * frac:.2f} % of ticks > {100 * limit:g} %"
    return ""


def compute_time_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """§4.4: the per-step compute time of every case beside the thesis's mean.

    Returns one row per case with ``mean_us``, ``median_us``, ``p99_us``, ``max_us``,
    ``deadline_misses``, ``thesis_mean_us`` (§4.4, AMPC only; NaN elsewhere) and
    ``ratio_mean`` (measured mean / thesis mean).
    """
    _require(metrics, ("controller", "reference", "compute_mean_ns"))
    out = pd.DataFrame(
        {
            "controller": metrics["controller"],
            "reference": metrics["reference"],
            "status": metrics.get("status", "ok"),
            "mean_us": metrics["compute_mean_ns"] / 1e3,
            "median_us": metrics["compute_median_ns"] / 1e3,
            "p99_us": metrics["compute_p99_ns"] / 1e3,
            "max_us": metrics["compute_max_ns"] / 1e3,
            "deadline_misses": metrics["deadline_misses"],
        }
    )
    quoted = thesis_compute_ms()
    out["thesis_mean_us"] = [
        quoted.get((c, r), math.nan) * 1e3
        for c, r in zip(out["controller"], out["reference"], strict=True)
    ]
    out["ratio_mean"] = out["mean_us"] / out["thesis_mean_us"]
    return out.reset_index(drop=True)


__all__ = ["compute_time_table", "deadline_flag", "table_6_1"]
