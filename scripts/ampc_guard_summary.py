"""Summarise an AMPC guard sweep: Table 6.1's error and the rejected / projected fractions.

    wb sweep --from pipelines/sweeps/ampc_guard.toml        # prints the traces.parquet path
    python scripts/ampc_guard_summary.py data/thesis/sweeps/sweep-<id>/traces.parquet

For each setting of the sweep (column ``trials.options``) and case: the max steady-state
error in % of the 10 µm amplitude (t >= 5 s, as the metrics stage), the fraction of the
steady-state steps whose RLS estimate was rejected (``est_degenerate``, the freeze; over half
is "adaptation frozen", workbench.report.claims) and the fraction projected onto
b̂1 = b1_min (``est_projected``).
"""

from __future__ import annotations

import sys

import pandas as pd

from workbench.report.claims import rejected_fractions

STEADY_STATE_START_S = 5.0  # the metrics stage's default (pipelines/thesis.toml)
AMPLITUDE_UM = 10.0  # the references' amplitude (§2.4)


def main(path: str) -> int:
    df = pd.read_parquet(path)
    for setting, g in df.groupby("trials.options", sort=False):
        rejected = rejected_fractions(g, STEADY_STATE_START_S)
        print(setting)
        for case, t in g.groupby("case_id"):
            ss = t[t["t_s"] >= STEADY_STATE_START_S]
            err = 100.0 * ss["e_um"].abs().max() / AMPLITUDE_UM
            print(
                f"  {case}: {err:.3g} % (rejected {100 * rejected.get(case, 0.0):.3g} %, "
                f"projected {100 * ss['est_projected'].mean():.3g} %)"
            )
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python scripts/ampc_guard_summary.py TRACES.parquet")
    sys.exit(main(sys.argv[1]))
