"""Acquisition: run an excitation :class:`~workbench.signals.Signal` on a rig.

The result is a Parquet-ready DataFrame with columns ``t_s, u_V, v_abs_V, y_um, clipped`` and
a metadata dict holding the rig's :meth:`~workbench.rigs.protocol.Rig.describe`. Writing goes
through the pipeline store (:func:`workbench.pipeline.store.write_frame`: metadata in the
Parquet schema, atomic temp-file + ``os.replace``).

Sample alignment (used by the identification, Eq. (3.2)): row k holds the command u(k)
applied over [t_k, t_k + dt) and the reading y(k) taken at t_k *before* u(k) acts, so y
responds to u with one sample of delay. ``y_um[0]`` is the reading returned by ``reset``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.rigs.protocol import Rig
from workbench.signals import Signal
from workbench.validation import check_int

UNITS = {"t_s": "s", "u_V": "V", "v_abs_V": "V", "y_um": "um", "clipped": "-"}


def hold_factor(signal_dt_s: float, rig_dt_s: float) -> int:
    """Whole number of rig periods per signal sample (the DAC holds each command that long).

    Raises
    ------
    ValueError
        ``signal: ...`` when the signal period is not a whole multiple of the rig period.
    """
    ratio = signal_dt_s / rig_dt_s
    m = round(ratio)
    if m < 1 or abs(ratio - m) > 1e-6 * max(1.0, ratio):
        raise ValueError(
            f"signal: sample period {signal_dt_s} s is not a whole multiple of the rig "
            f"period {rig_dt_s} s"
        )
    return int(m)


def acquire(rig: Rig, signal: Signal, *, seed: int = 0) -> tuple[pd.DataFrame, dict]:
    """Run ``signal`` (command in V relative to the offset, §2.4) on ``rig``.

    Parameters
    ----------
    rig : Rig
        Any rig (simulator, network rig). It is reset with ``seed`` first. A rig with a
        whole-sequence ``simulate`` method (the simulator) runs in one call; the results are
        identical to stepping.
    signal : Signal
        Excitation in V, e.g. :func:`workbench.signals.pi_identification_excitation` (§2.2,
        1 ms) or :func:`~workbench.signals.arx_identification_excitation` (§3.2, 0.5 ms). Its
        period must be a whole multiple m of ``rig.dt_s``; each command is then held for m
        rig periods and y is read every m periods (a DAQ running at the signal rate).
    seed : int
        Seed passed to ``rig.reset`` (sensor noise).

    Returns
    -------
    df : DataFrame
        ``t_s`` (s), ``u_V`` (V, command), ``v_abs_V`` (V, applied absolute drive),
        ``y_um`` (µm, reading at t_s, before u acts), ``clipped`` (bool: the limits changed
        the command in any of its held periods). ``df.attrs["units"]`` is set.
    metadata : dict
        ``rig`` (its ``describe()``), ``signal`` (label, dt, n, unit), ``seed``, ``hold``,
        ``alignment``, ``units``.
    """
    if not isinstance(signal, Signal):
        raise ValueError(f"signal: must be a workbench.signals.Signal, got {type(signal).__name__}")
    if signal.unit != "V":
        raise ValueError(f"signal: must be a voltage (unit 'V'), got unit {signal.unit!r}")
    if len(signal) < 2:
        raise ValueError("signal: needs at least 2 samples")
    seed = check_int(seed, "seed", minimum=0)
    steps = np.diff(np.asarray(signal.t_s, dtype=float))
    if not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise ValueError("signal: must be sampled uniformly (the DAQ runs at one rate)")
    m = hold_factor(signal.dt_s, rig.dt_s)
    u = np.asarray(signal.values, dtype=float)
    n = u.shape[0]
    y = np.empty(n)
    v = np.empty(n)
    clipped = np.zeros(n, dtype=bool)
    y[0] = rig.reset(seed)
    simulate = getattr(rig, "simulate", None)
    if callable(simulate):
        uu = np.repeat(u[:-1], m)
        yy, rec = simulate(uu)
        y[1:] = yy[m - 1 :: m]
        v[:-1] = rec.v_abs_V[m - 1 :: m]
        clipped[:-1] = rec.clipped.reshape(-1, m).any(axis=1)
    else:
        for k in range(n - 1):
            for _ in range(m):
                yk = rig.step(float(u[k]))
                clipped[k] |= rig.last_step.clipped
            y[k + 1] = yk
            v[k] = rig.last_step.v_abs_V
    # the last command is recorded but not applied (nothing would read its effect)
    lim = rig.limits
    v[-1] = min(max(u[-1] + lim.offset_V, lim.v_min_V), lim.v_max_V)
    clipped[-1] = v[-1] != u[-1] + lim.offset_V
    df = pd.DataFrame(
        {"t_s": np.array(signal.t_s), "u_V": u, "v_abs_V": v, "y_um": y, "clipped": clipped}
    )
    df.attrs["units"] = dict(UNITS)
    metadata = {
        "kind": "acquisition",
        "rig": rig.describe(),
        "signal": {
            "label": signal.label,
            "dt_s": signal.dt_s,
            "n": n,
            "unit": signal.unit,
        },
        "seed": seed,
        "hold": m,
        "alignment": "y_um[k] is read at t_s[k] before u_V[k] is applied (one-sample delay)",
        "n_clipped": int(clipped.sum()),
        "units": dict(UNITS),
    }
    return df, metadata


def excitation(which: str) -> Signal:
    """The identification excitation by name: ``"pi"`` (§2.2, 1 ms) or ``"arx"`` (§3.2)."""
    from workbench import signals

    if which == "pi":
        return signals.pi_identification_excitation()
    if which == "arx":
        return signals.arx_identification_excitation()
    raise ValueError(f"which: must be 'pi' or 'arx', got {which!r}")


def acquire_from_rig_file(
    rig_file: str | Path | None, which: str, *, seed: int = 0
) -> tuple[pd.DataFrame, dict]:
    """Build the simulator from a rig file (default ``hw/pft1110-sim.toml``) and acquire."""
    from workbench.rigs.sim import SimulatedBench

    sig = excitation(which)
    bench = SimulatedBench.default(rig_file)
    return acquire(bench, sig, seed=seed)


def write_acquisition(path: str | Path, df: pd.DataFrame, metadata: dict) -> None:
    """Write an acquisition atomically to Parquet with ``metadata`` in the schema."""
    from workbench.pipeline.store import write_frame

    clean = _json_ready(metadata)
    write_frame(path, df, clean)


def _json_ready(obj):
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj
