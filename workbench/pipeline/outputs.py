"""A stage's return value as Parquet bytes, with the provenance metadata of each artifact.

The metadata (schema key ``workbench``, see :mod:`.store`) holds the pipeline, stage and
artifact names, the function, parameters and seed, the input and dependency hashes, the code
hashes, the package and engine versions and the determinism flag: nothing that depends on
where the checkout is or when it ran. An input declared ``deterministic = false`` is recorded
as ``"nondeterministic"`` rather than by its hash, so that what is computed from it stays
byte-stable.

A non-deterministic artifact (measured compute times) also records ``measured_on``, the
machine that measured it (:func:`.environment.machine_label`): the machine running the stage,
or, for a stage that derives it from non-deterministic inputs (compute-time statistics from
fetched timings), the machine those inputs name. A report of fetched timings can say where
they were measured.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .cache import ENGINE_VERSION, StageKey
from .environment import machine_label
from .errors import StageError
from .spec import Pipeline, StageSpec
from .store import frame_to_table, table_bytes

if TYPE_CHECKING:
    import pandas as pd

NONDETERMINISTIC = "nondeterministic"


def package_version() -> str:
    """The installed piezo-workbench version (recorded in metadata and the manifest)."""
    try:
        from workbench import __version__

        return __version__
    except ImportError:  # pragma: no cover
        return "unknown"


def measured_on(pipeline: Pipeline, spec: StageSpec, inputs: dict[str, pd.DataFrame]) -> dict:
    """The machine label for ``spec``'s non-deterministic outputs (see the module docstring)."""
    for a in spec.inputs:
        if not pipeline.output_spec(a).deterministic:
            label = inputs[a].attrs.get("workbench", {}).get("measured_on")
            if isinstance(label, dict):
                return label
    return dict(machine_label())


def serialise_outputs(
    pipeline: Pipeline,
    spec: StageSpec,
    key: StageKey,
    result: Any,
    machine: dict[str, Any] | None = None,
) -> dict[str, tuple[memoryview, int, list[str], Any]]:
    """Validate a stage's return value and turn each output into Parquet bytes, in memory.

    ``machine`` (:func:`measured_on`) goes into the metadata of each non-deterministic output.

    Returns
    -------
    dict
        Artifact name -> (Parquet bytes (:func:`~.store.table_bytes`), row count, column
        names, the Arrow table the bytes encode: the runner holds it, with the stage's frame,
        for the stages that read the artifact in the same run).

    Raises
    ------
    StageError
        Not a dict of DataFrames, missing or undeclared outputs, or a frame that cannot be
        stored (the stage wrote nothing: this runs before any file is written).
    """
    if result is None:
        result = {}
    if not isinstance(result, dict):
        raise StageError(
            spec.name,
            TypeError(f"must return a dict of DataFrames, returned {type(result).__name__}"),
        )
    want, got = set(spec.output_names), set(result)
    if want != got:
        parts = []
        if want - got:
            parts.append(f"missing {sorted(want - got)}")
        if got - want:
            parts.append(f"undeclared {sorted(got - want)}")
        raise StageError(spec.name, TypeError(f"returned outputs {', '.join(parts)}"))
    det_inputs = {
        a: (h if pipeline.output_spec(a).deterministic else NONDETERMINISTIC)
        for a, h in key.inputs.items()
    }
    import pandas as pd

    blobs = {}
    for o in spec.outputs:
        df = result[o.name]
        if not isinstance(df, pd.DataFrame):
            raise StageError(
                spec.name,
                TypeError(f"output {o.name!r} must be a DataFrame, got {type(df).__name__}"),
            )
        meta = {
            "pipeline": pipeline.name,
            "stage": spec.name,
            "artifact": o.name,
            "fn": spec.fn_ref,
            "params": spec.params,
            "seed": spec.seed,
            "inputs": det_inputs,
            "deps": key.deps,
            "code": key.code,
            "package_version": package_version(),
            "engine": ENGINE_VERSION,
            "deterministic": o.deterministic,
        }
        if not o.deterministic:
            meta["measured_on"] = machine or dict(machine_label())
        try:
            table = frame_to_table(df, meta)
            data = table_bytes(table)
        except (TypeError, ValueError) as exc:
            raise StageError(spec.name, TypeError(f"output {o.name!r}: {exc}")) from exc
        except Exception as exc:  # pyarrow conversion errors
            raise StageError(spec.name, TypeError(f"output {o.name!r}: {exc}")) from exc
        blobs[o.name] = (data, int(len(df)), [str(c) for c in df.columns], table)
    return blobs
