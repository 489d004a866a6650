"""The one saturation helper and its numba twin (workbench.controllers.saturation)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.saturation import saturate, saturate_nb


def test_flags_are_signed():
    assert saturate(5.0, -1.0, 2.0) == (2.0, 1.0)
    assert saturate(-5.0, -1.0, 2.0) == (-1.0, -1.0)
    assert saturate(0.5, -1.0, 2.0) == (0.5, 0.0)
    assert saturate(2.0, -1.0, 2.0) == (2.0, 0.0)  # at the limit is not beyond it
    u, flag = saturate(math.nan, -1.0, 2.0)
    assert math.isnan(u) and flag == 0.0


@settings(deadline=None)  # the first call compiles the twin
@given(st.floats(allow_nan=False, width=64), st.floats(-1e6, 0.0), st.floats(0.0, 1e6))
def test_numba_twin_is_identical(u, lo, hi):
    assert saturate_nb(u, lo, hi) == saturate(u, lo, hi)
