"""Load and check a pipeline declaration (TOML): stages, wiring by artifact name, params, seeds.

See ``docs/pipeline.md`` for the format. Loading checks everything it can without running
project code: keys, types, names, wiring, cycles, dependency files, and that every stage's
module exists on ``sys.path`` (found, not imported). A stage function is imported, and its
signature checked against the declaration, only when the stage is about to run
(:meth:`StageSpec.load_function`, also ``wb status --check``), so a cached run imports only the
engine and stage modules may import the library at the top.

A pipeline file is code: it names modules (``fn``, ``checks``) that ``wb`` imports and runs.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .closure import ModuleFinder
from .config import apply_overrides, lookup, split_override, suggest
from .errors import ConfigError
from .spec import CheckSpec, OutputSpec, Pipeline, StageSpec, SweepSpec, project_relative

_STAGE_KEYS = {
    "fn",
    "inputs",
    "outputs",
    "params",
    "seed",
    "code",
    "deps",
    "path_params",
    "optional_path_params",
    "files_dir",
    "description",
    "uses_overrides",
}
_PIPELINE_KEYS = {"name", "seed", "data_dir", "code", "report_stage", "description", "checks"}
_SWEEP_KEYS = {"collect", "until"}
_CHECK_KEYS = {"fn", "description"}
#: Stage and artifact names become file and directory names in the store.
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_REF = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")


def find_root(config_path: Path) -> Path:
    """Nearest ancestor of ``config_path`` holding ``pyproject.toml``, else its directory."""
    for d in config_path.resolve().parents:
        if (d / "pyproject.toml").is_file():
            return d
    return config_path.resolve().parent


def _deps_with_path_params(body: dict, params: dict, root: Path, where: str) -> tuple[str, ...]:
    """Declared ``deps`` plus the files that ``path_params`` name (after ``--set``): a
    parameter such as ``rig = "hw/pft1110-sim.toml"`` makes the file it points to a
    dependency, so editing that file, or pointing the parameter elsewhere, re-runs the stage.

    Each ``path_params`` value is rewritten in ``params`` (in place) relative to the project
    root, as :func:`project_relative` gives it: the stage, the parameter hash and the artifact
    metadata see ``hw/rig.toml`` whether ``--set`` gave it relative or absolute."""
    deps = [project_relative(d, root) for d in _str_list(body.get("deps", []), f"{where}.deps")]
    for name in _str_list(body.get("path_params", []), f"{where}.path_params"):
        value = params.get(name)
        if not isinstance(value, str) or not value:
            raise ConfigError(
                f"{where}.path_params: parameter {name!r} must be a file path string, got {value!r}"
            )
        params[name] = project_relative(value, root)
        if params[name] not in deps:
            deps.append(params[name])
    return tuple(deps)


def _optional_path_params(body: dict, params: dict, root: Path, where: str) -> tuple[str, ...]:
    """Files that ``optional_path_params`` name: as ``path_params``, but the file may be
    missing (a result another command writes, read when present); ``""`` names no file."""
    out = []
    for name in _str_list(body.get("optional_path_params", []), f"{where}.optional_path_params"):
        value = params.get(name)
        if value == "":
            continue
        if not isinstance(value, str):
            raise ConfigError(
                f"{where}.optional_path_params: parameter {name!r} must be a file path string,"
                f" got {value!r}"
            )
        params[name] = project_relative(value, root)
        out.append(params[name])
    return tuple(out)


def _str_list(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where}: must be a list of strings, got {value!r}")
    return tuple(value)


def _outputs(value: Any, where: str) -> tuple[OutputSpec, ...]:
    if not isinstance(value, list):
        raise ConfigError(f"{where}: must be a list of names or {{name=..., ...}} tables")
    out = []
    for item in value:
        if isinstance(item, str):
            out.append(OutputSpec(item))
        elif isinstance(item, dict):
            unknown = set(item) - {"name", "deterministic"}
            if unknown or not isinstance(item.get("name"), str):
                raise ConfigError(
                    f"{where}: each table needs name (str) and may have deterministic (bool);"
                    f" got {item!r}"
                )
            det = item.get("deterministic", True)
            if not isinstance(det, bool):
                raise ConfigError(f"{where}: deterministic must be true or false, got {det!r}")
            out.append(OutputSpec(item["name"], det))
        else:
            raise ConfigError(f"{where}: bad output entry {item!r}")
    return tuple(out)


def _checks(value: Any, src: str) -> tuple[CheckSpec, ...]:
    where = f"{src}: pipeline.checks"
    if not isinstance(value, list):
        raise ConfigError(f"{where}: must be an array of tables ([[pipeline.checks]])")
    out = []
    for item in value:
        if not isinstance(item, dict) or set(item) - _CHECK_KEYS or "fn" not in item:
            raise ConfigError(f"{where}: each entry needs fn = 'module:function'; got {item!r}")
        fn = item["fn"]
        if not isinstance(fn, str) or not _REF.match(fn):
            raise ConfigError(f"{where}.fn: {fn!r} must look like 'package.module:function'")
        out.append(CheckSpec(fn, str(item.get("description", ""))))
    return tuple(out)


def _check_name(name: str, what: str, where: str) -> None:
    if not _NAME.match(name) or name in (".", ".."):
        raise ConfigError(
            f"{where}: {what} {name!r} must be letters, digits, '_', '-' or '.', not starting"
            " with '.' or '-' (it names a file in the store)"
        )


def _toposort(stages: dict[str, StageSpec], producer: dict[str, str], src: str) -> list[str]:
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(name: str, chain: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = " -> ".join([*chain[chain.index(name) :], name])
            raise ConfigError(f"{src}: stages form a cycle: {cycle}")
        state[name] = 1
        for a in stages[name].inputs:
            visit(producer[a], [*chain, name])
        state[name] = 2
        order.append(name)

    for name in stages:
        visit(name, [])
    return order


def parse_pipeline(raw: dict[str, Any], path: Path, overrides: Iterable[str] = ()) -> Pipeline:
    """Build a :class:`Pipeline` from an already parsed TOML mapping (see :func:`load_pipeline`)."""
    src = str(path)
    overrides = tuple(overrides)
    raw = apply_overrides(copy.deepcopy(raw), overrides)
    # The type-checked value of each --set key (the last one wins), for uses_overrides stages.
    typed = {k: lookup(raw, k) for k in (split_override(t)[0] for t in overrides)}
    head = raw.get("pipeline", {})
    if not isinstance(head, dict):
        raise ConfigError(f"{src}: [pipeline] must be a table")
    unknown = set(raw) - {"pipeline", "stages", "sweep"}
    if unknown:
        raise ConfigError(f"{src}: unknown top-level table(s) {sorted(unknown)}")
    unknown = set(head) - _PIPELINE_KEYS
    if unknown:
        raise ConfigError(f"{src}: [pipeline] unknown key(s) {sorted(unknown)}")
    name = head.get("name", path.stem)
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(f"{src}: pipeline.name must be a non-empty string without '/'")
    seed = head.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f"{src}: pipeline.seed must be an integer, got {seed!r}")
    common_code = _str_list(head.get("code", []), f"{src}: pipeline.code")
    root = find_root(path)
    data_dir = root / head.get("data_dir", f"data/{name}")

    raw_stages = raw.get("stages")
    if not isinstance(raw_stages, dict) or not raw_stages:
        raise ConfigError(f"{src}: needs at least one [stages.<name>] table")
    stages: dict[str, StageSpec] = {}
    producer: dict[str, str] = {}
    for sname, body in raw_stages.items():
        where = f"{src}: stages.{sname}"
        if not isinstance(body, dict):
            raise ConfigError(f"{where}: must be a table")
        unknown = set(body) - _STAGE_KEYS
        if unknown:
            raise ConfigError(
                f"{where}: unknown key(s) {sorted(unknown)} (allowed: {sorted(_STAGE_KEYS)})"
            )
        if sname == "all":
            raise ConfigError(f"{where}: 'all' is reserved")
        _check_name(sname, "stage name", where)
        fn_ref = body.get("fn")
        if not isinstance(fn_ref, str):
            raise ConfigError(f"{where}.fn: required, 'package.module:function'")
        if not _REF.match(fn_ref):
            raise ConfigError(f"{where}.fn: {fn_ref!r} must look like 'package.module:function'")
        params = body.get("params", {})
        if not isinstance(params, dict):
            raise ConfigError(f"{where}.params: must be a table")
        st_seed = body.get("seed", seed)
        if not isinstance(st_seed, int) or isinstance(st_seed, bool):
            raise ConfigError(f"{where}.seed: must be an integer, got {st_seed!r}")
        files_dir = body.get("files_dir")
        if files_dir is not None and not isinstance(files_dir, str):
            raise ConfigError(f"{where}.files_dir: must be a string path")
        uses_overrides = body.get("uses_overrides", False)
        if not isinstance(uses_overrides, bool):
            raise ConfigError(f"{where}.uses_overrides: must be true or false")
        spec = StageSpec(
            name=sname,
            fn_ref=fn_ref,
            inputs=_str_list(body.get("inputs", []), f"{where}.inputs"),
            outputs=_outputs(body.get("outputs", []), f"{where}.outputs"),
            params=params,
            seed=st_seed,
            code=(*common_code, *_str_list(body.get("code", []), f"{where}.code")),
            deps=_deps_with_path_params(body, params, root, where),
            optional_deps=_optional_path_params(body, params, root, where),
            files_dir=files_dir,
            description=str(body.get("description", "")),
            overrides=copy.deepcopy(typed) if uses_overrides else None,
        )
        if not spec.outputs and not spec.files_dir:
            raise ConfigError(f"{where}: declares no outputs and no files_dir; nothing to build")
        for o in spec.outputs:
            _check_name(o.name, "artifact name", f"{where}.outputs")
            if o.name in producer:
                raise ConfigError(
                    f"{where}.outputs: artifact {o.name!r} is already produced by stage"
                    f" {producer[o.name]!r}"
                )
            producer[o.name] = sname
        stages[sname] = spec
    for sname, spec in stages.items():
        for a in spec.inputs:
            if a not in producer:
                raise ConfigError(
                    f"{src}: stages.{sname}.inputs: artifact {a!r} is not produced by any"
                    f" stage (known: {', '.join(sorted(producer))})"
                )
        for d in spec.deps:
            if not (root / d).is_file():
                raise ConfigError(
                    f"{src}: stages.{sname}.deps: file {d!r} not found under {root}"
                    " (a deps entry or a path_params value)"
                )
    order = _toposort(stages, producer, src)
    stages = {n: stages[n] for n in order}

    finder = ModuleFinder()  # finds source files; imports nothing
    for sname, spec in stages.items():
        for key, module in (("fn", spec.module), *(("code", m) for m in spec.code)):
            if finder.find(module) is None:
                raise ConfigError(
                    f"{src}: stages.{sname}.{key}: cannot find module {module!r} on sys.path"
                )

    sweep = None
    if "sweep" in raw:
        body = raw["sweep"]
        if not isinstance(body, dict) or set(body) - _SWEEP_KEYS:
            raise ConfigError(f"{src}: [sweep] allows only {sorted(_SWEEP_KEYS)}")
        collect = _str_list(body.get("collect", []), f"{src}: sweep.collect")
        for a in collect:
            if a not in producer:
                raise ConfigError(f"{src}: sweep.collect: unknown artifact {a!r}")
        until = body.get("until")
        if until is not None and until not in stages:
            raise ConfigError(
                f"{src}: sweep.until: unknown stage {until!r}" + suggest(until, stages)
            )
        sweep = SweepSpec(collect, until)

    report_stage = head.get("report_stage", "report")
    return Pipeline(
        name=name,
        path=path,
        root=root,
        data_dir=data_dir,
        seed=seed,
        stages=stages,
        sweep=sweep,
        report_stage=report_stage,
        raw=raw,
        overrides=overrides,
        description=str(head.get("description", "")),
        producer=producer,
        checks=_checks(head.get("checks", []), src),
    )


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; errors become :class:`ConfigError` naming the file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"config: file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from None


def load_pipeline(path: str | Path, overrides: Iterable[str] = ()) -> Pipeline:
    """Load, override (``--set`` strings) and check a pipeline declaration.

    Parameters
    ----------
    path : str or Path
        The TOML file, e.g. ``pipelines/thesis.toml``.
    overrides : iterable of str
        ``"stage.param.path=value"`` strings; see :func:`workbench.pipeline.config.apply_overrides`.

    Returns
    -------
    Pipeline

    Raises
    ------
    ConfigError
        Bad TOML, unknown keys, a bad stage or artifact name, broken wiring, a cycle, a
        missing dependency file, a stage module that does not exist, or a bad override.
        (A missing function or a wrong signature is found when the stage is about to run.)
    """
    path = Path(path)
    return parse_pipeline(read_toml(path), path, overrides)
