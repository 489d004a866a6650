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

Two passes, because the decorations depend on the axes' size: the number of ticks (and so
which tick labels there are) follows the axes' height and width, and a legend anchored at
``bbox_to_anchor=(x, 1)`` in axes coordinates moves with the axes' width (solved exactly).
The second pass measures at the final height, so the y tick labels it reserves room for are
the ones drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox

__all__ = ["PAD_IN", "place_column"]

#: Space between a decoration and the figure's edge or the next row's decorations, inches
#: (constrained layout's default ``w_pad`` and ``h_pad``).
PAD_IN = 3 / 72


@dataclass(frozen=True)
class _Margins:
    """What one axes' decorations take around its box, pixels: ``left``, ``top``,
    ``bottom``, and on the right the constraints ``(beyond, per_width)``: a decoration ends
    ``beyond + per_width * width`` right of the box (``per_width`` > 0 for a legend anchored
    in axes coordinates, which moves right as the axes grows)."""

    left: float
    top: float
    bottom: float
    right: tuple[tuple[float, float], ...]


def _decorations(ax: Axes, renderer) -> list[Bbox]:
    """The extents of what ``ax`` draws outside its box, but its legend (pixels)."""
    boxes = [
        ax.xaxis.get_tightbbox(renderer, for_layout_only=True),
        ax.yaxis.get_tightbbox(renderer, for_layout_only=True),
    ]
    if ax.title.get_text():
        boxes.append(ax.title.get_window_extent(renderer))
    for child in ax.child_axes:  # the secondary axes, placed on their parent first
        locator = child.get_axes_locator()
        child.apply_aspect(locator(child, renderer) if locator else None)
        boxes += [
            child.xaxis.get_tightbbox(renderer, for_layout_only=True),
            child.yaxis.get_tightbbox(renderer, for_layout_only=True),
        ]
    return [b for b in boxes if b is not None]


def _margins(ax: Axes, renderer) -> _Margins:
    box = ax.get_window_extent(renderer)
    found = _decorations(ax, renderer)
    right = [(max([b.x1 - box.x1 for b in found], default=0.0), 0.0)]
    legend = ax.get_legend()
    if legend is not None:
        extent = legend.get_window_extent(renderer)
        found.append(extent)
        anchor_x = legend.get_bbox_to_anchor().x0
        fraction = (anchor_x - box.x0) / box.width  # the anchor, in axes coordinates
        right.append((extent.x1 - anchor_x, max(fraction - 1.0, 0.0)))
    return _Margins(
        left=max(0.0, *(box.x0 - b.x0 for b in found)),
        top=max(0.0, *(b.y1 - box.y1 for b in found)),
        bottom=max(0.0, *(box.y0 - b.y0 for b in found)),
        right=tuple(right),
    )


def _place(fig: Figure, axes: Sequence[Axes], title: Text | None, renderer) -> None:
    width_px, height_px = fig.bbox.width, fig.bbox.height
    pad = PAD_IN * fig.dpi
    margins = [_margins(ax, renderer) for ax in axes]
    top = height_px - pad  # below the figure title, two pads from the first row's decorations
    if title is not None and title.get_text():
        title.set_y(1.0 - pad / height_px)
        title.set_verticalalignment("top")
        top -= title.get_window_extent(renderer).height + 2 * pad
    # rows of equal height, each between its own decorations, two pads apart
    used = sum(m.top + m.bottom for m in margins) + 2 * pad * (len(axes) - 1)
    row = max((top - pad - used) / len(axes), 1.0)
    left = max(m.left for m in margins) + pad
    # the widest axes whose every right-hand decoration ends a pad inside the figure
    room = width_px - left - pad
    width = min(
        (room - beyond) / (1.0 + per_width) for m in margins for beyond, per_width in m.right
    )
    width = max(width, 1.0)
    y1 = top
    for ax, m in zip(axes, margins, strict=True):
        y1 -= m.top
        ax.set_position(
            [left / width_px, (y1 - row) / height_px, width / width_px, row / height_px]
        )
        y1 -= row + m.bottom + 2 * pad


def place_column(fig: Figure, axes: Sequence[Axes], title: Text | None = None) -> None:
    """Place ``axes`` (one column, top to bottom, every axes of ``fig``) and the figure
    title ``title`` (the ``suptitle`` artist, or None) so that nothing they draw leaves the
    figure or meets another's decorations; the figure has no layout engine afterwards."""
    if not axes:
        raise ValueError("axes: give at least one axes to place")
    fig.set_layout_engine("none")
    renderer = fig.canvas.get_renderer()
    for _ in range(2):
        _place(fig, axes, title, renderer)
