"""The figures' PNG encoder (workbench.report.png): savefig's pixels and chunks, faster."""

from __future__ import annotations

import io

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from workbench.report.png import SOFTWARE, encode_png, figure_png


def _figure():
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.0, 4.0), dpi=120)
    t = np.linspace(0.0, 1.0, 5000)
    a1.plot(t, np.sin(40 * t), lw=0.8, label="sin")
    a1.legend()
    a2.plot(t, np.exp(-t), "x", ms=2, color="tab:red")
    a2.fill_between(t, 0, 1, where=t > 0.5, alpha=0.2, transform=a2.get_xaxis_transform())
    fig.suptitle("Fig. 9.9 — µm, α̂ and −")
    return fig


def test_a_figure_png_has_savefigs_pixels_size_dpi_and_software_text():
    fig = _figure()
    try:
        ours = figure_png(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=fig.dpi)
    finally:
        plt.close(fig)
    a, b = Image.open(io.BytesIO(ours)), Image.open(buf)
    assert a.mode == b.mode == "RGBA" and a.size == b.size == (720, 480)
    assert np.array_equal(np.asarray(a), np.asarray(b))
    assert a.info["dpi"] == b.info["dpi"]
    assert a.info["Software"] == b.info["Software"] == SOFTWARE


def test_encode_png_round_trips_any_pixels():
    rng = np.random.default_rng(3)
    px = rng.integers(0, 256, size=(7, 11, 4), dtype=np.uint8)
    img = Image.open(io.BytesIO(encode_png(px, 72.0)))
    img.load()  # checks every chunk's CRC and the compressed rows
    assert np.array_equal(np.asarray(img), px)
    assert img.info["dpi"] == pytest.approx((72.0, 72.0), abs=0.01)


@pytest.mark.parametrize(
    ("px", "dpi", "match"),
    [
        (np.zeros((4, 4, 3), np.uint8), 100.0, "rgba"),
        (np.zeros((4, 4, 4), np.float64), 100.0, "rgba"),
        (np.zeros((0, 4, 4), np.uint8), 100.0, "rgba"),
        (np.zeros((4, 4, 4), np.uint8), 0.0, "dpi"),
    ],
)
def test_bad_pixels_or_dpi_are_named_errors(px, dpi, match):
    with pytest.raises(ValueError, match=match):
        encode_png(px, dpi)
