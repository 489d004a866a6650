"""Table 6.1 over five seeds at the derived point and both ends of its evidence interval.

    python scripts/seed_campaign.py                 # the derived point (wb pipeline seeds)
    python scripts/seed_campaign.py --ends          # + both ends (wb sweep table_6_1_ends)
    python scripts/seed_campaign.py --write-rigs    # the ends as rig files in data/derived_rigs/

The numbers are the pipeline's own: the seeds stage (workbench.stages.seeds: the six thesis
variants on the four references with trial seeds 0-4, each cell's median and min-max) on the
default rig, through ``wb pipeline seeds``, and the same stage on the two corners of the
evidence interval through ``wb sweep --from pipelines/sweeps/table_6_1_ends.toml``. Both are
cached: a second call re-runs nothing. The script prints, per rig, each cell's median and
min-max beside Table 6.1, the count of the 24 cells whose median is no more than 2x the
printed value, and MRAC's ratio at each reference (issue 10's goal). The report shows the
same tables (its "Table 6.1 at the derived point and both ends" section).

``--write-rigs`` derives the two corners by the fixed procedure of workbench.rigs.derivation
(the fastest: K_u = K_p/0.5 with an 18 % loop; the slowest: K_u = K_p/0.45·(0.5/0.45) with a
12 % loop) and writes them as rig files (the values of the sweep's ``[grid.rig]`` tables).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "thesis"
SWEEP = "pipelines/sweeps/table_6_1_ends.toml"
ENDS = DATA / "sweeps" / "table_6_1_ends" / "table_6_1_seeds.parquet"


def _set_value(text: str, key: str, value) -> str:
    """Replace ``value = ...`` of ``key`` in rig-file text (one ``{ value, unit, source }``)."""
    lit = (
        "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
        if isinstance(value, tuple)
        else repr(value)
    )
    pat = re.compile(rf"^({re.escape(key)} = \{{ value = )(.*?)(, unit = )", re.M)
    new, n = pat.subn(lambda m: m.group(1) + lit + m.group(3), text)
    if n != 1:
        raise ValueError(f"rig file: no single entry {key!r}")
    return new


def write_end_rigs() -> list[Path]:
    """Derive the two corners of the evidence interval and write them as rig files."""
    from workbench.rigs import derivation as D
    from workbench.rigs.sim import DEFAULT_RIG_FILE, params_from_toml

    low, _centre, high = D.ku_targets()
    base = params_from_toml(DEFAULT_RIG_FILE)
    text = DEFAULT_RIG_FILE.read_text(encoding="utf-8")
    out = []
    for name, ku, width in (("fast-end", low, 18.0), ("slow-end", high, 12.0)):
        p = D.derive_rig(base, ku, width).params
        t = text
        for key in ("driver_R_ohm", "a0_um_per_V", "weights_um_per_V", "thresholds_V"):
            val = getattr(p, key)
            t = _set_value(t, key, round(val, 4) if isinstance(val, float) else val)
        t = _set_value(t, "name", f"pft1110-sim-{name}")
        path = ROOT / "data" / "derived_rigs" / f"pft1110-sim-{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(t, encoding="utf-8")
        print(
            f"{path.name}: K_u target {ku:.4f}, width {width:.0f} %, R = {p.driver_R_ohm:.4f} "
            f"ohm, a0 = {p.a0_um_per_V:.4f} um/V"
        )
        out.append(path)
    return out


def summarise(name: str, table: pd.DataFrame) -> None:
    """Print one rig's ``table_6_1_seeds`` and the goal's figures."""
    from workbench.report.seed_spread import rig_summary

    cols = ["controller", "reference", "measured_percent", "min_percent", "max_percent"]
    tab = table[cols + ["thesis_percent", "ratio", "status"]].rename(
        columns={"measured_percent": "median_%", "min_percent": "min_%", "max_percent": "max_%"}
    )
    n = int(table["n_seeds"].max())
    print(f"\n=== {name}: median over {n} seeds ===")
    print(tab.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    s = rig_summary(table)
    print(f"cells within 2x of Table 6.1 (median): {s['n_within']} of {s['n_cells']}")
    print("MRAC ratio: " + ", ".join(f"{r} {v:.2f}" for r, v in s["mrac_ratios"].items()))
    print(f"MRAC within 2.5x everywhere: {s['mrac_within']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ends", action="store_true", help="also both ends of the evidence interval")
    ap.add_argument("--write-rigs", action="store_true", help="write the ends as rig files")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes")
    a = ap.parse_args(argv)
    if a.write_rigs:
        write_end_rigs()
    jobs = ["--jobs", str(a.jobs)] if a.jobs else []
    subprocess.run(["wb", "pipeline", "seeds", "-q", *jobs], cwd=ROOT, check=True)
    summarise(
        "derived point (hw/pft1110-sim.toml)",
        pd.read_parquet(DATA / "seeds" / "table_6_1_seeds.parquet"),
    )
    if a.ends:
        subprocess.run(["wb", "sweep", "--from", SWEEP, *jobs], cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL)  # fmt: skip
        ends = pd.read_parquet(ENDS)
        for rig, table in ends.groupby("rig", sort=False):
            summarise(str(rig), table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
