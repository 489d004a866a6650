"""Load numba's on-disk cache for the kernels of the imported workbench modules, in advance.

A pool worker would load each cached kernel on its first call (about 8 ms each; 56 overloads
for the thesis pipeline's stage modules). The forkserver does it once instead
(:mod:`._forkserver_warm`) and the workers it forks inherit the loaded code.

numba has no public call for "load what the cache holds": this reads the dispatcher's cache
index (``Dispatcher._cache``) and compiles only the signatures whose index key matches the
current source and machine, which numba then takes from the cache, never compiling anew.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator

#: Kernels are looked for in the modules of these packages.
PACKAGES = ("workbench",)


def _dispatchers(packages: tuple[str, ...]) -> Iterator[object]:
    from numba.core.registry import CPUDispatcher

    seen: set[int] = set()
    for name, module in list(sys.modules.items()):
        if name.partition(".")[0] not in packages or module is None:
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, CPUDispatcher) and id(obj) not in seen:
                seen.add(id(obj))
                yield obj


def warm_cached_kernels(packages: tuple[str, ...] = PACKAGES) -> int:
    """Load every cached overload of the numba kernels defined in ``packages``' imported
    modules that the cache holds for their current source; returns how many were loaded.
    Never raises (a failure leaves the loading to the first call), never compiles."""
    if "numba" not in sys.modules:
        return 0
    loaded = 0
    try:
        for disp in _dispatchers(packages):
            cache = getattr(disp, "_cache", None)
            index_file = getattr(cache, "_cache_file", None)
            if index_file is None:  # not cache=True
                continue
            codegen = disp.targetctx.codegen()
            for key in list(index_file._load_index()):
                sig = key[0]
                if sig not in disp.overloads and cache._index_key(sig, codegen) == key:
                    disp.compile(sig)
                    loaded += 1
    except Exception:  # noqa: BLE001 - an optimisation only: the workers load what is left
        pass
    return loaded
