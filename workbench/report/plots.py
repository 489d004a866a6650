"""One plotting function per figure kind (matplotlib, Agg backend), registered in :data:`PLOTS`.

Every function takes a figure's :class:`~workbench.report.figure_specs.FigureSpec` and its
DataFrame, and returns the matplotlib figure with the axes
that get a grid and a legend. :func:`draw` checks the kind's columns, calls the function,
finishes the axes and lays the column of axes out
(:func:`workbench.report.figure_layout.place_column`: no layout engine, so the figure is drawn
once when saved); :mod:`workbench.report.render` saves the result.

Inputs are DataFrames with the documented columns (docs/CONTRACTS.md):

- trial traces: ``t_s`` [s], ``yd_um``, ``y_um``, ``e_um`` [µm], ``u_V`` [V rel. the 30 V
  offset], ``compute_ns`` [ns], ``est_*``;
- identification frames: ``t_s``, ``u_V``, ``y_um`` (measured) and ``y_model_um`` or
  ``y_<model>_um`` columns;
- simulations: the Fig. 5.1 loop with ``u``/``y`` (or ``u_V``/``y_um``); the §5.4 MRAC
  simulation, a trace with ``t_s, e_um, u_V``.

Every figure is titled "Fig. N — <thesis caption>", with a subtitle saying what this run
plots; axes carry units.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from workbench.controllers.ampc import ESTIMATE_UNITS as AMPC_ESTIMATE_UNITS  # noqa: E402
from workbench.controllers.mrac import ESTIMATE_UNITS as MRAC_ESTIMATE_UNITS  # noqa: E402
from workbench.reference.catalogue import REFERENCES  # noqa: E402
from workbench.report.figure_layout import place_column  # noqa: E402
from workbench.report.figure_specs import FigureSpec  # noqa: E402
from workbench.report.png import PNG_COMPRESS_LEVEL  # noqa: E402
from workbench.report.vocabulary import reference_label, variant_label  # noqa: E402
from workbench.trace.columns import model_columns  # noqa: E402

_EST_LABELS = {
    "alpha": r"$\hat\alpha$",
    "beta": r"$\hat\beta$",
    "gamma": r"$\hat\gamma$",
    "a1": r"$\hat a_1$",
    "a2": r"$\hat a_2$",
    "b1": r"$\hat b_1$",
    "b2": r"$\hat b_2$",
}

#: The parameter estimates of Figs. 4.11-4.26 (AMPC, ARX θ̂ of Eq. 4.10) and 5.5-5.18 (MRAC,
#: Eq. 5.10); other ``est_*`` diagnostics (prediction error, u_x, saturation) are left to the
#: rerun recording.
ESTIMATED_PARAMETERS: tuple[str, ...] = ("a1", "a2", "b1", "b2", "alpha", "beta", "gamma")

#: Legend names of the identify stage's model columns ``y_<model>_um`` (ERRATA 2, 3).
_MODEL_LABELS = {
    "least_squares": "ARX, least squares (Eq. 3.5)",
    "output_error": "ARX, output-error refined (ERRATA 3)",
    "thesis_table_3_1_a2_minus": "Table 3.1 with a₂ = −0.01666 (§4.2.2)",
    "thesis_table_3_1_a2_plus": "Table 3.1 as printed, a₂ = +0.01666",
}

#: Colours of model outputs (measured data are always tab:blue).
_MODEL_COLOURS = ("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:olive")

#: Units of the estimates: ARX (Eq. 4.10, y in µm, u in V) and pseudo Bouc-Wen (Eq. 5.10),
#: as the controllers derive them, written for an axis label.
_EST_UNITS = {
    k: v.replace("um", "µm").replace("*", "·").replace("-", "–")
    for k, v in {**AMPC_ESTIMATE_UNITS, **MRAC_ESTIMATE_UNITS}.items()
}

#: Length of the zoomed window when a reference is not in the catalogue, s.
_DEFAULT_ZOOM_S = 1.0


# --------------------------------------------------------------------------- helpers
def _require(df: pd.DataFrame, cols: tuple[str, ...], name: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{name}: must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing columns {missing}")
    if len(df) == 0:
        raise ValueError(f"{name}: has no rows")


def _col(df: pd.DataFrame, c: str) -> np.ndarray:
    return np.asarray(df[c], dtype=np.float64)


def _where(spec: FigureSpec) -> str:
    return f"{spec.source} (Fig. {spec.number})"


#: Resolution of the registry figures, dots per inch (10 in wide: 1200 px). The figures are
#: made at it (so the layout measures the text that is drawn) and saved at it.
FIGURE_DPI = 120

#: The figure title of every figure :func:`_new_figure` made, for its layout.
_TITLES: weakref.WeakKeyDictionary[Figure, Text] = weakref.WeakKeyDictionary()


def _new_figure(spec: FigureSpec, subtitle: str, nrows: int = 1, height: float = 4.2):
    fig, axes = plt.subplots(
        nrows,
        1,
        figsize=(10.0, height if nrows == 1 else 2.6 * nrows + 1.0),
        dpi=FIGURE_DPI,
        squeeze=False,
    )
    _TITLES[fig] = fig.suptitle(spec.title, fontsize=11.5, fontweight="bold")
    _axes_title(axes[0, 0], subtitle)
    return fig, [a[0] for a in axes]


def _axes_title(ax, text: str) -> None:
    """The grey title above ``ax``, at its top (``y`` given: matplotlib does not move it
    up at every draw for ticks on top, which these axes have not)."""
    ax.set_title(text, fontsize=9, color="0.25", y=1.0)


def _finish(axes) -> None:
    for ax in axes:
        ax.grid(True, alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            # Outside the axes, to the right: dense traces leave no free corner.
            # Further right when a secondary (%) axis holds the right-hand side.
            x0 = 1.12 if getattr(ax, "_wb_percent_axis", False) else 1.01
            ax.legend(loc="upper left", bbox_to_anchor=(x0, 1.0), fontsize=8.5, frameon=False)


def _trial_subtitle(spec: FigureSpec) -> str:
    c = variant_label(spec.controller or "")
    r = reference_label(spec.reference or "")
    return f"this run: {c}, reference {spec.reference} ({r})"


def _percent_axis(ax, df: pd.DataFrame) -> None:
    """Right-hand axis in % of the reference amplitude max|y_d| (Table 6.1's unit)."""
    if "yd_um" not in df.columns:
        return
    amp = float(np.nanmax(np.abs(_col(df, "yd_um"))))
    if not np.isfinite(amp) or amp <= 0:
        return
    sec = ax.secondary_yaxis(
        "right", functions=(lambda e: 100.0 * e / amp, lambda p: p * amp / 100.0)
    )
    sec.set_ylabel(f"% of amplitude ({amp:.3g} µm)")
    ax._wb_percent_axis = True


def _steady_window(t: np.ndarray, reference: str | None) -> tuple[float, float]:
    r = REFERENCES.get(reference or "")
    w = r.zoom_window_s if r is not None else _DEFAULT_ZOOM_S
    return max(float(t[0]), float(t[-1]) - w), float(t[-1])


# --------------------------------------------------------------------------- identification
def _models(spec: FigureSpec, df: pd.DataFrame):
    """The model columns of an identification frame, the figure and its axis, and a
    function naming each model in the legend."""
    models = model_columns(df)
    if not models:
        raise ValueError(f"{_where(spec)}: missing columns ['y_model_um'] (or y_<model>_um)")
    what = "PI model" if spec.source == "ident:pi" else "identified ARX model"
    if len(models) > 1:
        what = f"{len(models)} models"
    fig, (ax,) = _new_figure(spec, f"this run: measured vs {what}")

    def name(m: str) -> str:
        if m == "model":
            return what
        return _MODEL_LABELS.get(m, m.replace("_", " "))

    return models, fig, ax, name


def plot_ident_output(spec: FigureSpec, df: pd.DataFrame):
    """Measured output and every model's output against time (Figs. 2.1, 3.2)."""
    models, fig, ax, name = _models(spec, df)
    t, y = _col(df, "t_s"), _col(df, "y_um")
    ax.plot(t, y, lw=1.3, color="tab:blue", label="measured output y")
    for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
        ax.plot(t, _col(df, c), lw=1.0, ls="--", color=col, label=f"{name(m)} output")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("displacement y (µm)")
    return fig, [ax]


def _ident_error(spec: FigureSpec, df: pd.DataFrame, x_col: str):
    models, fig, ax, name = _models(spec, df)
    y, x = _col(df, "y_um"), _col(df, x_col)
    single = len(models) == 1
    for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
        colour = "tab:red" if single else col
        lab = "measured − model" if single else f"measured − {name(m)}"
        ax.plot(x, y - _col(df, c), lw=0.8, color=colour, label=lab)
    ax.axhline(0.0, color="0.4", lw=0.7)
    ax.set_xlabel("time t (s)" if x_col == "t_s" else "input u (V, rel. 30 V offset)")
    ax.set_ylabel("error y − y_model (µm)")
    return fig, [ax]


def plot_ident_error(spec: FigureSpec, df: pd.DataFrame):
    """Measured minus model output against time (Fig. 2.2)."""
    return _ident_error(spec, df, "t_s")


def plot_ident_error_vs_input(spec: FigureSpec, df: pd.DataFrame):
    """Measured minus model output against the input (Fig. 2.3)."""
    return _ident_error(spec, df, "u_V")


def plot_ident_loop(spec: FigureSpec, df: pd.DataFrame):
    """Measured and model hysteresis loops, y against u (Fig. 2.4)."""
    models, fig, ax, name = _models(spec, df)
    u, y = _col(df, "u_V"), _col(df, "y_um")
    ax.plot(u, y, lw=1.4, color="tab:blue", label="measured")
    for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
        ax.plot(u, _col(df, c), lw=1.0, ls="--", color=col, label=name(m))
    ax.set_xlabel("input u (V, rel. 30 V offset)")
    ax.set_ylabel("displacement y (µm)")
    return fig, [ax]


def plot_ident_io(spec: FigureSpec, df: pd.DataFrame):
    """The identification excitation and the response, two panels (Fig. 3.1)."""
    fig, (a1, a2) = _new_figure(spec, "this run: identification excitation and response", 2)
    t = _col(df, "t_s")
    a1.plot(t, _col(df, "u_V"), color="tab:green", lw=1.0, label="input u")
    a1.set_ylabel("input u (V)")
    a2.plot(t, _col(df, "y_um"), color="tab:blue", lw=1.0, label="measured output y")
    a2.set_ylabel("displacement y (µm)")
    a2.set_xlabel("time t (s)")
    return fig, [a1, a2]


def plot_measured_loop(spec: FigureSpec, df: pd.DataFrame):
    """The rig's measured loop (Fig. 5.2)."""
    fig, (ax,) = _new_figure(spec, "this run: the rig's measured loop (PI identification run)")
    ax.plot(_col(df, "u_V"), _col(df, "y_um"), lw=1.0, label="measured")
    ax.set_xlabel("input u (V, rel. 30 V offset)")
    ax.set_ylabel("displacement y (µm)")
    return fig, [ax]


# --------------------------------------------------------------------------- simulations
def plot_model_loop(spec: FigureSpec, df: pd.DataFrame):
    """The pseudo Bouc-Wen model's loop, Eq. (5.10) (Fig. 5.1)."""
    if {"u", "y"} <= set(df.columns):
        u, y, xl, yl = _col(df, "u"), _col(df, "y"), "input u", "output y"
    else:
        _require(df, ("u_V", "y_um"), _where(spec))
        u, y = _col(df, "u_V"), _col(df, "y_um")
        xl, yl = "input u (V)", "output y (µm)"
    fig, (ax,) = _new_figure(spec, "this run: pseudo Bouc-Wen model, Eq. (5.10)")
    ax.plot(u, y, lw=1.0, label="model (5.10)")
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    return fig, [ax]


def plot_sim_error_input(spec: FigureSpec, df: pd.DataFrame):
    """The §5.4 MRAC simulation: tracking error and input, two panels (Fig. 5.3)."""
    fig, (a1, a2) = _new_figure(spec, "this run: MRAC on the model (5.10), §5.4", 2)
    t = _col(df, "t_s")
    a1.plot(t, _col(df, "e_um"), color="tab:red", lw=0.9, label="tracking error e")
    a1.axhline(0.0, color="0.4", lw=0.7)
    a1.set_ylabel("error e (µm)")
    _percent_axis(a1, df)
    a2.plot(t, _col(df, "u_V"), color="tab:green", lw=0.9, label="controller input u")
    a2.set_ylabel("input u (V)")
    a2.set_xlabel("time t (s)")
    return fig, [a1, a2]


def plot_lyapunov(spec: FigureSpec, df: pd.DataFrame):
    """L(k) of Eq. (5.25) for both projections of the §5.4 run; the steps where L grew by more
    than rounding (1e-12 of L(0)) are marked (the bound (5.26) says it may not)."""
    fig, (ax,) = _new_figure(spec, "this run: MRAC on the model (5.10), §5.4")
    t = _col(df, "t_s")
    for col, colour, name in (
        ("lyapunov_thesis", "tab:red", "printed projection (5.24b)"),
        ("lyapunov_orthogonal", "tab:blue", "orthogonal projection (Lemma 1)"),
    ):
        L = _col(df, col)
        grew = np.r_[False, np.diff(L) > 1e-12 * L[0]]
        ax.plot(t, L, color=colour, lw=1.0, label=f"{name}: L grew at {int(grew.sum())} steps")
        ax.plot(t[grew], L[grew], "x", ms=3, color=colour)
    ax.set_yscale("log")
    ax.set_ylabel("L(k) = α̃² + β̃² + γ̃² (Eq. 5.25, mixed units)")
    ax.set_xlabel("time t (s)")
    return fig, [ax]


# --------------------------------------------------------------------------- trials
#: Reference frequency from which the input and error figures get a zoom panel, Hz: at the
#: 10 Hz and 30 Hz references the start-up transient sets the full trial's scale.
ZOOM_FROM_HZ = 10.0


def zooms_input_and_error(reference: str | None) -> bool:
    """True for a single-frequency reference at :data:`ZOOM_FROM_HZ` or above (y_d2, y_d3)."""
    r = REFERENCES.get(reference or "")
    return r is not None and len(r.frequencies_hz) == 1 and r.frequencies_hz[0] >= ZOOM_FROM_HZ


def _trial_axes(spec: FigureSpec, t: np.ndarray):
    """The figure and axes of an input or error figure: one panel, or the full trial and a
    zoom on the reference's last window (:func:`zooms_input_and_error`); and that window."""
    lo, hi = _steady_window(t, spec.reference)
    zoom = zooms_input_and_error(spec.reference) and (hi - lo) < 0.5 * (float(t[-1]) - float(t[0]))
    fig, axes = _new_figure(spec, _trial_subtitle(spec), 2 if zoom else 1)
    if zoom:
        _axes_title(axes[1], f"zoom: last {hi - lo:.3g} s")
    return fig, axes, (lo, hi)


def plot_input(spec: FigureSpec, df: pd.DataFrame):
    """A trial's control input, clipped samples marked; a zoom on the last window at 10 and
    30 Hz."""
    t, u = _col(df, "t_s"), _col(df, "u_V")
    fig, axes, (lo, hi) = _trial_axes(spec, t)
    clipped = np.asarray(df["clipped"], dtype=bool) if "clipped" in df.columns else None
    for i, ax in enumerate(axes):
        m = (t >= lo) & (t <= hi) if i else np.ones(t.shape, dtype=bool)
        ax.plot(t[m], u[m], color="tab:green", lw=0.8 if not i else 1.0, label="control input u")
        if clipped is not None and np.any(clipped & m):
            c = clipped & m
            ax.plot(t[c], u[c], "x", ms=3, color="tab:red", label="drive clipped")
        ax.set_ylabel("input u (V, rel. 30 V offset)")
    axes[-1].set_xlabel("time t (s)")
    return fig, axes


def plot_error(spec: FigureSpec, df: pd.DataFrame):
    """A trial's tracking error, with a % of amplitude axis; a zoom on the last window at 10
    and 30 Hz."""
    t, e = _col(df, "t_s"), _col(df, "e_um")
    fig, axes, (lo, hi) = _trial_axes(spec, t)
    for i, ax in enumerate(axes):
        m = (t >= lo) & (t <= hi) if i else np.ones(t.shape, dtype=bool)
        ax.plot(t[m], e[m], color="tab:red", lw=0.7 if not i else 1.0,
                label="tracking error e = y_d − y")  # fmt: skip
        ax.axhline(0.0, color="0.4", lw=0.7)
        ax.set_ylabel("error e (µm)")
        _percent_axis(ax, df)
    axes[-1].set_xlabel("time t (s)")
    return fig, axes


def plot_tracking(spec: FigureSpec, df: pd.DataFrame):
    """Reference and measured output, with a zoom on the reference's last window."""
    t = _col(df, "t_s")
    lo, hi = _steady_window(t, spec.reference)
    zoom = (hi - lo) < 0.5 * (float(t[-1]) - float(t[0]))
    fig, axes = _new_figure(spec, _trial_subtitle(spec), 2 if zoom else 1)
    a1 = axes[0]
    yd, y = _col(df, "yd_um"), _col(df, "y_um")
    a1.plot(t, yd, color="0.35", lw=1.2, label="reference y_d")
    a1.plot(t, y, color="tab:blue", lw=0.8, ls="--", label="measured y")
    a1.set_ylabel("displacement (µm)")
    if not zoom:
        a1.set_xlabel("time t (s)")
        return fig, axes
    a2 = axes[1]
    m = (t >= lo) & (t <= hi)
    a2.plot(t[m], yd[m], color="0.35", lw=1.4, label="reference y_d")
    a2.plot(t[m], y[m], color="tab:blue", lw=1.0, ls="--", label="measured y")
    _axes_title(a2, f"zoom: last {hi - lo:.3g} s")
    a2.set_ylabel("displacement (µm)")
    a2.set_xlabel("time t (s)")
    return fig, [a1, a2]


def plot_estimates(spec: FigureSpec, df: pd.DataFrame):
    """A trial's parameter estimates, one panel each.

    ``est_*`` holds every per-step diagnostic; the figure shows the parameter estimates
    (:data:`ESTIMATED_PARAMETERS`) and skips columns that are NaN throughout (the trials
    artifact carries every controller's ``est_*`` columns).
    """
    t = _col(df, "t_s")
    live = [c for c in df.columns if str(c).startswith("est_") and np.isfinite(_col(df, c)).any()]
    est = [c for c in live if str(c)[4:] in ESTIMATED_PARAMETERS] or live
    if not est:
        raise ValueError(f"trial (Fig. {spec.number}): no est_* columns to plot")
    fig, axes = _new_figure(spec, _trial_subtitle(spec), len(est))
    rejected = _col(df, "est_degenerate") == 1.0 if "est_degenerate" in df.columns else None
    for ax, c in zip(axes, est, strict=True):
        short = str(c)[4:]
        ax.plot(t, _col(df, c), lw=1.0, label=f"estimate {_EST_LABELS.get(short, short)}")
        ax.set_ylabel(f"{_EST_LABELS.get(short, short)} ({_EST_UNITS.get(short, '–')})")
        if rejected is not None and rejected.any():  # AMPC: the estimate rejected, model held
            band = {"color": "tab:red", "alpha": 0.15, "lw": 0, "label": "estimate rejected"}
            ax.fill_between(t, 0, 1, where=rejected, transform=ax.get_xaxis_transform(), **band)
    axes[-1].set_xlabel("time t (s)")
    return fig, axes


def plot_compute(spec: FigureSpec, df: pd.DataFrame):
    """A trial's per-step compute time with its median and 99th percentile."""
    t = _col(df, "t_s")
    us = _col(df, "compute_ns") / 1000.0
    fig, (ax,) = _new_figure(spec, _trial_subtitle(spec))
    ax.plot(t, us, ".", ms=1.5, color="tab:brown", label="per-step compute time")
    med, p99 = float(np.median(us)), float(np.percentile(us, 99))
    ax.axhline(med, color="k", lw=1.0, label=f"median {med:.3g} µs (mean {us.mean():.3g} µs)")
    ax.axhline(p99, color="tab:red", lw=0.8, ls=":", label=f"99th percentile {p99:.3g} µs")
    top = max(p99 * 3.0, med * 2.0)
    if float(us.max()) > top:
        ax.set_ylim(0.0, top)
        _axes_title(ax, ax.get_title() + f"\n(axis cut at {top:.3g} µs; max {us.max():.3g} µs)")
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("compute time (µs)")
    return fig, [ax]


# --------------------------------------------------------------------------- registry
PlotFn = Callable[[FigureSpec, pd.DataFrame], tuple[Figure, list]]


@dataclass(frozen=True)
class Plot:
    """A figure kind: the columns its data must have and the function that draws it.

    Identification kinds also need ``y_model_um`` or ``y_<model>_um`` columns and the model
    loop ``u``/``y`` or ``u_V``/``y_um``: their functions check those.
    """

    columns: tuple[str, ...]
    draw: PlotFn
    #: Every column the function may read (``"est_*"``: every column of that prefix), for
    #: the trial kinds, whose frames are long and wide; None: any column (the small frames).
    reads: tuple[str, ...] | None = None

    def read_columns(self, columns) -> list[str]:
        """Those of ``columns`` (in their order) the function may read."""
        if self.reads is None:
            return list(columns)
        exact = {c for c in self.reads if not c.endswith("*")}
        prefixes = tuple(c[:-1] for c in self.reads if c.endswith("*"))
        return [c for c in columns if c in exact or (prefixes and str(c).startswith(prefixes))]


#: Every figure kind of :data:`~workbench.report.figure_specs.REPORT_FIGURES`.
def plot_learning_convergence(spec: FigureSpec, df: pd.DataFrame):
    """Max steady-state error against iteration per reference, log scale, with each
    reference's sensor floor dashed (beyond the thesis, issue 13)."""
    fig, (ax,) = _new_figure(spec, "this run: learning stage, learning_convergence")
    for i, (ref, g) in enumerate(df.groupby("reference", sort=False)):
        color = f"C{i}"
        g = g.sort_values("iteration")
        ax.semilogy(
            _col(g, "iteration"),
            _col(g, "max_error_percent"),
            "o-",
            color=color,
            lw=1.2,
            ms=3.5,
            label=f"{ref} ({reference_label(str(ref))})",
        )
        ax.axhline(float(g["sensor_floor_percent"].iloc[0]), color=color, ls="--", lw=0.8)
    ax.plot([], [], "k--", lw=0.8, label="sensor floor (noise and quantisation)")
    ax.set_xlabel("iteration j (-)")
    ax.set_ylabel("max steady-state error (% of 10 µm)")
    return fig, [ax]


PLOTS: dict[str, Plot] = {
    "ident_output": Plot(("t_s", "y_um"), plot_ident_output),
    "ident_error": Plot(("t_s", "y_um"), plot_ident_error),
    "ident_error_vs_input": Plot(("u_V", "y_um"), plot_ident_error_vs_input),
    "ident_loop": Plot(("u_V", "y_um"), plot_ident_loop),
    "ident_io": Plot(("t_s", "u_V", "y_um"), plot_ident_io),
    "measured_loop": Plot(("u_V", "y_um"), plot_measured_loop),
    "model_loop": Plot((), plot_model_loop),
    "sim_error_input": Plot(("t_s", "e_um", "u_V"), plot_sim_error_input),
    "lyapunov": Plot(("t_s", "lyapunov_thesis", "lyapunov_orthogonal"), plot_lyapunov),
    "input": Plot(("t_s", "u_V"), plot_input, ("t_s", "u_V", "clipped")),
    "error": Plot(("t_s", "e_um"), plot_error, ("t_s", "e_um", "yd_um")),
    "tracking": Plot(("t_s", "yd_um", "y_um"), plot_tracking, ("t_s", "yd_um", "y_um")),
    "estimates": Plot(("t_s",), plot_estimates, ("t_s", "est_*")),
    "compute": Plot(("t_s", "compute_ns"), plot_compute, ("t_s", "compute_ns")),
    "learning_convergence": Plot(
        ("reference", "iteration", "max_error_percent", "sensor_floor_percent"),
        plot_learning_convergence,
    ),
}


def drawn_frame(spec: FigureSpec, df: pd.DataFrame) -> pd.DataFrame:
    """The columns of ``df`` that figure ``spec`` may read (shared with ``df``, not copied):
    what is sent to the worker that draws it, and what its cache key hashes."""
    plot = PLOTS.get(spec.kind)
    if plot is None or plot.reads is None:
        return df
    return df[plot.read_columns(df.columns)]


def draw(spec: FigureSpec, df: pd.DataFrame) -> Figure:
    """Draw figure ``spec`` from ``df``: the finished matplotlib figure (the caller saves and
    closes it)."""
    plot = PLOTS.get(spec.kind)
    if plot is None:
        raise ValueError(f"kind: unknown plot kind {spec.kind!r}")
    _require(df, plot.columns, _where(spec))
    fig, axes = plot.draw(spec, df)
    _finish(axes)
    place_column(fig, fig.axes, _TITLES.get(fig))
    return fig


__all__ = [
    "ESTIMATED_PARAMETERS",
    "FIGURE_DPI",
    "PLOTS",
    "Plot",
    "draw",
    "drawn_frame",
    "savefig_options",
]


def savefig_options(fmt: str, png_dpi: int) -> dict:
    """``savefig`` keyword arguments for format ``fmt``: PNG at ``png_dpi`` and
    :data:`~workbench.report.png.PNG_COMPRESS_LEVEL` (the same pixels as zlib's default
    level, faster); vector formats as matplotlib writes them."""
    if fmt == "png":
        return {"dpi": png_dpi, "pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}}
    return {}


def save_figure_files(
    fig: Figure, fig_dir: Path, stem: str, formats: tuple[str, ...], png_dpi: int
) -> list[Path]:
    """Write ``fig`` as ``fig_dir/stem.<format>`` for every format (PNG at ``png_dpi``), each
    written aside and renamed into place (a failure leaves no partial file), then close it.
    For the report's section figures drawn outside the figure registry (the conclusion map,
    the Monte-Carlo distributions)."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    try:
        for f in formats:
            path = fig_dir / f"{stem}.{f}"
            tmp = fig_dir / f".{stem}.{f}.tmp"
            try:
                fig.savefig(tmp, format=f, **savefig_options(f, png_dpi))
                tmp.replace(path)
            finally:
                tmp.unlink(missing_ok=True)
            paths.append(path)
    finally:
        plt.close(fig)
    return paths
