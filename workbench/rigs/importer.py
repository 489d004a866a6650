"""Import of measured files (CSV or Parquet) into the acquisition format.

A bench recording becomes the same frame :func:`workbench.rigs.acquire.acquire` produces:
``t_s, u_V, v_abs_V, y_um, clipped``, so that identification runs on simulated and measured
data alike. The command column is read as the voltage relative to the driver offset
(§2.4, docs/CONTRACTS.md); ``v_abs_V = u_V + offset_V``. ``clipped`` flags a row whose
absolute drive is at or beyond the bench's declared limits; the measured values are never
rewritten.

Units: one rule (docs/measured-data.md)
---------------------------------------
A column name may end in a unit suffix, as the workbench's own names do (``t_s``, ``t_ms``,
``y_um``, ``y_mm``, ``y_m``, ``u_V``, ``u_mV``). The suffix *is* the column's unit. A unit
option (``time_unit``, ``y_unit``, ``u_unit``) gives the unit of a column whose name has no
known suffix (``time``, ``disp``); an option that contradicts a suffix is refused. With
neither, the workbench unit (s, µm, V) applies. The same rule holds for names from the
file's header and for names given with ``columns`` (a headerless file).

Bounds
------
Only regular files are read (a FIFO or a device is refused without being opened for
reading: it could block or never end), at most ``max_bytes`` bytes (default
:data:`DEFAULT_MAX_BYTES`). Every value is checked finite *after* conversion to s, µm and V.

Every problem raises one ``ValueError`` whose message names the argument (``path``,
``time_col`` ...) and the problem on one line: missing columns, NaN or inf, time not strictly
increasing or not regular, fewer than two rows, non-numeric cells, ragged rows, binary data,
an over-long CSV field, a non-regular or oversized file.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import stat
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.rigs.acquire import UNITS
from workbench.rigs.protocol import OFFSET_V, V_MAX_ABS_V, V_MIN_ABS_V

#: Unit name -> factor to the workbench unit.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
Y_UNITS = {"um": 1.0, "µm": 1.0, "mm": 1e3, "m": 1e6}
U_UNITS = {"V": 1.0, "mV": 1e-3}

#: Role -> (column-name prefix, unit table, workbench unit, argument names).
_ROLES = {
    "t_s": ("t_", TIME_UNITS, "s", "time_col", "time_unit"),
    "u_V": ("u_", U_UNITS, "V", "u_col", "u_unit"),
    "y_um": ("y_", Y_UNITS, "um", "y_col", "y_unit"),
}

#: Relative tolerance on the sample-period spread for a file to count as regularly sampled.
REGULAR_RTOL = 1e-3

#: Largest file read unless ``max_bytes`` (``--max-bytes``) raises it: 256 MiB, about an hour
#: of a four-column 5 kHz text record.
DEFAULT_MAX_BYTES = 256 * 2**20

#: Name given with ``columns`` to skip a file column.
SKIP = "-"

_INDEX_NAMES = ("", "Unnamed: 0", "index", "__index_level_0__")


def _kind_of(mode: int) -> str:
    for test, label in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a directory"),
    ):
        if test(mode):
            return label
    return "not a regular file"


def _read_bytes(path: Path, max_bytes: int) -> bytes:
    """Read a regular file of at most ``max_bytes`` bytes.

    The file is opened non-blocking and checked with ``fstat`` before any read, so a FIFO
    with no writer or a device such as /dev/zero is refused at once (also behind a symlink).
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise ValueError(f"path: file not found: {path}") from None
    except OSError as exc:
        raise ValueError(f"path: cannot read {path}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(
                f"path: {path.name} is {_kind_of(st.st_mode)}, not a regular file; "
                "only regular files are imported"
            )
        if st.st_size > max_bytes:
            raise ValueError(
                f"path: {path.name} has {st.st_size} bytes, over the limit of {max_bytes} "
                "(raise it with --max-bytes / max_bytes)"
            )
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:
            raise ValueError(
                f"path: {path.name} grew beyond the limit of {max_bytes} bytes while read "
                "(raise it with --max-bytes / max_bytes)"
            )
        return b"".join(chunks)
    except OSError as exc:
        raise ValueError(f"path: cannot read {path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def check_output_path(source: str | Path, out: str | Path) -> None:
    """Refuse an output path that is the source file itself (``--out`` equal to ``--from``).

    Raises
    ------
    ValueError
        ``out: ...`` when both name the same file (same resolved path, or the same inode).
    """
    src, dst = Path(source), Path(out)
    same = src.resolve() == dst.resolve()
    if not same and src.exists() and dst.exists():
        try:
            same = os.path.samefile(src, dst)
        except OSError:
            same = False
    if same:
        raise ValueError(f"out: {dst.name} is the input file; it would be overwritten")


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


def _csv_rows(raw: bytes, path: Path) -> list[list[str]]:
    if b"\x00" in raw:
        raise ValueError(f"path: {path.name} holds binary data (NUL bytes), not CSV text")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"path: {path.name} is not UTF-8 text (byte {exc.start}); binary data?"
        ) from None
    reader = csv.reader(io.StringIO(text))
    try:
        rows = [r for r in reader if r and any(c.strip() for c in r)]
    except csv.Error as exc:
        raise ValueError(
            f"path: {path.name} line {reader.line_num}: {exc} (a CSV field over "
            f"{csv.field_size_limit()} bytes: not a table of numbers?)"
        ) from None
    if not rows:
        raise ValueError(f"path: {path.name} is empty")
    return rows


def _csv_frame(raw: bytes, path: Path, header: bool, columns: list[str] | None) -> pd.DataFrame:
    rows = _csv_rows(raw, path)
    if header:
        names = [h.strip() for h in rows[0]]
        body = rows[1:]
    else:
        names = list(columns or [])
        body = rows
    width = len(columns) if columns is not None else len(names)
    what = "--columns gives" if columns is not None else "header has"
    if header and columns is not None and len(names) != width:
        raise ValueError(f"columns: {width} names for a file with {len(names)} columns")
    for i, r in enumerate(body):
        if len(r) != width:
            raise ValueError(
                f"path: ragged row at data line {i + 1}: {len(r)} fields, {what} {width}"
            )
    if columns is not None:
        names = columns
    cols: dict[str, list[str]] = {}
    for j, name in enumerate(names):
        if columns is not None and name == SKIP:
            continue
        if name in cols:
            raise ValueError(
                f"path: duplicate column name {name!r}"
                + ("" if columns is not None else " (a headerless file? use --no-header)")
            )
        cols[name] = [r[j].strip() for r in body]
    if columns is None and names and names[0] in _INDEX_NAMES:
        cols.pop(names[0])  # an unnamed index column (pandas to_csv with its index)
    return pd.DataFrame(cols)


def _check_columns(columns: Sequence[str] | str | None) -> list[str] | None:
    if columns is None:
        return None
    names = columns.split(",") if isinstance(columns, str) else list(columns)
    names = [str(n).strip() for n in names]
    if not names or any(not n for n in names):
        raise ValueError(f"columns: every file column needs a name or {SKIP!r}, got {names}")
    kept = [n for n in names if n != SKIP]
    dup = sorted({n for n in kept if kept.count(n) > 1})
    if dup:
        raise ValueError(f"columns: duplicate name(s) {dup}")
    if not kept:
        raise ValueError(f"columns: every column is skipped ({SKIP!r})")
    return names


def suffix_unit(name: str, table: dict[str, float]) -> str | None:
    """The unit that ``name`` states by its suffix (text after the last ``_``), if any.

    ``suffix_unit("t_ms", TIME_UNITS) == "ms"``; ``suffix_unit("time", TIME_UNITS) is None``.
    """
    head, sep, suffix = str(name).rpartition("_")
    return suffix if sep and head and suffix in table else None


def column_unit(name: str, given: str | None, table: dict[str, float], arg: str, default: str):
    """Unit of column ``name`` by the rule of the module docstring.

    The name's unit suffix if it has one (``given`` must then agree), else ``given``, else
    ``default``.

    Raises
    ------
    ValueError
        ``<arg>: ...`` for an unknown unit or one that contradicts the name's suffix.
    """
    if given is not None and given not in table:
        raise ValueError(f"{arg}: must be one of {sorted(table)}, got {given!r}")
    suffix = suffix_unit(name, table)
    if suffix is not None and given is not None and table[suffix] != table[given]:
        raise ValueError(
            f"{arg}: column {name!r} is in {suffix} by its name's suffix, but {arg} says "
            f"{given}; rename the column or drop the option"
        )
    return suffix or given or default


def _find_column(df: pd.DataFrame, role: str, given: str | None, path: Path) -> str:
    prefix, table, _, arg, _ = _ROLES[role]
    have = ", ".join(map(str, df.columns)) or "none"
    if given is not None:
        if given not in df.columns:
            raise ValueError(f"{arg}: column {given!r} not in {path.name} (columns: {have})")
        return given
    if role in df.columns:
        return role
    found = [c for c in df.columns if str(c).startswith(prefix) and suffix_unit(c, table)]
    if len(found) == 1:
        return str(found[0])
    detail = f"several candidates {found}" if found else f"columns: {have}"
    if not found and _looks_like_data(df.columns):
        detail += "; the first row looks like data: a headerless file? use --no-header --columns"
    raise ValueError(f"{arg}: column {role!r} not in {path.name} ({detail})")


def _looks_like_data(names) -> bool:
    """True when every non-empty column name parses as a number (a data row as header)."""
    named = [str(n).strip() for n in names if str(n).strip()]
    try:
        [float(n) for n in named]
    except ValueError:
        return False
    return bool(named)


def _numeric(df: pd.DataFrame, col: str, arg: str, unit: str, factor: float) -> np.ndarray:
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
    with np.errstate(over="ignore"):
        out = arr * factor
    if not np.all(np.isfinite(out)):
        i = int(np.flatnonzero(~np.isfinite(out))[0])
        raise ValueError(
            f"{arg}: column {col!r} at row {i + 1}: {arr[i]!r} {unit} is not finite after "
            "conversion to the workbench unit"
        )
    return out


def _check_limits(limits_V) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in limits_V)
    except (TypeError, ValueError):
        raise ValueError(f"limits_V: must be a pair LO,HI of volts, got {limits_V!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"limits_V: must be finite with LO < HI, got ({lo}, {hi})")
    return lo, hi


def import_measured(
    path: str | Path,
    *,
    time_col: str | None = None,
    u_col: str | None = None,
    y_col: str | None = None,
    time_unit: str | None = None,
    y_unit: str | None = None,
    u_unit: str | None = None,
    offset_V: float = OFFSET_V,
    limits_V: tuple[float, float] = (V_MIN_ABS_V, V_MAX_ABS_V),
    header: bool = True,
    columns: Sequence[str] | str | None = None,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> tuple[pd.DataFrame, dict]:
    """Read a measured CSV or Parquet file into the acquisition frame.

    Parameters
    ----------
    path : path-like
        ``.csv`` (or any text) or ``.parquet``/``.pq`` (also recognised by the ``PAR1``
        magic). A regular file of at most ``max_bytes`` bytes. A leading unnamed index column
        (``pandas.DataFrame.to_csv`` default) is dropped.
    time_col, u_col, y_col : str, optional
        Column names of time, command and displacement. Default ``t_s``, ``u_V``, ``y_um``,
        else the one column named ``t_<unit>``, ``u_<unit>``, ``y_<unit>``.
    time_unit : {"s", "ms"}, optional
    y_unit : {"um", "mm", "m"}, optional
    u_unit : {"V", "mV"}, optional
        Units of columns whose names carry no unit suffix (module docstring: one rule);
        converted to s, µm and V. An option contradicting a suffix is refused.
    offset_V : float
        Driver offset added to get ``v_abs_V`` (default the thesis's 30 V, §2.4).
    limits_V : (float, float)
        Absolute drive limits of the measuring bench, V (default [0, 150] V, Table 1.1). A
        row with ``v_abs_V`` at or beyond them is flagged ``clipped``; nothing is rewritten.
    header : bool
        False for a file without a header row; ``columns`` then names the columns.
    columns : sequence of str or "a,b,c", optional
        One name per file column, ``"-"`` to skip one (e.g. ``"-,t_s,y_um,u_V"``). Replaces
        the header when the file has one. CSV only.
    max_bytes : int
        Largest file size read (default :data:`DEFAULT_MAX_BYTES`).

    Returns
    -------
    df : DataFrame
        ``t_s, u_V, v_abs_V, y_um, clipped``.
    metadata : dict
        ``rig`` (``{"rig": "imported", "path" (file name), "sha256", "offset_V",
        "limits_V", ...}``), ``dt_s``, ``n``, ``n_clipped``, ``columns``, ``units_in``,
        ``units``.

    Raises
    ------
    ValueError
        One line naming the argument and the problem (see module docstring).
    """
    if not (isinstance(offset_V, int | float) and math.isfinite(offset_V)):
        raise ValueError(f"offset_V: must be a finite number, got {offset_V!r}")
    lo, hi = _check_limits(limits_V)
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
        raise ValueError(f"max_bytes: must be a positive whole number, got {max_bytes!r}")
    names = _check_columns(columns)
    if not header and names is None:
        raise ValueError("columns: a file without a header (--no-header) needs --columns")
    given_units = {"t_s": time_unit, "u_V": u_unit, "y_um": y_unit}
    for role, unit in given_units.items():
        _, table, _, _, arg = _ROLES[role]
        if unit is not None and unit not in table:
            raise ValueError(f"{arg}: must be one of {sorted(table)}, got {unit!r}")
    p = Path(path)
    raw = _read_bytes(p, max_bytes)
    if len(raw) == 0:
        raise ValueError(f"path: {p.name} is empty")
    if raw[:4] == b"PAR1" or p.suffix.lower() in (".parquet", ".pq"):
        if not header:
            raise ValueError("header: a Parquet file always names its columns")
        df = _parquet_frame(raw, p)
        if names is not None:
            if len(names) != df.shape[1]:
                raise ValueError(f"columns: {len(names)} names for {df.shape[1]} columns")
            df = df.set_axis(names, axis=1).drop(columns=[SKIP], errors="ignore")
        fmt = "parquet"
    else:
        df = _csv_frame(raw, p, header, names)
        fmt = "csv"
    given_cols = {"t_s": time_col, "u_V": u_col, "y_um": y_col}
    found = {role: _find_column(df, role, given_cols[role], p) for role in _ROLES}
    if len(df) < 2:
        raise ValueError(f"path: {p.name} has {len(df)} data row(s); need at least 2")
    values, units_in = {}, {}
    for role, col in found.items():
        _, table, default, arg, unit_arg = _ROLES[role]
        unit = column_unit(col, given_units[role], table, unit_arg, default)
        units_in[role] = unit
        values[role] = _numeric(df, col, arg, unit, table[unit])
    t, u, y = values["t_s"], values["u_V"], values["y_um"]
    with np.errstate(over="ignore", invalid="ignore"):
        dt = np.diff(t)
    if not np.all(np.isfinite(dt)):
        i = int(np.flatnonzero(~np.isfinite(dt))[0])
        raise ValueError(
            f"time_col: the time step at row {i + 2} is not finite ({t[i]} s -> {t[i + 1]} s)"
        )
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
    if not np.all(np.isfinite(v)):
        raise ValueError("offset_V: the absolute drive u_V + offset_V overflows")
    clipped = (v <= lo) | (v >= hi)
    out = pd.DataFrame({"t_s": t, "u_V": u, "v_abs_V": v, "y_um": y, "clipped": clipped})
    out.attrs["units"] = dict(UNITS)
    meta = {
        "kind": "import",
        "rig": {
            "rig": "imported",
            "path": p.name,
            "format": fmt,
            "sha256": hashlib.sha256(raw).hexdigest(),
            "offset_V": float(offset_V),
            "limits_V": [lo, hi],
        },
        "dt_s": med,
        "n": int(len(out)),
        "n_clipped": int(clipped.sum()),
        "clipped_rule": "v_abs_V at or beyond limits_V (flag only; data not rewritten)",
        "alignment": "y_um[k] and u_V[k] are simultaneous samples",
        "columns": {"t_s": found["t_s"], "u_V": found["u_V"], "y_um": found["y_um"]},
        "units_in": {"time": units_in["t_s"], "u": units_in["u_V"], "y": units_in["y_um"]},
        "units": dict(UNITS),
    }
    return out, meta


def load_acquisition(path: str | Path, max_bytes: int = DEFAULT_MAX_BYTES) -> pd.DataFrame:
    """Read an acquisition Parquet file (``wb acquire`` output) for identification.

    The same bounds as :func:`import_measured` (a regular file, at most ``max_bytes``).
    ``df.attrs`` gets ``workbench`` (the file's metadata), as
    :func:`workbench.pipeline.store.read_artifact` gives it.

    Raises
    ------
    ValueError
        ``path: ...`` for a file that is not a readable Parquet file with finite numeric
        ``t_s``, ``u_V`` and ``y_um`` columns (a CSV must be imported first).
    """
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from workbench.pipeline.store import META_KEY

    p = Path(path)
    raw = _read_bytes(p, max_bytes)
    if raw[:4] != b"PAR1":
        raise ValueError(
            f"path: {p.name} is not a Parquet acquisition; import it first with "
            "`wb acquire --from FILE --out M.parquet`"
        )
    try:
        table = pq.read_table(io.BytesIO(raw))
    except (pa.ArrowException, OSError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"path: not a readable Parquet file {p.name}: {msg}") from None
    raw_meta = (table.schema.metadata or {}).get(META_KEY)
    try:
        meta = json.loads(raw_meta) if raw_meta else {}
    except ValueError:
        meta = {}
    df = table.to_pandas().reset_index(drop=True)
    for col in ("t_s", "u_V", "y_um"):
        if col not in df.columns:
            raise ValueError(f"path: {p.name} has no column {col!r} (columns: {list(df.columns)})")
        _numeric(df, col, "path", "", 1.0)
    df.attrs = {"workbench": meta if isinstance(meta, dict) else {}}
    return df
