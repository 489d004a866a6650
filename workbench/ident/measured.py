"""Identify a hysteresis model from one measured record (beyond the thesis; issue 12).

One function, :func:`fit_record`, takes an acquisition frame (``t_s, u_V, y_um``, as
``wb acquire`` writes it from a rig or from a measured file) and returns a :class:`RecordFit`:
the fitted model, its output over the whole record, the fit and held-out scores, whether it
is invertible and how well its inverse recovers the command from the measured displacement.
``wb identify`` and the measured-data pipeline (``pipelines/measured.toml``) both call it, so
they give the same numbers.

Rules (docs/measured-data.md)
-----------------------------
- **Alignment.** A measured record holds simultaneous samples: y(k) is fitted to u(k). A
  workbench acquisition (metadata ``kind = "acquisition"``) reads y(k) before u(k) acts
  (:mod:`workbench.rigs.acquire`): y(k + 1) is fitted to u(k) there.
- **Windows.** The fit uses ``[start_s, holdout_s)`` and the score on ``[holdout_s, end]`` is
  held out (without ``holdout_s`` the fit runs to the end). ``start_s="auto"``: one full
  period after the periodic part of the input begins (:func:`periodic_start_s`). The play
  operators run over the whole record from its start, so the fit window starts in the
  state the record left them in (:func:`workbench.ident.pi_fit.fit_pi`, ``start``).
- **Thresholds.** ``"auto"``: :func:`workbench.ident.pi_fit.auto_thresholds` on the fit
  window's input (16 thresholds equally spaced inside (0, R/2)); or an explicit list, V.
- **Constraints.** By default invertible by construction: PI: μ ≥ 0 and A above the floor
  of :data:`workbench.ident.pi_fit.MIN_GAIN_FRACTION`; asymmetric PI: P' above the same
  floor on the fitted range; ``constrained=False`` gives the plain least-squares fit.
- **Bias** (an output offset) on by default.
- **Scores.** RMS and max |y − y_model| as % of the output range of the same window
  (:func:`workbench.ident.fit_metrics.error_percent_of_range`).
- **Inverse check.** The inverse model driven by the measured y over the scored rows; its
  error against the measured u as % of the input range.
- **Noise level.** ``1.4826 MAD(Δ²y) / √6``: the second difference of a smooth signal
  sampled fast is dominated by white noise, whose Δ² has variance 6σ², and the median
  absolute deviation ignores the few samples at steps.
- **Linear dynamics** (for the model rig): a first-order lag y(k) = a y(k−1) + (1 − a) h(k)
  after the hysteresis output h, with a in [0, 0.9999] minimising the output error
  ||y − lag_a(h)|| on the fit window (the lag starts settled at h). ARX models carry their
  own dynamics.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from workbench.ident.fit_metrics import error_percent_of_range

MODELS = ("pi", "asym_pi", "arx")

#: Scale from the median absolute deviation to the standard deviation of a normal variable.
MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, eq=False)
class RecordFit:
    """Result of :func:`fit_record` (arrays cover the whole aligned record).

    Attributes
    ----------
    kind : str
        ``"pi"``, ``"asym_pi"`` or ``"arx"``.
    model : PIModel, AsymmetricPIModel or ARXModel
    t_s, u_V, y_um, y_model_um : ndarray
        Aligned record and the model's output over it (s, V, µm, µm).
    fit_rows : (int, int)
        Fitted rows ``[i0, i1)``.
    holdout_rows : (int, int) or None
        Held-out rows ``[i1, n)``.
    scores : dict
        ``rms_percent_of_range``, ``max_percent_of_range`` (fit window) and, with a holdout,
        ``holdout_rms_percent_of_range``, ``holdout_max_percent_of_range``; the inverse
        check ``inverse_rms_percent_of_input_range``, ``inverse_max_percent_of_input_range``
        (NaN when there is no inverse).
    invertible : bool
    u_inverse_V : ndarray or None
        The inverse model's command for the measured y (rows ``i0..n``), V.
    info : dict
        Thresholds rule, alignment, windows in s, noise level, the lag, warnings.
    """

    kind: str
    model: Any
    t_s: np.ndarray = field(repr=False)
    u_V: np.ndarray = field(repr=False)
    y_um: np.ndarray = field(repr=False)
    y_model_um: np.ndarray = field(repr=False)
    fit_rows: tuple[int, int]
    holdout_rows: tuple[int, int] | None
    scores: dict
    invertible: bool
    u_inverse_V: np.ndarray | None = field(repr=False)
    info: dict = field(default_factory=dict)


def parse_thresholds(spec: str | list | tuple | np.ndarray) -> str | np.ndarray:
    """``"auto"`` or thresholds in V from ``"1,2,4"`` or a sequence (checked increasing)."""
    from workbench.hysteresis.play import check_thresholds

    if isinstance(spec, str):
        if spec.strip() == "auto":
            return "auto"
        try:
            values = [float(v) for v in spec.split(",")]
        except ValueError:
            raise ValueError(
                f"thresholds: must be 'auto' or a list of volts like 1,2,4; got {spec!r}"
            ) from None
    else:
        values = list(spec)
    return check_thresholds(np.asarray(values, dtype=float), "thresholds")


def noise_rms_um(y: np.ndarray) -> float:
    """Sensor-noise estimate ``1.4826 MAD(Δ²y) / √6``, µm (module docstring)."""
    d2 = np.diff(np.asarray(y, dtype=float), 2)
    if d2.size == 0:
        return 0.0
    return float(MAD_TO_SIGMA * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def aligned_record(
    df: pd.DataFrame, delay: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(t_s, u_V, y_um, delay): the record with y(k + delay) paired to u(k).

    ``delay`` None: 1 for a workbench acquisition (``attrs["workbench"]["kind"]``), else 0
    (module docstring).
    """
    for c in ("t_s", "u_V", "y_um"):
        if c not in df.columns:
            raise ValueError(f"record: missing column {c!r} (columns: {list(df.columns)})")
    if delay is None:
        kind = (df.attrs.get("workbench") or {}).get("kind")
        delay = 1 if kind == "acquisition" else 0
    elif delay not in (0, 1):
        raise ValueError(f"delay: must be 0 or 1 sample, got {delay!r}")
    t = df["t_s"].to_numpy(dtype=float)
    u = df["u_V"].to_numpy(dtype=float)
    y = df["y_um"].to_numpy(dtype=float)
    if delay:
        t, u, y = t[delay:], u[:-delay], y[delay:]
    return t, u, y, delay


#: ``periodic_start_s``: the Schmitt band around the input's mid level, as a fraction of its range.
CROSSING_BAND = 0.25
#: ``periodic_start_s``: an RMS of u(t) - u(t + T) at or below this fraction of the input
#: range is periodic ...
PERIODIC_TOLERANCE = 0.02
#: ... over windows of T / PERIODIC_WINDOW.
PERIODIC_WINDOW = 20


def input_period_s(t: np.ndarray, u: np.ndarray) -> float:
    """The input's period, s: the median spacing of its upward crossings of the mid level.

    Mid level m = (max u + min u) / 2, range R = max u − min u. An upward crossing counts
    when u goes from at or below m − ``CROSSING_BAND`` R to at or above m + ``CROSSING_BAND`` R
    (a Schmitt trigger, so sensor noise near m does not count); its time is the last sample
    at or below m before that. Needs at least three crossings (two periods).

    Raises
    ------
    ValueError
        ``start_s: ...`` when the input has fewer than three such crossings.
    """
    lo, hi = float(np.min(u)), float(np.max(u))
    mid, band = 0.5 * (lo + hi), CROSSING_BAND * (hi - lo)
    times, armed, below_at = [], False, None
    for k in range(u.size):
        if u[k] <= mid:
            below_at = k
        if u[k] <= mid - band:
            armed = True
        elif armed and u[k] >= mid + band:
            times.append(float(t[below_at]))
            armed = False
    if len(times) < 3:
        raise ValueError(
            f"start_s: 'auto' needs a periodic input with at least two full periods; found "
            f"{max(len(times) - 1, 0)} (upward crossings of {mid:.4g} V from below "
            f"{mid - band:.4g} V to above {mid + band:.4g} V); give --start-s in s"
        )
    return float(np.median(np.diff(times)))


def periodic_start_s(t: np.ndarray, u: np.ndarray) -> float:
    """The ``start_s = "auto"`` rule: one full period after the periodic part of u begins, s.

    - The period T is :func:`input_period_s`.
    - The periodic part begins at t₀, the first sample after the last t whose window
      [t, t + T/``PERIODIC_WINDOW``) has an RMS of u(·) − u(· + T) above
      ``PERIODIC_TOLERANCE`` × (max u − min u) (u(· + T) interpolated; windows inside the
      record; the RMS over a window keeps the input's own noise from counting): from t₀ on,
      the input repeats itself.
    - The fit starts at t₀ + T. The first period after whatever came before (a step, a
      rest) is a start-up transient of the actuator that a rate-independent model cannot
      follow; a full period of the periodic part, which reaches its extremes, also wipes
      out the PI model's memory of what came before, so the fit starts in a state set by
      the periodic input alone.

    The rule reads the input only, never a fit score.

    Raises
    ------
    ValueError
        ``start_s: ...`` when no periodic part with a full period after t₀ is found.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    period = input_period_s(t, u)
    m = t + period <= t[-1]
    d2 = (u[m] - np.interp(t[m] + period, t, u)) ** 2
    w = max(1, int(np.sum(t[m] < t[0] + period / PERIODIC_WINDOW)))
    c = np.concatenate(([0.0], np.cumsum(d2)))
    window_rms = np.sqrt((c[w:] - c[:-w]) / w)  # window starting at each sample
    tol = PERIODIC_TOLERANCE * float(np.ptp(u))
    bad = np.flatnonzero(window_rms > tol)
    t0 = float(t[0]) if bad.size == 0 else float(t[min(int(bad[-1]) + 1, t.size - 1)])
    start = t0 + period
    if start + period > t[-1]:
        raise ValueError(
            f"start_s: 'auto' found the periodic part (period {period:.4g} s) from "
            f"{t0:.6g} s, which leaves less than one period after skipping the first one "
            f"(the record ends at {t[-1]:.6g} s); give --start-s in s"
        )
    return start


def window_rows(t: np.ndarray, start_s: float, holdout_s: float | None) -> tuple[int, int, int]:
    """Rows (i0, i1, n) of the fit window [start_s, holdout_s) and the held-out [holdout_s, end]."""
    n = t.size
    if not np.isfinite(start_s):
        raise ValueError(f"start_s: must be finite, got {start_s}")
    i0 = int(np.searchsorted(t, start_s))
    if holdout_s is None:
        i1 = n
    else:
        if not (np.isfinite(holdout_s) and holdout_s > start_s):
            raise ValueError(f"holdout_s: must be after start_s ({start_s} s), got {holdout_s}")
        i1 = int(np.searchsorted(t, holdout_s))
        if i1 >= n - 1:
            raise ValueError(
                f"holdout_s: {holdout_s} s leaves fewer than 2 held-out samples "
                f"(the record ends at {t[-1]:.6g} s)"
            )
    if i1 - i0 < 10:
        raise ValueError(
            f"start_s: the fit window [{start_s}, {holdout_s if holdout_s is not None else 'end'}) "
            f"holds {i1 - i0} samples; need at least 10 (record {t[0]:.6g}..{t[-1]:.6g} s)"
        )
    return i0, i1, n


def _score(y: np.ndarray, y_model: np.ndarray, rows: tuple[int, int]) -> tuple[float, float]:
    a, b = rows
    return (
        error_percent_of_range(y[a:b], y_model[a:b], "rms"),
        error_percent_of_range(y[a:b], y_model[a:b], "max"),
    )


def _fit_pi_kind(kind, u, y, r, i0, i1, bias, constrained, degree):
    if kind == "pi":
        from workbench.hysteresis.pi_model import pi_output
        from workbench.ident.pi_fit import fit_pi, is_invertible

        fit = fit_pi(u, y, r, "nnls" if constrained else "ls", bias=bias, start=i0, stop=i1)
        return fit.model, pi_output(fit.model, u), is_invertible(fit.model)
    from workbench.hysteresis.asymmetric import asym_pi_output
    from workbench.ident.asym_pi_fit import fit_asymmetric_pi

    fit = fit_asymmetric_pi(
        u,
        y,
        r,
        degree=degree,
        constraint="monotone" if constrained else "none",
        bias=bias,
        start=i0,
        stop=i1,
    )
    return fit.model, asym_pi_output(fit.model, u), fit.invertible


def _inverse_command(kind: str, model, y: np.ndarray) -> np.ndarray:
    if kind == "pi":
        from workbench.hysteresis.inverse import inverse_initial_state, inverse_pi
        from workbench.hysteresis.pi_model import pi_output

        inv = inverse_pi(model, require_nonnegative_weights=False)
        return pi_output(inv, y, inverse_initial_state(model))
    if kind == "asym_pi":
        from workbench.hysteresis.asymmetric import asym_pi_inverse

        return asym_pi_inverse(model, y)
    from scipy.signal import lfilter

    # A(q) y = B(q) u(k - nk): u(k - nk) = (A/B)(q) y, stable when the zeros are inside
    w = lfilter(np.concatenate(([1.0], model.a)), np.asarray(model.b), y)
    return np.concatenate([w[model.nk :], np.full(model.nk, w[-1])])


def lag_output(h: np.ndarray, a: float) -> np.ndarray:
    """y(k) = a y(k−1) + (1 − a) h(k), starting settled at h(0)."""
    from scipy.signal import lfilter

    hh = np.asarray(h, dtype=float)
    return lfilter([1.0 - a], [1.0, -a], hh, zi=[a * hh[0]])[0]


def first_order_lag(h: np.ndarray, y: np.ndarray) -> float:
    """Pole a in [0, 0.9999] of the lag from h to y with the least output error."""
    from scipy.optimize import minimize_scalar

    def cost(a: float) -> float:
        e = y - lag_output(h, a)
        return float(e @ e)

    sol = minimize_scalar(cost, bounds=(0.0, 0.9999), method="bounded", options={"xatol": 1e-6})
    a = float(sol.x)
    return a if cost(a) < cost(0.0) else 0.0


def fit_record(
    df: pd.DataFrame,
    model: str = "pi",
    *,
    start_s: float | str = 0.0,
    holdout_s: float | None = None,
    thresholds: str | list | np.ndarray = "auto",
    bias: bool = True,
    constrained: bool = True,
    degree: int = 2,
    delay: int | None = None,
) -> RecordFit:
    """Fit ``model`` to the record ``df`` by the rules of the module docstring.

    Parameters
    ----------
    df : DataFrame
        ``t_s`` (s), ``u_V`` (V), ``y_um`` (µm); its ``attrs["workbench"]["kind"]`` decides
        the alignment.
    model : {"pi", "asym_pi", "arx"}
        Eq. (1.10) (with optional bias), the asymmetric PI model (degree ``degree``), or the
        ARX model of Eq. (3.1) (na = nb = 2, nk = 1).
    start_s, holdout_s : float
        Fit window ``[start_s, holdout_s)``; scores held out on ``[holdout_s, end]``.
        ``start_s="auto"``: :func:`periodic_start_s` of the record's input.
    thresholds : "auto", "r1,r2,..." or sequence
        Play thresholds, V.
    bias, constrained : bool
        Module docstring.
    degree : int
        Degree of P(u) for ``asym_pi``.
    delay : {0, 1} or None
        Samples from u to the y it is fitted to; None: from the metadata (module docstring).

    Returns
    -------
    RecordFit
    """
    if model not in MODELS:
        raise ValueError(f"model: must be one of {MODELS}, got {model!r}")
    t, u, y, delay = aligned_record(df, delay)
    info: dict = {"alignment_delay_samples": delay, "bias": bool(bias)}
    if isinstance(start_s, str):
        if start_s != "auto":
            raise ValueError(f"start_s: must be a time in s or 'auto', got {start_s!r}")
        start_s = periodic_start_s(t, u)
        info["start_rule"] = (
            f"auto: one period ({input_period_s(t, u):.6g} s) after the periodic part begins"
        )
    else:
        info["start_rule"] = "given"
    i0, i1, n = window_rows(t, float(start_s), holdout_s)
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        if model == "arx":
            from workbench.ident.arx_fit import fit_arx_ls

            dt = float(np.median(np.diff(t)))
            arx = fit_arx_ls(u[i0:i1], y[i0:i1], na=2, nb=2, nk=1, dt_s=dt).model
            fitted, y_model = arx, arx.simulate(u)
            invertible = bool(arx.b[0] != 0 and np.all(np.abs(arx.zeros) < 1.0))
            info["thresholds_rule"] = "none (ARX)"
        else:
            spec = parse_thresholds(thresholds)
            if isinstance(spec, str):
                from workbench.ident.pi_fit import auto_thresholds

                r = auto_thresholds(u[i0:i1])
                info["thresholds_rule"] = (
                    "auto: r_i = i R / (2 (N + 1)), N = 16, R = ptp(u) of the fit window"
                )
            else:
                r = spec
                info["thresholds_rule"] = "given"
            fitted, y_model, invertible = _fit_pi_kind(
                model, u, y, r, i0, i1, bias, constrained, degree
            )
            info["lag_pole"] = first_order_lag(y_model[i0:i1], y[i0:i1])
        u_inv = _inverse_command(model, fitted, y)[i0:] if invertible else None
    caught = [str(w.message) for w in seen]
    for msg in caught:  # pass the warnings on to the caller
        warnings.warn(msg, stacklevel=2)
    rms, mx = _score(y, y_model, (i0, i1))
    scores = {"rms_percent_of_range": rms, "max_percent_of_range": mx}
    holdout = (i1, n) if holdout_s is not None else None
    if holdout is not None:
        h_rms, h_max = _score(y, y_model, holdout)
        scores |= {"holdout_rms_percent_of_range": h_rms, "holdout_max_percent_of_range": h_max}
    if u_inv is not None:
        u_scored = u[i0:]
        rng = float(np.ptp(u_scored)) or 1.0
        e = u_inv - u_scored
        scores["inverse_rms_percent_of_input_range"] = 100.0 * float(np.sqrt(np.mean(e * e))) / rng
        scores["inverse_max_percent_of_input_range"] = 100.0 * float(np.max(np.abs(e))) / rng
    else:
        scores["inverse_rms_percent_of_input_range"] = float("nan")
        scores["inverse_max_percent_of_input_range"] = float("nan")
    info |= {
        "fit_window_s": [float(t[i0]), float(t[i1 - 1])],
        "holdout_window_s": [float(t[i1]), float(t[-1])] if holdout else None,
        "dt_s": float(np.median(np.diff(t))),
        "noise_rms_um": noise_rms_um(y),
        "warnings": caught,
    }
    return RecordFit(
        kind=model,
        model=fitted,
        t_s=t,
        u_V=u,
        y_um=y,
        y_model_um=y_model,
        fit_rows=(i0, i1),
        holdout_rows=holdout,
        scores=scores,
        invertible=invertible,
        u_inverse_V=u_inv,
        info=info,
    )


def model_frame(fit: RecordFit) -> pd.DataFrame:
    """The fitted model as a table with its scalars in ``attrs["meta"]`` (units in names)."""
    m = fit.model
    if fit.kind == "arx":
        df = pd.DataFrame({"coefficient": ["a1", "a2", "b1", "b2"], "value": [*m.a, *m.b]})
        df.attrs["units"] = {"value": "-"}
        df.attrs["meta"] = {"kind": "arx", "nk": int(m.nk), "dt_s": float(m.dt_s)}
        return df
    df = pd.DataFrame(
        {
            "i": np.arange(1, m.n_operators + 1),
            "r_V": np.array(m.thresholds),
            "mu": np.array(m.weights),
        }
    )
    df.attrs["units"] = {"r_V": "V", "mu": "um/V"}
    meta: dict = {"kind": fit.kind, "bias_um": float(m.bias)}
    if fit.kind == "pi":
        meta["A_um_per_V"] = float(m.A)
    else:
        meta["poly"] = [float(c) for c in m.poly]
        meta["u_range_V"] = list(m.u_range_V)
    df.attrs["meta"] = meta
    return df


def model_from_frame(df: pd.DataFrame):
    """Rebuild the model written by :func:`model_frame` (from ``attrs["meta"]``)."""
    meta = df.attrs.get("meta") or {}
    kind = meta.get("kind")
    if kind == "pi":
        from workbench.hysteresis.pi_model import PIModel

        return PIModel(
            df["r_V"].to_numpy(),
            df["mu"].to_numpy(),
            float(meta["A_um_per_V"]),
            float(meta["bias_um"]),
        )
    if kind == "asym_pi":
        from workbench.hysteresis.asymmetric import AsymmetricPIModel

        return AsymmetricPIModel(
            df["r_V"].to_numpy(),
            df["mu"].to_numpy(),
            np.array(meta["poly"]),
            bias=float(meta["bias_um"]),
            u_range_V=tuple(meta["u_range_V"]),
        )
    raise ValueError(f"model: a 'pi' or 'asym_pi' model table is needed, got kind {kind!r}")


def summary_frame(fit: RecordFit) -> pd.DataFrame:
    """One row: the model kind, invertibility, every score and the windows."""
    row = {"model": fit.kind, "invertible": bool(fit.invertible)} | {
        k: float(v) for k, v in fit.scores.items()
    }
    row |= {
        "fit_start_s": fit.info["fit_window_s"][0],
        "fit_end_s": fit.info["fit_window_s"][1],
        "noise_rms_um": fit.info["noise_rms_um"],
        "n_fit": fit.fit_rows[1] - fit.fit_rows[0],
        "n_holdout": 0 if fit.holdout_rows is None else fit.holdout_rows[1] - fit.holdout_rows[0],
    }
    df = pd.DataFrame([row])
    df.attrs["units"] = {k: "%" for k in fit.scores} | {
        "fit_start_s": "s",
        "fit_end_s": "s",
        "noise_rms_um": "um",
    }
    df.attrs["meta"] = {
        k: v for k, v in fit.info.items() if k not in ("fit_window_s",) and v is not None
    }
    return df


def trace_frame(fit: RecordFit) -> pd.DataFrame:
    """The aligned record with the model output, error and window labels."""
    n = fit.t_s.size
    i0, i1 = fit.fit_rows
    window = np.full(n, "before", dtype=object)
    window[i0:i1] = "fit"
    window[i1:] = "holdout" if fit.holdout_rows is not None else "after"
    u_inv = np.full(n, np.nan)
    if fit.u_inverse_V is not None:
        u_inv[i0:] = fit.u_inverse_V
    df = pd.DataFrame(
        {
            "t_s": fit.t_s,
            "u_V": fit.u_V,
            "y_um": fit.y_um,
            "y_model_um": fit.y_model_um,
            "e_um": fit.y_um - fit.y_model_um,
            "u_inverse_V": u_inv,
            "window": window.astype(str),
        }
    )
    df.attrs["units"] = {
        "t_s": "s",
        "u_V": "V",
        "y_um": "um",
        "y_model_um": "um",
        "e_um": "um",
        "u_inverse_V": "V",
        "window": "-",
    }
    return df


def rig_spec(fit: RecordFit, limits: dict, source: str = "", dt_s: float | None = None) -> dict:
    """A ``kind = "model"`` rig description of the fitted plant (see
    :func:`workbench.rigs.model_rig.rig_from_toml`): hysteresis, first-order lag, noise.

    ``dt_s`` (default the record's period): the rig's sample period; the lag keeps its time
    constant (:func:`workbench.rigs.model_rig.resample_pole`).
    """
    from workbench.rigs.model_rig import resample_pole
    from workbench.validation import check_positive

    if fit.kind == "arx":
        raise ValueError("model: a rig needs a hysteresis model (pi or asym_pi), not arx")
    dt = fit.info["dt_s"] if dt_s is None else check_positive(dt_s, "rig_dt_s")
    pole = resample_pole(float(fit.info["lag_pole"]), fit.info["dt_s"], dt)
    m = fit.model
    hyst: dict = {
        "type": fit.kind,
        "thresholds_V": [float(v) for v in m.thresholds],
        "weights_um_per_V": [float(v) for v in m.weights],
        "bias_um": float(m.bias),
    }
    if fit.kind == "pi":
        hyst["A_um_per_V"] = float(m.A)
    else:
        hyst["poly"] = [float(c) for c in m.poly]
        hyst["u_range_V"] = [float(v) for v in m.u_range_V]
    return {
        "kind": "model",
        "name": f"twin of {source}" if source else "model twin",
        "dt_s": dt,
        "hysteresis": hyst,
        "dynamics": {"type": "first_order_lag", "pole": pole},
        "noise": {"sensor_rms_um": float(fit.info["noise_rms_um"])},
        "limits": {k: float(v) for k, v in limits.items()},
    }


__all__ = [
    "MODELS",
    "RecordFit",
    "aligned_record",
    "first_order_lag",
    "fit_record",
    "model_frame",
    "model_from_frame",
    "noise_rms_um",
    "parse_thresholds",
    "rig_spec",
    "summary_frame",
    "trace_frame",
    "window_rows",
]
