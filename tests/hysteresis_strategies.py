"""Shared Hypothesis strategies and inputs for the hysteresis tests (PI model, inverse).

Not a test module (no ``test_`` prefix); imported as ``from hysteresis_strategies import ...``
(pytest puts ``tests/`` on ``sys.path``, as for ``pipeline_toy``).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from workbench.hysteresis.pi_model import PIModel


@st.composite
def pi_models(draw, max_n=8, nonnegative=True):
    """Random valid models: increasing thresholds >= 0, A > 0, weights >= 0 (or >= -0.5 with
    ``nonnegative=False``)."""
    n = draw(st.integers(1, max_n))
    gaps = draw(st.lists(st.floats(0.05, 5.0), min_size=n, max_size=n))
    r0 = draw(st.floats(0.0, 2.0))
    thresholds = r0 + np.concatenate(([0.0], np.cumsum(gaps[1:])))
    lo = 0.0 if nonnegative else -0.5
    weights = np.array(draw(st.lists(st.floats(lo, 2.0), min_size=n, max_size=n)))
    A = draw(st.floats(0.05, 3.0))
    return PIModel(thresholds=thresholds, weights=weights, A=A)


@st.composite
def piecewise_monotone(draw, lo=-30.0, hi=30.0, max_turns=12):
    """Random turning points joined linearly by random numbers of samples."""
    turns = draw(st.lists(st.floats(lo, hi), min_size=2, max_size=max_turns))
    lens = draw(st.lists(st.integers(1, 25), min_size=len(turns) - 1, max_size=len(turns) - 1))
    pieces = [np.array([turns[0]])]
    for a, b, m in zip(turns[:-1], turns[1:], lens, strict=True):
        pieces.append(a + (b - a) * np.arange(1, m + 1) / m)
    return np.concatenate(pieces)


def decaying_sine(n=6000, dt=0.001, amp=22.0, f=1.0, decay=0.06):
    """The §2.2 excitation shape: amp (1 - decay t / 1.1) sin(2 pi f t + 3 pi / 2) + 1.1."""
    t = np.arange(n) * dt
    return amp * (1 - decay * t / 1.1) * np.sin(2 * np.pi * f * t + 1.5 * np.pi) + 1.1
