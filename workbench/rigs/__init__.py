"""Rigs: the rig protocol, the simulated PFT-1110 bench, the network rig, measured-file import.

Import the submodules directly (``workbench.rigs.sim``, ``.net``, ``.importer``, ``.acquire``);
this package module re-exports the protocol types and the one rig loader
(:func:`load_rig`, :mod:`workbench.rigs.loader`).
"""

from workbench.rigs.loader import RigSpec, load_rig, load_rig_spec
from workbench.rigs.protocol import Rig, StepRecord, VoltageLimits

__all__ = ["Rig", "RigSpec", "StepRecord", "VoltageLimits", "load_rig", "load_rig_spec"]
