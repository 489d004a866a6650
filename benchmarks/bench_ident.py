"""Speed of the identification code (workbench.ident).

Run:  python benchmarks/bench_ident.py

Prints medians (and p99 for the per-step RLS) of:

- ``RLS.update`` per step (the AMPC's real-time estimator, §4.3.2; target < ~5 µs median),
  against two alternatives measured the same way: a hand-unrolled pure-Python scalar update
  for p = 4 and the raw njit kernel call without the Python wrapper;
- ``rls_run`` per sample (whole-sequence form);
- ``ARXModel.simulate`` on 30 000 samples (numba kernel) vs ``scipy.signal.lfilter``;
- ``fit_arx_ls`` and ``refine_output_error`` on 30 000 samples (the §3.2 record length);
- ``fit_pi`` (NNLS and LM) on the 15 000-sample §2.2 record.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.signal

from workbench.hysteresis import PIModel, pi_output
from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import arx_regressors, fit_arx_ls
from workbench.ident.arx_output_error import refine_output_error
from workbench.ident.pi_fit import fit_pi
from workbench.ident.rls import RLS, rls_run, rls_update_kernel
from workbench.signals import arx_identification_excitation, pi_identification_excitation


def _per_call_ns(fn, args_list) -> np.ndarray:
    out = np.empty(len(args_list))
    clock = time.perf_counter_ns
    for i, args in enumerate(args_list):
        t0 = clock()
        fn(*args)
        out[i] = clock() - t0
    return out


def _unrolled_rls4(state, phi, y):
    """Hand-unrolled scalar RLS for p = 4, lambda = 1 (the alternative to numba)."""
    t0, t1, t2, t3 = state[0]
    p = state[1]
    f0, f1, f2, f3 = phi
    e = y - (f0 * t0 + f1 * t1 + f2 * t2 + f3 * t3)
    q0 = p[0] * f0 + p[1] * f1 + p[2] * f2 + p[3] * f3
    q1 = p[1] * f0 + p[5] * f1 + p[6] * f2 + p[7] * f3
    q2 = p[2] * f0 + p[6] * f1 + p[10] * f2 + p[11] * f3
    q3 = p[3] * f0 + p[7] * f1 + p[11] * f2 + p[15] * f3
    d = 1.0 + f0 * q0 + f1 * q1 + f2 * q2 + f3 * q3
    g = e / d
    state[0] = (t0 + q0 * g, t1 + q1 * g, t2 + q2 * g, t3 + q3 * g)
    q = (q0, q1, q2, q3)
    state[1] = [p[4 * i + j] - q[i] * q[j] / d for i in range(4) for j in range(4)]
    return state[0]


def _report(label: str, t_ns: np.ndarray) -> None:
    print(f"  {label:36s} median {np.median(t_ns):7.0f}  p99 {np.percentile(t_ns, 99):7.0f}")


def _median_s(fn, repeat: int = 7) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    plant = ARXModel.table_3_1()
    rng = np.random.default_rng(0)
    u = arx_identification_excitation().values
    y = plant.simulate(u) + 0.01 * rng.standard_normal(u.size)
    Phi, Y, _ = arx_regressors(u, y)
    n_steps = 20_000
    rows = [(np.ascontiguousarray(Phi[k]), float(Y[k])) for k in range(n_steps)]

    # warm up (numba compile / cache load)
    est = RLS.thesis_ampc()
    est.update(*rows[0])
    est.reset()

    print(f"RLS per step (p = 4), {n_steps} steps, ns:")
    t = _per_call_ns(est.update, rows)
    _report("RLS.update (njit kernel + wrapper)", t)
    th, P = np.full(4, 0.2), 0.1 * np.eye(4)
    work, diag = np.empty(4), np.empty(3)
    t = _per_call_ns(lambda phi, yy: rls_update_kernel(th, P, phi, yy, 1.0, work, diag), rows)
    _report("raw njit kernel call", t)
    state = [(0.2,) * 4, list((0.1 * np.eye(4)).ravel())]
    rows_t = [(tuple(r[0]), r[1]) for r in rows]
    t = _per_call_ns(lambda phi, yy: _unrolled_rls4(state, phi, yy), rows_t)
    _report("hand-unrolled pure Python", t)

    rls_run(Phi[:10], Y[:10], [0.2] * 4, 0.1)
    s = _median_s(lambda: rls_run(Phi, Y, [0.2] * 4, 0.1))
    print(f"rls_run: {s * 1e9 / Y.size:.1f} ns/sample over {Y.size} samples")

    plant.simulate(u[:10])
    num, den = plant.transfer_function()
    s1 = _median_s(lambda: plant.simulate(u))
    s2 = _median_s(lambda: scipy.signal.lfilter(num, den, u))
    print(f"ARXModel.simulate, {u.size} samples: {s1 * 1e3:.3f} ms (lfilter {s2 * 1e3:.3f} ms)")
    s = _median_s(lambda: fit_arx_ls(u, y))
    print(f"fit_arx_ls (na=nb=2, nk=1), {u.size} samples: {s * 1e3:.2f} ms")
    ls = fit_arx_ls(u, y)
    s = _median_s(lambda: refine_output_error(ls.model, u, y), repeat=3)
    print(f"refine_output_error from LS, {u.size} samples: {s * 1e3:.1f} ms")

    pim = PIModel.table_2_1()
    up = pi_identification_excitation().values
    yp = pi_output(pim, up) + 0.01 * rng.standard_normal(up.size)
    for method in ("nnls", "lm"):
        s = _median_s(lambda m=method: fit_pi(up, yp, pim.thresholds, m), repeat=3)
        print(f"fit_pi method={method}, {up.size} samples, N = 16: {s * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
