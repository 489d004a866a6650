"""Temporary bridge: the comparison tables of the former ``workbench/campaign.py``, verbatim.

The metrics stage and the report still call :func:`table_6_1`, :func:`compute_time_table`,
:func:`table_6_1_markdown` and :func:`frame_markdown`; their move to the metrics stage and the
report floor belongs to the report redesign (issue 9, item 3). The thesis's numbers they use
come from the catalogue (:mod:`workbench.reference.catalogue`), no longer typed here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from workbench.reference import catalogue

#: The four references of §2.4 and the Table 6.1 column each one fills.
REFERENCES: dict[str, str] = {r.name: r.table_6_1_column for r in catalogue.REFERENCES.values()}

#: Controller variant -> Table 6.1 row it is compared with.
CONTROLLER_VARIANTS: dict[str, str] = {
    "feedforward": "feedforward_inverse_pi",
    "pi": "pi_control",
    "mpc": "mpc",
    "ampc_np3": "ampc",
    "ampc_np5": "ampc",
    "mrac": "mrac",
    # Beyond the thesis (§6.3 future work): feedforward + PI feedback; no Table 6.1 row.
    "ff_pi": "feedforward_plus_pi",
    # Beyond the thesis: the same two with the asymmetric PI model's numerical inverse.
    "ff_asym": "feedforward_asymmetric_pi",
    "ff_asym_pi": "feedforward_asymmetric_pi_plus_pi",
}
#: The six variants the thesis compares (Table 6.1 with AMPC at N_p = 3 and 5).
THESIS_VARIANTS: tuple[str, ...] = catalogue.thesis_variants()

#: Numbers the thesis's text gives beside Table 6.1 (ERRATA 9), percent:
#: (variant, reference) -> (value, where).
THESIS_TEXT_PERCENT: dict[tuple[str, str], tuple[float, str]] = catalogue.thesis_text_percent()

#: §4.4 mean computation times, ms (AMPC N_p = 5 is one number for all references).
THESIS_COMPUTE_MS: dict[tuple[str, str], float] = catalogue.thesis_compute_ms()


def _thesis_table_6_1() -> pd.DataFrame:
    from workbench.reference import load_table

    return load_table("table_6_1_max_error_percent").set_index("controller")


def table_6_1(metrics: pd.DataFrame) -> pd.DataFrame:
    """Table 6.1 analogue in long form: measured max steady-state error next to the thesis's.

    Parameters
    ----------
    metrics : pandas.DataFrame
        per-case metrics (columns ``controller``, ``reference``, ``status``,
        ``max_ss_error_percent``).

    Returns
    -------
    pandas.DataFrame
        One row per (controller, reference): ``measured_percent``, ``thesis_percent`` (Table
        6.1), ``ratio`` (measured / thesis), ``thesis_text_percent`` and ``thesis_text_where``
        (the number the text gives, ERRATA 9; NaN where it gives none), ``status``.
    """
    for col in ("controller", "reference", "status", "max_ss_error_percent"):
        if col not in metrics.columns:
            raise ValueError(f"metrics: missing column {col!r}")
    thesis = _thesis_table_6_1()
    rows = []
    for _, m in metrics.iterrows():
        variant, ref = m["controller"], m["reference"]
        th_row = CONTROLLER_VARIANTS.get(variant)
        th = float(thesis.loc[th_row, REFERENCES[ref]]) if th_row in thesis.index else math.nan
        meas = float(m["max_ss_error_percent"])
        txt, where = THESIS_TEXT_PERCENT.get((variant, ref), (math.nan, ""))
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
        )
    return pd.DataFrame(rows)


def compute_time_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """§4.4 comparison: per-step compute time of every case, with the thesis's mean.

    Returns one row per case with ``mean_us``, ``median_us``, ``p99_us``, ``max_us``,
    ``deadline_misses`` and ``thesis_mean_us`` (§4.4, AMPC only; NaN elsewhere) and
    ``ratio_mean`` (measured mean / thesis mean).
    """
    for col in ("controller", "reference", "compute_mean_ns"):
        if col not in metrics.columns:
            raise ValueError(f"metrics: missing column {col!r}")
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
    th = [
        THESIS_COMPUTE_MS.get((c, r), math.nan) * 1e3
        for c, r in zip(out["controller"], out["reference"], strict=True)
    ]
    out["thesis_mean_us"] = th
    out["ratio_mean"] = out["mean_us"] / out["thesis_mean_us"]
    return out.reset_index(drop=True)


def table_6_1_markdown(table: pd.DataFrame, digits: int = 2) -> str:
    """Wide Markdown rendering of :func:`table_6_1`: "measured (thesis, ×ratio)" per cell."""
    refs = [r for r in REFERENCES if r in set(table["reference"])]
    head = "| controller | " + " | ".join(REFERENCES[r] for r in refs) + " |"
    sep = "|---|" + "---|" * len(refs)
    lines = [head, sep]
    for variant in [v for v in CONTROLLER_VARIANTS if v in set(table["controller"])]:
        cells = []
        for r in refs:
            sel = table[(table["controller"] == variant) & (table["reference"] == r)]
            if sel.empty:
                cells.append("")
                continue
            x = sel.iloc[0]
            meas = x["measured_percent"]
            txt = f"{meas:.{digits}g}" if np.isfinite(meas) else "n/a"
            if x["status"] != "ok":
                txt += f" ({x['status']})"
            extra = f"{x['thesis_percent']:g}"
            if np.isfinite(x["thesis_text_percent"]) and (
                x["thesis_text_percent"] != x["thesis_percent"]
            ):
                extra += f"; text {x['thesis_text_percent']:g}"
            ratio = x["ratio"]
            rtxt = f", ×{ratio:.{digits}g}" if np.isfinite(ratio) else ""
            cells.append(f"{txt} ({extra}{rtxt})")
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def frame_markdown(df: pd.DataFrame, digits: int = 3) -> str:
    """A DataFrame as a Markdown table, floats with ``digits`` significant digits."""

    def fmt(v: Any) -> str:
        if isinstance(v, float | np.floating):
            return "nan" if not np.isfinite(v) else f"{v:.{digits}g}"
        return str(v).replace("|", "/")

    head = "| " + " | ".join(str(c) for c in df.columns) + " |"
    sep = "|" + "---|" * len(df.columns)
    body = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep, *body])
