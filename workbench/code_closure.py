"""One digest over the source of a module's import closure (for caches keyed by code).

The scan itself is the pipeline engine's (:class:`workbench.pipeline.closure.ImportClosure`:
``import`` statements and literal ``import_module`` calls, transitively, the project's own
modules only); this module hashes the files it finds. Used by the trials stage's per-case
cache (:mod:`workbench.campaign.case_cache`) and the fused loop's generated drivers
(:mod:`workbench.fused_loop`).
"""

from __future__ import annotations

import functools
import hashlib

__all__ = ["closure_files", "closure_hash"]


@functools.lru_cache(maxsize=64)
def closure_files(modules: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """``(module, sha256 of its source)`` over the import closure of ``modules``, sorted."""
    from workbench.pipeline.closure import ImportClosure

    # A fresh scanner per closure (module paths found anew); a file's parse is shared by
    # every scanner of the process, keyed by its content (workbench.pipeline.closure).
    found = ImportClosure().modules(modules, stage_top=modules[0].partition(".")[0])
    return tuple((n, hashlib.sha256(p.read_bytes()).hexdigest()) for n, p in found.items())


def closure_hash(modules: tuple[str, ...]) -> str:
    """One sha256 hex digest over :func:`closure_files` of ``modules``."""
    h = hashlib.sha256()
    for name, digest in closure_files(tuple(modules)):
        h.update(f"{name}={digest}\n".encode())
    return h.hexdigest()
