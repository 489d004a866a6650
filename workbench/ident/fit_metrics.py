"""Validation metrics for identified models (ARX §3.2, PI §2.2).

All functions compare a measured sequence ``y`` with a model sequence ``y_hat`` of the same
length, in the unit of ``y`` (µm for displacement). They do not know how ``y_hat`` was made:
a one-step-ahead prediction or a free-run simulation. :func:`workbench.ident.arx.validate_arx`
uses them for both.

Definitions
-----------
- RMSE: ``sqrt(mean((y - y_hat)**2))``.
- Fit (NRMSE fit, as in MATLAB's ``compare``):
  ``fit % = 100 * (1 - ||y - y_hat|| / ||y - mean(y)||)``. 100 % is perfect; 0 % is no better
  than the constant mean; it can be negative.
- Error as % of output range: ``100 * max|y - y_hat| / (max(y) - min(y))`` (``kind="max"``,
  the way the thesis reads Fig. 2.2 and Fig. 3.2) or the same with the RMS error
  (``kind="rms"``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from workbench.validation import as_1d_finite

__all__ = ["rmse", "fit_percent", "error_percent_of_range", "output_range"]


def _pair(y: ArrayLike, y_hat: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    y = as_1d_finite(y, "y")
    y_hat = as_1d_finite(y_hat, "y_hat")
    if y.shape != y_hat.shape:
        raise ValueError(f"y_hat: length {y_hat.size} differs from y's length {y.size}")
    return y, y_hat


def rmse(y: ArrayLike, y_hat: ArrayLike) -> float:
    """Root-mean-square error between ``y`` and ``y_hat`` (unit of ``y``, e.g. µm).

    Parameters
    ----------
    y, y_hat : array_like, shape (n,)
        Measured and model sequences.

    Returns
    -------
    float
        ``sqrt(mean((y - y_hat)**2))``.
    """
    y, y_hat = _pair(y, y_hat)
    return float(np.sqrt(np.mean((y - y_hat) ** 2)))


def fit_percent(y: ArrayLike, y_hat: ArrayLike) -> float:
    """Normalised fit ``100 * (1 - ||y - y_hat|| / ||y - mean(y)||)`` in percent.

    Parameters
    ----------
    y, y_hat : array_like, shape (n,)
        Measured and model sequences.

    Returns
    -------
    float
        Fit in %. 100 is a perfect match; may be negative.

    Raises
    ------
    ValueError
        ``y`` is constant (the fit is undefined).
    """
    y, y_hat = _pair(y, y_hat)
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        raise ValueError("y: is constant, the fit percentage is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / den))


def output_range(y: ArrayLike) -> float:
    """Peak-to-peak range ``max(y) - min(y)`` (unit of ``y``)."""
    y = as_1d_finite(y, "y")
    return float(np.max(y) - np.min(y))


def error_percent_of_range(y: ArrayLike, y_hat: ArrayLike, kind: str = "max") -> float:
    """Error as a percentage of the output range ``max(y) - min(y)``.

    Parameters
    ----------
    y, y_hat : array_like, shape (n,)
        Measured and model sequences.
    kind : {"max", "rms"}
        ``"max"``: ``100 * max|y - y_hat| / range(y)`` (default; how the thesis quotes the
        model error of Fig. 2.2 / Fig. 3.2). ``"rms"``: the RMS error over the range.

    Returns
    -------
    float
        Error in % of the range of ``y``.

    Raises
    ------
    ValueError
        ``y`` is constant, or ``kind`` is not one of the above.
    """
    y, y_hat = _pair(y, y_hat)
    rng = float(np.max(y) - np.min(y))
    if rng == 0.0:
        raise ValueError("y: is constant, the output range is zero")
    err = y - y_hat
    if kind == "max":
        e = float(np.max(np.abs(err)))
    elif kind == "rms":
        e = float(np.sqrt(np.mean(err**2)))
    else:
        raise ValueError(f"kind: must be 'max' or 'rms', got {kind!r}")
    return 100.0 * e / rng
