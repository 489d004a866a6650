"""The thesis's figures, regenerated from a run's artifacts (matplotlib, Agg backend).

A data-driven registry, :data:`FIGURES`, maps every thesis figure number that shows data
(Figs. 2.1-2.4, 2.6-2.13, 3.1-3.2, 3.4-3.11, 4.2-4.37, 5.1-5.20; the block diagrams 1.x, 2.5,
3.3 and 4.1 are not data) to a :class:`FigureSpec`: what kind of plot, which data set, which
controller and reference, and the thesis's caption. One plotting function per *kind* draws
them; one function per thesis *family* (chapter section) writes its figures.

Inputs are DataFrames with the documented columns (docs/CONTRACTS.md):

- trial traces: ``t_s`` [s], ``yd_um``, ``y_um``, ``e_um`` [µm], ``u_V`` [V rel. the 30 V
  offset], ``compute_ns`` [ns], ``est_*``;
- identification frames (``identification["pi"]`` and ``["arx"]``): ``t_s``, ``u_V``,
  ``y_um`` (measured), ``y_model_um``;
- simulations: ``simulations["bouc_wen_loop"]`` with ``u``/``y`` (or ``u_V``/``y_um``) for
  Fig. 5.1; ``simulations["mrac_simulation"]``, a trace with ``t_s, e_um, u_V`` for Fig. 5.3.

Every figure is titled "Fig. N — <thesis caption>", with a subtitle saying what this run
plots; axes carry units.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

#: References of §2.4 and their labels.
REFERENCE_LABELS: dict[str, str] = {
    "yd1": "1 Hz",
    "yd2": "10 Hz",
    "yd3": "30 Hz",
    "yd4": "multiple frequencies",
}
#: Controller keys the registry uses, and how they are named in titles.
CONTROLLER_LABELS: dict[str, str] = {
    "feedforward": "feedforward (inverse PI)",
    "pi": "PI control",
    "mpc": "MPC (N_p = 3)",
    "ampc_np3": "AMPC (N_p = 3)",
    "ampc_np5": "AMPC (N_p = 5)",
    "mrac": "MRAC",
}
#: Length of the zoomed window (s) at the end of each reference, for the tracking panels.
ZOOM_WINDOW_S: dict[str, float] = {"yd1": 2.0, "yd2": 0.3, "yd3": 0.1, "yd4": 1.0}

#: Plot kinds and the columns each needs.
KIND_COLUMNS: dict[str, tuple[str, ...]] = {
    # ident kinds also need y_model_um or y_<model>_um columns (checked in the plotter)
    "ident_output": ("t_s", "y_um"),
    "ident_error": ("t_s", "y_um"),
    "ident_error_vs_input": ("u_V", "y_um"),
    "ident_loop": ("u_V", "y_um"),
    "ident_io": ("t_s", "u_V", "y_um"),
    "measured_loop": ("u_V", "y_um"),
    "model_loop": (),  # u/y or u_V/y_um, checked in the plotter
    "sim_error_input": ("t_s", "e_um", "u_V"),
    "input": ("t_s", "u_V"),
    "error": ("t_s", "e_um"),
    "tracking": ("t_s", "yd_um", "y_um"),
    "estimates": ("t_s",),
    "compute": ("t_s", "compute_ns"),
}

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

#: Units of the estimates: ARX (Eq. 3.2, y in µm, u in V) and pseudo Bouc-Wen (Eq. 5.10).
_EST_UNITS = {
    "a1": "–",
    "a2": "–",
    "b1": "µm/V",
    "b2": "µm/V",
    "alpha": "µm/V",
    "beta": "1/V",
    "gamma": "1/V",
}


@dataclass(frozen=True)
class FigureSpec:
    """One thesis figure.

    Attributes
    ----------
    number : str
        Thesis figure number, e.g. ``"4.18"``.
    kind : str
        Plot kind, a key of :data:`KIND_COLUMNS`.
    source : str
        ``"trial"`` (a closed-loop trace), ``"ident:<name>"`` (``identification[name]``) or
        ``"sim:<name>"`` (``simulations[name]``).
    family : str
        Thesis section the figure belongs to (``"pi_identification"``, ``"feedforward"``, ...).
    caption : str
        The thesis's caption (list of figures), with ERRATA typos corrected and noted.
    controller, reference : str or None
        For trial figures: registry controller key and reference name (``"yd1"``..``"yd4"``).
    note : str
        Where the caption differs from the print, or how the figure is read.
    """

    number: str
    kind: str
    source: str
    family: str
    caption: str
    controller: str | None = None
    reference: str | None = None
    note: str = ""

    @property
    def filename_stem(self) -> str:
        """``fig_<chapter>_<nn>``, e.g. ``fig_4_07`` (sorts in thesis order)."""
        chap, num = self.number.split(".")
        return f"fig_{chap}_{int(num):02d}"

    @property
    def title(self) -> str:
        return f"Fig. {self.number} — {self.caption}"


def _fig_sort_key(number: str) -> tuple[int, int]:
    a, b = number.split(".")
    return int(a), int(b)


def _build_registry() -> tuple[FigureSpec, ...]:
    refs = ("yd1", "yd2", "yd3", "yd4")
    hz = {"yd1": "1 Hz", "yd2": "10 Hz", "yd3": "30 Hz"}
    specs: list[FigureSpec] = []

    def add(number, kind, source, family, caption, controller=None, reference=None, note=""):
        specs.append(FigureSpec(number, kind, source, family, caption, controller, reference, note))

    pid, arx = "pi_identification", "arx_identification"
    add("2.1", "ident_output", "ident:pi", pid, "Comparison of measured output and model output")
    add(
        "2.2",
        "ident_error",
        "ident:pi",
        pid,
        "Difference between measured output and calculated PI model output",
    )
    add("2.3", "ident_error_vs_input", "ident:pi", pid, "Input and output error")
    add("2.4", "ident_loop", "ident:pi", pid, "Comparison of hysteresis loop")
    add("3.1", "ident_io", "ident:arx", arx, "Input and output signal for identification")
    add(
        "3.2",
        "ident_output",
        "ident:arx",
        arx,
        "Comparison of measured output and identified output",
    )
    add(
        "5.1",
        "model_loop",
        "sim:bouc_wen_loop",
        "bouc_wen",
        "Hysteresis curve by model (5.10)",
        note="The thesis's caption says 'model (3.16)'; it means (5.10) (ERRATA, typos).",
    )
    add(
        "5.2",
        "measured_loop",
        "ident:pi",
        "bouc_wen",
        "Hysteresis curve by PEA",
        note="The rig's measured loop from the PI identification run (§2.2).",
    )
    add(
        "5.3",
        "sim_error_input",
        "sim:mrac_simulation",
        "bouc_wen",
        "Tracking error and input for simulation",
    )
    for i, r in enumerate(refs):
        # Chapter 2, §2.5: feedforward compensation, (input, error) per reference.
        lab = f"({hz[r]})" if r in hz else "with multiple frequencies signal"
        ff = "feedforward compensation"
        add(f"2.{6 + 2 * i}", "input", "trial", "feedforward",
            f"Control input of {ff} {lab}", "feedforward", r)  # fmt: skip
        add(f"2.{7 + 2 * i}", "error", "trial", "feedforward",
            f"Tracking error of {ff} {lab}", "feedforward", r)  # fmt: skip
        # Chapter 3, §3.4: PI control, (input, tracking) per reference.
        what = f"y_d{r[2]}(k) ({hz[r]})" if r in hz else "multiple frequencies signal"
        add(f"3.{4 + 2 * i}", "input", "trial", "pi_control",
            f"Control input for {what} in PI control", "pi", r)  # fmt: skip
        add(f"3.{5 + 2 * i}", "tracking", "trial", "pi_control",
            f"Tracking result for {what} in PI control", "pi", r)  # fmt: skip
        # Chapter 4, §4.2.2: MPC, (input, tracking) per reference.
        mp = f"MPC ({hz[r]})" if r in hz else "MPC with multiple frequencies signal"
        add(f"4.{2 + 2 * i}", "input", "trial", "mpc",
            f"Control input for {mp} (3 predictive steps)", "mpc", r)  # fmt: skip
        add(f"4.{3 + 2 * i}", "tracking", "trial", "mpc",
            f"Tracking result for {mp} (3 predictive steps)", "mpc", r)  # fmt: skip
        # §4.3.2: AMPC N_p = 3, five figures per reference; N_p = 5, two per reference.
        am = f"AMPC ({hz[r]})" if r in hz else "AMPC with multiple frequencies signal"
        base = 10 + 5 * i
        five = [
            ("input", "Control input for"),
            ("estimates", "Estimated parameters for"),
            ("tracking", "Tracking results for"),
            ("error", "Tracking error for"),
            ("compute", "Computation time for"),
        ]
        for j, (kind, what_) in enumerate(five):
            note = ""
            if base + j == 13:
                note = (
                    "The list of figures captions Fig. 4.13 'Tracking results'; §4.3.2.1 says "
                    "it shows the tracking error, which is what is plotted."
                )
            add(f"4.{base + j}", kind, "trial", "ampc",
                f"{what_} {am} (3 predictive steps)", "ampc_np3", r, note)  # fmt: skip
        add(f"4.{30 + 2 * i}", "error", "trial", "ampc",
            f"Tracking error for {am} (5 predictive steps)", "ampc_np5", r)  # fmt: skip
        add(f"4.{31 + 2 * i}", "compute", "trial", "ampc",
            f"Computation time for {am} (5 predictive steps)", "ampc_np5", r)  # fmt: skip
    # Chapter 5, §5.5: MRAC, 5.4-5.7 at 1 Hz plus 5.8 compute time; then 4 per reference.
    mrac_start = {"yd1": 4, "yd2": 9, "yd3": 13, "yd4": 17}
    for r in refs:
        at = f"at {hz[r]}" if r in hz else "for multiple frequencies signal"
        ctrl_in = (
            f"Control input for experiment {at} in MRAC"
            if r in hz
            else "Control input for multiple frequencies signal in MRAC"
        )
        four = [
            ("input", ctrl_in),
            ("estimates", f"Estimated parameters {at} in MRAC"),
            ("tracking", f"Measured output and reference output {at} in MRAC"),
            ("error", f"Tracking error {at} in MRAC"),
        ]
        for j, (kind, cap) in enumerate(four):
            add(f"5.{mrac_start[r] + j}", kind, "trial", "mrac", cap, "mrac", r)
    add("5.8", "compute", "trial", "mrac", "Computation time in MRAC", "mrac", "yd1",
        "Plotted for the 1 Hz experiment, as in §5.5.")  # fmt: skip
    specs.sort(key=lambda s: _fig_sort_key(s.number))
    numbers = [s.number for s in specs]
    assert len(set(numbers)) == len(numbers), "duplicate figure numbers in the registry"
    return tuple(specs)


#: Families (thesis sections) in order.
FAMILIES: tuple[str, ...] = (
    "pi_identification",
    "feedforward",
    "arx_identification",
    "pi_control",
    "mpc",
    "ampc",
    "bouc_wen",
    "mrac",
)
#: The registry: every data figure of the thesis, in thesis order.
FIGURES: tuple[FigureSpec, ...] = _build_registry()
if not {s.family for s in FIGURES} <= set(FAMILIES):  # pragma: no cover - registry guard
    raise RuntimeError("figure registry: a family is missing from FAMILIES")


def figure_spec(number: str) -> FigureSpec:
    """The registry entry of thesis figure ``number`` (e.g. ``"4.18"``)."""
    for s in FIGURES:
        if s.number == number:
            return s
    raise ValueError(f"number: no data figure {number!r} in the registry")


def registry_frame() -> pd.DataFrame:
    """The registry as a DataFrame (number, kind, source, family, controller, reference,
    caption, note, file stem)."""
    return pd.DataFrame(
        [
            {
                "number": s.number,
                "kind": s.kind,
                "source": s.source,
                "family": s.family,
                "controller": s.controller,
                "reference": s.reference,
                "caption": s.caption,
                "note": s.note,
                "file_stem": s.filename_stem,
            }
            for s in FIGURES
        ]
    )


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class WrittenFigure:
    """A figure that was written: its registry entry and its files (one per format)."""

    spec: FigureSpec
    paths: tuple[Path, ...]


@dataclass
class FigureReport:
    """What :func:`write_figures` produced and what it could not (with the reason)."""

    written: list[WrittenFigure] = field(default_factory=list)
    missing: list[tuple[FigureSpec, str]] = field(default_factory=list)

    def paths(self) -> list[Path]:
        return [p for w in self.written for p in w.paths]

    def extend(self, other: FigureReport) -> None:
        self.written.extend(other.written)
        self.missing.extend(other.missing)


# --------------------------------------------------------------------------- helpers
def _check_formats(formats: str | Sequence[str]) -> tuple[str, ...]:
    fmts = (formats,) if isinstance(formats, str) else tuple(formats)
    if not fmts:
        raise ValueError("formats: give at least one of 'png', 'pdf', 'svg'")
    for f in fmts:
        if f not in ("png", "pdf", "svg"):
            raise ValueError(f"formats: unsupported format {f!r}; use 'png', 'pdf' or 'svg'")
    return fmts


def _require(df: pd.DataFrame, cols: Iterable[str], name: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{name}: must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing columns {missing}")
    if len(df) == 0:
        raise ValueError(f"{name}: has no rows")


def _col(df: pd.DataFrame, c: str) -> np.ndarray:
    return np.asarray(df[c], dtype=np.float64)


def _new_figure(spec: FigureSpec, subtitle: str, nrows: int = 1, height: float = 4.2):
    fig, axes = plt.subplots(
        nrows,
        1,
        figsize=(10.0, height if nrows == 1 else 2.6 * nrows + 1.0),
        squeeze=False,
        layout="constrained",
    )
    fig.suptitle(spec.title, fontsize=11.5, fontweight="bold")
    axes[0, 0].set_title(subtitle, fontsize=9, color="0.25")
    return fig, [a[0] for a in axes]


def _finish(fig, ax_list, out_dir: Path, spec: FigureSpec, formats: tuple[str, ...]):
    for ax in ax_list:
        ax.grid(True, alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            # Outside the axes, to the right: dense traces leave no free corner.
            # Further right when a secondary (%) axis holds the right-hand side.
            x0 = 1.12 if getattr(ax, "_wb_percent_axis", False) else 1.01
            ax.legend(loc="upper left", bbox_to_anchor=(x0, 1.0), fontsize=8.5, frameon=False)
    paths = []
    for f in formats:
        p = out_dir / f"{spec.filename_stem}.{f}"
        fig.savefig(p, dpi=120 if f == "png" else None)
        paths.append(p)
    plt.close(fig)
    return tuple(paths)


def _trial_subtitle(spec: FigureSpec, label: str) -> str:
    c = CONTROLLER_LABELS.get(spec.controller or "", spec.controller or "")
    r = REFERENCE_LABELS.get(spec.reference or "", spec.reference or "")
    s = f"this run: {c}, reference {spec.reference} ({r})"
    return f"{s}, {label}" if label else s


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
    w = ZOOM_WINDOW_S.get(reference or "", 1.0)
    return max(float(t[0]), float(t[-1]) - w), float(t[-1])


# --------------------------------------------------------------------------- plotters
def _plot(spec: FigureSpec, df: pd.DataFrame, out_dir: Path, formats, label: str):
    """Draw one registry figure from its DataFrame; return the written paths."""
    kind = spec.kind
    _require(df, KIND_COLUMNS[kind], f"{spec.source} (Fig. {spec.number})")
    if kind in ("ident_output", "ident_error", "ident_error_vs_input", "ident_loop"):
        from workbench.trace import model_columns  # rerun-free helper

        models = model_columns(df)
        if not models:
            raise ValueError(
                f"{spec.source} (Fig. {spec.number}): missing columns ['y_model_um'] "
                "(or y_<model>_um)"
            )
        what = "PI model" if spec.source == "ident:pi" else "identified ARX model"
        if len(models) > 1:
            what = f"{len(models)} models"
        sub = f"this run: measured vs {what}" + (f", {label}" if label else "")
        fig, (ax,) = _new_figure(spec, sub)
        y = _col(df, "y_um")
        single = len(models) == 1

        def name(m: str) -> str:
            if m == "model":
                return what
            return _MODEL_LABELS.get(m, m.replace("_", " "))

        if kind == "ident_output":
            t = _col(df, "t_s")
            ax.plot(t, y, lw=1.3, color="tab:blue", label="measured output y")
            for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
                ax.plot(t, _col(df, c), lw=1.0, ls="--", color=col, label=f"{name(m)} output")
            ax.set_xlabel("time t (s)")
            ax.set_ylabel("displacement y (µm)")
        elif kind in ("ident_error", "ident_error_vs_input"):
            x = _col(df, "t_s" if kind == "ident_error" else "u_V")
            for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
                colour = "tab:red" if single else col
                lab = "measured − model" if single else f"measured − {name(m)}"
                ax.plot(x, y - _col(df, c), lw=0.8, color=colour, label=lab)
            ax.axhline(0.0, color="0.4", lw=0.7)
            ax.set_xlabel(
                "time t (s)" if kind == "ident_error" else "input u (V, rel. 30 V offset)"
            )
            ax.set_ylabel("error y − y_model (µm)")
        else:
            u = _col(df, "u_V")
            ax.plot(u, y, lw=1.4, color="tab:blue", label="measured")
            for (m, c), col in zip(models.items(), _MODEL_COLOURS, strict=False):
                ax.plot(u, _col(df, c), lw=1.0, ls="--", color=col, label=name(m))
            ax.set_xlabel("input u (V, rel. 30 V offset)")
            ax.set_ylabel("displacement y (µm)")
        return _finish(fig, [ax], out_dir, spec, formats)
    if kind == "ident_io":
        fig, (a1, a2) = _new_figure(spec, "this run: identification excitation and response", 2)
        t = _col(df, "t_s")
        a1.plot(t, _col(df, "u_V"), color="tab:green", lw=1.0, label="input u")
        a1.set_ylabel("input u (V)")
        a2.plot(t, _col(df, "y_um"), color="tab:blue", lw=1.0, label="measured output y")
        a2.set_ylabel("displacement y (µm)")
        a2.set_xlabel("time t (s)")
        return _finish(fig, [a1, a2], out_dir, spec, formats)
    if kind == "measured_loop":
        fig, (ax,) = _new_figure(spec, "this run: the rig's measured loop (PI identification run)")
        ax.plot(_col(df, "u_V"), _col(df, "y_um"), lw=1.0, label="measured")
        ax.set_xlabel("input u (V, rel. 30 V offset)")
        ax.set_ylabel("displacement y (µm)")
        return _finish(fig, [ax], out_dir, spec, formats)
    if kind == "model_loop":
        if {"u", "y"} <= set(df.columns):
            u, y, xl, yl = _col(df, "u"), _col(df, "y"), "input u", "output y"
        else:
            _require(df, ("u_V", "y_um"), f"{spec.source} (Fig. {spec.number})")
            u, y = _col(df, "u_V"), _col(df, "y_um")
            xl, yl = "input u (V)", "output y (µm)"
        fig, (ax,) = _new_figure(spec, "this run: pseudo Bouc-Wen model, Eq. (5.10)")
        ax.plot(u, y, lw=1.0, label="model (5.10)")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        return _finish(fig, [ax], out_dir, spec, formats)
    if kind == "sim_error_input":
        fig, (a1, a2) = _new_figure(spec, "this run: MRAC on the model (5.10), §5.4", 2)
        t = _col(df, "t_s")
        a1.plot(t, _col(df, "e_um"), color="tab:red", lw=0.9, label="tracking error e")
        a1.axhline(0.0, color="0.4", lw=0.7)
        a1.set_ylabel("error e (µm)")
        _percent_axis(a1, df)
        a2.plot(t, _col(df, "u_V"), color="tab:green", lw=0.9, label="controller input u")
        a2.set_ylabel("input u (V)")
        a2.set_xlabel("time t (s)")
        return _finish(fig, [a1, a2], out_dir, spec, formats)
    # trial kinds
    t = _col(df, "t_s")
    if kind == "input":
        fig, (ax,) = _new_figure(spec, _trial_subtitle(spec, label))
        ax.plot(t, _col(df, "u_V"), color="tab:green", lw=0.8, label="control input u")
        if "clipped" in df.columns and np.any(np.asarray(df["clipped"], dtype=bool)):
            m = np.asarray(df["clipped"], dtype=bool)
            ax.plot(t[m], _col(df, "u_V")[m], "x", ms=3, color="tab:red", label="drive clipped")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("input u (V, rel. 30 V offset)")
        return _finish(fig, [ax], out_dir, spec, formats)
    if kind == "error":
        fig, (ax,) = _new_figure(spec, _trial_subtitle(spec, label))
        ax.plot(t, _col(df, "e_um"), color="tab:red", lw=0.7, label="tracking error e = y_d − y")
        ax.axhline(0.0, color="0.4", lw=0.7)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("error e (µm)")
        _percent_axis(ax, df)
        return _finish(fig, [ax], out_dir, spec, formats)
    if kind == "tracking":
        lo, hi = _steady_window(t, spec.reference)
        zoom = (hi - lo) < 0.5 * (float(t[-1]) - float(t[0]))
        fig, axes = _new_figure(spec, _trial_subtitle(spec, label), 2 if zoom else 1)
        a1 = axes[0]
        yd, y = _col(df, "yd_um"), _col(df, "y_um")
        a1.plot(t, yd, color="0.35", lw=1.2, label="reference y_d")
        a1.plot(t, y, color="tab:blue", lw=0.8, ls="--", label="measured y")
        a1.set_ylabel("displacement (µm)")
        if not zoom:
            a1.set_xlabel("time t (s)")
            return _finish(fig, axes, out_dir, spec, formats)
        a2 = axes[1]
        m = (t >= lo) & (t <= hi)
        a2.plot(t[m], yd[m], color="0.35", lw=1.4, label="reference y_d")
        a2.plot(t[m], y[m], color="tab:blue", lw=1.0, ls="--", label="measured y")
        a2.set_title(f"zoom: last {hi - lo:.3g} s", fontsize=9, color="0.25")
        a2.set_ylabel("displacement (µm)")
        a2.set_xlabel("time t (s)")
        return _finish(fig, [a1, a2], out_dir, spec, formats)
    if kind == "estimates":
        # est_* holds every per-step diagnostic; the figure shows the parameter estimates
        # (ESTIMATED_PARAMETERS) and skips columns that are NaN throughout (the trials
        # artifact carries every controller's est_* columns).
        live = [
            c for c in df.columns if str(c).startswith("est_") and np.isfinite(_col(df, c)).any()
        ]
        est = [c for c in live if str(c)[4:] in ESTIMATED_PARAMETERS] or live
        if not est:
            raise ValueError(f"trial (Fig. {spec.number}): no est_* columns to plot")
        fig, axes = _new_figure(spec, _trial_subtitle(spec, label), len(est))
        for ax, c in zip(axes, est, strict=True):
            short = str(c)[4:]
            ax.plot(t, _col(df, c), lw=1.0, label=f"estimate {_EST_LABELS.get(short, short)}")
            ax.set_ylabel(f"{_EST_LABELS.get(short, short)} ({_EST_UNITS.get(short, '–')})")
        axes[-1].set_xlabel("time t (s)")
        return _finish(fig, axes, out_dir, spec, formats)
    if kind == "compute":
        us = _col(df, "compute_ns") / 1000.0
        fig, (ax,) = _new_figure(spec, _trial_subtitle(spec, label))
        ax.plot(t, us, ".", ms=1.5, color="tab:brown", label="per-step compute time")
        med, p99 = float(np.median(us)), float(np.percentile(us, 99))
        ax.axhline(med, color="k", lw=1.0, label=f"median {med:.3g} µs (mean {us.mean():.3g} µs)")
        ax.axhline(p99, color="tab:red", lw=0.8, ls=":", label=f"99th percentile {p99:.3g} µs")
        top = max(p99 * 3.0, med * 2.0)
        if float(us.max()) > top:
            ax.set_ylim(0.0, top)
            ax.set_title(
                ax.get_title() + f"\n(axis cut at {top:.3g} µs; max {us.max():.3g} µs)",
                fontsize=9,
                color="0.25",
            )
        else:
            ax.set_ylim(bottom=0.0)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("compute time (µs)")
        return _finish(fig, [ax], out_dir, spec, formats)
    raise ValueError(f"kind: unknown plot kind {kind!r}")


# --------------------------------------------------------------------------- drivers
def _lookup(
    spec: FigureSpec,
    trials: Mapping[tuple[str, str], pd.DataFrame],
    identification: Mapping[str, pd.DataFrame],
    simulations: Mapping[str, pd.DataFrame],
    controller_alias: Mapping[str, str],
) -> tuple[pd.DataFrame | None, str]:
    if spec.source == "trial":
        c = controller_alias.get(spec.controller or "", spec.controller or "")
        df = trials.get((c, spec.reference or ""))
        return df, (f"no trial ({c}, {spec.reference})" if df is None else "")
    kind, _, name = spec.source.partition(":")
    pool = identification if kind == "ident" else simulations
    df = pool.get(name)
    where = "identification" if kind == "ident" else "simulations"
    return df, (f"no {where}[{name!r}]" if df is None else "")


def _figure_inputs(trials, identification, simulations, formats, families, alias, labels):
    """Validate and normalise the arguments shared by :func:`write_figures` and
    :func:`figure_tasks`: (formats, trials, identification, simulations, alias, labels,
    families)."""
    from workbench.trace import normalise_trials  # rerun-free helper

    fmts = _check_formats(formats)
    tr = normalise_trials(trials or {})
    fam = set(FAMILIES if families is None else families)
    unknown = fam - set(FAMILIES)
    if unknown:
        raise ValueError(f"families: unknown {sorted(unknown)}; expected some of {FAMILIES}")
    return (
        fmts,
        tr,
        dict(identification or {}),
        dict(simulations or {}),
        dict(alias or {}),
        dict(labels or {}),
        fam,
    )


def write_figures(
    out_dir: str | Path,
    *,
    trials: Mapping | None = None,
    identification: Mapping[str, pd.DataFrame] | None = None,
    simulations: Mapping[str, pd.DataFrame] | None = None,
    formats: str | Sequence[str] = ("png",),
    families: Iterable[str] | None = None,
    controller_alias: Mapping[str, str] | None = None,
    labels: Mapping[str, str] | None = None,
    skip_missing: bool = True,
) -> FigureReport:
    """Write every registry figure whose data are given.

    Parameters
    ----------
    out_dir : str or Path
        Directory for the files (created), named ``fig_<chapter>_<nn>.<format>``.
    trials : mapping, optional
        ``{(controller, reference): trace_df}`` or ``{controller: {reference: trace_df}}``
        with controller keys of :data:`CONTROLLER_LABELS` (``feedforward, pi, mpc, ampc,
        ampc_np5, mrac``) and references ``yd1..yd4``.
    identification : mapping, optional
        ``{"pi": df, "arx": df}``, each with ``t_s, u_V, y_um, y_model_um``.
    simulations : mapping, optional
        ``{"bouc_wen_loop": df (u, y), "mrac_simulation": trace}`` for Figs. 5.1 and 5.3.
    formats : str or sequence of str
        ``"png"`` (default), ``"pdf"``, ``"svg"`` or several.
    families : iterable of str, optional
        Restrict to these families of :data:`FAMILIES`.
    controller_alias : mapping, optional
        Registry key -> key used in ``trials`` (e.g. ``{"ampc_np5": "ampc5"}``).
    labels : mapping, optional
        Source label per controller key or identification name, appended to the subtitle
        (e.g. ``{"mpc": "reference mode 'preview' (ERRATA 5)"}``).
    skip_missing : bool
        If False, raise ``ValueError`` for the first figure whose data are missing.

    Returns
    -------
    FigureReport
        The written figures (with paths) and the missing ones (with the reason).
    """
    fmts, tr, ident, sims, alias, lab, fam = _figure_inputs(
        trials, identification, simulations, formats, families, controller_alias, labels
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = FigureReport()
    for spec in FIGURES:
        if spec.family not in fam:
            continue
        df, why = _lookup(spec, tr, ident, sims, alias)
        if df is None:
            if not skip_missing:
                raise ValueError(f"trials: Fig. {spec.number} needs data: {why}")
            report.missing.append((spec, why))
            continue
        key = spec.controller if spec.source == "trial" else spec.source.partition(":")[2]
        paths = _plot(spec, df, out, fmts, lab.get(key or "", ""))
        report.written.append(WrittenFigure(spec, paths))
    return report


# --------------------------------------------------------------------------- fan-out
@dataclass(frozen=True)
class FigureTask:
    """One family's figures, with only the data that family draws (picklable).

    Built by :func:`figure_tasks`, rendered by :func:`render_figure_task` (in a worker
    process) and written by :func:`write_rendered`.
    """

    family: str
    trials: dict[tuple[str, str], pd.DataFrame]
    identification: dict[str, pd.DataFrame]
    simulations: dict[str, pd.DataFrame]
    formats: tuple[str, ...]
    controller_alias: dict[str, str]
    labels: dict[str, str]
    skip_missing: bool = True


@dataclass(frozen=True)
class RenderedFigures:
    """What :func:`render_figure_task` returns: the files' bytes, by file name, and the
    written (spec, file names) and missing (spec, reason) figures, in registry order."""

    family: str
    files: dict[str, bytes]
    written: tuple[tuple[FigureSpec, tuple[str, ...]], ...]
    missing: tuple[tuple[FigureSpec, str], ...]


def figure_tasks(
    *,
    trials: Mapping | None = None,
    identification: Mapping[str, pd.DataFrame] | None = None,
    simulations: Mapping[str, pd.DataFrame] | None = None,
    formats: str | Sequence[str] = ("png",),
    families: Iterable[str] | None = None,
    controller_alias: Mapping[str, str] | None = None,
    labels: Mapping[str, str] | None = None,
    skip_missing: bool = True,
) -> list[FigureTask]:
    """Split :func:`write_figures` into one task per family, for ``ctx.map``.

    Takes the arguments of :func:`write_figures` (validated here, in the caller). Each task
    carries only the traces, identification frames and simulations its family's figures
    draw, so that pickling stays small. Tasks come largest family first (most figures), so
    that a pool finishes them evenly; :func:`write_rendered` restores the registry order.
    """
    fmts, tr, ident, sims, alias, lab, fam = _figure_inputs(
        trials, identification, simulations, formats, families, controller_alias, labels
    )
    tasks = []
    for family in FAMILIES:
        if family not in fam:
            continue
        specs = [s for s in FIGURES if s.family == family]
        t_keys, i_keys, s_keys = set(), set(), set()
        for s in specs:
            if s.source == "trial":
                c = alias.get(s.controller or "", s.controller or "")
                t_keys.add((c, s.reference or ""))
            else:
                kind, _, name = s.source.partition(":")
                (i_keys if kind == "ident" else s_keys).add(name)
        tasks.append(
            FigureTask(
                family,
                {k: v for k, v in tr.items() if k in t_keys},
                {k: v for k, v in ident.items() if k in i_keys},
                {k: v for k, v in sims.items() if k in s_keys},
                fmts,
                alias,
                lab,
                skip_missing,
            )
        )
    count = {f: sum(s.family == f for s in FIGURES) for f in FAMILIES}
    return sorted(tasks, key=lambda t: -count[t.family])  # stable: ties in FAMILIES order


def render_figure_task(task: FigureTask) -> RenderedFigures:
    """Draw one task's figures in a scratch directory and return their bytes.

    Module-level, so that an executor can run it in another process (or machine): the
    files come back as bytes rather than being written where the worker happens to run.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wb-figures-") as tmp:
        rep = write_figures(
            tmp,
            trials=task.trials,
            identification=task.identification,
            simulations=task.simulations,
            formats=task.formats,
            families=[task.family],
            controller_alias=task.controller_alias,
            labels=task.labels,
            skip_missing=task.skip_missing,
        )
        files = {p.name: p.read_bytes() for p in rep.paths()}
    return RenderedFigures(
        task.family,
        files,
        tuple((w.spec, tuple(p.name for p in w.paths)) for w in rep.written),
        tuple(rep.missing),
    )


def write_rendered(out_dir: str | Path, rendered: Iterable[RenderedFigures]) -> FigureReport:
    """Write rendered tasks' files into ``out_dir`` (created) and return the
    :class:`FigureReport` that :func:`write_figures` would have returned for them (figures
    in registry order)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    order = {s.number: i for i, s in enumerate(FIGURES)}
    written: list[WrittenFigure] = []
    missing: list[tuple[FigureSpec, str]] = []
    for r in rendered:
        for name, data in r.files.items():
            (out / name).write_bytes(data)
        written += [WrittenFigure(spec, tuple(out / n for n in names)) for spec, names in r.written]
        missing += list(r.missing)
    written.sort(key=lambda w: order[w.spec.number])
    missing.sort(key=lambda m: order[m[0].number])
    return FigureReport(written, missing)


def _family_writer(family: str, doc: str):
    def writer(out_dir: str | Path, *, formats: str | Sequence[str] = ("png",), **data):
        rep = write_figures(out_dir, families=[family], formats=formats, **data)
        return rep.paths()

    writer.__name__ = f"{family}_figures"
    writer.__doc__ = (
        f"{doc}\n\nTakes the keyword arguments of :func:`write_figures` (``trials``, "
        "``identification``, ``simulations``, ``formats``, ...) and returns the list of "
        "written paths."
    )
    return writer


#: Fig. 2.1-2.4 from ``identification={"pi": df}``.
pi_identification_figures = _family_writer(
    "pi_identification", "Figs. 2.1-2.4: PI identification, measured vs model (§2.2)."
)
#: Figs. 2.6-2.13 from ``trials={("feedforward", "yd1"): df, ...}``.
feedforward_figures = _family_writer(
    "feedforward", "Figs. 2.6-2.13: feedforward control input and tracking error (§2.5)."
)
arx_identification_figures = _family_writer(
    "arx_identification", "Figs. 3.1-3.2: ARX identification input/output and comparison (§3.2)."
)
pi_control_figures = _family_writer(
    "pi_control", "Figs. 3.4-3.11: PI control input and tracking result (§3.4)."
)
mpc_figures = _family_writer("mpc", "Figs. 4.2-4.9: MPC control input and tracking (§4.2.2).")
ampc_figures = _family_writer(
    "ampc",
    "Figs. 4.10-4.37: AMPC N_p=3 input, estimates, tracking, error, compute time; "
    "N_p=5 error and compute time (§4.3.2).",
)
bouc_wen_figures = _family_writer(
    "bouc_wen",
    "Figs. 5.1-5.3: pseudo Bouc-Wen loop, the rig's loop, the §5.4 MRAC simulation.",
)
mrac_figures = _family_writer(
    "mrac", "Figs. 5.4-5.20: MRAC input, estimates, tracking, error, compute time (§5.5)."
)


__all__ = [
    "CONTROLLER_LABELS",
    "FAMILIES",
    "FIGURES",
    "FigureReport",
    "FigureSpec",
    "FigureTask",
    "REFERENCE_LABELS",
    "RenderedFigures",
    "WrittenFigure",
    "ampc_figures",
    "arx_identification_figures",
    "bouc_wen_figures",
    "feedforward_figures",
    "figure_spec",
    "figure_tasks",
    "mpc_figures",
    "mrac_figures",
    "pi_control_figures",
    "pi_identification_figures",
    "registry_frame",
    "render_figure_task",
    "write_figures",
    "write_rendered",
]
