"""Stages of the measured-data pipeline (``pipelines/measured.toml``; docs/measured-data.md).

``wb pipeline all --config pipelines/measured.toml --set acquire.path=FILE`` imports a
measured file, identifies a hysteresis model on it, inverts the model and writes a fit
report. The file is a ``path_params`` dependency: its content hash is part of the acquire
stage's key, so an edited or different file re-runs everything, and an unchanged one nothing.

Every stage calls the library that ``wb acquire --from`` and ``wb identify`` call
(:func:`workbench.rigs.importer.import_measured`, :func:`workbench.ident.measured.fit_record`),
so the pipeline and the command line give the same numbers.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from workbench.frames import with_units


def _holdout(value) -> float | None:
    if isinstance(value, str):
        if value.strip().lower() == "none":
            return None
        raise ValueError(f"identify.holdout_s: a number of seconds or 'none', got {value!r}")
    return float(value)


def acquire(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Import the measured file ``path`` (relative to the project root, or absolute).

    Parameters: ``path``, ``header`` (bool), ``columns`` (``"-,t_s,y_um,u_V"``, or ``""`` to
    use the header), ``offset_V``, ``limits_V`` ([LO, HI] absolute, V), ``time_unit``,
    ``y_unit``, ``u_unit`` (``""``: by the column names' suffixes; the rule of
    :mod:`workbench.rigs.importer`), ``max_bytes``.
    """
    from workbench.rigs.importer import import_measured

    path = Path(params["path"])
    if not path.is_absolute():
        path = Path(ctx.root) / path
    df, meta = import_measured(
        path,
        header=bool(params["header"]),
        columns=params["columns"] or None,
        offset_V=float(params["offset_V"]),
        limits_V=tuple(params["limits_V"]),
        time_unit=params["time_unit"] or None,
        y_unit=params["y_unit"] or None,
        u_unit=params["u_unit"] or None,
        max_bytes=int(params["max_bytes"]),
    )
    units = df.attrs.get("units", {})
    return {"record": with_units(df, units, **{k: v for k, v in meta.items() if k != "units"})}


def identify(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Fit ``model`` ("pi" | "asym_pi") on ``[start_s, holdout_s)``, score on the rest.

    Parameters: ``model``, ``start_s`` (s, or "auto"), ``holdout_s`` (s, or "none"), ``thresholds``
    ("auto" or a list of volts), ``bias`` (default true here; the thesis pipeline keeps
    Eq. 1.10 as printed), ``constrained`` (invertible by construction), ``degree``.
    """
    from workbench.ident.measured import fit_record, model_frame, summary_frame, trace_frame

    if params["model"] not in ("pi", "asym_pi"):
        raise ValueError(f"identify.model: must be 'pi' or 'asym_pi', got {params['model']!r}")
    record = inputs["record"]
    thresholds = params["thresholds"]
    fit = fit_record(
        record,
        params["model"],
        start_s=params["start_s"] if params["start_s"] == "auto" else float(params["start_s"]),
        holdout_s=_holdout(params["holdout_s"]),
        thresholds=thresholds if isinstance(thresholds, str) else list(thresholds),
        bias=bool(params["bias"]),
        constrained=bool(params["constrained"]),
        degree=int(params["degree"]),
        delay=0,  # an imported record holds simultaneous samples
    )
    if not fit.invertible:
        raise ValueError(
            f"identify: the fitted {params['model']} model is not invertible; the invert "
            "stage needs one (set identify.constrained = true)"
        )
    model, summary, trace = model_frame(fit), summary_frame(fit), trace_frame(fit)
    return {
        "model": with_units(model, model.attrs["units"], **model.attrs["meta"]),
        "fit_summary": with_units(summary, summary.attrs["units"], **summary.attrs["meta"]),
        "fit_trace": with_units(trace, trace.attrs["units"]),
    }


def invert(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """The inverse: for "pi" the table of Eqs. (2.2)-(2.4) with the bias's b_hat (module
    docstring of :mod:`workbench.hysteresis.inverse`); for "asym_pi" the numerical inverse's
    search range and tolerance (:mod:`workbench.hysteresis.asymmetric`)."""
    from workbench.ident.measured import model_from_frame

    frame = inputs["model"]
    model = model_from_frame(frame)
    if frame.attrs["meta"]["kind"] == "pi":
        from workbench.hysteresis.inverse import inverse_table

        inv = inverse_table(model)
        a_hat, b_hat = float(inv.attrs["A_hat"]), float(inv.attrs.get("bias_hat", 0.0))
        inv = inv.rename(columns={"r_hat": "r_hat_um", "mu_hat": "mu_hat_V_per_um"})
        inv.attrs.clear()
        return {
            "inverse_model": with_units(
                inv,
                {"r_hat_um": "um", "mu_hat_V_per_um": "V/um"},
                A_hat_V_per_um=a_hat,
                bias_hat_V=b_hat,
                source="Eqs. (2.2)-(2.4) with the bias (workbench.hysteresis.inverse)",
            )
        }
    from workbench.hysteresis.asymmetric import INVERSE_TOL_V

    lo, hi = model.u_range_V
    inv = pd.DataFrame({"u_min_V": [lo], "u_max_V": [hi], "tol_V": [INVERSE_TOL_V]})
    return {
        "inverse_model": with_units(
            inv,
            {"u_min_V": "V", "u_max_V": "V", "tol_V": "V"},
            source="bisection per sample on the fitted command range",
        )
    }


def report(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Write ``index.md`` (the fit summary) and the figures (loop, error, inverse check)."""
    from workbench.report.fit_figures import write_fit_figures

    summary = inputs["fit_summary"].iloc[0]
    meta = inputs["record"].attrs.get("meta", {})
    rig = meta.get("rig", {})
    source = rig.get("path", "measured file")
    figures = write_fit_figures(
        inputs["fit_trace"], ctx.output_dir, f"{summary['model']} model of {source}"
    )
    lines = [
        f"# Fit report: {summary['model']} model of `{source}`",
        "",
        f"- record: {meta.get('n')} samples at {meta.get('dt_s')} s, sha256 `{rig.get('sha256')}`,"
        f" offset {rig.get('offset_V')} V, limits {rig.get('limits_V')} V, "
        f"{meta.get('n_clipped')} rows at or beyond the limits",
        f"- fit window: {summary['fit_start_s']:.6g}..{summary['fit_end_s']:.6g} s "
        f"({int(summary['n_fit'])} samples); held out: {int(summary['n_holdout'])} samples",
        f"- invertible: {bool(summary['invertible'])}",
        "",
        "| score | % |",
        "|---|---|",
    ]
    for col in summary.index:
        if col.endswith("percent_of_range") or col.endswith("percent_of_input_range"):
            lines.append(f"| {col} | {summary[col]:.4g} |")
    lines += ["", f"Sensor noise estimate: {summary['noise_rms_um']:.4g} µm RMS.", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    (ctx.output_dir / "index.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    files = [p.name for p in figures] + ["index.md"]
    return {"fit_report": pd.DataFrame({"file": files})}
