"""``wb identify``: fit a hysteresis (or ARX) model to a measured record.

No logic of its own: :func:`workbench.ident.measured.fit_record` fits and scores,
:mod:`workbench.report.fit_figures` draws, :func:`workbench.rigs.model_rig.write_rig_toml`
writes the model rig. Any problem prints one ``error: ...`` line and exits non-zero, with
nothing written. A fit that is not invertible prints a ``warning: ...`` line (and
``"invertible": false`` in the JSON).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import click

from workbench.cli.acquire import _one_line


def _start_time(value: str) -> float | str:
    """``--start-s``: a time in s, or ``auto``
    (:func:`workbench.ident.measured.periodic_start_s`)."""
    if value == "auto":
        return value
    try:
        return float(value)
    except ValueError:
        raise ValueError(
            f"start_s: --start-s must be a time in s or 'auto', got {value!r}"
        ) from None


def _default_out(from_file: str, model: str) -> Path:
    p = Path(from_file)
    return p.with_name(f"{p.stem}_{model}")


def _limits_of(meta: dict) -> dict:
    """The bench's absolute limits and offset from the record's metadata (else Table 1.1)."""
    from workbench.rigs.protocol import VoltageLimits

    rig = meta.get("rig") if isinstance(meta.get("rig"), dict) else {}
    if "limits_V" in rig and "offset_V" in rig:
        lo, hi = rig["limits_V"]
        return {"v_min_V": lo, "v_max_V": hi, "offset_V": rig["offset_V"]}
    lim = rig.get("limits") if isinstance(rig.get("limits"), dict) else {}
    d = VoltageLimits()
    return {
        "v_min_V": lim.get("v_min_V", d.v_min_V),
        "v_max_V": lim.get("v_max_V", d.v_max_V),
        "offset_V": lim.get("offset_V", d.offset_V),
    }


def _fmt(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.3g}"


def _summary_lines(fit, source: str, out: Path, written: list[Path]) -> list[str]:
    s, info = fit.scores, fit.info
    fw = info["fit_window_s"]
    lines = [
        f"{fit.kind} model of {source}: fit {fw[0]:.4g}..{fw[1]:.4g} s "
        f"({fit.fit_rows[1] - fit.fit_rows[0]} samples)"
    ]
    if info["start_rule"] != "given":
        lines.append(f"  start:    {info['start_rule']}")
    m = fit.model
    if fit.kind != "arx":
        r = m.thresholds
        lines.append(
            f"  thresholds: {info['thresholds_rule'].split(':')[0]} ({r.size}, "
            f"{r[0]:.4g}..{r[-1]:.4g} V); bias {m.bias:.4g} µm"
            + (f"; A {m.A:.4g} µm/V" if fit.kind == "pi" else f"; poly {m.poly.tolist()}")
        )
    else:
        lines.append(f"  a = {list(m.a)}, b = {list(m.b)}, nk = {m.nk}")
    lines.append(
        f"  fit:      RMS {_fmt(s['rms_percent_of_range'])} %, "
        f"max {_fmt(s['max_percent_of_range'])} % of the output range"
    )
    if fit.holdout_rows is not None:
        hw = info["holdout_window_s"]
        lines.append(
            f"  held out: RMS {_fmt(s['holdout_rms_percent_of_range'])} %, max "
            f"{_fmt(s['holdout_max_percent_of_range'])} % ({hw[0]:.4g}..{hw[1]:.4g} s)"
        )
    if fit.invertible:
        lines.append(
            f"  inverse:  invertible; the command from the measured y to RMS "
            f"{_fmt(s['inverse_rms_percent_of_input_range'])} %, max "
            f"{_fmt(s['inverse_max_percent_of_input_range'])} % of the input range"
        )
    else:
        lines.append("  inverse:  NOT invertible")
    lines.append(
        f"  noise:    {info['noise_rms_um']:.3g} µm RMS"
        + (f"; lag pole {info['lag_pole']:.4g}" if "lag_pole" in info else "")
    )
    lines.append(f"  wrote {out}/: " + ", ".join(p.name for p in written))
    return lines


@click.command("identify")
@click.option(
    "--from",
    "from_file",
    type=click.Path(dir_okay=False),
    required=True,
    help="Acquisition Parquet file (wb acquire --from FILE --out M.parquet).",
)
@click.option(
    "--model", type=click.Choice(["pi", "asym_pi", "arx"]), default="pi", show_default=True
)
@click.option(
    "--start-s",
    default="0",
    show_default=True,
    help="Fit from here, s; 'auto': one period after the input's periodic part begins.",
)
@click.option(
    "--holdout-s", type=float, default=None, help="Fit on [start, H), score on [H, end], s."
)
@click.option(
    "--thresholds",
    default="auto",
    show_default=True,
    help="'auto' (16 thresholds inside half the excited range) or a list of volts, e.g. 1,2,4.",
)
@click.option("--bias/--no-bias", default=True, show_default=True, help="Fit an output offset, µm.")
@click.option(
    "--unconstrained",
    is_flag=True,
    help="Plain least squares (may not be invertible) instead of the invertible fit.",
)
@click.option("--degree", type=int, default=2, show_default=True, help="asym_pi: degree of P(u).")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Output directory [default: <record stem>_<model> next to the record].",
)
@click.option(
    "--rig-out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write a model rig file (TOML, kind = 'model') of the fitted plant.",
)
@click.option(
    "--rig-dt-s",
    type=float,
    default=None,
    help="The model rig's sample period, s [default: the record's; the campaign runs at 0.0005].",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead.")
def identify(
    from_file,
    model,
    start_s,
    holdout_s,
    thresholds,
    bias,
    unconstrained,
    degree,
    out_dir,
    rig_out,
    rig_dt_s,
    as_json,
) -> None:
    """Fit a model to a measured record; write the model, a fit summary and figures."""
    from workbench.ident.measured import (
        fit_record,
        model_frame,
        rig_spec,
        summary_frame,
        trace_frame,
    )
    from workbench.pipeline.store import write_frame
    from workbench.report.fit_figures import write_fit_figures
    from workbench.rigs.importer import load_acquisition
    from workbench.rigs.model_rig import write_rig_toml

    out = Path(out_dir) if out_dir is not None else _default_out(from_file, model)
    try:
        if out.exists() and not out.is_dir():
            raise ValueError(f"out: {out} exists and is not a directory")
        start_s = _start_time(start_s)
        df = load_acquisition(from_file)
        meta = df.attrs["workbench"]
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            fit = fit_record(
                df,
                model,
                start_s=start_s,
                holdout_s=holdout_s,
                thresholds=thresholds,
                bias=bias,
                constrained=not unconstrained,
                degree=degree,
            )
        source = Path(from_file).name
        if rig_dt_s is not None and rig_out is None:
            raise ValueError("rig_dt_s: --rig-dt-s needs --rig-out FILE")
        spec = rig_spec(fit, _limits_of(meta), source, rig_dt_s) if rig_out is not None else None
        provenance = {
            "kind": "identify",
            "source": source,
            "source_sha256": (meta.get("rig") or {}).get("sha256"),
            "params": {
                "model": model,
                "start_s": start_s,
                "holdout_s": holdout_s,
                "thresholds": thresholds,
                "bias": bias,
                "constrained": not unconstrained,
                "degree": degree,
            },
        }
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for name, frame in (
            ("model", model_frame(fit)),
            ("fit_summary", summary_frame(fit)),
            ("fit_trace", trace_frame(fit)),
        ):
            path = out / f"{name}.parquet"
            write_frame(path, frame, provenance)
            written.append(path)
        written += write_fit_figures(trace_frame(fit), out, f"{model} model of {source}")
        if spec is not None:
            write_rig_toml(rig_out, spec)
    except (ValueError, OSError) as exc:
        raise click.ClickException(_one_line(exc)) from None
    notes = [_one_line(w.message) for w in seen]
    if not fit.invertible and not notes:
        notes.append(f"identify: the fitted {model} model is not invertible")
    for note in notes:
        click.echo(f"warning: {note}", err=True)
    if as_json:
        doc = {
            "model": str(out / "model.parquet"),
            "model_kind": model,
            "invertible": bool(fit.invertible),
            **{k: (v if math.isfinite(v) else None) for k, v in fit.scores.items()},
            "fit_window_s": fit.info["fit_window_s"],
            "start_rule": fit.info["start_rule"],
            "holdout_window_s": fit.info["holdout_window_s"],
            "noise_rms_um": fit.info["noise_rms_um"],
            "summary": str(out / "fit_summary.parquet"),
            "trace": str(out / "fit_trace.parquet"),
            "figures": [str(p) for p in written if p.suffix == ".png"],
            "rig": rig_out,
            "warnings": notes,
        }
        if model != "arx":
            doc["thresholds_V"] = [float(v) for v in fit.model.thresholds]
            doc["bias_um"] = float(fit.model.bias)
        click.echo(json.dumps(doc))
    else:
        for line in _summary_lines(fit, source, out, written):
            click.echo(line)
        if rig_out is not None:
            click.echo(f"  rig:      {rig_out} (kind = 'model')")
