"""Per-case caching of the trials stage: a case's key is what its trial depends on.

A sweep or a ``--set`` re-runs the trials stage as a whole (its parameters changed); inside
it, a case whose key is already stored is not run again (issue 15, item 3). The key hashes

- the **controller**: the variant (:meth:`Variant.to_dict`), its merged options, and the
  built controller's ``describe()`` (the settings it runs with: a knob such as
  ``mrac_gain_scale`` or the model a feedforward inverts reaches the key only through the
  variants it changes); for an external variant also the knobs;
- the **code**: the source of every module in the import closure of the variant's build
  module (an external ``package.module:Factory`` included) and of
  :mod:`workbench.campaign.runner` (the loop, the rigs, the metrics), by the pipeline
  engine's scanner (:func:`workbench.code_closure.closure_files`);
- the **rig**: kind, source, overrides and resolved parameters (a model rig: its file's
  bytes);
- the **models** the case takes (their pickled bytes) and the **reference**, duration,
  sampling period, seed, stop rule, steady-state window, label and whether the case is timed
  (a timed case's trace carries measured ``compute_ns``, an untimed one's none);
- the **environment**: the Python, numpy, numba and pyarrow versions and the CPU
  architecture (:func:`workbench.pipeline.environment.environment`), as in every stage key,
  since a trace's numbers depend on them.

A stored case is ``<key>.parquet``: the trace (``compute_ns`` included) with the runner's
row as JSON in the file metadata, written to a temporary name and renamed (atomic). It is
scratch space, written in the worker beside each trial: snappy with the store's encodings
(:func:`workbench.pipeline.store.column_encodings`: floats byte-stream-split, no
dictionaries on them), four times faster to write than pyarrow's defaults.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from workbench.campaign.cases import CampaignCase
from workbench.campaign.variants import BuildContext, build_controller, merge_options
from workbench.code_closure import closure_files
from workbench.controllers.base import CommandLimits
from workbench.pipeline.store import column_encodings
from workbench.trials import command_limits

__all__ = ["CaseCache", "case_key"]

_ROW_KEY = b"workbench_case_row"
_LOOP_MODULES = ("workbench.campaign.runner",)


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=repr)


def _rig_part(case: CampaignCase) -> dict:
    rig = case.rig
    if rig is None:
        return {"default": True}
    part = {"kind": rig.kind, "source": rig.source, "overrides": rig.overrides}
    if rig.params is not None:
        part["params"] = rig.params.to_dict()
    else:
        part["file_sha256"] = hashlib.sha256(Path(rig.path).read_bytes()).hexdigest()
    return part


def _limits(case: CampaignCase) -> CommandLimits:
    """The case's command limits: a simulated bench's from its parameters (no bench built:
    building one discretises its plant), another rig's from the rig itself."""
    if case.rig is not None and case.rig.kind == "simulated":
        lim = case.rig.params.limits
        return CommandLimits(lim.u_min_V, lim.u_max_V)
    if case.rig is not None:
        rig = case.rig.build()
    else:
        from workbench.rigs.loader import load_rig
        from workbench.rigs.sim import DEFAULT_RIG_FILE

        rig = load_rig(DEFAULT_RIG_FILE)
    try:
        return command_limits(rig)
    finally:
        rig.close()


#: ``describe()`` of the controllers built for keys in this process, by what the build takes
#: (the seeds stage keys each controller once per seed: built once).
_DESCRIBED: dict[str, dict] = {}


def _describe(case: CampaignCase, options: dict, models_sha: str) -> dict:
    """The case's controller's ``describe()`` (built once per build context and process)."""
    v, limits = case.variant, _limits(case)
    what = _json(
        [v.to_dict(), case.reference, [limits.u_min_V, limits.u_max_V], models_sha, options,
         dataclasses.asdict(case.knobs)]
    )  # fmt: skip
    if what not in _DESCRIBED:
        ctx = BuildContext(v, case.reference, limits, case.models, options, case.knobs)
        _DESCRIBED[what] = build_controller(ctx).describe()
    return _DESCRIBED[what]


def case_key(case: CampaignCase) -> str:
    """The hex key of ``case`` (module docstring); builds the case's controller (once per
    build context and process)."""
    v = case.variant
    options = merge_options(v, case.options)
    models_sha = hashlib.sha256(pickle.dumps(case.models, protocol=5)).hexdigest()
    from workbench.pipeline.environment import environment  # the one list, as code_closure

    build_module = v.build.partition(":")[0]
    parts = {
        "variant": v.to_dict(),
        "options": options,
        "describe": _describe(case, options, models_sha),
        "knobs": dataclasses.asdict(case.knobs) if v.origin == "external" else None,
        "code": closure_files((build_module,) + _LOOP_MODULES),
        "rig": _rig_part(case),
        "models": models_sha,
        "reference": case.reference,
        "duration_s": case.duration_s,
        "dt_s": case.dt_s,
        "seed": case.seed,
        "stop_on_saturation_s": case.stop_on_saturation_s,
        "steady_state_start_s": case.steady_state_start_s,
        "label": case.label,
        "timed": case.timed,
        "environment": environment(),
    }
    return hashlib.sha256(_json(parts).encode()).hexdigest()[:32]


class CaseCache:
    """A directory of stored cases, ``<key>.parquet`` each."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.parquet"

    def load(self, key: str) -> tuple[pd.DataFrame, dict] | None:
        """The stored ``(trace, row)`` of ``key``, or ``None`` (absent or unreadable)."""
        p = self.path(key)
        if not p.is_file():
            return None
        try:
            table = pq.read_table(p)
            row = json.loads(table.schema.metadata[_ROW_KEY])
        except (OSError, KeyError, ValueError, pa.ArrowException):
            return None
        return table.to_pandas(), row

    def store(self, key: str, trace: pd.DataFrame, row: dict) -> None:
        """Write ``(trace, row)`` under ``key`` atomically (temporary file, then rename)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        plain = trace.copy(deep=False)  # converted without attrs: pandas would deep-copy them
        plain.attrs = {}  # for every column; they are stored as pyarrow stores them
        table = pa.Table.from_pandas(plain, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        if trace.attrs and b"pandas" in meta:
            pandas_meta = json.loads(meta[b"pandas"])
            pandas_meta["attributes"] = trace.attrs
            meta[b"pandas"] = json.dumps(pandas_meta).encode()
        meta[_ROW_KEY] = json.dumps(row, default=repr).encode()
        table = table.replace_schema_metadata(meta)
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".{key}.tmp-")  # store.tidy removes
        os.close(fd)
        try:
            pq.write_table(table, tmp, compression="snappy", **column_encodings(table))
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
