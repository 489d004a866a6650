"""Measurements are data: how the engine treats a stage that drives a bench on the network.

A stage **drives a bench** when one of its dependency files (a ``path_params`` rig file) is a
rig file of ``kind = "network"`` (``hw/bench-network.toml``). Such a stage is one of two kinds:

- a **measurement** — it has no input artifacts: it reads nothing but the bench (the acquire
  stage). What it wrote is kept as data: its artifacts carry a ``measurement`` record (id,
  UTC time, ``deterministic = false``, the bench's HELLO reply; written by the stage) that
  the manifest copies. A later run re-uses it, **even when its code, parameters or rig file
  changed** (the differences are printed), until the user asks for a new one with
  ``--remeasure STAGE``; ``--force`` does not re-measure. ``wb status`` says
  ``measured at <time> (<id>), kept``. Stages downstream are cached as usual on the
  measurement's content hash;
- a **bench run** — it drives the bench with something computed upstream (the trials stage
  with a network ``trials.rig``). It is not silently kept and not silently re-run: when its
  code, parameters or inputs change, ``wb status`` marks it stale, and it runs again only
  when **asked**: ``--remeasure STAGE``, ``--yes`` (every bench stage that is stale may run),
  or "y" at the confirmation prompt ``wb pipeline`` shows on a terminal. Not asked, its last
  artifacts are kept and the run says so; never built and not asked, the run stops with one
  line before anything moves.

A measurement stage that must run (never built, or ``--remeasure``) is asked for in the same
way. The determinism rule is unchanged for everything else: a simulated acquisition has no
measurement record and stays byte-identical across clones. A measurement is marked as what
it is: its record says ``deterministic = false`` in every artifact's metadata, and the
manifest entry carries its ``measurement`` (id, time); the determinism check
(:mod:`.determinism`) means nothing on a bench. A stage that drives a bench is never fetched
from a cache store (the runner): when it runs, it runs on the bench, as asked.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from .cache import Decision
from .errors import ConfigError
from .manifest import ManifestEntry
from .spec import Pipeline, StageSpec
from .store import META_KEY

__all__ = ["BenchStage", "MeasurementPolicy", "bench_stage", "record_measurement"]

#: The rig file ``kind`` of a bench on the network.
NETWORK_KIND = "network"
#: Reasons (of :func:`workbench.pipeline.cache.decide`) that mean the last outputs are gone.
_LOST = ("never built", "output missing", "output modified", "file missing", "file modified",
         "manifest entry refused", "declared outputs changed")  # fmt: skip


@dataclass(frozen=True)
class BenchStage:
    """A stage that drives a bench: its rig file, and whether it measures (no inputs)."""

    name: str
    rig_file: str
    measures: bool


def bench_stage(spec: StageSpec, root: Path) -> BenchStage | None:
    """The bench ``spec`` drives (a dependency file of ``kind = "network"``), or None."""
    for dep in spec.deps:
        if not dep.endswith(".toml"):
            continue
        try:
            kind = tomllib.loads((Path(root) / dep).read_text(encoding="utf-8")).get("kind")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue  # not a rig file the engine can read; the stage reports its own error
        if kind == NETWORK_KIND:
            return BenchStage(spec.name, dep, measures=not spec.inputs)
    return None


def _kept_note(entry: ManifestEntry, reasons: list[str]) -> str:
    m = entry.measurement or {}
    note = f"measured at {m.get('measured_at', '?')} ({m.get('id', '?')}), kept"
    if reasons:
        note += f"; differs from now: {'; '.join(reasons)}"
    return note


def _lost(reasons: list[str]) -> bool:
    return any(r.startswith(_LOST) for r in reasons)


@dataclass(frozen=True)
class MeasurementPolicy:
    """What the user allowed for the stages that drive a bench.

    Attributes
    ----------
    remeasure : frozenset of str
        Stages named with ``--remeasure``: run them (a new measurement, or the bench run
        again) whatever the cache says.
    yes : bool
        ``--yes``: every bench stage that must run may run, without a prompt.
    confirm : callable, optional
        ``confirm(question) -> bool``, asked before a bench stage runs without ``--yes``
        (the CLI asks on a terminal); None: nobody to ask, so it does not run.
    """

    remeasure: frozenset[str] = frozenset()
    yes: bool = False
    confirm: Callable[[str], bool] | None = None

    def validate(self, pipeline: Pipeline, order: Iterable[str]) -> None:
        """Refuse ``--remeasure`` of a stage not in this run or that drives no bench."""
        order = list(order)
        pipeline.check_stages(sorted(self.remeasure), "--remeasure")
        for name in sorted(self.remeasure):
            if name not in order:
                raise ConfigError(f"--remeasure: stage {name!r} is not part of this run")
            if bench_stage(pipeline.stages[name], pipeline.root) is None:
                raise ConfigError(
                    f"--remeasure: stage {name!r} drives no bench (its rig file is not "
                    f"kind = '{NETWORK_KIND}'); use --force to rebuild it"
                )

    def settle(
        self, bench: BenchStage | None, decision: Decision, entry: ManifestEntry | None
    ) -> Decision:
        """The decision with the measurement rules applied (asks nothing): ``--remeasure``
        runs the stage; a kept measurement is ``Decision(False, [note])``."""
        if bench is None:
            return decision
        if bench.name in self.remeasure:
            what = "new measurement" if bench.measures else "bench run"
            return Decision(True, [f"--remeasure: {what} on {bench.rig_file}"])
        reasons = [r for r in decision.reasons if r != "forced"]
        if bench.measures and entry is not None and entry.measurement and not _lost(reasons):
            note = _kept_note(entry, reasons)
            if "forced" in decision.reasons:
                note += f"; --force does not re-measure (--remeasure {bench.name} does)"
            return Decision(False, [note])
        return decision

    def consent(
        self, bench: BenchStage | None, decision: Decision, entry: ManifestEntry | None
    ) -> Decision:
        """Whether a bench stage that must run (and was not fetched) may drive the bench:
        ``--remeasure``, ``--yes`` or the prompt let it; otherwise its intact last artifacts
        are kept (``Decision(False, ["stale, kept ..."])``).

        Raises
        ------
        ConfigError
            It must run (never built, or its artifacts are gone) and was not asked.
        """
        if bench is None or not decision.run or bench.name in self.remeasure:
            return decision
        if self._asked(bench, decision.reasons):
            return decision
        hint = f"--yes or --remeasure {bench.name}"
        why = "; ".join(decision.reasons)
        reasons = [r for r in decision.reasons if r != "forced"]
        if entry is not None and not _lost(reasons):
            return Decision(False, [f"stale, kept ({why}): it drives the bench; run with {hint}"])
        raise ConfigError(
            f"{bench.name}: drives the bench of {bench.rig_file} ({why}); "
            f"nothing moved: run with {hint} to let it run"
        )

    def _asked(self, bench: BenchStage, reasons: list[str]) -> bool:
        if self.yes:
            return True
        if self.confirm is None:
            return False
        what = "take a new measurement on" if bench.measures else "run its trials on"
        return bool(
            self.confirm(
                f"{bench.name} ({'; '.join(reasons)}): {what} the bench of {bench.rig_file}?"
            )  # fmt: skip
        )


def status_note(bench: BenchStage | None, fresh: bool, reasons: list[str],
                entry: ManifestEntry | None) -> tuple[bool, list[str], str]:  # fmt: skip
    """``wb status`` for a bench stage: (fresh, reasons, note), changing nothing.

    A kept measurement is fresh with the note ``measured at …, kept``; a stale bench run says
    how it is run again.
    """
    if bench is None:
        return fresh, reasons, ""
    if bench.measures and entry is not None and entry.measurement and not _lost(reasons):
        return True, [], _kept_note(entry, reasons)
    if not fresh:
        reasons = [*reasons, f"drives the bench: runs again only with --yes or --remeasure "
                             f"{bench.name}"]  # fmt: skip
    return fresh, reasons, ""


def record_measurement(entry: ManifestEntry, artifact_paths: Iterable[Path]) -> ManifestEntry:
    """``entry`` with the measurement record its artifacts carry (``meta.measurement``: the
    id and time), if they carry one. The outputs keep their declared determinism (a cache
    store checks it against the declaration); the measurement itself says it is not
    deterministic, in the artifacts' metadata and by its record in the manifest."""
    import pyarrow.parquet as pq

    record = None
    for path in artifact_paths:
        raw = (pq.read_schema(path).metadata or {}).get(META_KEY)
        meta = json.loads(raw) if raw else {}
        record = (meta.get("meta") or {}).get("measurement")
        if record:
            break
    if not record:
        return entry
    keep = {"id": str(record.get("id", "")), "measured_at": str(record.get("measured_at", ""))}
    return dataclasses.replace(entry, measurement=keep)
