"""Table 6.1 on a rig over several seeds: each cell's median and min-max (issue 10, item 9).

    python scripts/seed_campaign.py                          # derived rig, seeds 0-4
    python scripts/seed_campaign.py --rig hw/pft1110-slow.toml --seeds 0,1
    python scripts/seed_campaign.py --ends                   # + both ends of the evidence interval

For every rig and seed it runs the thesis pipeline up to the metrics stage through the CLI,

    wb pipeline metrics --set acquire.rig=RIG --set trials.rig=RIG --set pipeline.seed=N
        --set trials.seed=N --set trials.controllers=[the six thesis variants]
        --set trials.extra=[]

so the PI and ARX models are identified again on that rig and seed (acquire -> identify ->
invert -> trials -> metrics, 10 s trials at 0.5 ms), then reads the ``case_metrics`` and
``pi_fit_summary`` artifacts. It prints, per rig, each cell's median and min-max over the
seeds beside Table 6.1, the count of the 24 cells whose median is no more than 2x the printed
value, MRAC's ratio at each reference, and the §2.2 PI fit error (identify stage).

``--ends`` adds the two corners of the evidence interval of workbench.rigs.derivation (the
fastest: K_u = K_p/0.5 with an 18 % loop; the slowest: K_u = K_p/0.45·(0.5/0.45) with a 12 %
loop), derived by the same procedure and written to data/derived_rigs/. The pipeline's
artifacts in data/ are overwritten by each run.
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
THESIS = ["feedforward", "pi", "mpc", "ampc_np3", "ampc_np5", "mrac"]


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


def end_rigs() -> list[Path]:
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
            f"{path.name}: K_u target {ku:.4f}, width {width:.0f} %, R = {p.driver_R_ohm:.3f} ohm"
        )
        out.append(path)
    return out


def run_one(rig: Path, seed: int, jobs: int | None) -> tuple[pd.DataFrame, pd.DataFrame]:
    cmd = [
        "wb", "pipeline", "metrics", "-q",
        "--set", f"acquire.rig={rig}", "--set", f"trials.rig={rig}",
        "--set", f"pipeline.seed={seed}", "--set", f"trials.seed={seed}",
        "--set", "trials.controllers=[" + ",".join(f'"{c}"' for c in THESIS) + "]",
        "--set", "trials.extra=[]",
    ]  # fmt: skip
    if jobs:
        cmd += ["--jobs", str(jobs)]
    subprocess.run(cmd, cwd=ROOT, check=True)
    metrics = pd.read_parquet(DATA / "metrics" / "case_metrics.parquet")
    fit = pd.read_parquet(DATA / "identify" / "pi_fit_summary.parquet")
    return metrics.assign(seed=seed), fit.assign(seed=seed)


def summarise(name: str, metrics: pd.DataFrame, fit: pd.DataFrame) -> None:
    from workbench.reference.catalogue import thesis_cell

    m = metrics[metrics["controller"].isin(THESIS)]
    g = m.groupby(["controller", "reference"])["max_ss_error_percent"]
    rows = []
    for (c, r), s in g:
        th = thesis_cell(c, r)
        med = float(s.median())
        rows.append((c, r, med, float(s.min()), float(s.max()), th, med / th))
    tab = pd.DataFrame(
        rows, columns=["controller", "ref", "median_%", "min_%", "max_%", "thesis_%", "ratio"]
    )
    tab["controller"] = pd.Categorical(tab["controller"], THESIS)
    tab = tab.sort_values(["controller", "ref"])
    print(f"\n=== {name}: {m['seed'].nunique()} seeds ===")
    print(tab.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    within = int((tab["ratio"] <= 2.0).sum())
    print(f"cells within 2x of Table 6.1 (median): {within} of {len(tab)}")
    mr = tab[tab["controller"] == "mrac"]
    print(
        "MRAC ratio: "
        + ", ".join(f"{r} {v:.2f}" for r, v in zip(mr["ref"], mr["ratio"], strict=True))
    )
    print(f"MRAC within 2.5x everywhere: {bool((mr['ratio'] <= 2.5).all())}")
    bad = m[m["status"] != "ok"]
    if len(bad):
        print(f"trials not ok: {len(bad)} ({', '.join(sorted(set(bad['case_id'])))})")
    cols = [c for c in fit.columns if "error" in c or c in ("method", "A_um_per_V")]
    print("§2.2 PI fit (identify stage pi_fit_summary), median over seeds:")
    print(
        fit.groupby("method")[[c for c in cols if c != "method"]]
        .median()
        .to_string(float_format=lambda v: f"{v:.3g}")
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--rig", action="append", help="rig file (repeatable); default hw/pft1110-sim.toml"
    )
    ap.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated seeds (default 0-4)")
    ap.add_argument("--ends", action="store_true", help="also both ends of the evidence interval")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes for the trials stage")
    ap.add_argument("--csv", type=Path, default=None, help="write every run's case metrics here")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rigs = [ROOT / r for r in (a.rig or ["hw/pft1110-sim.toml"])]
    if a.ends:
        rigs += end_rigs()
    every = []
    for rig in rigs:
        runs = [run_one(rig, s, a.jobs) for s in seeds]
        metrics = pd.concat([r[0] for r in runs], ignore_index=True)
        fit = pd.concat([r[1] for r in runs], ignore_index=True)
        summarise(rig.name, metrics, fit)
        every.append(metrics.assign(rig=rig.name))
    if a.csv:
        pd.concat(every, ignore_index=True).to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
