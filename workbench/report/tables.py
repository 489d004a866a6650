"""The thesis's tables, ours beside the thesis's, as CSV and Markdown files.

Each function writes ``<stem>.csv`` (full float precision, so numbers parse back exactly) and
``<stem>.md`` (rounded for reading, with the title and the notes that say which reading of the
thesis is used, ERRATA items cited), and returns a :class:`TableOutput`.

Table 6.1 and the compute-time table are rendered by :mod:`workbench.report.campaign_tables`.

- :func:`table_2_1`, :func:`table_2_2`, :func:`table_3_1` and :func:`table_5_1` set the
  identify and invert stages' artifacts and the run's MRAC settings beside the thesis's
  printed tables (the CSV transcriptions in :mod:`workbench.reference`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.reference import TABLE_2_1_A, TABLE_2_2_A_HAT, load_table
from workbench.reference.catalogue import table_5_1_thesis
from workbench.report.grid_tables import table_5_1_grid
from workbench.report.table_files import TableOutput, pick_column, require_frame, write_table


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
    r_col = pick_column(pi_model, ("threshold_r", "r_V", "r"), "pi_model")
    mu_col = pick_column(pi_model, ("weight_mu", "mu"), "pi_model")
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
    r = pick_column(df, _R_HAT, name)
    m = pick_column(df, _MU_HAT, name)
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
        require_frame(identified, ("model", "a1", "a2", "b1", "b2"), "identified")
        methods = {
            str(r["model"]): {k: float(r[k]) for k in ("b1", "b2", "a1", "a2")}
            for r in identified.to_dict("records")
            if not str(r["model"]).startswith("thesis_")  # the thesis columns come from the CSV
        }
    elif isinstance(identified, pd.DataFrame):
        require_frame(identified, ("parameter",), "identified")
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
    """Table 5.1: the MRAC settings this run used beside the thesis's, as the thesis's grid
    (:func:`workbench.report.grid_tables.table_5_1_grid`) and in long form.

    Parameters
    ----------
    settings : pandas.DataFrame
        One row per reference with a ``reference`` column and any of the columns of
        ``table_5_1_mrac_settings.csv`` (``alpha_hat_0, beta_hat_0, gamma_hat_0,
        sampling_time_s, adaptive_gain, lambda, vartheta``) plus any extra settings (e.g.
        ``alpha_0``, ``a_m``) the thesis leaves open (ERRATA 6).
    """
    require_frame(settings, ("reference",), "settings")
    thesis = table_5_1_thesis()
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
        grids=(table_5_1_grid(settings),),
    )


__all__ = ["table_2_1", "table_2_2", "table_3_1", "table_5_1"]
