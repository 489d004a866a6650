"""Stage 2, identify: the PI hysteresis model (§2.2) and the ARX model (§3.2)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from workbench.frames import require_columns, with_units

if TYPE_CHECKING:  # type names only: stage modules import the library lazily
    from workbench.ident.arx import ARXModel


def _aligned(run: pd.DataFrame, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, u(k), y(k+1)): the reading that follows each command (acquisition alignment)."""
    require_columns(run, name, ["t_s", "u_V", "y_um"])
    t = run["t_s"].to_numpy()
    u = run["u_V"].to_numpy()
    y = run["y_um"].to_numpy()
    return t[1:], u[:-1], y[1:]


def _pi_outputs(run: pd.DataFrame, params: dict) -> dict[str, pd.DataFrame]:
    from workbench.hysteresis.play import play_operators
    from workbench.ident.pi_fit import fit_pi

    t, u, y = _aligned(run, "pi_ident_run")
    thresholds = np.asarray(params["thresholds_V"], dtype=float)
    # The §2.2 excitation starts with a jump to u(0) = -20.9 V; the start-up transient that
    # follows is rate dependent and no PI model can follow it, so the fit starts at skip_s.
    # The operators still see the whole input: their states at skip_s seed the fit.
    i0 = int(np.searchsorted(t, float(params["skip_s"])))
    if i0 >= t.size - 10:
        raise ValueError(f"identify.skip_s: leaves fewer than 10 samples ({params['skip_s']} s)")
    w0 = play_operators(u[:i0], thresholds)[-1] if i0 > 0 else None
    t, u, y = t[i0:], u[i0:], y[i0:]
    fits = {
        "nnls": fit_pi(u, y, thresholds, method="nnls", w0=w0),
        "lm": fit_pi(u, y, thresholds, method="lm", w0=w0, max_nfev=int(params["lm_max_nfev"])),
    }
    chosen = fits[params["method"]]
    model = pd.DataFrame(
        {
            "i": np.arange(1, thresholds.size + 1),
            "r_V": chosen.model.thresholds,
            "mu": chosen.model.weights,
        }
    )
    with_units(
        model, {"r_V": "V", "mu": "um/V"}, A_um_per_V=float(chosen.model.A), method=params["method"]
    )
    summary = pd.DataFrame(
        [
            {
                "method": m,
                "A_um_per_V": float(f.model.A),
                "sum_mu_um_per_V": float(np.sum(f.model.weights)),
                "fit_error_percent": float(f.fit_error_percent),
                "rms_error_um": float(f.rms_error_um),
                "fit_percent": float(f.fit_percent),
                "rms_error_percent": float(f.rms_error_percent),
                "solver": str(f.info.get("message", "")) if m == "lm" else "scipy.optimize.nnls",
                "chosen": m == params["method"],
            }
            for m, f in fits.items()
        ]
    )
    asym, asym_row, y_asym = _asymmetric(t, u, y, thresholds, w0, int(params["asym_degree"]))
    summary = pd.concat([summary, pd.DataFrame([asym_row])], ignore_index=True)
    with_units(
        summary,
        {
            "A_um_per_V": "um/V",
            "sum_mu_um_per_V": "um/V",
            "fit_error_percent": "%",
            "rms_error_um": "um",
            "fit_percent": "%",
            "rms_error_percent": "%",
        },
        skip_s=float(params["skip_s"]),
    )
    weights = pd.DataFrame(
        {"i": np.arange(1, thresholds.size + 1), "r_V": thresholds}
        | {f"mu_{m}": f.model.weights for m, f in fits.items()}
    )
    with_units(weights, {"r_V": "V", "mu_nnls": "um/V", "mu_lm": "um/V"})
    trace = pd.DataFrame(
        {
            "t_s": t,
            "u_V": u,
            "y_um": y,
            "y_model_um": chosen.y_model_um,
            "e_um": y - chosen.y_model_um,
            "y_asymmetric_um": y_asym,
        }
    )
    with_units(trace, {c: "s" if c == "t_s" else "V" if c == "u_V" else "um" for c in trace})
    return {
        "asym_pi_model": asym,
        "pi_model": model,
        "pi_fit_summary": summary,
        "pi_weights": weights,
        "pi_fit_trace": trace,
    }


def _asymmetric(t, u, y, thresholds, w0, degree: int):
    """The asymmetric (polynomial-input) PI model on the same data (beyond the thesis)."""
    from workbench.ident.asym_pi_fit import fit_asymmetric_pi

    fit = fit_asymmetric_pi(u, y, thresholds, degree=degree, w0=w0)
    if fit.min_slope_um_per_V <= 0:
        raise ValueError(
            f"identify.asym_degree: the degree-{degree} fit is not increasing on the "
            f"identification range {fit.invertible_on_V} V; use a lower degree"
        )
    m = fit.model
    frame = pd.DataFrame(
        {"i": np.arange(1, m.n_operators + 1), "r_V": m.thresholds, "mu": m.weights}
    )
    with_units(
        frame,
        {"r_V": "V", "mu": "um/V"},
        poly=[float(c) for c in m.poly],
        u_range_V=list(fit.invertible_on_V),
        degree=degree,
        min_slope_um_per_V=fit.min_slope_um_per_V,
    )
    e = y - fit.y_model_um
    row = {
        "method": f"asymmetric_deg{degree}",
        "A_um_per_V": float(m.poly[0]),
        "sum_mu_um_per_V": float(np.sum(m.weights)),
        "fit_error_percent": fit.fit_error_percent,
        "rms_error_um": float(np.sqrt(np.mean(e * e))),
        "fit_percent": float(100.0 * (1 - np.linalg.norm(e) / np.linalg.norm(y - y.mean()))),
        "rms_error_percent": fit.rms_error_percent,
        "solver": "scipy.optimize.lsq_linear (bvls)",
        "chosen": False,
    }
    return frame, row, fit.y_model_um


def _arx_row(label: str, model: ARXModel, val) -> dict:
    poles = np.sort(np.abs(model.poles))[::-1]
    return {
        "model": label,
        "a1": model.a[0],
        "a2": model.a[1],
        "b1": model.b[0],
        "b2": model.b[1],
        "dc_gain_um_per_V": float(model.dc_gain),
        "pole1_abs": float(poles[0]),
        "pole2_abs": float(poles[1]),
        "one_step_rmse_um": float(val.one_step_rmse_um),
        "sim_rmse_um": float(val.sim_rmse_um),
        "fit_percent": float(val.fit_percent),
    }


def _arx_outputs(run: pd.DataFrame) -> dict[str, pd.DataFrame]:
    from workbench.ident.arx import ARXModel
    from workbench.ident.arx_fit import fit_arx_ls, validate_arx
    from workbench.ident.arx_output_error import refine_output_error

    require_columns(run, "arx_ident_run", ["t_s", "u_V", "y_um"])
    t = run["t_s"].to_numpy()
    u = run["u_V"].to_numpy()
    y = run["y_um"].to_numpy()
    ls = fit_arx_ls(u, y, na=2, nb=2, nk=1).model
    oe = refine_output_error(ls, u, y).model
    candidates = {
        "least_squares": ls,
        "output_error": oe,
        "thesis_table_3_1_a2_minus": ARXModel.table_3_1(a2_sign=-1),
        "thesis_table_3_1_a2_plus": ARXModel.table_3_1(a2_sign=+1),
    }
    vals = {k: validate_arx(m, u, y) for k, m in candidates.items()}
    table = pd.DataFrame([_arx_row(k, m, vals[k]) for k, m in candidates.items()])
    with_units(
        table,
        {
            "dc_gain_um_per_V": "um/V",
            "one_step_rmse_um": "um",
            "sim_rmse_um": "um",
            "fit_percent": "%",
        },
    )
    trace = pd.DataFrame(
        {"t_s": t, "u_V": u, "y_um": y} | {f"y_{k}_um": v.y_sim_um for k, v in vals.items()}
    )
    with_units(
        trace, {c: ("s" if c == "t_s" else "V" if c == "u_V" else "um") for c in trace.columns}
    )
    return {"arx_models": table, "arx_fit_trace": trace}


def _lag_outputs(run: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """``lag_model``: the first-order lag of :mod:`workbench.ident.lag` (beyond the thesis)."""
    from workbench.ident.lag import fit_lag, lag_time_constant_s

    require_columns(run, "lag_ident_run", ["t_s", "u_V", "y_um"])
    t = run["t_s"].to_numpy()
    model = fit_lag(run["u_V"].to_numpy(), run["y_um"].to_numpy(), float(t[1] - t[0]))
    frame = pd.DataFrame(
        [
            {
                "a1": float(model.a[0]),
                "b1": float(model.b[0]),
                "nk": int(model.nk),
                "dt_s": float(model.dt_s),
                "dc_gain_um_per_V": float(model.dc_gain),
                "tau_s": lag_time_constant_s(model),
            }
        ]
    )
    units = {"a1": "-", "b1": "um/V", "nk": "sample", "dt_s": "s", "dc_gain_um_per_V": "um/V"}
    return {"lag_model": with_units(frame, units | {"tau_s": "s"}, source=model.source)}


def identify(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Fit the PI model (NNLS and LM, Appendix A) and the ARX model (LS, Eqs. 3.2–3.5, and its
    output-error refinement, ERRATA 3), and validate Table 3.1 with both signs of a₂ (ERRATA 2)
    on the same data. Beyond the thesis, with the ``lag_ident_run`` input: ``lag_model``, the
    first-order driver lag (:func:`workbench.ident.lag.fit_lag`).

    Parameters: ``thresholds_V`` (Table 2.1 uses r_i = 1..16 V), ``method`` ("nnls"|"lm",
    which fit becomes ``pi_model``), ``skip_s`` (start-up transient left out of the PI fit),
    ``lm_max_nfev`` (LM budget; LM starts cold from equal weights, as a curve-fitting tool
    would, and its convergence message is reported).
    """
    if params["method"] not in ("nnls", "lm"):
        raise ValueError(f"identify.method: must be 'nnls' or 'lm', got {params['method']!r}")
    out = _pi_outputs(inputs["pi_ident_run"], params) | _arx_outputs(inputs["arx_ident_run"])
    if "lag_ident_run" in inputs:
        out |= _lag_outputs(inputs["lag_ident_run"])
    return out
