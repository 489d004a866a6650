"""workbench.hot_kernel: per-sample kernels without numba's reference counting."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from workbench.hot_kernel import HOT_KERNEL_OPTIONS

#: Compiled here, not loaded from numba's cache (a cached function cannot be inspected).
UNCACHED = {**HOT_KERNEL_OPTIONS, "cache": False}


def _branchy(a, b, i):
    """Array arguments and a branch: the shape that costs a refcount pair per call."""
    if a[i] > 0.5:
        a[0] += b[0]
    else:
        a[i] = 0.0
    return a[i]


def _refcount_calls(options: dict) -> int:
    """NRT incref/decref calls in the compiled body of ``_branchy`` (not its Python wrapper)."""
    f = njit(**options)(_branchy)
    f(np.ones(4), np.ones(4), 1)
    ir = next(iter(f.inspect_llvm().values()))
    n = 0
    for fn in ir.split("\ndefine ")[1:]:
        name = fn.split("(", 1)[0]
        if "_branchy" in name and "cpython" not in name:
            body = fn.split("\n}", 1)[0]
            n += body.count("@NRT_incref") + body.count("@NRT_decref")
    return n


def test_a_hot_kernel_has_no_refcount_operations_where_plain_njit_has():
    assert _refcount_calls({}) > 0  # numba issue #2350: the pairs plain njit leaves in
    assert _refcount_calls(UNCACHED) == 0


def test_a_hot_kernel_that_allocates_is_refused_at_compilation():
    f = njit(**UNCACHED)(lambda n: np.empty(n))
    with pytest.raises(TypingError, match="array passed into the function"):
        f(3)
