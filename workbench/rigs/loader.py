"""The one rig loader: a rig file (TOML) plus overrides -> a rig, or one clear error.

Every path that reads a rig file goes through :func:`load_rig_spec` / :func:`load_rig`: the
pipeline's acquire and trials stages, ``wb acquire --rig``, ``wb rig`` and the sweeps. A
missing file is a ``FileNotFoundError`` and a bad one a ``ValueError``, each with one line
naming the file; there is no silent fallback to default parameters.

The file's optional top-level ``kind`` key chooses the rig:

- ``"simulated"`` (default): the simulated PFT-1110 bench,
  :class:`~workbench.rigs.sim.SimulatedBench` (sections ``[rig] [limits] ...`` of
  :func:`workbench.rigs.sim.params_from_toml`);
- ``"model"``: a model plant, built by
  ``workbench.rigs.model_rig:rig_from_toml(path, overrides)``;
- ``"network"``: a bench server on loopback (hw/README.md), e.g. ``hw/bench-network.toml``
  (:mod:`workbench.rigs.network_file`); ``build()`` opens the session and checks the
  bench's HELLO limits against the file's (:class:`workbench.rigs.guarded.GuardedBench`).

:class:`RigSpec` is the resolved rig as frozen, picklable data: the pipeline resolves the file
once and hands the spec to every case, so workers do not re-parse it (the model kind, whose
builder takes a file, is rebuilt from its path).
"""

from __future__ import annotations

import dataclasses
import importlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from workbench.rigs.network_file import NetworkBenchParams, network_params_from_toml
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import BenchParams, SimulatedBench, params_from_toml

__all__ = ["RIG_KINDS", "RigSpec", "load_rig", "load_rig_spec"]

#: Values of the rig file's top-level ``kind`` key.
RIG_KINDS = ("simulated", "model", "network")


@dataclass(frozen=True)
class RigSpec:
    """A resolved rig file: what a worker needs to build the rig, as plain frozen data.

    Parameters
    ----------
    kind : {"simulated", "model", "network"}
        The rig file's ``kind``.
    source : str
        The file as recorded in metadata: relative to the project root when the loader was
        given one (two clones record the same bytes).
    path : str
        The file's resolved path (read by the model kind's builder).
    params : BenchParams or None
        The simulated bench's parameters with the overrides applied (``kind="simulated"``).
    overrides : dict
        The overrides given (for ``kind="model"`` they go to its builder).
    bench : NetworkBenchParams or None
        The bench server's address, limits and safety settings (``kind="network"``).
    """

    kind: str
    source: str
    path: str
    params: BenchParams | None = None
    overrides: dict = field(default_factory=dict)
    bench: NetworkBenchParams | None = None

    @property
    def is_hardware(self) -> bool:
        """Whether the rig is a bench on the network (real time, real hardware)."""
        return self.kind == "network"

    def build(self) -> Rig:
        """A fresh rig (a new bench, reset to its rest state; a network bench: a new
        session, its HELLO limits checked against the file's)."""
        if self.kind == "simulated":
            return SimulatedBench(self.params, source=self.source)
        if self.kind == "network":
            from workbench.rigs.guarded import GuardedBench

            return GuardedBench(self.bench, source=self.source)
        return _model_builder()(self.path, dict(self.overrides) or None)


def _model_builder():
    try:
        module = importlib.import_module("workbench.rigs.model_rig")
    except ImportError:  # pragma: no cover - the module ships with the workbench
        module = None
    builder = getattr(module, "rig_from_toml", None)
    if not callable(builder):
        raise ValueError(
            "rig: kind = 'model' needs workbench.rigs.model_rig:rig_from_toml, which this "
            "workbench does not provide"
        )
    return builder


def _resolve(path: str | Path, root: str | Path | None) -> tuple[Path, str]:
    p = Path(path)
    if root is not None and not p.is_absolute():
        return Path(root) / p, p.as_posix()
    if root is not None:
        try:
            return p, p.relative_to(Path(root)).as_posix()
        except ValueError:
            return p, p.as_posix()
    return p, p.as_posix()


def _apply_overrides(params: BenchParams, overrides: dict, where: str) -> BenchParams:
    names = {f.name for f in dataclasses.fields(BenchParams)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"rig overrides: unknown BenchParams field(s) {unknown} for {where}")
    try:
        return params.replace(**overrides)
    except TypeError as exc:
        raise ValueError(f"rig overrides: {exc} for {where}") from None


def load_rig_spec(
    path: str | Path, overrides: dict | None = None, *, root: str | Path | None = None
) -> RigSpec:
    """Read a rig file once into a :class:`RigSpec`.

    Parameters
    ----------
    path : str or Path
        The rig file; relative paths are taken from ``root`` when given (else the current
        directory).
    overrides : dict, optional
        Changes to the file's values: ``BenchParams`` fields for a simulated rig (e.g.
        ``{"sensor_noise_um": 0.002}``, ``{"limits": {"slew_V_per_s": 1e4}}``); for a model
        rig, whatever its builder accepts; for a network rig, keys of its sections
        (``{"port": 47111}``).
    root : str or Path, optional
        The project root: relative paths resolve against it and the recorded ``source`` is
        relative to it.

    Raises
    ------
    FileNotFoundError
        ``rig: no rig file <path>``.
    ValueError
        Unreadable file, unknown ``kind``, unknown section or key, bad override.
    """
    resolved, source = _resolve(path, root)
    if not resolved.is_file():
        raise FileNotFoundError(f"rig: no rig file {source}")
    overrides = dict(overrides or {})
    try:
        data = tomllib.loads(resolved.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"rig: cannot read rig file {source}: {exc}") from None
    kind = data.get("kind", "simulated")
    if kind not in RIG_KINDS:
        raise ValueError(f"rig: kind must be one of {RIG_KINDS}, got {kind!r} in {source}")
    if kind == "network":
        bench = network_params_from_toml(resolved, overrides, source=source)
        return RigSpec("network", source, str(resolved), None, overrides, bench)
    if kind == "model":
        _model_builder()
        return RigSpec("model", source, str(resolved), None, overrides)
    try:
        from_file = params_from_toml(resolved, skip=("kind",))
    except ValueError as exc:  # a bad value or section: name the file it is in
        raise ValueError(f"rig: {source}: {exc}") from None
    params = _apply_overrides(from_file, overrides, source)
    return RigSpec("simulated", source, str(resolved), params, overrides)


def load_rig(
    path: str | Path, overrides: dict | None = None, *, root: str | Path | None = None
) -> Rig:
    """The rig of a rig file with ``overrides`` applied (see :func:`load_rig_spec`)."""
    return load_rig_spec(path, overrides, root=root).build()
