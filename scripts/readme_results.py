"""Rebuild the README's results block from this run's artifacts (no hand snapshot).

Usage::

    wb pipeline all && python scripts/readme_results.py            # rewrite README.md in place
    python scripts/readme_results.py --check                       # exit 1 if README differs

The block between ``<!-- results:begin -->`` and ``<!-- results:end -->`` in README.md is
replaced by tables built from ``data/thesis/``: Table 6.1 (ours beside the thesis, with the
count of thesis cells no more than 2x worse than printed), the identified PI and ARX models,
the learning stage's ILC convergence and the §4.4 compute times of the run. Labels come from
the catalogue.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

from workbench.markdown import pipe_table
from workbench.reference.catalogue import REFERENCES, variant
from workbench.report.seed_medians import table_6_1_by_median

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def _g(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    s = f"{x:.{digits}g}"
    return "0" if s in ("-0", "-0.0") else s


def table_6_1_block(t61: pd.DataFrame) -> str:
    refs = [r for r in REFERENCES if r in set(t61["reference"])]
    rows, within, counted = [], 0, 0
    for key in dict.fromkeys(t61["controller"]):
        cells = []
        for r in refs:
            sel = t61[(t61.controller == key) & (t61.reference == r)]
            if sel.empty:
                cells.append("")
                continue
            x = sel.iloc[0]
            ours = f"**{_g(x.measured_percent)}**"
            if math.isfinite(x.get("min_percent", math.nan)):  # a median over seeds
                ours += f" [{_g(x.min_percent)}–{_g(x.max_percent)}]"
            if x.status != "ok":
                ours += f" ({x.status})"
            if math.isfinite(x.thesis_percent):
                extra = _g(x.thesis_percent)
                text = x.thesis_text_percent
                if math.isfinite(text) and text != x.thesis_percent:
                    extra += f"; text {_g(text)}"
                ours += f" ({extra})"
                counted += 1
                within += bool(x.status == "ok" and x.measured_percent <= 2 * x.thesis_percent)
            cells.append(ours)
        rows.append([variant(key).label, *cells])
    head = ["controller", *(f"{REFERENCES[r].short_label}" for r in refs)]
    n = t61["n_seeds"].max() if "n_seeds" in t61.columns else math.nan
    seeds = f"the median over {int(n)} trial seeds" if math.isfinite(n) else "seed 0 only"
    note = (
        f"\n\n{within} of the {counted} thesis cells are no more than 2× worse than printed "
        f"(the issue-10 criterion; {seeds})."
    )
    return pipe_table(head, rows) + note


def identification_block(pi: pd.DataFrame, arx: pd.DataFrame) -> str:
    pi_rows = [
        [
            r.method,
            _g(r.A_um_per_V),
            _g(r.sum_mu_um_per_V),
            _g(r.fit_error_percent),
            _g(r.rms_error_percent),
        ]
        for r in pi.itertuples()
    ]
    pi_t = pipe_table(
        ["PI fit", "A (µm/V)", "Σμ (µm/V)", "peak error (% of range)", "RMS error (% of range)"],
        pi_rows,
    )
    arx_rows = [
        [
            r.model,
            _g(r.b1, 4),
            _g(r.b2, 4),
            _g(r.a1, 5),
            _g(r.a2, 4),
            _g(r.dc_gain_um_per_V, 4),
            f"{_g(r.pole1_abs, 4)}, {_g(r.pole2_abs, 3)}",
            _g(r.fit_percent),
        ]
        for r in arx.itertuples()
    ]
    arx_t = pipe_table(
        ["ARX model", "b₁", "b₂", "a₁", "a₂", "DC gain (µm/V)", "|poles|", "simulation fit (%)"],
        arx_rows,
    )
    return pi_t + "\n\n" + arx_t


def compute_block(ct: pd.DataFrame) -> str:
    rows = []
    for key, g in ct.groupby("controller", sort=False):
        th = g["thesis_mean_us"].dropna()
        rows.append(
            [
                variant(key).label,
                _g(g["median_us"].median()),
                _g(g["p99_us"].median()),
                _g(th.mean(), 4) if len(th) else "—",
            ]
        )
    return pipe_table(["controller", "median (µs)", "p99 (µs)", "thesis mean (µs)"], rows)


def learning_block(conv: pd.DataFrame) -> str:
    """Inverse-model ILC per reference (the learning stage, beyond the thesis): measured max
    error at iteration 1, 10 and the last, the first iteration at <= 0.1 %, the sensor floor,
    the replay on an unseen noise seed, the true displacement error and the stop status."""
    rows = []
    for ref in [r for r in REFERENCES if r in set(conv["reference"])]:
        g = conv[conv.reference == ref].sort_values("iteration")
        at = dict(zip(g.iteration, g.max_error_percent, strict=True))
        last = g.iloc[-1]
        hit = g[g.max_error_percent <= 0.1]
        rows.append(
            [
                REFERENCES[ref].short_label,
                " / ".join(_g(at.get(k, math.nan)) for k in (1, 10, int(last.iteration))),
                str(int(hit.iteration.iloc[0])) if len(hit) else "—",
                f"{_g(last.sensor_floor_percent)}; {_g(last.final_floor_ratio)}",
                _g(last.replay_max_error_percent),
                _g(last.final_max_true_error_percent),
                str(last.status),
            ]
        )
    n = int(conv.iteration.max())
    return pipe_table(
        [
            "reference",
            f"iteration 1 / 10 / {n} (%)",
            "first ≤ 0.1 %",
            "sensor floor (%); final ÷ floor",
            "replay, unseen seed (%)",
            "true displacement (%)",
            "status",
        ],
        rows,
    )


def results_block(data: Path) -> str:
    t61 = pd.read_parquet(data / "metrics" / "table_6_1.parquet")
    seeds = data / "seeds" / "table_6_1_seeds.parquet"  # the thesis cells over seeds
    if seeds.is_file():
        t61 = table_6_1_by_median(t61, pd.read_parquet(seeds))
    ct = pd.read_parquet(data / "metrics" / "compute_time.parquet")
    pi = pd.read_parquet(data / "identify" / "pi_fit_summary.parquet")
    arx = pd.read_parquet(data / "identify" / "arx_models.parquet")
    conv = pd.read_parquet(data / "learning" / "learning_convergence.parquet")
    return "\n".join(
        [
            BEGIN,
            "#### Table 6.1: maximum steady-state tracking error, % of the 10 µm amplitude",
            "",
            "Each cell: **ours** (a thesis cell: the median [min–max] over the seeds stage's "
            "trial seeds) (thesis Table 6.1; the thesis's text where it differs, ERRATA 9).",
            "",
            table_6_1_block(t61),
            "",
            "#### Identification on the rig (§2.2 PI fit, §3.2 ARX; ERRATA 2, 3)",
            "",
            identification_block(pi, arx),
            "",
            "#### Inverse-model ILC, the learning stage (beyond the thesis; max error, % of 10 µm)",
            "",
            learning_block(conv),
            "",
            "#### §4.4 computation time per step (one sample run; not deterministic)",
            "",
            compute_block(ct),
            END,
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "thesis")
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--check", action="store_true", help="exit 1 if the README block differs")
    args = ap.parse_args(argv)
    text = args.readme.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        print(f"readme: no {BEGIN} ... {END} block in {args.readme}", file=sys.stderr)
        return 2
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = head + results_block(args.data) + tail
    if args.check:
        if new != text:
            print("readme: the results block differs from this run's artifacts", file=sys.stderr)
            return 1
        return 0
    args.readme.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
