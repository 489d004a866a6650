"""Compare the artifacts of two pipeline runs: data (columns, dtypes, values, units) and metadata.

Usage::

    python scripts/compare_artifacts.py DATA_DIR_A DATA_DIR_B [--skip compute_times,compute_time]

For every ``<stage>/<artifact>.parquet`` present in either directory it prints one line:
``same data`` (columns, dtypes and every value bitwise equal, NaN equal to NaN, and the same
column units), or what differs. After the data lines it lists the metadata keys whose values
differ (code hashes are expected to change with the code). Exit code 1 if any deterministic
artifact's data differ, else 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

META_KEY = b"workbench"


def _meta(path: Path) -> dict:
    md = pq.read_schema(path).metadata or {}
    return json.loads(md.get(META_KEY, b"{}"))


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _same_values(a: pd.Series, b: pd.Series) -> bool:
    if a.dtype != b.dtype:
        return False
    if a.dtype.kind in "fc":
        x, y = a.to_numpy(), b.to_numpy()
        return bool(np.array_equal(x, y, equal_nan=True))
    xa = a.astype(object).where(a.notna(), None).tolist()
    xb = b.astype(object).where(b.notna(), None).tolist()
    return bool(xa == xb)


def data_difference(pa_: Path, pb: Path) -> str:
    """'' when the two artifacts hold the same data, else what differs."""
    a, b = pd.read_parquet(pa_), pd.read_parquet(pb)
    if list(a.columns) != list(b.columns):
        only_a = sorted(set(a.columns) - set(b.columns))
        only_b = sorted(set(b.columns) - set(a.columns))
        return f"columns differ: only in A {only_a}, only in B {only_b} (or their order)"
    if len(a) != len(b):
        return f"row count {len(a)} vs {len(b)}"
    bad = [c for c in a.columns if not _same_values(a[c], b[c])]
    if bad:
        return f"values differ in {bad[:8]}"
    ua, ub = _meta(pa_).get("units", {}), _meta(pb).get("units", {})
    if ua != ub:
        return f"units differ: {sorted(k for k in set(ua) | set(ub) if ua.get(k) != ub.get(k))}"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument(
        "--skip", default="compute_times,compute_time", help="non-deterministic artifacts"
    )
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    names = sorted(
        {p.relative_to(args.a).as_posix() for p in args.a.glob("*/*.parquet")}
        | {p.relative_to(args.b).as_posix() for p in args.b.glob("*/*.parquet")}
    )
    failed = 0
    meta_diffs: dict[str, list[str]] = {}
    for name in names:
        pa_, pb = args.a / name, args.b / name
        stem = Path(name).stem
        if not pa_.exists() or not pb.exists():
            print(f"{name}: only in {'B' if not pa_.exists() else 'A'}")
            failed += stem not in skip
            continue
        if stem in skip:
            print(f"{name}: not deterministic, skipped")
            continue
        diff = data_difference(pa_, pb)
        print(f"{name}: {'same data' if not diff else diff}")
        failed += bool(diff)
        ma, mb = _flatten(_meta(pa_)), _flatten(_meta(pb))
        keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
        if keys:
            meta_diffs[name] = keys
    print("\nmetadata keys that differ:")
    for name, keys in meta_diffs.items():
        print(f"  {name}: {', '.join(keys)}")
    print(f"\n{len(names)} artifacts, {failed} with different data")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
