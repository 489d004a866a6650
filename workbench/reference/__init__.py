"""Thesis tables shipped as CSV files, transcribed from ``thesis.txt``.

The files live in this package and are read with :mod:`importlib.resources`, so they work from
an installed wheel as well as from a source tree.

Available tables (see :data:`TABLE_NAMES`):

- ``table_2_1_pi_model`` -- Table 2.1, identified PI model (thresholds r_i, weights mu_i). The
  constant A = 0.5 printed in the table's last column is not in the CSV; it is
  :data:`TABLE_2_1_A`.
- ``table_2_2_inverse_pi_as_printed`` -- Table 2.2 as printed (A_hat = 2 not in the CSV, see
  :data:`TABLE_2_2_A_HAT`). ERRATA 1: it does not follow from Eqs. (2.2)-(2.4).
- ``table_3_1_arx`` -- Table 3.1, ARX parameters (ERRATA 2, 3).
- ``table_5_1_mrac_settings`` -- Table 5.1, MRAC settings (ERRATA 8).
- ``table_6_1_max_error_percent`` -- Table 6.1, max errors in percent (ERRATA 9).
- ``other_reported_figures`` -- other numbers quoted in the text, with where they are quoted.
"""

from __future__ import annotations

from importlib import resources

import pandas as pd

TABLE_NAMES: tuple[str, ...] = (
    "table_2_1_pi_model",
    "table_2_2_inverse_pi_as_printed",
    "table_3_1_arx",
    "table_5_1_mrac_settings",
    "table_6_1_max_error_percent",
    "other_reported_figures",
)

#: The constant A of Table 2.1 (printed in the table's last column, absent from the CSV).
TABLE_2_1_A: float = 0.5
#: The constant A_hat of Table 2.2 as printed (absent from the CSV); equals 1/A by Eq. (2.3).
TABLE_2_2_A_HAT: float = 2.0


def table_names() -> tuple[str, ...]:
    """Return the names accepted by :func:`load_table`."""
    return TABLE_NAMES


def load_table(name: str) -> pd.DataFrame:
    """Load one shipped thesis table as a DataFrame.

    Parameters
    ----------
    name : str
        Table name without the ``.csv`` suffix, one of :data:`TABLE_NAMES`
        (e.g. ``"table_2_1_pi_model"``). A trailing ``.csv`` is accepted.

    Returns
    -------
    pandas.DataFrame
        The table as transcribed; ``df.attrs["source"]`` holds the file name.

    Raises
    ------
    ValueError
        ``name: ...`` if the name is not a shipped table.
    """
    if not isinstance(name, str):
        raise ValueError(f"name: must be a string, got {name!r}")
    stem = name.removesuffix(".csv")
    if stem not in TABLE_NAMES:
        raise ValueError(f"name: unknown table {name!r}; expected one of {', '.join(TABLE_NAMES)}")
    path = resources.files(__name__).joinpath(f"{stem}.csv")
    with path.open("r", encoding="utf-8") as fh:
        df = pd.read_csv(fh)
    df.attrs["source"] = f"{stem}.csv"
    return df


__all__ = ["TABLE_NAMES", "TABLE_2_1_A", "TABLE_2_2_A_HAT", "load_table", "table_names"]
