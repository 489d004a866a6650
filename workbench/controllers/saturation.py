"""The one saturation of a command to its limits, with the ±1 flag every controller reports.

``saturate(u, lo, hi) -> (u_sat, flag)``: ``flag`` is +1.0 when ``u`` was above ``hi`` (the
command is ``hi``), −1.0 when below ``lo``, 0.0 inside (a NaN passes through with 0.0, for the
caller to handle). :func:`saturate_nb` is its numba twin for the compiled controller kernels
(MRAC, AMPC); both give identical results.
"""

from __future__ import annotations

from numba import njit

__all__ = ["saturate", "saturate_nb"]


def saturate(u: float, lo: float, hi: float) -> tuple[float, float]:
    """Clamp ``u`` to ``[lo, hi]`` (V) and return ``(u_sat, flag)``, flag +1/−1/0."""
    if u > hi:
        return hi, 1.0
    if u < lo:
        return lo, -1.0
    return u, 0.0


@njit(cache=True)
def saturate_nb(u, lo, hi):  # pragma: no cover - compiled
    """Numba twin of :func:`saturate`."""
    if u > hi:
        return hi, 1.0
    if u < lo:
        return lo, -1.0
    return u, 0.0
