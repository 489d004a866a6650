"""What a stage's bytes depend on besides its key, and which machine measured a timing.

:func:`environment` is part of every :class:`~workbench.pipeline.cache.StageKey`: the numbers
a stage computes and the Parquet bytes it writes depend on the versions of Python, numpy,
numba and pyarrow (and the workbench itself, whose version is in every artifact's metadata),
and on the processor architecture. Two machines share a cached stage only when all of these
agree; a local upgrade re-runs the stages (``ran (environment changed: numpy 1.26.4 ->
2.0.0)``).

:func:`machine_label` names the machine that measured a non-deterministic artifact (compute
times): the engine writes it into such an artifact's metadata as ``measured_on``, and the
cache store's record repeats it, so a fetched timing says where it was measured.
"""

from __future__ import annotations

import functools
import os
import platform
import socket
from importlib import metadata

#: Distributions whose versions enter every stage key (the workbench's own version is
#: recorded in each artifact's metadata, so it changes the bytes too).
KEYED_DISTRIBUTIONS = ("numpy", "numba", "pyarrow", "piezo-workbench")


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, str]:
    """Versions the artifacts' numbers and bytes depend on (read without importing numba).

    Returns
    -------
    dict
        ``{"python": "3.11.7", "machine": "x86_64", "numpy": ..., "numba": ...,
        "pyarrow": ..., "piezo-workbench": ...}``.
    """
    env = {"python": platform.python_version(), "machine": platform.machine() or "unknown"}
    env.update({d: _version(d) for d in KEYED_DISTRIBUTIONS})
    return env


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


@functools.lru_cache(maxsize=1)
def machine_label() -> dict[str, object]:
    """The machine running this process: host name, CPU model, core count, system.

    Returns
    -------
    dict
        ``{"host": ..., "cpu": ..., "cores": int, "system": "Linux x86_64",
        "description": "HOST (CPU, N cores, SYSTEM)"}`` (the description is what the report
        and ``wb cache list`` print).
    """
    host, cpu, cores = socket.gethostname(), _cpu_model(), os.cpu_count() or 1
    system = f"{platform.system()} {platform.machine()}".strip()
    return {
        "host": host,
        "cpu": cpu,
        "cores": cores,
        "system": system,
        "description": f"{host} ({cpu}, {cores} cores, {system})",
    }
