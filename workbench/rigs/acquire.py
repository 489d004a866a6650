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

from pathlib import Path

import numpy as np
import pandas as pd

from workbench.rigs.limits import limit_drive
from workbench.rigs.protocol import Rig, json_ready
from workbench.signals import Signal
from workbench.validation import check_int, check_positive

UNITS = {"t_s": "s", "u_V": "V", "v_abs_V": "V", "y_um": "um", "clipped": "-"}


def hold_factor(signal_dt_s: float, rig_dt_s: float) -> int:
    """Whole number of rig periods per signal sample (the DAC holds each command that long).

    Raises
    ------
    ValueError
        ``rig_dt_s: ...`` / ``signal_dt_s: ...`` when a period is not a positive number;
        ``signal: ...`` when the signal period is not a whole multiple of the rig period.
    """
    rig_dt_s = check_positive(rig_dt_s, "rig_dt_s")
    signal_dt_s = check_positive(signal_dt_s, "signal_dt_s")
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

    A stepped rig with a ``go_safe`` method (a bench on the network) is sent to its safe
    voltage right after the last command, so that its watchdog does not trip while the
    record is put together.

    Returns
    -------
    df : DataFrame
        ``t_s`` (s), ``u_V`` (V, command), ``v_abs_V`` (V, applied absolute drive),
        ``y_um`` (µm, reading at t_s, before u acts), ``clipped`` (bool: the limits changed
        the command in any of its held periods). ``df.attrs["units"]`` is set.

        The last command is recorded but not applied (nothing would read its effect). Its
        ``v_abs_V`` and ``clipped`` are what the rig's limits would make of it when held for
        m periods after the previous applied drive: :func:`workbench.rigs.limits.limit_drive`
        with ``rig.limits`` (range, offset, slew rate x ``rig.dt_s``) and the DAC step when
        the rig exposes one (``rig.params.dac_lsb_V``, or ``dac_bits`` in the ``params`` of
        its ``describe()`` or its server's), else no quantisation.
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
        go_safe = getattr(rig, "go_safe", None)  # a bench: at its safe voltage when done
        if callable(go_safe):
            go_safe()
    # the last command is recorded but not applied (nothing would read its effect): record
    # what the rig's limits would apply, held m periods after the previous drive
    v[-1], clipped[-1] = _unapplied_drive(rig, float(u[-1]), float(v[-2]), m)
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


def acquire_on(
    rig: Rig, signal: Signal, *, seed: int = 0, measurement: dict | None = None
) -> tuple[pd.DataFrame, dict]:
    """:func:`acquire`, and on a bench on the network (``kind = "network"``) a measurement.

    On a :class:`~workbench.rigs.guarded.GuardedBench` the bench is first held at its safe
    voltage for the rig file's ``safe_settle_s``, Ctrl-C sends SAFE before any further
    command and aborts (:class:`~workbench.rigs.guarded.BenchAbort`, nothing returned), the
    safe voltage is driven right after the last command (:func:`acquire` does that for any
    rig with ``go_safe``), the server's deadline statistics of the record go into the
    metadata (``bench_deadline``: a command that missed its tick was held one period longer
    than the record says, so the misses say how faithful the record is), and the metadata
    gets ``measurement``: ``measurement`` if given (one record shared by the records of one
    acquisition), else a new one (:func:`~workbench.rigs.guarded.new_measurement`: id, UTC
    time, not deterministic, the bench's HELLO reply). Any other rig: exactly
    :func:`acquire`.
    """
    from workbench.rigs.guarded import GuardedBench, collector_paused, new_measurement

    if not isinstance(rig, GuardedBench):
        return acquire(rig, signal, seed=seed)
    with rig.interrupt_to_safe():
        rig.rest()
        with collector_paused():
            df, meta = acquire(rig, signal, seed=seed)  # ends with SAFE
        meta["bench_deadline"] = rig.trial_stats()  # how faithfully the record is paced
    meta["measurement"] = dict(measurement) if measurement else new_measurement(rig)
    return df, meta


def _unapplied_drive(rig: Rig, u_V: float, v_prev_V: float, m: int) -> tuple[float, bool]:
    """Drive and clip flag of ``u_V`` held m periods after ``v_prev_V`` (not applied)."""
    lim = rig.limits
    max_dv = lim.slew_V_per_s * rig.dt_s if lim.slew_V_per_s > 0 else 0.0
    lsb = _dac_lsb_V(rig)
    v, any_clip = v_prev_V, False
    for _ in range(m):
        v, c = limit_drive(u_V, v, lim.offset_V, lim.v_min_V, lim.v_max_V, max_dv, lsb)
        any_clip |= bool(c)
    return float(v), any_clip


def _dac_lsb_V(rig: Rig) -> float:
    """The rig's DAC step referred to the drive, V, if it exposes one (else 0: none).

    Looked up in ``rig.params.dac_lsb_V`` (the simulator), else in the ``params`` of its
    ``describe()`` (``dac_bits`` over the limits' span, as :attr:`BenchParams.dac_lsb_V`), or
    of the served rig's description (a network rig serving the simulator).
    """
    lsb = getattr(getattr(rig, "params", None), "dac_lsb_V", None)
    if lsb is not None:
        return float(lsb)
    desc = rig.describe()
    for d in (desc, desc.get("server")):
        params = d.get("params") if isinstance(d, dict) else None
        if isinstance(params, dict) and isinstance(params.get("dac_bits"), int):
            bits, lim = params["dac_bits"], params.get("limits", {})
            if bits > 0 and "v_min_V" in lim and "v_max_V" in lim:
                return (float(lim["v_max_V"]) - float(lim["v_min_V"])) / (2**bits - 1)
            return 0.0
    return 0.0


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
    """Load the rig of a rig file (default ``hw/pft1110-sim.toml``) and acquire.

    The file's ``kind`` chooses the rig (:func:`workbench.rigs.load_rig`): the simulated
    bench, a model rig (``kind = "model"``, :func:`workbench.rigs.model_rig.rig_from_toml`,
    as ``wb identify --rig-out`` writes it) or a bench on the network (``kind = "network"``,
    e.g. ``hw/bench-network.toml``: a measurement, :func:`acquire_on`). A missing file
    raises ``FileNotFoundError``."""
    from workbench.rigs.loader import load_rig
    from workbench.rigs.sim import DEFAULT_RIG_FILE

    sig = excitation(which)
    bench = load_rig(rig_file if rig_file is not None else DEFAULT_RIG_FILE)
    try:
        return acquire_on(bench, sig, seed=seed)
    finally:
        bench.close()


def write_acquisition(path: str | Path, df: pd.DataFrame, metadata: dict) -> None:
    """Write an acquisition atomically to Parquet with ``metadata`` in the schema."""
    from workbench.pipeline.store import write_frame

    clean = json_ready(metadata)
    write_frame(path, df, clean)
