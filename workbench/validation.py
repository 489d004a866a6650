"""Argument checks shared by every public function.

Each check raises :class:`ValueError` whose message starts with the argument's name, so a
user (or the CLI, which prints it on one line) sees exactly which input is wrong.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def as_1d_finite(x: ArrayLike, name: str, *, min_len: int = 1) -> np.ndarray:
    """Return ``x`` as a 1-D float64 array, or raise if it is not finite or too short."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be numeric ({exc})") from None
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name}: must be one-dimensional, got shape {arr.shape}")
    if arr.size < min_len:
        raise ValueError(f"{name}: needs at least {min_len} samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name}: must be finite (NaN or inf at index {bad})")
    return arr


def check_finite_scalar(x: float, name: str) -> float:
    """Return ``x`` as a float, or raise if it is not a finite number."""
    try:
        val = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {x!r}") from None
    if not math.isfinite(val):
        raise ValueError(f"{name}: must be finite, got {val}")
    return val


def check_positive(x: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``x`` as a float, or raise if it is not (strictly) positive."""
    val = check_finite_scalar(x, name)
    if val < 0 or (val == 0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name}: must be {kind}, got {val}")
    return val


def check_in_range(
    x: float, name: str, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False
) -> float:
    """Return ``x`` as a float, or raise if it lies outside ``[lo, hi]`` (ends optionally open)."""
    val = check_finite_scalar(x, name)
    below = val <= lo if lo_open else val < lo
    above = val >= hi if hi_open else val > hi
    if below or above:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name}: must lie in {lb}{lo}, {hi}{rb}, got {val}")
    return val


def check_increasing(x: np.ndarray, name: str, *, strict: bool = True) -> np.ndarray:
    """Raise unless the 1-D array ``x`` is (strictly) increasing; return it unchanged."""
    d = np.diff(x)
    if (strict and np.any(d <= 0)) or (not strict and np.any(d < 0)):
        kind = "strictly increasing" if strict else "non-decreasing"
        raise ValueError(f"{name}: must be {kind}")
    return x


def check_int(x: int, name: str, *, minimum: int | None = None) -> int:
    """Return ``x`` as an int, or raise if it is not an integer or below ``minimum``."""
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise ValueError(f"{name}: must be an integer, got {x!r}")
    val = int(x)
    if minimum is not None and val < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {val}")
    return val
