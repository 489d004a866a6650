"""Bridge: the column checks moved to :mod:`workbench.frames`; ``pipelines/thesis.toml``'s
``code`` list still names this module (its hash input) until the engine derives code hashes
from imports."""

from workbench.frames import TRACE_UNITS, require_columns, with_units

__all__ = ["TRACE_UNITS", "require_columns", "with_units"]
