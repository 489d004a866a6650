"""Table 6.1's thesis cells judged by their median over seeds (issue 10, item 9).

The seeds stage (:mod:`workbench.stages.seeds`) writes ``table_6_1_seeds``: every thesis
cell's median and min–max of the max steady-state error over the trial seeds. The report's
Table 6.1 and its verdicts read the thesis cells from it; the cells beyond the thesis and the
labelled extra cases stay the trials seed's (they are not re-run). Without a seeds table
(a pipeline without the stage) both functions return their first argument unchanged.
"""

from __future__ import annotations

import pandas as pd

#: The seeds table's columns that replace a case-metrics row's figures.
_CASE_COLUMNS = {"measured_percent": "max_ss_error_percent", "transient_s": "transient_s"}


def _keys(frame: pd.DataFrame) -> pd.Series:
    return frame["controller"].astype(str) + "\x00" + frame["reference"].astype(str)


def table_6_1_by_median(table_6_1: pd.DataFrame, seeds: pd.DataFrame) -> pd.DataFrame:
    """``table_6_1`` (the metrics stage's, one seed) with every cell that ``seeds`` has
    given its row's values there (median, ``min_percent``, ``max_percent``, ``n_seeds``, ...;
    a column only ``table_6_1`` has, such as a bench's ``deadline_flag``, is kept); the
    other rows keep their values, with NaN in the seed columns. Row order as
    ``table_6_1``, then any cell only ``seeds`` has."""
    if seeds is None or seeds.empty:
        return table_6_1
    by_key = dict(zip(_keys(seeds), range(len(seeds)), strict=True))
    rows = []
    for key, rec in zip(_keys(table_6_1), table_6_1.to_dict("records"), strict=True):
        rows.append(rec | seeds.iloc[by_key.pop(key)].to_dict() if key in by_key else rec)
    rows += [seeds.iloc[i].to_dict() for i in by_key.values()]
    out = pd.DataFrame(rows, columns=list(dict.fromkeys([*table_6_1.columns, *seeds.columns])))
    out.attrs = dict(table_6_1.attrs)
    return out


def case_metrics_by_median(case_metrics: pd.DataFrame, seeds: pd.DataFrame) -> pd.DataFrame:
    """``case_metrics`` with the main-campaign rows of the cells in ``seeds`` given their
    median ``max_ss_error_percent`` and ``transient_s`` and the cell's ``status`` (not ok
    when any seed was not), so that every verdict read from case metrics judges the median.
    The row's other figures (``max_ss_error_um``, the RMS and settling columns) stay the
    trials seed's: no verdict reads them."""
    if seeds is None or seeds.empty:
        return case_metrics
    out = case_metrics.copy()
    main = out["label"].fillna("") == "" if "label" in out.columns else True
    med = seeds.set_index(_keys(seeds))
    keys = _keys(out)
    hit = main & keys.isin(med.index)
    for src, dst in _CASE_COLUMNS.items():
        if dst in out.columns:
            out.loc[hit, dst] = med.loc[keys[hit], src].to_numpy(dtype=float)
    out.loc[hit, "status"] = med.loc[keys[hit], "status"].to_numpy()
    return out


__all__ = ["case_metrics_by_median", "table_6_1_by_median"]
