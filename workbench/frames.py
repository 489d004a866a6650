"""Units and column checks on DataFrames: the one home of the trace columns' units.

Used by the closed loop (:mod:`workbench.trials`), the campaign and the stage functions.
"""

from __future__ import annotations

import pandas as pd

#: Columns of a trial trace, with units (ARCHITECTURE: units in names). ``u_V`` is relative
#: to the driver offset, ``v_abs_V`` the absolute drive applied (CONTRACTS.md conventions);
#: ``est_*`` columns carry the controller's own units.
TRACE_UNITS = {
    "k": "-",
    "t_s": "s",
    "yd_um": "um",
    "y_um": "um",
    "e_um": "um",
    "u_V": "V",
    "v_abs_V": "V",
    "clipped": "-",
    "compute_ns": "ns",
}


def with_units(df: pd.DataFrame, units: dict[str, str], **meta) -> pd.DataFrame:
    """Attach ``units`` (column -> unit) and ``meta`` to ``df.attrs`` and return ``df``."""
    df.attrs["units"] = {c: u for c, u in units.items() if c in df.columns}
    if meta:
        df.attrs["meta"] = dict(meta)
    return df


def require_columns(df: pd.DataFrame, name: str, columns: list[str]) -> None:
    """Raise ``ValueError("<name>: missing column ...")`` unless ``df`` has ``columns``."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing column(s) {missing}")
