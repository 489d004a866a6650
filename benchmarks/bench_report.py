"""The report's figures: CPU per figure, by phase, and the whole report written serially.

Usage::

    python benchmarks/bench_report.py [--data data/thesis] [--repeats 3]

From a built run's artifacts (``<data>/<stage>/*.parquet``, the report stage's inputs), draws
every registry figure in this process ``--repeats`` times and prints the median CPU seconds
(``time.process_time``: the figures' cost whatever else the machine runs) of all of them and
of each phase: the plot (artists), the layout (:mod:`workbench.report.figure_layout`), the
draw and the PNG encoding (:func:`workbench.report.png.figure_png` minus the draw). Then
writes the whole report (:func:`workbench.report.write.write_report`, serial map, no figure
cache, the recording included) into a temporary directory ``--repeats`` times and prints its
median wall and CPU seconds. A pool of ``n`` workers draws the figures in about 1/n of their
CPU time, with the rest of the report written meanwhile.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import tomllib
from pathlib import Path

import matplotlib.pyplot as plt

from workbench.pipeline import read_artifact
from workbench.report.figure_specs import REPORT_FIGURES
from workbench.report.inputs import ReportInputs
from workbench.report.png import figure_png
from workbench.report.write import ReportOptions, write_report
from workbench.stages.report import mrac_settings_frame

PHASES = ("plot", "layout", "draw", "encode")


def _inputs(data: Path) -> ReportInputs:
    with open("pipelines/thesis.toml", "rb") as fh:
        names = set(tomllib.load(fh)["stages"]["report"]["inputs"])
    found = {p.stem: read_artifact(p) for p in data.glob("*/*.parquet") if p.stem in names}
    return ReportInputs.from_artifacts(found, mrac_settings_frame())


def _figure_phases(inputs: ReportInputs) -> dict[str, float]:
    """CPU seconds of each phase over every figure the run can draw."""
    import workbench.report.plots as plots
    from workbench.report.figure_layout import place_column

    data = inputs.figure_data()
    total = dict.fromkeys(PHASES, 0.0)
    for spec in REPORT_FIGURES:
        df, _why = data.lookup(spec)
        if df is None:
            continue
        t0 = time.process_time()
        fig, axes = plots.PLOTS[spec.kind].draw(spec, df)
        plots._finish(axes)
        t1 = time.process_time()
        place_column(fig, fig.axes, plots._TITLES.get(fig))
        t2 = time.process_time()
        fig.canvas.draw()
        t3 = time.process_time()
        figure_png(fig)
        t4 = time.process_time()
        plt.close(fig)
        # figure_png draws again: its encoding is its time less one draw
        spent = (t1 - t0, t2 - t1, t3 - t2, (t4 - t3) - (t3 - t2))
        for phase, s in zip(PHASES, spent, strict=True):
            total[phase] += s
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("data/thesis"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if not (args.data / "trials" / "traces.parquet").is_file():
        raise SystemExit(f"data: no run in {args.data} (build it first: wb pipeline all)")
    inputs = _inputs(args.data)
    n = sum(inputs.figure_data().lookup(s)[0] is not None for s in REPORT_FIGURES)
    runs = [_figure_phases(inputs) for _ in range(args.repeats)]
    med = {p: statistics.median(r[p] for r in runs) for p in PHASES}
    all_s = statistics.median(sum(r.values()) for r in runs)
    each_ms = 1000 * all_s / n
    print(f"figures: {n}, median of {args.repeats}: {all_s:.2f} CPU s ({each_ms:.0f} ms each)")
    print("  " + ", ".join(f"{p} {med[p]:.2f} s" for p in PHASES))
    wall, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            write_report(Path(tmp) / f"run{i}", inputs, ReportOptions(run_name="bench"))
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    print(
        f"write_report (serial, no figure cache): median {statistics.median(wall):.2f} s wall, "
        f"{statistics.median(cpu):.2f} CPU s"
    )


if __name__ == "__main__":
    main()
