"""Figures of a fit to a measured record (``wb identify``, the measured-data pipeline).

Three figures from the fit trace of :func:`workbench.ident.measured.trace_frame`
(``t_s, u_V, y_um, y_model_um, e_um, u_inverse_V, window``):

- ``loop``: measured and model displacement against the command (the hysteresis loop), fit
  and held-out windows;
- ``error``: y − y_model against time, the windows marked;
- ``inverse``: the inverse model's command for the measured displacement against the
  measured command (the inverse check), with its error.

Each file is written atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

FIGURES = ("loop", "error", "inverse")
_COLOURS = {"fit": "tab:blue", "holdout": "tab:orange", "after": "tab:blue", "before": "0.7"}


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=110, metadata={"Software": None})
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path


def write_fit_figures(trace: pd.DataFrame, out_dir: str | Path, title: str) -> list[Path]:
    """Write ``loop.png``, ``error.png`` and (when there is an inverse) ``inverse.png``.

    Returns the paths written.
    """
    missing = [
        c for c in ("t_s", "u_V", "y_um", "y_model_um", "e_um", "window") if c not in trace.columns
    ]
    if missing:
        raise ValueError(f"trace: missing column(s) {missing}")
    out = Path(out_dir)
    t, u, y = (trace[c].to_numpy() for c in ("t_s", "u_V", "y_um"))
    ym, e, win = trace["y_model_um"].to_numpy(), trace["e_um"].to_numpy(), trace["window"]
    scored = (win != "before").to_numpy()
    paths = []

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for w in ("fit", "holdout", "after"):
        m = (win == w).to_numpy()
        if m.any():
            ax.plot(u[m], y[m], ".", ms=1, color=_COLOURS[w], label=f"measured ({w})")
    ax.plot(u[scored], ym[scored], "-", lw=0.8, color="k", label="model")
    ax.set_xlabel("command u [V]")
    ax.set_ylabel("displacement y [µm]")
    ax.set_title(f"{title}: hysteresis loop")
    ax.legend(loc="upper left", fontsize=8, markerscale=8)
    paths.append(_save(fig, out / "loop.png"))

    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    for w in ("before", "fit", "holdout", "after"):
        m = (win == w).to_numpy()
        if m.any():
            ax.plot(t[m], e[m], lw=0.6, color=_COLOURS[w], label=w)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("y − y_model [µm]")
    ax.set_title(f"{title}: model error against time")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, out / "error.png"))

    if "u_inverse_V" in trace.columns and np.isfinite(trace["u_inverse_V"].to_numpy()).any():
        ui = trace["u_inverse_V"].to_numpy()
        m = np.isfinite(ui)
        fig, axs = plt.subplots(2, 1, figsize=(8.0, 5.2), sharex=True)
        axs[0].plot(t[m], u[m], lw=0.8, label="measured command u")
        axs[0].plot(t[m], ui[m], lw=0.8, ls="--", label="inverse model on measured y")
        axs[0].set_ylabel("command [V]")
        axs[0].legend(loc="upper right", fontsize=8)
        axs[1].plot(t[m], ui[m] - u[m], lw=0.6)
        axs[1].set_ylabel("inverse − u [V]")
        axs[1].set_xlabel("time t [s]")
        axs[0].set_title(f"{title}: inverse check")
        fig.tight_layout()
        paths.append(_save(fig, out / "inverse.png"))
    return paths
