"""The registry figures' one-column layout (workbench.report.figure_layout): every decoration
inside the figure and clear of the other axes and of each other, for every plot kind."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.transforms import Bbox
from test_report_figures import make_ident, make_sim, make_trace

from workbench.report.figure_layout import place_column
from workbench.report.figure_specs import REPORT_FIGURES, figure_spec
from workbench.report.plots import draw

#: One figure of every kind, and the zoomed input, error and tracking figures (two rows),
#: the four-row estimates and the compute figure whose title has two lines.
NUMBERS = sorted(
    set({s.kind: s.number for s in reversed(REPORT_FIGURES)}.values())
    | {"2.9", "4.14", "4.15", "4.16", "4.12", "4.11", "5.5", "B.2"}
)


def _frame(number: str) -> pd.DataFrame:
    spec = figure_spec(number)
    if spec.source == "trial":
        est = ("a1", "a2", "b1", "b2") if spec.controller.startswith("ampc") else ()
        est = ("alpha", "beta", "gamma") if spec.controller == "mrac" else est
        df = make_trace(spec.reference, n=20000, est=est)
        if spec.kind == "compute":  # a few outliers: the axis is cut, the title has 2 lines
            df.loc[::997, "compute_ns"] = 1e6
        return df
    if spec.source == "ident:arx":
        return make_ident(dt_s=0.0005).assign(y_least_squares_um=lambda d: d["y_model_um"])
    if spec.source.startswith("ident:"):
        return make_ident()
    if spec.source == "sim:bouc_wen_loop":
        u = np.linspace(0, 1, 500)
        return pd.DataFrame({"u": np.sin(2 * np.pi * 2 * u), "y": np.cos(u)})
    if spec.source == "sim:mrac_simulation":
        return make_sim(600)
    return pd.DataFrame(
        {
            "reference": np.repeat(["yd1", "yd2"], 6),
            "iteration": np.tile(np.arange(6), 2),
            "max_error_percent": np.geomspace(20, 0.2, 12),
            "sensor_floor_percent": np.repeat([0.1, 0.3], 6),
        }
    )


def _decorations(fig) -> list[tuple[str, int, Bbox]]:
    """(what, row, extent) of everything drawn outside the axes' boxes; row -1: the figure."""
    r = fig.canvas.get_renderer()
    out = [("figure title", -1, fig._suptitle.get_window_extent(r))]
    for i, ax in enumerate(fig.axes):
        out.append(("x axis", i, ax.xaxis.get_tightbbox(r)))
        out.append(("y axis", i, ax.yaxis.get_tightbbox(r)))
        out += [("secondary axis", i, c.get_tightbbox(r)) for c in ax.child_axes]
        if ax.title.get_text():
            out.append(("title", i, ax.title.get_window_extent(r)))
        if ax.get_legend() is not None:
            out.append(("legend", i, ax.get_legend().get_window_extent(r)))
    return [(w, i, b) for w, i, b in out if b is not None]


def _overlap(a: Bbox, b: Bbox) -> bool:
    return min(a.x1, b.x1) - max(a.x0, b.x0) > 0.5 and min(a.y1, b.y1) - max(a.y0, b.y0) > 0.5


@pytest.mark.parametrize("number", NUMBERS)
def test_every_decoration_is_inside_the_figure_and_clear_of_the_others(number):
    fig = draw(figure_spec(number), _frame(number))
    try:
        fig.canvas.draw()  # the ticks and labels that are saved
        r = fig.canvas.get_renderer()
        page = fig.bbox
        boxes = [ax.get_window_extent(r) for ax in fig.axes]
        found = _decorations(fig)
        for what, row, b in found:
            inside = b.x0 >= page.x0 - 0.5 and b.x1 <= page.x1 + 0.5
            assert inside and b.y0 >= page.y0 - 0.5 and b.y1 <= page.y1 + 0.5, (what, row, b)
            for j, box in enumerate(boxes):  # off every axes box (its own: the legend)
                if j != row or what in ("legend", "title"):
                    assert not _overlap(b, box), (what, row, "meets axes", j)
        # decorations of different rows (and the figure title) never meet; in one row the
        # legend and the title meet nothing else
        for k, (w1, r1, b1) in enumerate(found):
            for w2, r2, b2 in found[k + 1 :]:
                if r1 != r2 or {w1, w2} & {"legend", "title"}:
                    assert not _overlap(b1, b2), (w1, r1, w2, r2)
    finally:
        plt.close(fig)


def test_rows_are_equally_tall_and_aligned():
    fig = draw(figure_spec("4.11"), _frame("4.11"))
    try:
        pos = [ax.get_position() for ax in fig.axes]
        assert len(pos) == 4
        assert max(p.height for p in pos) - min(p.height for p in pos) < 1e-9
        assert {round(p.x0, 9) for p in pos} == {round(pos[0].x0, 9)}
        assert {round(p.x1, 9) for p in pos} == {round(pos[0].x1, 9)}
        assert all(a.y0 > b.y1 for a, b in zip(pos, pos[1:], strict=False))  # top to bottom
    finally:
        plt.close(fig)


def test_a_wider_legend_narrows_the_axes_and_stays_inside():
    widths = []
    for label in ("y", "a much longer legend entry, as the ARX comparison has"):
        fig, ax = plt.subplots(figsize=(10.0, 4.2), dpi=120)
        ax.plot([0, 1], [0, 1], label=label)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        place_column(fig, fig.axes)
        fig.canvas.draw()
        extent = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
        assert extent.x1 <= fig.bbox.x1
        widths.append(ax.get_position().width)
        plt.close(fig)
    assert widths[1] < widths[0]


def test_no_axes_is_a_named_error():
    fig = plt.figure()
    try:
        with pytest.raises(ValueError, match="axes"):
            place_column(fig, [])
    finally:
        plt.close(fig)
