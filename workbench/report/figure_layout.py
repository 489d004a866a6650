"""The registry figures' layout: one column of axes placed around what they carry.

Every registry figure (:mod:`workbench.report.plots`) is one column of full-width axes under
a figure title, each axes with its tick labels and axis labels, maybe a title above it
(the subtitle, a zoom's window), a legend outside to the right and a secondary "% of
amplitude" axis on the right. matplotlib's constrained layout placed them before; it measures
every axes' whole tight bounding box twice, and a figure with a layout engine is drawn twice
by ``savefig`` (once without output, to lay it out): about 40 % of a figure's time in all.
:func:`place_column` lays such a column out directly, as constrained layout does (the same
pads, every axes as tall as the others, their left and right edges aligned), from the
extents of the decorations alone, so the figure is then drawn once.

The decorations depend on the axes' size (the number of ticks, and so which tick labels
there are, follows the axes' height and width; a legend anchored at ``bbox_to_anchor=(x, 1)``
in axes coordinates moves with the axes' width, which is solved exactly), so the column is
solved in two steps, each measuring what does not change in the other: the rows' heights
from what is above and below each axes (the x axis's tick labels and label, whose height
does not depend on the width; the title; the legend), then the common left and right edges
from what is beside them (the y axes' tick labels and labels, measured at the final height,
so they are the ones drawn; the legend; the secondary axes). When a y axis reaches higher or
lower than its row left room for (a tick label at an untitled axes' top), the rows are
solved again with that room and the y axes measured again.
"""

from __future__ import annotations

from collections.abc import Sequence

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox

__all__ = ["PAD_IN", "place_column"]

#: Space between a decoration and the figure's edge or the next row's decorations, inches
#: (constrained layout's default ``w_pad`` and ``h_pad``).
PAD_IN = 3 / 72


def _boxes(boxes) -> list[Bbox]:
    return [b for b in boxes if b is not None]


def _x_axes(ax: Axes, renderer) -> list[Bbox]:
    """The extents of ``ax``'s x axes (its own and its secondary axes'), pixels."""
    boxes = [ax.xaxis.get_tightbbox(renderer, for_layout_only=True)]
    boxes += [c.xaxis.get_tightbbox(renderer, for_layout_only=True) for c in ax.child_axes]
    return _boxes(boxes)


def _title_and_legend(ax: Axes, renderer) -> list[Bbox]:
    boxes = [ax.title.get_window_extent(renderer)] if ax.title.get_text() else []
    if ax.get_legend() is not None:
        boxes.append(ax.get_legend().get_window_extent(renderer))
    return boxes


def _beside(ax: Axes, renderer) -> list[Bbox]:
    """The extents of ``ax``'s y axes (its own and its secondary axes', these placed on
    their parent first), pixels."""
    boxes = [ax.yaxis.get_tightbbox(renderer, for_layout_only=True)]
    for child in ax.child_axes:
        locator = child.get_axes_locator()
        child.apply_aspect(locator(child, renderer) if locator else None)
        boxes.append(child.yaxis.get_tightbbox(renderer, for_layout_only=True))
    return _boxes(boxes)


def _reach(ax: Axes, boxes: list[Bbox], renderer) -> tuple[float, float, float, float]:
    """How far ``boxes`` reach beyond ``ax``'s box: (left, right, top, bottom), pixels."""
    box = ax.get_window_extent(renderer)
    return (
        max([0.0, *(box.x0 - b.x0 for b in boxes)]),
        max([0.0, *(b.x1 - box.x1 for b in boxes)]),
        max([0.0, *(b.y1 - box.y1 for b in boxes)]),
        max([0.0, *(box.y0 - b.y0 for b in boxes)]),
    )


def _place_rows(fig: Figure, axes: Sequence[Axes], top: float, room: list[tuple[float, float]]):
    """Give every axes the same height between the figure title's bottom ``top`` and the
    figure's bottom, each row keeping ``room[i]`` (above, below) pixels for its decorations
    and two pads from the next; the left and right edges are kept."""
    height_px = fig.bbox.height
    pad = PAD_IN * fig.dpi
    used = sum(a + b for a, b in room) + 2 * pad * (len(axes) - 1)
    row = max((top - pad - used) / len(axes), 1.0)
    y1 = top
    for ax, (above, below) in zip(axes, room, strict=True):
        y1 -= above
        x0, _, w, _ = ax.get_position().bounds
        ax.set_position([x0, (y1 - row) / height_px, w, row / height_px])
        y1 -= row + below + 2 * pad


def _place_edges(fig: Figure, axes: Sequence[Axes], renderer, x_reach) -> list:
    """The common left and right edges: the widest axes whose every decoration beside it
    (``x_reach``: the x axes' (left, right) reach, measured before) ends a pad inside the
    figure. Returns how far each axes' y axes reach (above, below) its box."""
    width_px = fig.bbox.width
    pad = PAD_IN * fig.dpi
    left, ends, y_room = 0.0, [], []  # ends: (beyond, per_width) right of the box
    for ax, (x_left, x_right) in zip(axes, x_reach, strict=True):
        r_left, r_right, r_top, r_bottom = _reach(ax, _beside(ax, renderer), renderer)
        y_room.append((r_top, r_bottom))
        left = max(left, r_left, x_left)
        ends.append((max(r_right, x_right), 0.0))
        legend = ax.get_legend()
        if legend is not None:
            box = ax.get_window_extent(renderer)
            anchor = legend.get_bbox_to_anchor().x0
            extent = legend.get_window_extent(renderer)
            ends.append((extent.x1 - anchor, max((anchor - box.x0) / box.width - 1.0, 0.0)))
    left += pad
    room = width_px - left - pad
    width = max(min((room - beyond) / (1.0 + per) for beyond, per in ends), 1.0)
    for ax in axes:
        _, y0, _, h = ax.get_position().bounds
        ax.set_position([left / width_px, y0, width / width_px, h])
    return y_room


def place_column(fig: Figure, axes: Sequence[Axes], title: Text | None = None) -> None:
    """Place ``axes`` (one column, top to bottom, every axes of ``fig``) and the figure
    title ``title`` (the ``suptitle`` artist, or None) so that nothing they draw leaves the
    figure or meets another's decorations; the figure has no layout engine afterwards."""
    if not axes:
        raise ValueError("axes: give at least one axes to place")
    fig.set_layout_engine("none")
    renderer = fig.canvas.get_renderer()
    pad = PAD_IN * fig.dpi
    top = fig.bbox.height - pad  # the figure title's bottom, two pads above the first row
    if title is not None and title.get_text():
        title.set_y(1.0 - pad / fig.bbox.height)
        title.set_verticalalignment("top")
        top -= title.get_window_extent(renderer).height + 2 * pad
    # above and below each axes: its x axes, its title, its legend (their heights do not
    # depend on the axes' width); beside it, the x axes' end tick labels
    x_boxes = [_x_axes(ax, renderer) for ax in axes]
    room = [
        _reach(ax, x + _title_and_legend(ax, renderer), renderer)[2:]
        for ax, x in zip(axes, x_boxes, strict=True)
    ]
    x_reach = [_reach(ax, x, renderer)[:2] for ax, x in zip(axes, x_boxes, strict=True)]
    for _ in range(2):
        _place_rows(fig, axes, top, room)
        y_room = _place_edges(fig, axes, renderer, x_reach)
        grown = [(max(a, ya), max(b, yb)) for (a, b), (ya, yb) in zip(room, y_room, strict=True)]
        if grown == room:
            return
        room = grown
