"""piezo-workbench: precision control of piezoelectric actuators.

Reproduces and extends *Precision Control of Piezo Electric Actuator* (Tran Vu Minh, 2015):
the Prandtl-Ishlinskii model and its inverse (ch. 2), the ARX model (§3.2), the pseudo
discrete-time Bouc-Wen model (§5.2) and the five controllers compared in Table 6.1.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("piezo-workbench")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"
