"""Loading numba's on-disk cache in advance (the forkserver's warm-up): cached kernels only."""

from __future__ import annotations

import subprocess
import sys
import textwrap

KERNEL = """
from numba import njit

@njit(cache=True)
def twice(x):
    return 2.0 * x{extra}
"""

PROBE = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {root!r})
    import {pkg}.kern as k
    from workbench.pipeline.warm import warm_cached_kernels
    n = warm_cached_kernels(({pkg!r},))
    print(n, len(k.twice.overloads), k.twice.stats.cache_misses.most_common())
    """
)


def _probe(tmp_path, pkg: str) -> str:
    code = PROBE.format(root=str(tmp_path), pkg=pkg)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_warm_loads_what_the_cache_holds_and_compiles_nothing_else(tmp_path):
    pkg = "warm_probe_pkg"
    (tmp_path / pkg).mkdir()
    (tmp_path / pkg / "__init__.py").write_text("")
    src = tmp_path / pkg / "kern.py"
    src.write_text(KERNEL.format(extra=""))
    assert _probe(tmp_path, pkg) == "0 0 []"  # no cache yet: nothing loaded, nothing compiled
    fill = f"import sys; sys.path.insert(0, {str(tmp_path)!r}); import {pkg}.kern as k; k.twice(1.)"
    subprocess.run([sys.executable, "-c", fill], check=True)
    assert _probe(tmp_path, pkg) == "1 1 []"  # the cached overload, loaded without a call
    src.write_text(KERNEL.format(extra=" + 0.0"))  # the source changed: the cache is stale
    assert _probe(tmp_path, pkg) == "0 0 []"
