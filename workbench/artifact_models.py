"""Decode the identify stage's artifacts into model objects (once, where they are read).

The trials stage reads the identify stage's artifacts and hands each case the decoded models
its variant ``needs`` (:attr:`workbench.reference.catalogue.Variant.needs`):

- ``pi_model`` -> :class:`~workbench.hysteresis.pi_model.PIModel` (Eq. 1.10, identified);
- ``arx_models`` -> ``{model label: ARXModel}`` (Eqs. 3.1-3.2; one row per fitted model);
- ``asym_pi_model`` -> ``{"model": AsymmetricPIModel, "u_range_V": (lo, hi)}`` (beyond the
  thesis; the feedforward options the artifact fixes).
- ``lag_model`` -> ARXModel (beyond the thesis: the first-order driver lag,
  :mod:`workbench.ident.lag`).
- ``learned_feedforward`` -> ``{reference: LearnedCommand}`` (beyond the thesis: the learning
  stage's commands with their learning status, :mod:`workbench.stages.learning`).

:func:`plain_settings` lists the plain values among decoded models (e.g. ``u_range_V``): what
the trials stage records beside a case's options (model objects are left out).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from workbench.frames import require_columns
from workbench.hysteresis.asymmetric import AsymmetricPIModel
from workbench.hysteresis.pi_model import PIModel
from workbench.ident.arx import ARXModel

__all__ = [
    "DECODERS",
    "LearnedCommand",
    "lag_model_from_frame",
    "learned_feedforward_from_frame",
    "arx_models_from_frame",
    "asym_model_from_frame",
    "decode_artifacts",
    "pi_model_from_frame",
    "plain_settings",
]


def pi_model_from_frame(df: pd.DataFrame) -> PIModel:
    """Rebuild the identified :class:`PIModel` from the ``pi_model`` artifact."""
    require_columns(df, "pi_model", ["r_V", "mu"])
    meta = df.attrs.get("meta", {})
    if "A_um_per_V" not in meta:
        raise ValueError("pi_model: metadata has no A_um_per_V")
    return PIModel(
        thresholds=df["r_V"].to_numpy(), weights=df["mu"].to_numpy(), A=float(meta["A_um_per_V"])
    )


def arx_models_from_frame(df: pd.DataFrame) -> dict[str, ARXModel]:
    """Every ARX model of the ``arx_models`` artifact, by its ``model`` label."""
    require_columns(df, "arx_models", ["model", "a1", "a2", "b1", "b2"])
    return {
        str(r["model"]): ARXModel(
            a=(float(r["a1"]), float(r["a2"])), b=(float(r["b1"]), float(r["b2"]))
        )
        for _, r in df.iterrows()
    }


def asym_model_from_frame(df: pd.DataFrame) -> dict[str, Any]:
    """The asymmetric PI model and its invertible command range, V, from the artifact, as the
    feedforward options ``{"model": ..., "u_range_V": (lo, hi)}``."""
    require_columns(df, "asym_pi_model", ["r_V", "mu"])
    meta = df.attrs.get("meta", {})
    if "poly" not in meta or "u_range_V" not in meta:
        raise ValueError("asym_pi_model: metadata has no poly/u_range_V")
    model = AsymmetricPIModel(df["r_V"].to_numpy(), df["mu"].to_numpy(), np.array(meta["poly"]))
    return {"model": model, "u_range_V": tuple(float(v) for v in meta["u_range_V"])}


def lag_model_from_frame(df: pd.DataFrame) -> ARXModel:
    """The first-order lag of the ``lag_model`` artifact (one row)."""
    require_columns(df, "lag_model", ["a1", "b1", "nk", "dt_s"])
    if len(df) != 1:
        raise ValueError(f"lag_model: expected one row, got {len(df)}")
    r = df.iloc[0]
    source = str(df.attrs.get("meta", {}).get("source", "lag_model"))
    return ARXModel(
        a=(float(r["a1"]),),
        b=(float(r["b1"]),),
        nk=int(r["nk"]),
        dt_s=float(r["dt_s"]),
        source=source,
    )


@dataclass(frozen=True)
class LearnedCommand:
    """One reference's learned feedforward: the command and its learning's status."""

    u_ff_V: np.ndarray
    status: str
    reason: str


def learned_feedforward_from_frame(df: pd.DataFrame) -> dict[str, LearnedCommand]:
    """Every reference's learned command of the ``learned_feedforward`` artifact."""
    require_columns(df, "learned_feedforward", ["reference", "k", "u_ff_V"])
    meta = df.attrs.get("meta", {})
    status, reason = meta.get("status", {}), meta.get("reason", {})
    out = {}
    for ref, g in df.groupby("reference", sort=False):
        if ref not in status:
            raise ValueError(f"learned_feedforward: metadata has no status for {ref!r}")
        u = g.sort_values("k")["u_ff_V"].to_numpy(dtype=np.float64)
        out[str(ref)] = LearnedCommand(u, str(status[ref]), str(reason.get(ref, "")))
    return out


#: Artifact name -> decoder.
DECODERS: dict[str, Callable[[pd.DataFrame], Any]] = {
    "pi_model": pi_model_from_frame,
    "arx_models": arx_models_from_frame,
    "asym_pi_model": asym_model_from_frame,
    "lag_model": lag_model_from_frame,
    "learned_feedforward": learned_feedforward_from_frame,
}


def _plain(v: Any) -> bool:
    if isinstance(v, tuple | list):
        return all(_plain(x) for x in v)
    return v is None or isinstance(v, bool | int | float | str)


def plain_settings(models: Mapping[str, Any]) -> dict[str, Any]:
    """The plain-valued entries of decoded models that are option tables (``u_range_V``)."""
    return {
        k: v
        for decoded in models.values()
        if isinstance(decoded, dict)
        for k, v in decoded.items()
        if k != "model" and _plain(v)
    }


def decode_artifacts(inputs: Mapping[str, pd.DataFrame], names: Iterable[str]) -> dict[str, Any]:
    """Decode the artifacts ``names`` of ``inputs``; ``ValueError`` naming a missing one."""
    out: dict[str, Any] = {}
    for name in names:
        if name not in DECODERS:
            raise ValueError(f"needs: no decoder for artifact {name!r}; known: {sorted(DECODERS)}")
        if name not in inputs:
            raise ValueError(f"needs: artifact {name!r} is not an input of the trials stage")
        out[name] = DECODERS[name](inputs[name])
    return out
