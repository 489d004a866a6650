"""Import of measured files (CSV or Parquet) into the acquisition format.

A bench recording becomes the same frame :func:`workbench.rigs.acquire.acquire` produces:
``t_s, u_V, v_abs_V, y_um, clipped``, so that identification runs on simulated and measured
data alike. The command column is read as the voltage relative to the driver offset
(§2.4, docs/CONTRACTS.md); ``v_abs_V = u_V + offset_V``.

Every problem raises one ``ValueError`` whose message names the argument (``path``,
``time_col`` ...) and the problem on one line: missing columns, NaN or inf, time not strictly
increasing or not regular, fewer than two rows, non-numeric cells, ragged rows, binary data.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.rigs.acquire import UNITS
from workbench.rigs.protocol import OFFSET_V, V_MAX_ABS_V, V_MIN_ABS_V

#: Unit name -> factor to the workbench unit.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
Y_UNITS = {"um": 1.0, "µm": 1.0, "mm": 1e3, "m": 1e6}
U_UNITS = {"V": 1.0, "mV": 1e-3}

#: Relative tolerance on the sample-period spread for a file to count as regularly sampled.
REGULAR_RTOL = 1e-3

_INDEX_NAMES = ("", "Unnamed: 0", "index", "__index_level_0__")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"path: file not found: {path}") from None
    except OSError as exc:
        raise ValueError(f"path: cannot read {path}: {exc.strerror or exc}") from None


def _parquet_frame(raw: bytes, path: Path) -> pd.DataFrame:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(io.BytesIO(raw))
    except (pa.ArrowException, OSError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"path: not a readable Parquet file {path.name}: {msg}") from None
    df = table.to_pandas()
    df = df.reset_index(drop=True)
    drop = [c for c in df.columns if str(c) in _INDEX_NAMES]
    return df.drop(columns=drop)


def _csv_frame(raw: bytes, path: Path) -> pd.DataFrame:
    if b"\x00" in raw:
        raise ValueError(f"path: {path.name} holds binary data (NUL bytes), not CSV text")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"path: {path.name} is not UTF-8 text (byte {exc.start}); binary data?"
        ) from None
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"path: {path.name} is empty")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ValueError(
                f"path: ragged row at data line {i + 1}: {len(r)} fields, header has {len(header)}"
            )
    cols: dict[str, list[str]] = {}
    for j, name in enumerate(header):
        if name in cols:
            raise ValueError(f"path: duplicate column name {name!r}")
        cols[name] = [r[j].strip() for r in body]
    if header and header[0] in _INDEX_NAMES:
        cols.pop(header[0])  # an unnamed index column (pandas to_csv with its index)
    return pd.DataFrame(cols)


def _numeric(df: pd.DataFrame, col: str, arg: str) -> np.ndarray:
    s = df[col]
    if pd.api.types.is_bool_dtype(s):
        raise ValueError(f"{arg}: column {col!r} is not numeric (dtype {s.dtype})")
    if pd.api.types.is_numeric_dtype(s):
        arr = np.asarray(s, dtype=float)
    elif s.dtype == object or pd.api.types.is_string_dtype(s):
        arr = np.empty(len(s))
        for i, cell in enumerate(s.tolist()):
            try:
                arr[i] = float(str(cell).strip())
            except ValueError:
                shown = "an empty cell" if not str(cell).strip() else f"a non-numeric cell {cell!r}"
                raise ValueError(f"{arg}: column {col!r} has {shown} at row {i + 1}") from None
    else:
        raise ValueError(f"{arg}: column {col!r} is not numeric (dtype {s.dtype})")
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{arg}: column {col!r} has NaN or inf at row {i + 1}")
    return arr


def import_measured(
    path: str | Path,
    *,
    time_col: str = "t_s",
    u_col: str = "u_V",
    y_col: str = "y_um",
    time_unit: str = "s",
    y_unit: str = "um",
    u_unit: str = "V",
    offset_V: float = OFFSET_V,
) -> tuple[pd.DataFrame, dict]:
    """Read a measured CSV or Parquet file into the acquisition frame.

    Parameters
    ----------
    path : path-like
        ``.csv`` (or any text) or ``.parquet``/``.pq`` (also recognised by the ``PAR1``
        magic). A leading unnamed index column (``pandas.DataFrame.to_csv`` default) is
        dropped.
    time_col, u_col, y_col : str
        Column names of time, command and displacement.
    time_unit : {"s", "ms"}
    y_unit : {"um", "mm", "m"}
    u_unit : {"V", "mV"}
        Units of those columns; converted to s, µm and V.
    offset_V : float
        Driver offset added to get ``v_abs_V`` (§2.4: 30 V).

    Returns
    -------
    df : DataFrame
        ``t_s, u_V, v_abs_V, y_um, clipped`` (``clipped`` marks absolute drive outside
        [0, 150] V, Table 1.1).
    metadata : dict
        ``rig`` (``{"rig": "imported", "path", "sha256", ...}``), ``dt_s``, ``columns``,
        ``units_in``, ``units``.

    Raises
    ------
    ValueError
        One line naming the argument and the problem (see module docstring).
    """
    if time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit: must be one of {sorted(TIME_UNITS)}, got {time_unit!r}")
    if y_unit not in Y_UNITS:
        raise ValueError(f"y_unit: must be one of {sorted(Y_UNITS)}, got {y_unit!r}")
    if u_unit not in U_UNITS:
        raise ValueError(f"u_unit: must be one of {sorted(U_UNITS)}, got {u_unit!r}")
    if not (isinstance(offset_V, int | float) and math.isfinite(offset_V)):
        raise ValueError(f"offset_V: must be a finite number, got {offset_V!r}")
    p = Path(path)
    raw = _read_bytes(p)
    if len(raw) == 0:
        raise ValueError(f"path: {p.name} is empty")
    if raw[:4] == b"PAR1" or p.suffix.lower() in (".parquet", ".pq"):
        df = _parquet_frame(raw, p)
        fmt = "parquet"
    else:
        df = _csv_frame(raw, p)
        fmt = "csv"
    have = ", ".join(map(str, df.columns)) or "none"
    for arg, col in (("time_col", time_col), ("u_col", u_col), ("y_col", y_col)):
        if col not in df.columns:
            raise ValueError(f"{arg}: column {col!r} not in {p.name} (columns: {have})")
    if len(df) < 2:
        raise ValueError(f"path: {p.name} has {len(df)} data row(s); need at least 2")
    t = _numeric(df, time_col, "time_col") * TIME_UNITS[time_unit]
    u = _numeric(df, u_col, "u_col") * U_UNITS[u_unit]
    y = _numeric(df, y_col, "y_col") * Y_UNITS[y_unit]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(
            f"time_col: time not strictly increasing at row {i + 2} ({t[i]} s -> {t[i + 1]} s)"
        )
    med = float(np.median(dt))
    spread = float(np.max(np.abs(dt - med)))
    if spread > REGULAR_RTOL * med:
        i = int(np.argmax(np.abs(dt - med)))
        raise ValueError(
            f"time_col: irregular sampling: step {dt[i]:.6g} s at row {i + 2} differs from the "
            f"median {med:.6g} s by more than {REGULAR_RTOL:.0e} relative"
        )
    v = u + float(offset_V)
    out = pd.DataFrame(
        {
            "t_s": t,
            "u_V": u,
            "v_abs_V": v,
            "y_um": y,
            "clipped": (v < V_MIN_ABS_V) | (v > V_MAX_ABS_V),
        }
    )
    out.attrs["units"] = dict(UNITS)
    meta = {
        "kind": "import",
        "rig": {
            "rig": "imported",
            "path": str(p),
            "format": fmt,
            "sha256": hashlib.sha256(raw).hexdigest(),
            "offset_V": float(offset_V),
        },
        "dt_s": med,
        "n": int(len(out)),
        "columns": {"t_s": time_col, "u_V": u_col, "y_um": y_col},
        "units_in": {"time": time_unit, "u": u_unit, "y": y_unit},
        "units": dict(UNITS),
    }
    return out, meta
