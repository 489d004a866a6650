"""A scratch project for tests that run the thesis pipeline outside the checkout: the
pipeline declaration, the rig files it names and a ``pyproject.toml`` that marks the root."""

from __future__ import annotations

import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def scratch_project(
    root: Path, rigs: tuple[str, ...] = ("pft1110-sim.toml",), sweeps: bool = False
) -> Path:
    """``root`` with ``pipelines/thesis.toml`` (and an empty ``pipelines/sweeps/`` when
    ``sweeps``), ``hw/<rig>`` for each of ``rigs`` copied from the checkout, and a minimal
    ``pyproject.toml``; returns ``root``."""
    (root / ("pipelines/sweeps" if sweeps else "pipelines")).mkdir(parents=True)
    (root / "hw").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", root / "pipelines" / "thesis.toml")
    for rig in rigs:
        shutil.copy(ROOT / "hw" / rig, root / "hw" / rig)
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    return root
