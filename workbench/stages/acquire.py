"""Stage 1, acquire: run the identification excitations on the rig (§2.2 and §3.2)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from workbench.stages._frames import with_units

if TYPE_CHECKING:  # type names only: stage modules import the library lazily
    from workbench.rigs.sim import SimulatedBench


def _rig(ctx, rig_file: str) -> SimulatedBench:
    from workbench.rigs.sim import SimulatedBench

    path = Path(rig_file)
    if not path.is_absolute():
        path = Path(ctx.root) / path
    return SimulatedBench.from_toml(path)


def acquire(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Acquire the PI (§2.2, 1 ms) and ARX (§3.2, 0.5 ms) identification runs.

    Parameters (``[stages.acquire.params]``): ``rig`` (rig TOML file), ``pi_duration_s``,
    ``arx_duration_s`` (the thesis does not state the durations; default 15 s each, see
    :func:`workbench.signals.pi_identification_excitation`).
    """
    from workbench.rigs.acquire import acquire as run_acquisition
    from workbench.signals import arx_identification_excitation, pi_identification_excitation

    out = {}
    plans = {
        "pi_ident_run": pi_identification_excitation(duration_s=params["pi_duration_s"]),
        "arx_ident_run": arx_identification_excitation(duration_s=params["arx_duration_s"]),
    }
    for i, (name, signal) in enumerate(plans.items()):
        rig = _rig(ctx, params["rig"])
        try:
            df, meta = run_acquisition(rig, signal, seed=ctx.seed + i)
        finally:
            rig.close()
        units = df.attrs.get("units", {})
        out[name] = with_units(df, units, **{k: v for k, v in meta.items() if k != "units"})
    return out
