"""The decorator of the per-sample numba kernels: compiled, disk-cached, no reference counting.

A numba function that takes arrays and branches increments and decrements the reference
count of each array argument on every call (an atomic ``lock inc``/``lock dec`` pair), and
numba's pruning pass cannot remove such pairs when they sit in different basic blocks
(numba issue #2350, whose stated workaround is ``_nrt=False``). The kernels that run once
or more per sample (the rig's sub-steps, the controllers' steps, the fused loop) are
called 20 000 times a 10 s trial, and these pairs took about 40 % of a fused trial on the
2-core machine (``benchmarks/bench_trial.py``). With the runtime off they are not emitted.

The price: a hot kernel allocates nothing (no ``np.empty``, no new arrays; views of its
arguments are fine), which every kernel decorated here already respects; numba refuses to
compile one that does. The results are unchanged: reference counting only manages memory.
"""

from __future__ import annotations

from numba import njit

#: numba options of a per-sample kernel (module docstring).
HOT_KERNEL_OPTIONS = {"cache": True, "_nrt": False}


def hot_kernel(fn):
    """``njit`` ``fn`` with :data:`HOT_KERNEL_OPTIONS`."""
    return njit(**HOT_KERNEL_OPTIONS)(fn)
