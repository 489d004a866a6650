"""Rerun-free helpers shared by the rerun sink and the report: trial mappings and the model
columns of identification frames (no rerun import here)."""

from __future__ import annotations

import re
from collections.abc import Mapping

import pandas as pd

#: Allowed characters of one entity-path part (controller, reference, data-set name).
PART_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_MODEL_COL_RE = re.compile(r"^y_(.+)_um$")


def normalise_trials(trials: Mapping) -> dict[tuple[str, str], pd.DataFrame]:
    """Accept ``{(controller, reference): df}`` or ``{controller: {reference: df}}``."""
    if not isinstance(trials, Mapping):
        raise ValueError("trials: must be a mapping")
    out: dict[tuple[str, str], pd.DataFrame] = {}
    for key, val in trials.items():
        if isinstance(key, tuple):
            if len(key) != 2:
                raise ValueError(f"trials: tuple keys must be (controller, reference), got {key}")
            if not isinstance(val, pd.DataFrame):
                raise ValueError(f"trials: value for {key} must be a DataFrame")
            out[(str(key[0]), str(key[1]))] = val
        elif isinstance(val, Mapping):
            for ref, df in val.items():
                if not isinstance(df, pd.DataFrame):
                    raise ValueError(f"trials: value for ({key}, {ref}) must be a DataFrame")
                out[(str(key), str(ref))] = df
        else:
            raise ValueError(
                "trials: keys must be (controller, reference) tuples or controller names "
                "mapping to {reference: DataFrame}"
            )
    return out


def trial_controller_part(controller: str, label: str = "") -> str:
    """The controller part of a trial's entity path in the recording: the variant key, with
    a labelled extra's label appended (``pi_unstable``, ``mpc_hold``, ``mpc_printed_n``), so
    that an extra never shares a path with its main-campaign trial."""
    return f"{controller}_{label}" if label else controller


def model_columns(df: pd.DataFrame) -> dict[str, str]:
    """Model-output columns of an identification frame: ``{model name: column}``.

    ``y_model_um`` if present (name ``"model"``); otherwise every ``y_<model>_um`` column
    (e.g. ``y_least_squares_um``, ``y_output_error_um`` of the identify stage's
    ``arx_fit_trace``), in column order.
    """
    if "y_model_um" in df.columns:
        return {"model": "y_model_um"}
    out: dict[str, str] = {}
    for c in df.columns:
        m = _MODEL_COL_RE.match(str(c))
        if m and PART_RE.match(m.group(1)):
            out[m.group(1)] = str(c)
    return out
