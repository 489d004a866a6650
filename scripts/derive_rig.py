"""Run the fixed rig derivation (workbench.rigs.derivation) and print the rig-file values.

    python scripts/derive_rig.py            # the derived point and the evidence interval

For each §3.4 target K_u (Z–N P rule, PI rule, mirror of the P rule) and each Table 1.1
width (12, 15, 18 %) it prints the driver resistance, τ = R·C, K_u and P_u at the result,
the hysteresis scale s and linear term a0, the width and gain of the Table 1.1 measurement,
what the driver lag adds to the width, and the stroke. The centre line (K_u = K_p / 0.45,
15 %) is the default rig, hw/pft1110-sim.toml. Table 6.1 is not used.
"""

from __future__ import annotations

import sys
import time

from workbench.rigs import derivation as D
from workbench.rigs.sim import DEFAULT_RIG_FILE, params_from_toml


def main() -> int:
    start = params_from_toml(DEFAULT_RIG_FILE)
    targets = D.ku_targets()
    print(f"K_u targets (low, centre, high): {', '.join(f'{k:.4f}' for k in targets)}")
    print(f"gain target (Table 3.1 DC gain, a2 = -0.01666): {D.gain_target_um_per_V():.4f} um/V")
    cols = "K_u_target width_% R_ohm tau_ms at_bound K_u P_u_samples s a0 gain lag_pts stroke_um"
    print(cols)
    for width in D.WIDTH_TARGETS_PERCENT:
        for ku in targets:
            t0 = time.perf_counter()
            r = D.derive_rig(start, ku, width)
            h, d = r.hysteresis, r.driver
            print(
                f"{ku:.4f} {width:.0f} {d.R_ohm:.3f} {d.tau_s * 1e3:.4f} {d.at_bound} "
                f"{d.ultimate.k_u:.4f} {d.ultimate.p_u_samples:.2f} {h.s:.5f} "
                f"{h.a0_um_per_V:.5f} {h.gain_um_per_V:.4f} {r.width_lag_points:.4f} "
                f"{h.stroke_um:.1f}  ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
