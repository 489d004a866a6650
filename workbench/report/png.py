"""PNG files of drawn figures, encoded here: the Agg canvas's pixels, about twice as fast as
``savefig`` writes them.

Pillow (which ``savefig`` uses) tries every PNG row filter on every row and keeps the best;
for a plot (mostly flat colour) the filters win little, and trying them costs about as much
as the compression itself. :func:`figure_png` writes each row unfiltered (filter type 0)
and compresses with zlib at :data:`PNG_COMPRESS_LEVEL`: the same pixels as ``savefig``
(the figure drawn on its Agg canvas at its own dpi, RGBA, 8 bits), the same ``Software``
text and resolution (``pHYs``) chunks, in files about a fifth larger than ``savefig``'s
default (zlib level 6, filtered).
"""

from __future__ import annotations

import struct
import zlib

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["PNG_COMPRESS_LEVEL", "encode_png", "figure_png"]

#: zlib level of the figures' PNG files (1: fastest; the pixels do not depend on it).
PNG_COMPRESS_LEVEL = 1

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: What ``savefig`` writes as the ``Software`` text of a PNG.
SOFTWARE = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(data, zlib.crc32(kind))
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(rgba: np.ndarray, dpi: float, software: str = SOFTWARE) -> bytes:
    """``rgba`` (height x width x 4, uint8, top row first) as a PNG file of ``dpi`` dots
    per inch, with ``software`` as its ``Software`` text."""
    px = np.asarray(rgba)
    if px.ndim != 3 or px.shape[2] != 4 or px.dtype != np.uint8 or 0 in px.shape[:2]:
        raise ValueError(f"rgba: must be a height x width x 4 uint8 array, got {px.shape}")
    if not dpi > 0:
        raise ValueError(f"dpi: must be > 0, got {dpi}")
    height, width = px.shape[:2]
    raw = np.empty((height, 1 + 4 * width), dtype=np.uint8)
    raw[:, 0] = 0  # each row's filter type: 0 (none)
    raw[:, 1:] = px.reshape(height, 4 * width)
    per_metre = int(dpi / 0.0254 + 0.5)
    return b"".join(
        (
            _SIGNATURE,
            _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)),
            _chunk(b"tEXt", b"Software\0" + software.encode("latin-1")),
            _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
            _chunk(b"IDAT", zlib.compress(raw, PNG_COMPRESS_LEVEL)),  # raw's buffer: no copy
            _chunk(b"IEND", b""),
        )
    )


def figure_png(fig: Figure) -> bytes:
    """``fig`` drawn on its Agg canvas at its dpi, as PNG bytes (``savefig(format="png")``'s
    pixels at the figure's dpi)."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return encode_png(np.asarray(canvas.buffer_rgba()), fig.dpi)
