"""The run's rerun recording: its size against the traces' Parquet, and its write time.

Usage::

    python benchmarks/bench_recording.py [--data data/thesis] [--repeats 3]

Rebuilds ``recording.rrd`` from a built run's artifacts (``<data>/trials/*.parquet`` and
``<data>/identify/*_fit_trace.parquet``) the way the report stage does (the main campaign's
trials and every labelled extra, both identification runs), into a temporary directory, and
prints: the number of trials in the recording against the cases in ``trial_status``, the
recording's size, the traces' Parquet size and their ratio (issue 15: <= 2x and <= 60 MB for
the default run), and the median write time (splitting the artifacts apart, which the figures
share, is timed separately).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from workbench.pipeline import read_artifact
from workbench.report.inputs import trials_from_artifacts
from workbench.report.write import labelled_trials
from workbench.trace.rerun_sink import build_recording, read_recording_trials


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("data/thesis"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    d = args.data
    traces_path = d / "trials" / "traces.parquet"
    if not traces_path.is_file():
        raise SystemExit(f"data: no {traces_path} (build the run first: wb pipeline all)")
    traces = read_artifact(traces_path)
    times = read_artifact(d / "trials" / "compute_times.parquet")
    status = read_artifact(d / "trials" / "trial_status.parquet")
    ident = {
        "pi": read_artifact(d / "identify" / "pi_fit_trace.parquet"),
        "arx": read_artifact(d / "identify" / "arx_fit_trace.parquet"),
    }
    split_s, write_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "recording.rrd"
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            trials = trials_from_artifacts(traces, compute_times=times, trial_status=status)
            trials = {**trials, **labelled_trials(traces, times, status)}
            t1 = time.perf_counter()
            build_recording(out, trials, ident, parameters={"data": str(d)})
            t2 = time.perf_counter()
            split_s.append(t1 - t0)
            write_s.append(t2 - t1)
        size = out.stat().st_size
        n_back = len(read_recording_trials(out))
    parquet = traces_path.stat().st_size
    print(f"trials in recording       {n_back} of {len(status)} cases in trial_status")
    print(f"recording.rrd             {size / 1e6:.1f} MB")
    print(f"traces.parquet            {parquet / 1e6:.1f} MB")
    print(f"ratio rrd / parquet       {size / parquet:.2f} (target <= 2, and <= 60 MB)")
    print(f"split artifacts (median)  {statistics.median(split_s):.2f} s over {args.repeats}")
    print(f"write recording (median)  {statistics.median(write_s):.2f} s over {args.repeats}")


if __name__ == "__main__":
    main()
