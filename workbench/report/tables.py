"""The thesis's tables, ours beside the thesis's, as CSV and Markdown.

Each ``table_*`` function takes DataFrames (or small dicts) from a run's artifacts, builds the
comparison as a DataFrame, writes ``<stem>.csv`` (full float precision, so numbers parse back
exactly) and ``<stem>.md`` (rounded for reading, with the title and the notes that say which
reading of the thesis is used, ERRATA items cited), and returns a :class:`TableOutput`.

Thesis values come from the CSV transcriptions in :mod:`workbench.reference`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.campaign import CONTROLLER_VARIANTS, REFERENCES, THESIS_TEXT_PERCENT, THESIS_VARIANTS
from workbench.reference import TABLE_2_1_A, TABLE_2_2_A_HAT, load_table

# Table 6.1's thesis mappings have one source, workbench.campaign (what the trials stage
# runs); the names below are views of it.
#: Campaign variant -> Table 6.1 row (``table_6_1_max_error_percent.csv``): the six variants
#: the thesis compares. Both AMPC horizons are compared with the AMPC row (§4.4: "the
#: tracking errors in both 3 predictive steps and 5 predictive steps are almost the same").
TABLE_6_1_ROWS: dict[str, str] = {v: CONTROLLER_VARIANTS[v] for v in THESIS_VARIANTS}
#: Reference name -> Table 6.1 column.
TABLE_6_1_COLUMNS: dict[str, str] = REFERENCES
#: Values the thesis's *text* gives in percent beside Table 6.1, (variant, reference) ->
#: (value, where) (ERRATA 9; MRAC's §5.5 values in µm of the 10 µm amplitude).
TEXT_VALUES_PERCENT: dict[tuple[str, str], tuple[float, str]] = THESIS_TEXT_PERCENT


@dataclass(frozen=True)
class TableOutput:
    """One written table: its number, title, data, and files."""

    number: str
    title: str
    frame: pd.DataFrame
    csv_path: Path
    md_path: Path
    notes: tuple[str, ...] = field(default_factory=tuple)


# ------------------------------------------------------------------ writing helpers
def _fmt(x: object, decimals: int | None) -> str:
    if x is None:
        return ""
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        v = float(x)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if decimals is None:
            return f"{v:.6g}"
        return f"{v:.{decimals}f}"
    return str(x).replace("|", "\\|")


def markdown_table(df: pd.DataFrame, *, decimals: Mapping[str, int] | int | None = None) -> str:
    """A GitHub-flavoured Markdown pipe table of ``df`` (no index).

    ``decimals`` is one count for every float column, or a mapping column -> count; columns
    not named are printed with 6 significant digits.
    """
    if not isinstance(df, pd.DataFrame):
        raise ValueError("df: must be a pandas DataFrame")
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in df.itertuples(index=False):
        cells = []
        for c, v in zip(cols, row, strict=True):
            d = decimals.get(c) if isinstance(decimals, Mapping) else decimals
            cells.append(_fmt(v, d))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_markdown_table(text: str) -> pd.DataFrame:
    """Parse the first pipe table in ``text`` back into a DataFrame of strings."""
    rows: list[str] = []
    for ln in text.splitlines():
        if ln.strip().startswith("|"):
            rows.append(ln.strip())
        elif rows:
            break  # the first table ends at its first non-table line
    if len(rows) < 2:
        raise ValueError("text: contains no Markdown table")

    def cells(r: str) -> list[str]:
        inner = r[1:-1] if r.endswith("|") and not r.endswith("\\|") else r[1:]
        return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]

    split = [cells(r) for r in rows]
    header, body = split[0], [r for r in split[2:]]
    return pd.DataFrame(body, columns=header)


def write_table(
    frame: pd.DataFrame,
    out_dir: str | Path,
    stem: str,
    *,
    number: str,
    title: str,
    notes: Sequence[str] = (),
    decimals: Mapping[str, int] | int | None = None,
) -> TableOutput:
    """Write ``frame`` as ``<stem>.csv`` and ``<stem>.md`` under ``out_dir``."""
    if not isinstance(frame, pd.DataFrame):
        raise ValueError("frame: must be a pandas DataFrame")
    if not stem or "/" in stem:
        raise ValueError(f"stem: must be a plain file stem, got {stem!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{stem}.csv"
    md_path = out / f"{stem}.md"
    frame.to_csv(csv_path, index=False, float_format="%.17g")
    parts = [f"### {title}", "", markdown_table(frame, decimals=decimals), ""]
    for n in notes:
        parts.append(f"- {n}")
    md_path.write_text("\n".join(parts).rstrip() + "\n", encoding="utf-8")
    return TableOutput(number, title, frame, csv_path, md_path, tuple(notes))


def _require(df: pd.DataFrame, cols: Sequence[str], name: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{name}: must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing columns {missing}")
    if len(df) == 0:
        raise ValueError(f"{name}: has no rows")


def _pick(df: pd.DataFrame, options: Sequence[str], name: str) -> str:
    for c in options:
        if c in df.columns:
            return c
    raise ValueError(f"{name}: needs one of the columns {list(options)}")


# ------------------------------------------------------------------ Table 2.1
def table_2_1(
    pi_model: pd.DataFrame,
    out_dir: str | Path,
    *,
    A: float | None = None,
    label: str = "identified",
) -> TableOutput:
    """Table 2.1: our identified PI model (Eq. 1.10, §2.2) beside the thesis's.

    Parameters
    ----------
    pi_model : pandas.DataFrame
        One row per play operator: ``threshold_r`` (or ``r_V``, ``r``) [V] and ``weight_mu``
        (or ``mu``) [µm/V]; optional ``i`` (the identify stage's ``pi_model`` artifact fits).
        The linear gain A [µm/V] is ``A``, ``attrs["A"]`` or ``attrs["meta"]["A_um_per_V"]``.
    out_dir : str or Path
        Output directory.
    A : float, optional
        Our A; overrides ``attrs``.
    label : str
        Column label for ours (e.g. ``"nnls"``, ``"lm"``).
    """
    r_col = _pick(pi_model, ("threshold_r", "r_V", "r"), "pi_model")
    mu_col = _pick(pi_model, ("weight_mu", "mu"), "pi_model")
    a = A
    if a is None:
        a = pi_model.attrs.get("A", pi_model.attrs.get("meta", {}).get("A_um_per_V"))
    if a is None or not np.isfinite(float(a)):
        raise ValueError("A: give the identified A (argument or pi_model.attrs['A'])")
    thesis = load_table("table_2_1_pi_model")
    ours = pd.DataFrame(
        {
            "i": np.arange(1, len(pi_model) + 1)
            if "i" not in pi_model.columns
            else pi_model["i"].to_numpy(),
            f"threshold_r_{label}": pi_model[r_col].to_numpy(dtype=float),
            f"weight_mu_{label}": pi_model[mu_col].to_numpy(dtype=float),
        }
    )
    th = thesis.rename(
        columns={"threshold_r": "threshold_r_thesis", "weight_mu": "weight_mu_thesis"}
    )
    frame = ours.merge(th, on="i", how="outer").sort_values("i").reset_index(drop=True)
    frame["weight_difference"] = frame[f"weight_mu_{label}"] - frame["weight_mu_thesis"]
    a_row = pd.DataFrame(
        {
            "i": ["A"],
            f"threshold_r_{label}": [np.nan],
            f"weight_mu_{label}": [float(a)],
            "threshold_r_thesis": [np.nan],
            "weight_mu_thesis": [TABLE_2_1_A],
            "weight_difference": [float(a) - TABLE_2_1_A],
        }
    )
    frame = pd.concat([frame.astype({"i": object}), a_row], ignore_index=True)
    notes = (
        "Weights μ_i in µm/V per play operator of threshold r_i (V); the row 'A' is the linear "
        "gain A (µm/V) of Eq. (1.10). Thesis: Table 2.1 (fitted with MATLAB's "
        "Levenberg-Marquardt, §2.2).",
        "Identified weights are not unique (§2.2): compare model outputs (Figs. 2.1-2.4) "
        "before comparing weights one by one.",
    )
    return write_table(
        frame,
        out_dir,
        "table_2_1",
        number="2.1",
        title="Table 2.1 — Identified Prandtl-Ishlinskii model: ours beside the thesis's",
        notes=notes,
        decimals=4,
    )


# ------------------------------------------------------------------ Table 2.2
_R_HAT = ("r_hat", "r_hat_um", "r_hat_computed")
_MU_HAT = ("mu_hat", "mu_hat_V_per_um", "mu_hat_computed")


def _a_hat(df: pd.DataFrame) -> float:
    for key in ("A_hat", "A_hat_V_per_um"):
        if key in df.attrs:
            return float(df.attrs[key])
        if key in df.attrs.get("meta", {}):
            return float(df.attrs["meta"][key])
    return float("nan")


def _inverse_columns(df: pd.DataFrame, name: str) -> tuple[np.ndarray, np.ndarray]:
    r = _pick(df, _R_HAT, name)
    m = _pick(df, _MU_HAT, name)
    return df[r].to_numpy(dtype=float), df[m].to_numpy(dtype=float)


def table_2_2(
    inverse: pd.DataFrame | None,
    out_dir: str | Path,
    *,
    identified_inverse: pd.DataFrame | None = None,
    printed_recipe: pd.DataFrame | None = None,
    A_hat: float | None = None,
) -> TableOutput:
    """Table 2.2: the inverse PI model computed by Eqs. (2.2)-(2.4) beside the printed one.

    Parameters
    ----------
    inverse : pandas.DataFrame or None
        The inverse of the *Table 2.1* model by Eqs. (2.2)-(2.4): 16 rows with ``r_hat`` [µm]
        and ``mu_hat`` [V/µm] (also accepted: ``r_hat_um``/``mu_hat_V_per_um`` of the invert
        stage's ``inverse_pi``, ``r_hat_computed``/``mu_hat_computed`` of its
        ``inverse_table_2_2``). Â from ``A_hat`` or ``attrs`` (``A_hat`` or
        ``meta.A_hat_V_per_um``).
    identified_inverse : pandas.DataFrame, optional
        The inverse of *our identified* PI model (the ``inverse_pi`` artifact), shown as
        ``*_identified``.
    printed_recipe : pandas.DataFrame, optional
        The calculation that reproduces the printed table (ERRATA 1), shown as
        ``*_printed_recipe``.
    A_hat : float, optional
        Â of ``inverse``; overrides ``attrs``.
    """
    if inverse is None and identified_inverse is None:
        raise ValueError("inverse: give the Table 2.1 inverse and/or identified_inverse")
    thesis = load_table("table_2_2_inverse_pi_as_printed").rename(
        columns={"threshold_r_hat": "r_hat_thesis", "weight_mu_hat": "mu_hat_thesis"}
    )
    frame = pd.DataFrame({"i": thesis["i"].to_numpy()})
    a_row: dict[str, float] = {}
    sources = [("eq", inverse, A_hat), ("identified", identified_inverse, None)]
    sources.append(("printed_recipe", printed_recipe, None))
    for tag, df, a_given in sources:
        if df is None:
            continue
        name = {"eq": "inverse"}.get(tag, tag if tag != "identified" else "identified_inverse")
        if not isinstance(df, pd.DataFrame) or len(df) == 0:
            raise ValueError(f"{name}: must be a non-empty DataFrame")
        r, m = _inverse_columns(df, name)
        i = df["i"].to_numpy() if "i" in df.columns else np.arange(1, len(df) + 1)
        part = pd.DataFrame({"i": i, f"r_hat_{tag}": r, f"mu_hat_{tag}": m})
        frame = frame.merge(part, on="i", how="outer")
        a_row[f"mu_hat_{tag}"] = float(a_given) if a_given is not None else _a_hat(df)
        a_row[f"r_hat_{tag}"] = float("nan")
    frame = frame.merge(thesis, on="i", how="outer").sort_values("i").reset_index(drop=True)
    extra: dict[str, list] = {c: [a_row.get(c, np.nan)] for c in frame.columns}
    extra["i"] = ["A_hat"]
    extra["mu_hat_thesis"] = [TABLE_2_2_A_HAT]
    frame = pd.concat([frame.astype({"i": object}), pd.DataFrame(extra)], ignore_index=True)
    notes = (
        "'_eq': the inverse of Table 2.1 by Eqs. (2.2)-(2.4), whose composition with the "
        "forward model is the identity to rounding error; '_identified': the inverse of this "
        "run's identified PI model by the same equations; '_thesis': Table 2.2 as printed. "
        "r̂ in µm, μ̂ in V/µm.",
        "ERRATA 1: the printed table does not follow from Table 2.1 by Eqs. (2.2)-(2.4) "
        "(e.g. r̂₂ = 1.3209 by (2.2), printed 1.0011; μ̂₁ = −0.7818 by (2.4), printed +0.4762). "
        "It matches a different calculation ('_printed_recipe' when given).",
        "The row 'A_hat' is Â = 1/A (Eq. 2.3), in V/µm.",
    )
    return write_table(
        frame,
        out_dir,
        "table_2_2",
        number="2.2",
        title="Table 2.2 — Inverse PI model: computed by the equations beside the printed table",
        notes=notes,
        decimals=4,
    )


# ------------------------------------------------------------------ Table 3.1
def table_3_1(
    identified: Mapping[str, Mapping[str, float]] | pd.DataFrame,
    out_dir: str | Path,
) -> TableOutput:
    """Table 3.1: identified ARX parameters (Eq. 3.1) beside the thesis's, with DC gains.

    Parameters
    ----------
    identified : mapping or pandas.DataFrame
        ``{method: {"b1": .., "b2": .., "a1": .., "a2": ..}}`` (e.g. ``"least_squares"``,
        ``"output_error"``); or the identify stage's ``arx_models`` artifact (a ``model``
        column and ``a1, a2, b1, b2``; its ``thesis_*`` rows are skipped, the thesis columns
        come from Table 3.1); or a DataFrame with a ``parameter`` column and one column per
        method.
    """
    if isinstance(identified, pd.DataFrame) and "model" in identified.columns:
        # The identify stage's ``arx_models`` artifact: one row per model.
        _require(identified, ("model", "a1", "a2", "b1", "b2"), "identified")
        methods = {
            str(r["model"]): {k: float(r[k]) for k in ("b1", "b2", "a1", "a2")}
            for r in identified.to_dict("records")
            if not str(r["model"]).startswith("thesis_")  # the thesis columns come from the CSV
        }
    elif isinstance(identified, pd.DataFrame):
        _require(identified, ("parameter",), "identified")
        methods = {
            c: dict(zip(identified["parameter"], identified[c], strict=True))
            for c in identified.columns
            if c != "parameter"
        }
    elif isinstance(identified, Mapping):
        methods = {str(k): dict(v) for k, v in identified.items()}
    else:
        raise ValueError("identified: must be a mapping method -> parameters or a DataFrame")
    if not methods:
        raise ValueError("identified: give at least one identified parameter set")
    params = ("b1", "b2", "a1", "a2")
    for m, p in methods.items():
        miss = [k for k in params if k not in p]
        if miss:
            raise ValueError(f"identified: method {m!r} lacks {miss}")
    th = dict(zip(*load_table("table_3_1_arx").to_dict("list").values(), strict=True))
    th_neg = dict(th, a2=-abs(th["a2"]))

    def dc(p: Mapping[str, float]) -> float:
        den = 1.0 + float(p["a1"]) + float(p["a2"])
        return (float(p["b1"]) + float(p["b2"])) / den if den != 0 else math.inf

    cols = {"thesis_as_printed": th, "thesis_a2_sec_4_2_2": th_neg}
    cols.update(methods)
    rows = []
    for k in (*params, "dc_gain_um_per_V"):
        row: dict[str, object] = {"parameter": k}
        for name, p in cols.items():
            row[name] = dc(p) if k == "dc_gain_um_per_V" else float(p[k])
        rows.append(row)
    frame = pd.DataFrame(rows)
    notes = (
        "G(z) = (b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²), Eq. (3.1); y in µm, u in V, "
        "Ts = 0.5 ms; dc_gain = (b1 + b2)/(1 + a1 + a2) in µm/V.",
        "ERRATA 2: Table 3.1 prints a2 = +0.01666 (DC gain 0.55 µm/V), §4.2.2 writes "
        "a2 = −0.01666 (DC gain 1.19 µm/V, consistent with Table 2.1); both are shown.",
        "ERRATA 3: the thesis's values were 'manually refined'; plain least squares is "
        "reported as computed, an output-error refinement beside it when given.",
    )
    return write_table(
        frame,
        out_dir,
        "table_3_1",
        number="3.1",
        title="Table 3.1 — ARX model parameters: identified beside the thesis's",
        notes=notes,
        decimals=6,
    )


# ------------------------------------------------------------------ Table 5.1
def table_5_1(settings: pd.DataFrame, out_dir: str | Path) -> TableOutput:
    """Table 5.1: the MRAC settings this run used beside the thesis's.

    Parameters
    ----------
    settings : pandas.DataFrame
        One row per reference with a ``reference`` column and any of the columns of
        ``table_5_1_mrac_settings.csv`` (``alpha_hat_0, beta_hat_0, gamma_hat_0,
        sampling_time_s, adaptive_gain, lambda, vartheta``) plus any extra settings (e.g.
        ``alpha_0``, ``a_m``) the thesis leaves open (ERRATA 6).
    """
    _require(settings, ("reference",), "settings")
    thesis = load_table("table_5_1_mrac_settings").set_index("reference")
    rename = {"sampling_time_s_as_printed": "sampling_time_s"}
    thesis = thesis.rename(columns=rename)
    rows = []
    for rec in settings.to_dict("records"):
        ref = str(rec["reference"])
        for k, v in rec.items():
            if k == "reference":
                continue
            tv = np.nan
            if ref in thesis.index and k in thesis.columns:
                tv = float(thesis.loc[ref, k])
            note = ""
            if k == "sampling_time_s" and ref in ("yd3", "yd4"):
                note = "thesis prints 0.005 s; read as 0.0005 s (ERRATA 8)"
            elif not np.isfinite(tv):
                note = "not given in Table 5.1 (ERRATA 6)"
            ours = float(v) if isinstance(v, int | float | np.number) else v
            rows.append({"reference": ref, "setting": k, "ours": ours, "thesis": tv, "note": note})
    frame = pd.DataFrame(rows)
    notes = (
        "α̂(0), β̂(0), γ̂(0): initial estimates of Eq. (5.10)'s parameters; Γ the adaptive gain; "
        "λ, ϑ of Eqs. (5.7), (5.10).",
        "ERRATA 8: 0.005 s for y_d3, y_d4 is read as 0.0005 s, the period used everywhere else.",
    )
    return write_table(
        frame,
        out_dir,
        "table_5_1",
        number="5.1",
        title="Table 5.1 — MRAC settings: this run beside the thesis's",
        notes=notes,
        decimals=None,
    )


# ------------------------------------------------------------------ Table 6.1
def table_6_1(
    metrics: pd.DataFrame,
    out_dir: str | Path,
    *,
    value_column: str = "max_ss_error_percent",
    controller_rows: Mapping[str, str] | None = None,
    decimals: int = 2,
) -> TableOutput:
    """Table 6.1: our maximum steady-state tracking errors beside the thesis's, with ratios.

    Parameters
    ----------
    metrics : pandas.DataFrame
        Long format, one row per trial: ``controller`` (campaign variant: ``feedforward, pi,
        mpc, ampc_np3, ampc_np5, mrac``; other variants are listed without a thesis value),
        ``reference`` (``yd1..yd4``) and ``value_column`` [% of the reference amplitude];
        optional ``status`` (``"ok"``/``"diverged"``). The ``case_metrics`` artifact (filtered
        to ``label == ""``) or the ``table_6_1`` artifact (``value_column="measured_percent"``)
        of the metrics stage both fit.
    value_column : str
        Column holding the max steady-state error in percent (``workbench.metrics`` name).
    controller_rows : mapping, optional
        Controller key -> Table 6.1 row name, default :data:`TABLE_6_1_ROWS`.
    decimals : int
        Decimals in the Markdown (the CSV keeps full precision).

    Returns
    -------
    TableOutput
        ``frame`` is long: ``controller, reference, ours_percent, thesis_percent,
        ratio_ours_to_thesis, thesis_text_percent, status``. The Markdown is the wide
        thesis layout, each cell "ours / thesis (×ratio)".
    """
    _require(metrics, ("controller", "reference", value_column), "metrics")
    rows_map = dict(TABLE_6_1_ROWS if controller_rows is None else controller_rows)
    thesis = load_table("table_6_1_max_error_percent").set_index("controller")
    if metrics.duplicated(["controller", "reference"]).any():
        raise ValueError(
            "metrics: duplicate (controller, reference) rows; pass one row per trial "
            "(e.g. the main campaign only: label == '')"
        )
    recs = []
    for rec in metrics.to_dict("records"):
        c, r = str(rec["controller"]), str(rec["reference"])
        ours = float(rec[value_column])
        th = np.nan
        row = rows_map.get(c)
        col = TABLE_6_1_COLUMNS.get(r)
        if row is not None and col is not None and row in thesis.index:
            th = float(thesis.loc[row, col])
        text = TEXT_VALUES_PERCENT.get((c, r), (np.nan, ""))[0]
        recs.append(
            {
                "controller": c,
                "reference": r,
                "ours_percent": ours,
                "thesis_percent": th,
                "ratio_ours_to_thesis": ours / th if np.isfinite(th) and th != 0 else np.nan,
                "thesis_text_percent": text,
                "status": str(rec.get("status", "ok")),
            }
        )
    frame = pd.DataFrame(recs)
    order_c = {
        k: i for i, k in enumerate([*rows_map, *sorted(set(frame.controller) - set(rows_map))])
    }
    frame = (
        frame.assign(_c=frame.controller.map(order_c), _r=frame.reference)
        .sort_values(["_c", "_r"])
        .drop(columns=["_c", "_r"])
        .reset_index(drop=True)
    )
    # Wide Markdown in the thesis's layout.
    refs = [r for r in TABLE_6_1_COLUMNS if r in set(frame.reference)]
    refs += sorted(set(frame.reference) - set(refs))
    wide_rows = []
    for c in frame.controller.unique():
        row: dict[str, str] = {"controller": c}
        for r in refs:
            m = frame[(frame.controller == c) & (frame.reference == r)]
            if m.empty:
                row[r] = "—"
                continue
            x = m.iloc[0]
            cell = _fmt(x.ours_percent, decimals)
            if np.isfinite(x.thesis_percent):
                cell += f" / {_fmt(x.thesis_percent, None)}"
                if np.isfinite(x.ratio_ours_to_thesis):
                    cell += f" (×{x.ratio_ours_to_thesis:.2f})"
            if np.isfinite(x.thesis_text_percent) and x.thesis_text_percent != x.thesis_percent:
                cell += f"; text {_fmt(x.thesis_text_percent, None)}"
            if x.status != "ok":
                cell += f" [{x.status}]"
            row[r] = cell
        wide_rows.append(row)
    wide = pd.DataFrame(wide_rows)
    out = Path(out_dir)
    result = write_table(
        frame,
        out,
        "table_6_1",
        number="6.1",
        title="Table 6.1 — Maximum steady-state tracking error (% of amplitude): ours / thesis",
        notes=(),
        decimals={"ours_percent": decimals, "ratio_ours_to_thesis": 2},
    )
    notes = (
        "Each cell: ours / thesis Table 6.1 (×ratio ours ÷ thesis); 'text' is the value the "
        "thesis's text gives where it differs from or adds to the table (ERRATA 9: MPC 30 Hz "
        "18 % in the table, 8 % in §4.4; AMPC 10 Hz 4 % in the table, about 2 % in §4.3.2.1). "
        "The long form's thesis_text_percent also lists the text values that equal the table "
        "(AMPC §4.3.2.1; MRAC §5.5: 0.02, 0.1, 0.2, 0.05 µm of the 10 µm amplitude).",
        f"Ours rounded to {decimals} decimals here; {result.csv_path.name} keeps full "
        "precision in long format.",
        "Columns: yd1 = 1 Hz, yd2 = 10 Hz, yd3 = 30 Hz, yd4 = multiple frequencies (§2.4).",
    )
    md = [f"### {result.title}", "", markdown_table(wide), ""]
    md += [f"- {n}" for n in notes]
    md += [
        "",
        "Long form:",
        "",
        markdown_table(frame, decimals={"ours_percent": decimals, "ratio_ours_to_thesis": 2}),
    ]
    result.md_path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return TableOutput("6.1", result.title, frame, result.csv_path, result.md_path, notes)


def parse_table_6_1_markdown(text: str) -> pd.DataFrame:
    """Parse the wide Table 6.1 Markdown back: ``controller, reference, ours, thesis``.

    Used by tests to check that the published numbers are the input metrics.
    """
    wide = parse_markdown_table(text)
    recs = []
    for _, row in wide.iterrows():
        for ref in wide.columns[1:]:
            cell = row[ref]
            if cell in ("—", ""):
                continue
            m = re.match(r"^\s*([-+0-9.eE]+|—)(?:\s*/\s*([-+0-9.eE]+))?", cell)
            if not m:
                raise ValueError(f"text: cannot parse Table 6.1 cell {cell!r}")
            ours = float("nan") if m.group(1) == "—" else float(m.group(1))
            thesis = float(m.group(2)) if m.group(2) else float("nan")
            recs.append(
                {"controller": row["controller"], "reference": ref, "ours": ours, "thesis": thesis}
            )
    return pd.DataFrame(recs)


# ------------------------------------------------------------------ compute times
def compute_time_table(
    metrics: pd.DataFrame,
    out_dir: str | Path,
    *,
    mean_column: str | None = None,
) -> TableOutput:
    """Mean controller compute time per trial beside the times quoted in §4.4 (AMPC).

    Parameters
    ----------
    metrics : pandas.DataFrame
        Long format with ``controller``, ``reference`` and either ``compute_mean_ns`` [ns]
        (``workbench.metrics`` per-case metrics; optional ``compute_median_ns``,
        ``compute_p99_ns``, ``compute_max_ns``, ``deadline_misses``) or ``mean_us`` [µs] (the
        metrics stage's ``compute_time`` artifact; optional ``median_us``, ``p99_us``,
        ``max_us``).
    mean_column : str, optional
        Force the mean column; its unit is read from the suffix ``_ns`` or ``_us``.
    """
    if not isinstance(metrics, pd.DataFrame):
        raise ValueError("metrics: must be a pandas DataFrame")
    col = mean_column or ("compute_mean_ns" if "compute_mean_ns" in metrics.columns else "mean_us")
    if not (col.endswith("_ns") or col.endswith("_us")):
        raise ValueError(f"mean_column: must end in _ns or _us, got {col!r}")
    _require(metrics, ("controller", "reference", col), "metrics")
    scale = 1e-3 if col.endswith("_ns") else 1.0
    other = load_table("other_reported_figures").set_index("quantity")
    quoted = {
        ("ampc_np3", "yd1"): "ampc_np3_mean_compute_time_1hz",
        ("ampc_np3", "yd2"): "ampc_np3_mean_compute_time_10hz",
        ("ampc_np3", "yd3"): "ampc_np3_mean_compute_time_30hz",
        # §4.4 gives one N_p = 5 mean "at 1 Hz, 10 Hz and 30 Hz".
        ("ampc_np5", "yd1"): "ampc_np5_mean_compute_time",
        ("ampc_np5", "yd2"): "ampc_np5_mean_compute_time",
        ("ampc_np5", "yd3"): "ampc_np5_mean_compute_time",
    }
    extra_ns = ("compute_median_ns", "compute_p99_ns", "compute_max_ns")
    extra_us = ("median_us", "p99_us", "max_us")
    extra = [c for c in (*extra_ns, *extra_us, "deadline_misses") if c in metrics.columns]
    recs = []
    for rec in metrics.to_dict("records"):
        c, r = str(rec["controller"]), str(rec["reference"])
        q = quoted.get((c, r))
        th_ms = float(other.loc[q, "value"]) if q in other.index else np.nan
        mean_us = float(rec[col]) * scale
        d = {
            "controller": c,
            "reference": r,
            "mean_us": mean_us,
            "thesis_mean_us": th_ms * 1000.0,
            "ratio_mean": mean_us / (th_ms * 1000.0) if np.isfinite(th_ms) else np.nan,
        }
        for k in extra:
            v = float(rec[k])
            if k.endswith("_ns"):
                d[k.removeprefix("compute_").replace("_ns", "_us")] = v / 1000.0
            else:
                d[k] = v
        recs.append(d)
    frame = pd.DataFrame(recs)
    notes = (
        "Per-step controller compute time in µs (the thesis quotes ms on its 2015 PC, §4.4); "
        "the thesis's sampling period is 500 µs.",
    )
    return write_table(
        frame,
        out_dir,
        "compute_time",
        number="§4.4",
        title="Controller computation time per step: this run beside §4.4",
        notes=notes,
        decimals=3,
    )


__all__ = [
    "TABLE_6_1_COLUMNS",
    "TABLE_6_1_ROWS",
    "TableOutput",
    "compute_time_table",
    "markdown_table",
    "parse_markdown_table",
    "parse_table_6_1_markdown",
    "table_2_1",
    "table_2_2",
    "table_3_1",
    "table_5_1",
    "table_6_1",
    "write_table",
]
