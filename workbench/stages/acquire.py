"""Stage 1, acquire: run the identification excitations on the rig (§2.2 and §3.2)."""

from __future__ import annotations

import pandas as pd

from workbench.frames import with_units
from workbench.rigs.loader import load_rig_spec


def acquire(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Acquire the PI (§2.2, 1 ms) and ARX (§3.2, 0.5 ms) identification runs, and (beyond
    the thesis) ``lag_ident_run``: the PRBS record of :func:`workbench.ident.lag.lag_excitation`
    at 0.5 ms, from which the identify stage fits the driver lag (``lag_model``), when the
    parameters give ``lag_duration_s``.

    On a bench on the network (``kind = "network"``, e.g. ``hw/bench-network.toml``) the
    acquisition is a **measurement**: every output's metadata has the same ``measurement``
    record (id, UTC time, ``deterministic = false``, the bench's HELLO reply), and the
    pipeline keeps it until ``--remeasure acquire`` (:mod:`workbench.pipeline.measurement`).

    Parameters (``[stages.acquire.params]``): ``rig`` (rig TOML file, relative to the
    project root, read once by :func:`workbench.rigs.load_rig_spec`: the simulated bench,
    a bench on the network, or a model rig of ``kind = "model"``, e.g. a twin from
    ``wb identify --rig-out``; its period must divide 1 ms and 0.5 ms, so write it with
    ``--rig-dt-s 0.0005``), ``rig_overrides``
    (optional, e.g. from a sweep), ``pi_duration_s``,
    ``arx_duration_s`` (the thesis does not state the durations; default 15 s each, see
    :func:`workbench.signals.pi_identification_excitation`).
    """
    from workbench.ident.lag import lag_excitation
    from workbench.rigs.acquire import acquire_on
    from workbench.signals import arx_identification_excitation, pi_identification_excitation

    spec = load_rig_spec(params["rig"], params.get("rig_overrides", {}), root=ctx.root)
    out = {}
    plans = {
        "pi_ident_run": pi_identification_excitation(duration_s=params["pi_duration_s"]),
        "arx_ident_run": arx_identification_excitation(duration_s=params["arx_duration_s"]),
    }
    if "lag_duration_s" in params:  # a pipeline without the learning stages leaves it out
        plans["lag_ident_run"] = lag_excitation(duration_s=params["lag_duration_s"])
    measurement = None  # on a bench: one measurement record for the stage's records
    for i, (name, signal) in enumerate(plans.items()):
        rig = spec.build()
        try:
            df, meta = acquire_on(rig, signal, seed=ctx.seed + i, measurement=measurement)
        finally:
            rig.close()
        measurement = meta.get("measurement")
        units = df.attrs.get("units", {})
        out[name] = with_units(df, units, **{k: v for k, v in meta.items() if k != "units"})
    return out
