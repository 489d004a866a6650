"""The declared objects of a pipeline: stages, outputs, checks, the pipeline itself.

:mod:`.declaration` builds them from a TOML file; the runner, the cache and the CLI read
them. Also here: the optional :func:`stage` decorator, and the check of a stage function
against its declaration, run when the stage is about to run (:meth:`StageSpec.load_function`).
"""

from __future__ import annotations

import copy
import inspect
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import suggest
from .errors import ConfigError
from .hashing import import_object


@dataclass(frozen=True)
class OutputSpec:
    """One declared output artifact.

    Attributes
    ----------
    name : str
        Artifact name, unique in the pipeline; downstream stages list it in ``inputs``.
    deterministic : bool
        False for artifacts that legitimately differ run to run (measured compute times):
        determinism checks skip them; caching still works on their content hash.
    """

    name: str
    deterministic: bool = True


@dataclass(frozen=True)
class StageSpec:
    """One declared stage (``[stages.<name>]`` in the TOML)."""

    name: str
    fn_ref: str
    inputs: tuple[str, ...]
    outputs: tuple[OutputSpec, ...]
    params: dict[str, Any]
    seed: int | None
    code: tuple[str, ...]
    deps: tuple[str, ...]
    files_dir: str | None
    description: str = ""
    #: Files the stage reads when they exist (``optional_path_params``): hashed if present,
    #: "absent" otherwise, so the file appearing or changing re-runs the stage.
    optional_deps: tuple[str, ...] = ()
    #: The run's ``--set`` overrides (key -> type-checked value) for a stage that declares
    #: ``uses_overrides = true``; they are part of its cache key. None for every other stage.
    overrides: dict[str, Any] | None = None

    @property
    def module(self) -> str:
        """Module holding the stage function (the root of its code closure, :mod:`.closure`)."""
        return self.fn_ref.split(":")[0]

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outputs)

    def function(self) -> Callable:
        """Import and return the stage function (unchecked; see :meth:`load_function`)."""
        return import_object(self.fn_ref)

    def load_function(self, src: str = "pipeline") -> Callable:
        """Import the stage function and check it against the declaration.

        Raises
        ------
        ConfigError
            ``<src>: stages.<name>.fn: ...``: the attribute is missing, the module fails to
            import, the signature cannot take ``(inputs, params, ctx)``, or the function's
            ``@stage`` declaration disagrees with the wiring.
        """
        where = f"{src}: stages.{self.name}"
        try:
            fn = self.function()
        except ValueError as exc:
            raise ConfigError(f"{where}.{exc}") from None
        _check_function(fn, self, where)
        return fn


@dataclass(frozen=True)
class CheckSpec:
    """``[[pipeline.checks]]``: a function run on the stages' parameters before any stage.

    ``fn(params: dict[str, dict]) -> None`` gets every stage's parameter table (after
    ``--set``), keyed by stage name, and raises ``ValueError("stage.param: ...")`` when they
    do not make sense together (for instance a trial too short for the steady-state window).
    """

    fn_ref: str
    description: str = ""

    def run(self, params: dict[str, dict[str, Any]]) -> None:
        """Import and call the check; its ``ValueError`` becomes a one-line ConfigError."""
        try:
            fn = import_object(self.fn_ref)
        except ValueError as exc:
            raise ConfigError(f"pipeline.checks: {exc}") from None
        try:
            fn(copy.deepcopy(params))
        except ValueError as exc:
            raise ConfigError(f"{exc} (check {self.fn_ref})") from None


@dataclass(frozen=True)
class SweepSpec:
    """``[sweep]``: which outputs a sweep concatenates, and the last stage it runs."""

    collect: tuple[str, ...]
    until: str | None = None


@dataclass
class Pipeline:
    """A loaded, checked pipeline declaration.

    Attributes
    ----------
    name : str
        ``[pipeline].name``; artifacts go to ``<root>/data/<name>/`` unless ``data_dir`` is set.
    path : Path
        The TOML file.
    root : Path
        Project root: the nearest ancestor of the TOML holding ``pyproject.toml``, else the
        TOML's directory. Relative paths (``data_dir``, ``deps``, ``files_dir``) are from here.
    stages : dict[str, StageSpec]
        In a topological order (declaration order where the wiring allows).
    overrides : tuple[str, ...]
        The ``--set key=value`` strings applied on top of the file.
    """

    name: str
    path: Path
    root: Path
    data_dir: Path
    seed: int
    stages: dict[str, StageSpec]
    sweep: SweepSpec | None
    report_stage: str
    raw: dict[str, Any]
    overrides: tuple[str, ...] = ()
    description: str = ""
    producer: dict[str, str] = field(default_factory=dict)
    checks: tuple[CheckSpec, ...] = ()

    def run_checks(self) -> None:
        """Run the ``[[pipeline.checks]]`` on the stages' parameters (before any stage runs)."""
        params = {n: s.params for n, s in self.stages.items()}
        for check in self.checks:
            check.run(params)

    def check_functions(self) -> None:
        """Import every stage function and check its signature (``wb status --check``)."""
        for spec in self.stages.values():
            spec.load_function(str(self.path))

    def output_spec(self, artifact: str) -> OutputSpec:
        stage = self.stages[self.producer[artifact]]
        return next(o for o in stage.outputs if o.name == artifact)

    def upstream(self, stage: str) -> list[str]:
        """Stages whose outputs ``stage`` reads directly."""
        return sorted({self.producer[a] for a in self.stages[stage].inputs})

    def closure(self, targets: Iterable[str]) -> list[str]:
        """``targets`` and everything they need, in run order."""
        need: set[str] = set()
        todo = list(targets)
        while todo:
            s = todo.pop()
            if s in need:
                continue
            need.add(s)
            todo.extend(self.upstream(s))
        return [s for s in self.stages if s in need]

    def downstream(self, stages: Iterable[str]) -> list[str]:
        """``stages`` and everything that reads from them (transitively), in run order."""
        hit = set(stages)
        for name, spec in self.stages.items():
            if any(self.producer[a] in hit for a in spec.inputs):
                hit.add(name)
        return [s for s in self.stages if s in hit]

    def resolve_targets(self, targets: Iterable[str]) -> list[str]:
        """Expand ``"all"`` and check stage names; returns the stages to consider, in order."""
        targets = list(targets) or ["all"]
        if "all" in targets:
            return list(self.stages)
        self.check_stages(targets, "stage", also=("all",))
        return self.closure(targets)

    def check_stages(self, names: Iterable[str], what: str, also: tuple[str, ...] = ()) -> None:
        """Raise :class:`ConfigError` for the first of ``names`` that is not a stage (nor one of
        ``also``), naming ``what`` asked for it, with the known stages and the closest one."""
        for n in names:
            if n not in self.stages and n not in also:
                known = [*self.stages, *also]
                raise ConfigError(f"{what}: unknown stage {n!r}" + suggest(n, known))


def project_relative(path: str | os.PathLike, root: Path) -> str:
    """``path`` relative to the project ``root``, with ``/`` separators.

    A relative ``path`` is taken as relative to ``root`` already (and normalised); an
    absolute one is made relative, with ``..`` parts if it lies outside the project. The
    result does not depend on where the checkout is, so it can go into artifact metadata.
    """
    p = Path(path)
    full = p if p.is_absolute() else root / p
    return Path(os.path.relpath(os.path.normpath(full), root)).as_posix()


def _check_function(fn: Any, spec: StageSpec, where: str) -> None:
    """Check the stage function's signature (and its ``@stage`` declaration, if any)."""
    if not callable(fn):
        raise ConfigError(f"{where}.fn: {spec.fn_ref!r} is not callable")
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return
    try:
        sig.bind({}, {}, None)
    except TypeError as exc:
        raise ConfigError(
            f"{where}.fn: {spec.fn_ref} must accept (inputs, params, ctx); its signature is"
            f" {sig} ({exc})"
        ) from None
    declared = getattr(fn, "__wb_stage__", None)
    if declared is None:
        return
    for kind, have in (
        ("inputs", set(spec.inputs)),
        ("outputs", set(spec.output_names)),
    ):
        want = declared.get(kind)
        if want is not None and set(want) != have:
            raise ConfigError(
                f"{where}.{kind}: {spec.fn_ref} declares {kind} {sorted(want)}, the TOML"
                f" wires {sorted(have)}"
            )
    want_params = declared.get("params")
    if want_params is not None:
        missing = [p for p in want_params if p not in spec.params]
        if missing:
            raise ConfigError(
                f"{where}.params: {spec.fn_ref} needs parameter(s) {missing}; declared:"
                f" {sorted(spec.params)}"
            )


def stage(
    *,
    inputs: Iterable[str] | None = None,
    outputs: Iterable[str] | None = None,
    params: Iterable[str] | None = None,
) -> Callable[[Callable], Callable]:
    """Optional decorator stating what a stage function reads, writes and needs.

    When present, the TOML wiring is checked against it (inputs and outputs as sets, params
    as required keys) when the stage is about to run, and in ``wb status --check``; a
    mismatch fails with a message naming it.

    Examples
    --------
    >>> @stage(inputs=["raw"], outputs=["clean"], params=["cutoff_Hz"])
    ... def clean(inputs, params, ctx):
    ...     ...
    """

    def mark(fn: Callable) -> Callable:
        fn.__wb_stage__ = {
            "inputs": None if inputs is None else list(inputs),
            "outputs": None if outputs is None else list(outputs),
            "params": None if params is None else list(params),
        }
        return fn

    return mark
