"""Per-figure caching of the report (issue 15, item 4): a figure is drawn again only when what
it draws changed.

A figure's key hashes everything its file depends on:

- its registry entry (:class:`~workbench.report.figure_specs.FigureSpec`: number, kind,
  source, caption, controller, reference, note) and the file formats;
- the **data**: the columns of its frame that it reads (:func:`workbench.report.plots.
  drawn_frame`: every column's name, dtype and values, and the index), so a change in a
  column it does not read draws nothing again;
- the **code**: the source of the import closure of :mod:`workbench.report.render` (which
  holds :mod:`workbench.report.plots`, the figure registry and everything they import), by
  the pipeline engine's scanner (:func:`workbench.code_closure.closure_hash`);
- the **environment**: the matplotlib and Pillow versions (they draw and encode the pixels)
  and the pipeline's environment (Python, numpy, CPU architecture).

A stored figure is ``<key>.<format>`` in the cache directory (the report stage's
``ctx.cache_dir/figures``), written to a temporary name and renamed. A hit's bytes are the
bytes that drawing the figure again would write (drawing is deterministic: the report's
figures are byte-identical across cold runs), so a report assembled from the cache is the
report a full render writes.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
import zlib
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.report.figure_specs import FigureSpec

__all__ = ["FigureCache", "figure_key", "frame_digest"]

#: The modules whose sources draw a figure (their import closure is hashed).
RENDER_MODULES = ("workbench.report.render",)


def frame_digest(df: pd.DataFrame) -> str:
    """sha256 hex digest of a frame's columns (names, dtypes, values) and index."""
    h = hashlib.sha256()
    h.update(f"{len(df)}\n".encode())
    for name in df.columns:
        col = df[name]
        h.update(f"{name}\0{col.dtype}\n".encode())
        values = col.to_numpy()
        if values.dtype.kind in "biufcmM":
            h.update(np.ascontiguousarray(values).view(np.uint8))
        else:
            h.update(pd.util.hash_pandas_object(col, index=False).to_numpy().tobytes())
    if not isinstance(df.index, pd.RangeIndex):
        h.update(pd.util.hash_pandas_object(df.index.to_series(), index=False).to_numpy())
    else:
        h.update(f"range {df.index.start} {df.index.stop} {df.index.step}".encode())
    return h.hexdigest()


@functools.cache
def _code_and_environment() -> str:
    from workbench.code_closure import closure_hash
    from workbench.pipeline.environment import environment

    versions = {}
    for dist in ("matplotlib", "pillow"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:  # pragma: no cover - matplotlib needs both
            versions[dist] = "absent"
    versions["zlib"] = zlib.ZLIB_RUNTIME_VERSION  # the registry PNGs' encoder (report.png)
    env = dict(environment()) | versions
    return json.dumps({"code": closure_hash(RENDER_MODULES), "env": env}, sort_keys=True)


def figure_key(spec: FigureSpec, data_digest: str, formats: Iterable[str]) -> str:
    """The key of figure ``spec`` drawn from a frame of digest ``data_digest`` in ``formats``."""
    parts = {
        "spec": dataclasses.asdict(spec),
        "formats": list(formats),
        "data": data_digest,
        "code_env": _code_and_environment(),
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:32]


class FigureCache:
    """A directory of drawn figures, ``<key>.<format>`` each."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)

    def path(self, key: str, fmt: str) -> Path:
        return self.dir / f"{key}.{fmt}"

    def load(self, key: str, formats: Iterable[str]) -> dict[str, bytes] | None:
        """``{format: bytes}`` of ``key`` when every format is stored, else None."""
        out = {}
        for fmt in formats:
            try:
                out[fmt] = self.path(key, fmt).read_bytes()
            except OSError:
                return None
        return out

    def store(self, key: str, files: dict[str, bytes]) -> None:
        """Write ``{format: bytes}`` under ``key``, each atomically (temporary file, rename)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        for fmt, data in files.items():
            fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".{key}.tmp-")  # store.tidy removes
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                os.replace(tmp, self.path(key, fmt))
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
