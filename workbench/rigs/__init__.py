"""Rigs: the rig protocol, the simulated PFT-1110 bench, the network rig, measured-file import.

Import the submodules directly (``workbench.rigs.sim``, ``.net``, ``.importer``, ``.acquire``);
this package module re-exports the protocol types only, so importing it stays light.
"""

from workbench.rigs.protocol import Rig, StepRecord, VoltageLimits

__all__ = ["Rig", "StepRecord", "VoltageLimits"]
