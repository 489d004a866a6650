"""Small helpers shared by the stage functions: units and metadata on DataFrames."""

from __future__ import annotations

import pandas as pd

#: Columns of the trial trace artifacts, with units (ARCHITECTURE: units in names).
TRACE_UNITS = {
    "k": "-",
    "t_s": "s",
    "yd_um": "um",
    "y_um": "um",
    "e_um": "um",
    "u_V": "V",
    "v_abs_V": "V",
    "clipped": "-",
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
