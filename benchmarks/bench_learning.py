"""Learning control at the sensor floor: ILC across trials, repetitive and ZPETC within one.

Which rig calibrated what (``workbench.controllers.ilc``, "History of the defaults"): γ = 0.6
was chosen on the slow rig ``hw/pft1110-slow.toml`` (τ = 11.9 ms) and validated unchanged on
the default rig ``hw/pft1110-sim.toml`` (derived by issue 10); with the 950 Hz Q the defaults
then failed the default rig's 1.5 x sensor-floor must-show. The Q-filter was then removed
with the default rig as the calibration rig for that choice (the mechanism was found there:
``--mechanism``) and the slow rig held out. ``--rigs hw/pft1110-fast.toml`` runs a third rig.

For each rig this script

1. measures the sensor floor (:func:`workbench.learning.sensor_floor`: max |y - mean y| over
   5 s at the safe command after RESET and a 5 s settle);
2. identifies the models on the rig: the PI model and the ``arx_models`` of the identify stage
   (same function, same pipeline parameters) and the broadband first-order lag
   (:func:`workbench.learning.identify_lag`);
3. runs the inverse-model ILC (:class:`workbench.controllers.ilc.InverseModelILC`, defaults)
   for ``--iterations`` (default 20) on every reference, printing the max steady-state error
   (t >= 5 s, % of 10 µm) per iteration, the first iteration at <= 0.1 %, the final one
   against the floor (ratio), a replay of the learned command on an unseen seed, the true
   displacement's error, and the status; the P-type law for comparison;
4. runs the single-trial controllers as the campaign's variants build them: ``zpetc_ff_pi``,
   with the broadband lag and with the ``least_squares`` ARX model; ``zpetc_inv_pi``
   (default MIGO gains, and the ``gain_margin`` gains);
   ``zpetc_ff_ampc``, with the fraction of samples whose RLS estimate the AMPC guard
   rejected; ``repetitive``, on its default inverse-loop base and on the open-loop base;
5. ``--ms-sweep`` instead runs only ``zpetc_inv_pi`` with the MIGO PI at M_s = 1.4, 1.7, 2.0
   (the evidence its default M_s = 1.7 was chosen from, on the slow rig);
6. repeats 3-4 with sensor noise x 3 (``BenchParams.sensor_noise_um``) and checks that no
   command left the limits;
7. ``--schedule-sweep`` instead runs only the ILC candidates of :data:`SCHEDULE_SWEEP` (Q
   cut-off x a harmonic gain schedule, :class:`HarmonicSchedule`) on the slow rig, picks one by
   the criterion written down before the default rig was run (:func:`pick_candidate`), and
   validates it unchanged on the default rig beside the current defaults (issue 13, third
   session: the pick failed validation; ``workbench.controllers.ilc``);
8. ``--mechanism`` instead runs only the evidence for what limits the final error
   (:func:`run_mechanism`): the law with and without the 950 Hz Q on a noise-free copy of the
   rig (no sensor noise, no ADC or DAC quantisation, constant γ), where the error stalls and
   at which frequencies; then the defaults and a constant gain on the rig with and without
   DAC quantisation (final max error / floor and RMS error / noise RMS: the noise
   accumulation and the DAC's share), and a command learned without noise replayed with
   noise on unseen seeds (no learned noise).

Run::

    python benchmarks/bench_learning.py                    # both rigs, 20 iterations
    python benchmarks/bench_learning.py --rigs hw/pft1110-fast.toml --refs yd3 --iterations 10
    python benchmarks/bench_learning.py --out /tmp/ilc     # also write the learned Parquet
    python benchmarks/bench_learning.py --q-cutoff-hz none --no-noise3   # ILC without Q
    python benchmarks/bench_learning.py --schedule-sweep   # slow-rig pick, default-rig check
    python benchmarks/bench_learning.py --mechanism --rigs hw/pft1110-sim.toml
"""

from __future__ import annotations

import argparse
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.campaign.variants import BuildContext, Knobs, build_controller
from workbench.controllers.ff_feedback import max_integral_pi
from workbench.controllers.ilc import (
    DEFAULT_GAIN,
    DEFAULT_INVERSE_Q_CUTOFF_HZ,
    DEFAULT_Q_CUTOFF_HZ,
    InverseModelILC,
    PTypeILC,
    QFilter,
)
from workbench.ident.arx import ARXModel
from workbench.learning import (
    identify_lag,
    learn,
    read_feedforward,
    replay,
    run_open_loop,
    sensor_floor,
    write_feedforward,
)
from workbench.reference.catalogue import REFERENCES, VARIANTS
from workbench.rigs.acquire import acquire
from workbench.rigs.sim import SimulatedBench, params_from_toml
from workbench.signals import arx_identification_excitation, pi_identification_excitation
from workbench.signals import reference as make_reference
from workbench.stages.identify import identify
from workbench.stages.invert import pi_model_from_frame
from workbench.trial_metrics import loop_status
from workbench.trials import command_limits, run_trial

ROOT = Path(__file__).resolve().parents[1]
ROLE = {
    "hw/pft1110-sim.toml": "the default rig (derived): validation of gamma, calibration of no Q",
    "hw/pft1110-slow.toml": "the slow rig, tau = 11.9 ms: calibration of gamma, held out for no Q",
}
#: Also accepted by --rigs: hw/pft1110-fast.toml (tau = 1.0 ms, an earlier validation rig).
HISTORY = (
    "defaults of the inverse-model ILC: gamma = 0.6 tuned on the slow rig, validated unchanged "
    "on the default rig; with the 950 Hz Q they then failed the default rig's 1.5 x floor; the "
    "Q was removed with the default rig as the calibration rig for that choice and the slow rig "
    "held out (docs/learning.md)"
)
TARGET_PERCENT = 0.1
FLOOR_FACTOR = 1.5


def identified_models(rig: SimulatedBench):
    """The identify stage's PI model and ARX models, on this rig's §2.2/§3.2 records."""
    params = tomllib.loads((ROOT / "pipelines/thesis.toml").read_text())["stages"]["identify"]
    pi_run, _ = acquire(rig, pi_identification_excitation())
    arx_run, _ = acquire(rig, arx_identification_excitation())
    out = identify({"pi_ident_run": pi_run, "arx_ident_run": arx_run}, params["params"], None)
    arx = {
        r.model: ARXModel(a=(r.a1, r.a2), b=(r.b1, r.b2), source=f"arx_models {r.model}")
        for r in out["arx_models"].itertuples()
    }
    return pi_model_from_frame(out["pi_model"]), arx


def steady_percent(trace) -> float:
    e = trace["e_um"].to_numpy()[trace["t_s"].to_numpy() >= 5.0]
    return float(100.0 * np.max(np.abs(e)) / 10.0) if e.size else float("nan")


def within_limits(u: np.ndarray, lim) -> bool:
    return bool(np.all(u >= lim.u_min_V - 1e-12) and np.all(u <= lim.u_max_V + 1e-12))


def run_ilc(rig, lag, refs, iterations, floor, out_dir, tag, q=None):
    lim = command_limits(rig)
    limits = (lim.u_min_V, lim.u_max_V)
    summary = []
    for name in refs:
        ref = make_reference(name, rig.dt_s)
        law = InverseModelILC(lag, limits=limits, **({} if q is None else {"q": q}))
        res = learn(rig, ref, law, iterations=iterations, floor_um=floor)
        h = res.history
        pct = h["max_error_percent"].to_numpy()
        hit = np.flatnonzero(pct <= TARGET_PERCENT)
        first = int(h["iteration"].iloc[hit[0]]) if hit.size else None
        rep = replay(rig, res.u_V, ref, seed=900_000)
        true_final = h["max_true_error_percent"].iloc[-1]
        ratio = float(h["max_error_um"].iloc[-1]) / floor
        print(f"  {name}: max error % per iteration: " + " ".join(f"{p:.3f}" for p in pct))
        print(
            f"    first <= {TARGET_PERCENT} %: iteration {first}; final (it {len(pct)}) "
            f"{pct[-1]:.3f} % = {ratio:.2f} x floor; replay (unseen seed) "
            f"{rep['max_error_percent']:.3f} %; true displacement {true_final:.3f} %"
            f" (replay {rep['max_true_error_percent']:.3f} %); limits kept: "
            f"{within_limits(res.u_V, lim)}; status {res.status}: {res.reason}"
        )
        if out_dir is not None:
            path = Path(out_dir) / f"ilc_{tag}_{name}.parquet"
            write_feedforward(path, res, ref)
            df, _ = read_feedforward(path)
            again = replay(rig, df["u_ff_V"].to_numpy(), ref, seed=900_000)
            print(f"    wrote {path}; replay from Parquet {again['max_error_percent']:.3f} %")
        summary.append((name, first, pct[-1], ratio, res.status))
    return summary


@dataclass
class HarmonicSchedule:
    """A law whose update from iteration j's error is scaled by 1 for j < J (``decay_after``)
    and by ``1/(1 + j - J)`` after (γ, γ/2, γ/3, ...: the learned command becomes a running
    average of the corrections, so the fresh noise it keeps falls like 1/(j - J); an exact
    model with a constant γ keeps γ/(2-γ) of the noise variance). Run with ``learn(...,
    gain_decay=1)`` so the schedule replaces the stall decay."""

    law: InverseModelILC
    decay_after: int
    updates: int = 0

    def initial(self, yd_um: np.ndarray) -> np.ndarray:
        self.updates = 0
        return self.law.initial(yd_um)

    def update(self, u_V: np.ndarray, e_um: np.ndarray, scale: float = 1.0) -> np.ndarray:
        self.updates += 1
        j, big_j = self.updates, self.decay_after
        return self.law.update(u_V, e_um, scale * (1.0 if j < big_j else 1.0 / (1 + j - big_j)))

    def describe(self) -> dict:
        return self.law.describe() | {"decay_after": self.decay_after}


#: ``--schedule-sweep``'s candidates: (Q cut-off in Hz, None = no Q; J of the harmonic
#: schedule, None = the defaults' stall decay of :func:`workbench.learning.learn`).
SCHEDULE_SWEEP = tuple((q, j) for q in (950.0, None) for j in (None, 6, 8, 10))
SWEEP_TIE = 0.02


def learn_candidate(rig, lag, ref, iterations, floor, q_hz, decay_after):
    lim = command_limits(rig)
    law = InverseModelILC(lag, limits=(lim.u_min_V, lim.u_max_V), q=QFilter(q_hz))
    if decay_after is None:
        return learn(rig, ref, law, iterations=iterations, floor_um=floor)
    sched = HarmonicSchedule(law, decay_after)
    return learn(rig, ref, sched, iterations=iterations, floor_um=floor, gain_decay=1.0)


def sweep_rig(rig_file, refs, iterations, candidates):
    """Each candidate on every reference: (candidate, worst final/floor ratio, feasible)."""
    rig = SimulatedBench(params_from_toml(ROOT / rig_file))
    floor, lag = sensor_floor(rig), identify_lag(rig)
    print(f"\n== {rig_file} ({ROLE.get(rig_file, '')}): floor {floor * 1e3:.2f} nm")
    out = []
    for q_hz, big_j in candidates:
        cells = []
        for name in refs:
            ref = make_reference(name, rig.dt_s)
            res = learn_candidate(rig, lag, ref, iterations, floor, q_hz, big_j)
            pct = res.history["max_error_percent"].to_numpy()
            hit = np.flatnonzero(pct <= TARGET_PERCENT)
            first = int(hit[0]) + 1 if hit.size else None
            cells.append((name, first, float(res.history["max_error_um"].iloc[-1]) / floor, res))
        worst = max(c[2] for c in cells)
        feasible = all(c[1] is not None and c[1] <= 10 and c[3].status != "stopped" for c in cells)
        label = f"Q {q_hz if q_hz else 'none'} Hz, " + (f"J = {big_j}" if big_j else "stall decay")
        print(
            f"  {label}: "
            + " | ".join(f"{n} first {f} final {r:.2f} x {res.status}" for n, f, r, res in cells)
            + f" || worst {worst:.2f} x, <= {TARGET_PERCENT} % by 10 and none stopped: {feasible}"
        )
        out.append(((q_hz, big_j), worst, feasible))
    return out


def pick_candidate(results):
    """The criterion (written before the default rig was run): the lowest worst-reference
    final/floor ratio on the slow rig among the feasible candidates; ties within
    :data:`SWEEP_TIE` go to Q = 950 Hz (the current Q), then to the larger J."""
    feasible = [r for r in results if r[2]]
    best = min(r[1] for r in feasible)
    ties = [r[0] for r in feasible if r[1] <= best + SWEEP_TIE]
    return min(ties, key=lambda c: (c[0] != DEFAULT_Q_CUTOFF_HZ, -(c[1] or 0)))


def run_schedule_sweep(refs, iterations):
    calibration, validation = "hw/pft1110-slow.toml", "hw/pft1110-sim.toml"
    pick = pick_candidate(sweep_rig(calibration, refs, iterations, SCHEDULE_SWEEP))
    print(f"  => picked on {calibration}: Q {pick[0]} Hz, J = {pick[1]}")
    current = (DEFAULT_INVERSE_Q_CUTOFF_HZ, None)
    sweep_rig(validation, refs, iterations, [pick] + ([current] if pick != current else []))


#: ``--mechanism``'s Q cut-offs: the earlier default and the current one (none).
MECHANISM_Q = (DEFAULT_Q_CUTOFF_HZ, DEFAULT_INVERSE_Q_CUTOFF_HZ)
#: ``--mechanism``: unseen seeds for replaying the command learned without noise.
MECHANISM_REPLAY_SEEDS = tuple(range(500, 510))


def error_location(rig, u, ref, seed=5):
    """Max steady-state error (µm), its time (s) and the fraction of the steady-state error
    power at >= 950 Hz, of ``u`` replayed on ``rig`` (no settle)."""
    y, _ = run_open_loop(rig, u, seed, 0.0, truth=False)
    t = np.asarray(ref.t_s)
    e = (np.asarray(ref.values) - y)[t >= 5.0]
    power = np.abs(np.fft.rfft(e * np.hanning(e.size))) ** 2
    f = np.fft.rfftfreq(e.size, rig.dt_s)
    k = int(np.argmax(np.abs(e)))
    return float(np.abs(e[k])), float(t[t >= 5.0][k]), float(power[f >= 950].sum() / power.sum())


def run_mechanism(rig_file, refs, iterations):
    """What limits the final error (module docstring, item 8)."""
    base = params_from_toml(ROOT / rig_file)
    rig = SimulatedBench(base)
    floor, lag = sensor_floor(rig), identify_lag(rig)
    rest, _ = run_open_loop(rig, np.zeros(10_000), 0, 5.0, truth=False)  # the floor's record
    noise_rms = float(np.std(rest))
    lim = command_limits(rig)
    r_max = (base.a0_um_per_V + sum(base.weights_um_per_V)) / lag.dc_gain
    clean = SimulatedBench(base.replace(sensor_noise_um=0.0, adc_lsb_um=0.0, dac_bits=0))
    no_noise = SimulatedBench(base.replace(sensor_noise_um=0.0))
    no_dac = SimulatedBench(base.replace(dac_bits=0))
    print(
        f"\n== {rig_file} ({ROLE.get(rig_file, '')}): floor {floor * 1e3:.2f} nm, noise RMS "
        f"{noise_rms * 1e3:.3f} nm (the floor's record); largest incremental hysteresis gain / "
        f"model gain r = {r_max:.2f}: a constant gain leaves sqrt(2/(2 - gamma r)) = "
        f"{np.sqrt(2 / (2 - DEFAULT_GAIN)):.2f} (r = 1) .. "
        f"{np.sqrt(2 / (2 - DEFAULT_GAIN * r_max)):.2f} x the noise RMS"
    )
    for name in refs:
        ref = make_reference(name, rig.dt_s)
        print(f"  {name}:")
        for q_hz in MECHANISM_Q:
            law = InverseModelILC(lag, limits=(lim.u_min_V, lim.u_max_V), q=QFilter(q_hz))
            res = learn(clean, ref, law, iterations=iterations, floor_um=floor, gain_decay=1.0)
            emax, t_max, hf = error_location(clean, res.u_V, ref)
            print(
                f"    noise-free, no quantisation, constant gain, Q {q_hz or 'none'}: final "
                f"{emax * 1e3:.2f} nm at t = {t_max:.4f} s, {100 * hf:.0f} % of its power "
                ">= 950 Hz"
            )
        law = InverseModelILC(lag, limits=(lim.u_min_V, lim.u_max_V))
        for label, r in (("the rig", rig), ("the rig without DAC quantisation", no_dac)):
            cells = []
            for decay, what in ((0.5, "defaults (stall decay)"), (1.0, "constant gain")):
                res = learn(r, ref, law, iterations=iterations, floor_um=floor, gain_decay=decay)
                last = res.history.iloc[-1]
                cells.append(
                    f"{what} {last['max_error_um'] / floor:.2f} x floor, RMS "
                    f"{last['rms_error_um'] / noise_rms:.2f} x noise"
                )
            print(f"    {label}, final: " + "; ".join(cells))
        res = learn(no_noise, ref, law, iterations=iterations, floor_um=floor, gain_decay=1.0)
        ratios = [
            replay(rig, res.u_V, ref, seed=s, settle_s=0.0)["max_error_um"] / floor
            for s in MECHANISM_REPLAY_SEEDS
        ]
        print(
            f"    learned without sensor noise ({res.history['max_error_um'].iloc[-1] * 1e3:.2f}"
            f" nm left), replayed with noise on {len(ratios)} unseen seeds: median "
            f"{np.median(ratios):.2f} x floor ({min(ratios):.2f}-{max(ratios):.2f})"
        )


def run_ptype(rig, refs, iterations):
    lim = command_limits(rig)
    for name in refs:
        ref = make_reference(name, rig.dt_s)
        res = learn(rig, ref, PTypeILC(limits=(lim.u_min_V, lim.u_max_V)), iterations=iterations)
        pct = res.history["max_error_percent"].to_numpy()
        print(f"  P-type {name}: " + " ".join(f"{p:.2f}" for p in pct) + f" | status {res.status}")


def run_single(rig, pim, arx, lag, refs):
    lim = command_limits(rig)
    rows = []
    for name in refs:
        ref = make_reference(name, rig.dt_s)
        models = {"pi_model": pim, "lag_model": lag}

        def variant(key, options=None, models=models, name=name):
            v = VARIANTS[key]
            ctx = BuildContext(v, name, lim, models, dict(options or {}), Knobs("identified"))
            return build_controller(ctx)

        cases = {  # the campaign's variants, as the trials stage builds them
            "zpetc_ff_pi (lag)": variant("zpetc_ff_pi"),
            "zpetc_ff_pi (arx least_squares)": variant(
                "zpetc_ff_pi", models=models | {"lag_model": arx["least_squares"]}
            ),
            "zpetc_inv_pi (lag, MIGO M_s = 1.7: default)": variant("zpetc_inv_pi"),
            "zpetc_inv_pi (lag, gain_margin)": variant(
                "zpetc_inv_pi", {"feedback_gains": "gain_margin"}
            ),
            "zpetc_ff_ampc (lag)": variant("zpetc_ff_ampc"),
            "repetitive (inverse-loop base)": variant("repetitive"),
            "repetitive (open-loop base)": variant("repetitive", {"base": "open_loop"}),
        }
        for label, ctrl in cases.items():
            tr = run_trial(rig, ctrl, ref)
            ok = within_limits(tr.trace["u_V"].to_numpy(), lim)
            med_us = float(np.median(tr.trace["compute_ns"])) / 1e3
            deg = tr.trace.get("est_degenerate")
            frozen = float(deg.mean()) if deg is not None else float("nan")
            status = tr.status if tr.status != "ok" else loop_status(tr.trace, 10.0)[0]
            rows.append((label, name, steady_percent(tr.trace), status, ok, med_us, frozen))
    for label in dict.fromkeys(r[0] for r in rows):
        cells = [
            f"{r[1]} {r[2]:.3f} %{'' if r[3] == 'ok' else ' ' + r[3]}"
            for r in rows
            if r[0] == label
        ]
        kept = all(r[4] for r in rows if r[0] == label)
        frozen = [r[6] for r in rows if r[0] == label]
        note = ""
        if np.isfinite(frozen).any():
            note = " | AMPC estimate rejected: " + " ".join(f"{100 * f:.0f} %" for f in frozen)
        print(f"  {label}: " + " | ".join(cells) + f" | limits kept: {kept}{note}")


#: The maximum sensitivities ``--ms-sweep`` compares (Åström & Hägglund's range is 1.2-2).
MS_SWEEP = (1.4, 1.7, 2.0)


def run_ms_sweep(rig, pim, lag, refs):
    """``zpetc_inv_pi`` with the MIGO PI (:func:`max_integral_pi`) at each of :data:`MS_SWEEP`:
    the evidence ``MAX_SENSITIVITY`` was chosen from (on the slow rig)."""
    lim = command_limits(rig)
    models = {"pi_model": pim, "lag_model": lag}
    for ms in MS_SWEEP:
        kp, kis = max_integral_pi(lag, 1.0, ms)
        opts = {"kp": kp, "ki": kis / rig.dt_s}
        errs = []
        for name in refs:
            v = VARIANTS["zpetc_inv_pi"]
            ctx = BuildContext(v, name, lim, models, opts, Knobs("identified"))
            tr = run_trial(rig, build_controller(ctx), make_reference(name, rig.dt_s))
            errs.append(steady_percent(tr.trace))
        cells = " | ".join(f"{n} {e:.3f} %" for n, e in zip(refs, errs, strict=True))
        print(
            f"  M_s = {ms}: K_p = {kp:.4f} um/um, K_i T_s = {kis:.4f}: {cells} | "
            f"largest {max(errs):.3f} %"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", nargs="+", default=list(ROLE))
    ap.add_argument("--refs", nargs="+", default=list(REFERENCES))
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--ptype-iterations", type=int, default=10)
    ap.add_argument("--out", default=None, help="directory for the learned Parquet files")
    ap.add_argument("--no-noise3", action="store_true", help="skip the sensor noise x 3 runs")
    ap.add_argument(
        "--q-cutoff-hz",
        default=None,
        help="diagnostic: the ILC's Q cut-off instead of its default ('none': no Q filter)",
    )
    ap.add_argument(
        "--ms-sweep",
        action="store_true",
        help="only the zpetc_inv_pi M_s sweep (the evidence for MAX_SENSITIVITY), noise x 1",
    )
    ap.add_argument(
        "--mechanism",
        action="store_true",
        help="only the evidence for what limits the final error (Q, DAC, noise), per rig",
    )
    ap.add_argument(
        "--schedule-sweep",
        action="store_true",
        help="only the Q x gain-schedule sweep on the slow rig and its default-rig validation",
    )
    args = ap.parse_args()
    print(HISTORY)
    if args.mechanism:
        t0 = time.perf_counter()
        for rig_file in args.rigs:
            run_mechanism(rig_file, args.refs, args.iterations)
        print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")
        return
    if args.schedule_sweep:
        t0 = time.perf_counter()
        run_schedule_sweep(args.refs, args.iterations)
        print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")
        return
    if args.out is not None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    q = None
    if args.q_cutoff_hz is not None:
        q = QFilter(None if args.q_cutoff_hz == "none" else float(args.q_cutoff_hz))
    t0 = time.perf_counter()
    for rig_file in args.rigs:
        base = params_from_toml(ROOT / rig_file)
        if args.ms_sweep:
            rig = SimulatedBench(base)
            pim, _ = identified_models(rig)
            print(f"\n== {rig_file} ({ROLE.get(rig_file, '')}): zpetc_inv_pi, MIGO PI by M_s")
            run_ms_sweep(rig, pim, identify_lag(rig), args.refs)
            continue
        for scale in (1.0,) if args.no_noise3 else (1.0, 3.0):
            rig = SimulatedBench(base.replace(sensor_noise_um=base.sensor_noise_um * scale))
            tag = f"{Path(rig_file).stem}_noise{scale:g}"
            floor = sensor_floor(rig)
            lag = identify_lag(rig)
            pim, arx = identified_models(rig)
            tau_ms = -1e3 * rig.dt_s / np.log(-lag.a[0])
            print(
                f"\n== {rig_file} ({ROLE.get(rig_file, '')}), driver tau "
                f"{1e3 * base.driver_tau_s:.1f} ms, sensor noise x {scale:g} "
                f"({base.sensor_noise_um * scale * 1e3:.0f} nm RMS)"
            )
            print(
                f"  sensor floor {floor * 1e3:.2f} nm = {100 * floor / 10:.4f} % of 10 um; "
                f"identified lag: a = {lag.a[0]:.4f}, b = {lag.b[0]:.4f} um/V, "
                f"gain {lag.dc_gain:.3f} um/V, tau {tau_ms:.2f} ms"
            )
            print(f"  inverse-model ILC (defaults), {args.iterations} iterations")
            summ = run_ilc(rig, lag, args.refs, args.iterations, floor, args.out, tag, q)
            met10 = all(s[1] is not None and s[1] <= 10 for s in summ)
            met_floor = all(s[3] <= FLOOR_FACTOR for s in summ)
            print(
                f"  => <= {TARGET_PERCENT} % within 10 iterations at every reference: {met10}; "
                f"final within {FLOOR_FACTOR} x floor at every reference: {met_floor}"
            )
            if scale == 1.0:
                run_ptype(rig, args.refs, args.ptype_iterations)
            print("  single trial (no learning across trials), max steady-state error:")
            run_single(rig, pim, arx, lag, args.refs)
    print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
