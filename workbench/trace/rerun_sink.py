"""The rerun sink: the only module of the workbench that imports ``rerun``.

One concept, the boundary to rerun (writing, reading back and viewing recordings), kept in one
module on purpose so that exactly one file follows rerun's API changes; hence over 500 lines.

rerun's Python API changes from release to release (this module is written against
rerun-sdk 0.41.0, pinned in ``pyproject.toml``), so everything else in the workbench talks to
the viewer through :class:`RerunSink`. Parquet artifacts are the permanent record; an ``.rrd``
file is a *view* that :func:`build_recording` rebuilds from them at any time.

Entity layout (all time series are on the ``t`` timeline, a duration in seconds taken from the
trace's ``t_s`` column):

``trials/<controller>/<reference>/``
    ``yd_um``, ``y_um``, ``e_um``, ``u_V``, ``v_abs_V``, ``clipped`` (0/1), ``compute_us``
    (from ``compute_ns``) and ``est/<name>`` for every ``est_<name>`` column: the closed-loop
    traces of Figs. 2.6-2.13, 3.4-3.11, 4.2-4.37 and 5.4-5.20.
``identification/<name>/``
    ``u_V``, ``y_measured_um``, ``y_model_um``, ``error_um`` (measured minus model) over time,
    and ``loop/measured``, ``loop/model``: the hysteresis loop as one static
    :class:`rerun.Points2D` batch of (u in V, y in µm) per series (Figs. 2.1-2.4, 3.2, 5.2).
    A frame with several model outputs ``y_<model>_um`` (the ARX fits) gets
    ``y_<model>_um``, ``error_<model>_um`` and ``loop/<model>`` per model.
``run/parameters``
    The run's rig and parameters as a Markdown table.
``__properties/provenance`` (a recording property)
    The run's provenance (package version, commit, date, rig files, overrides, executor,
    seeds) and the recording's name, when :func:`build_recording` is given them.

Estimates in the ``est/`` group named in :data:`ESTIMATED_PARAMETERS` get the "estimated
parameters" view; the other ``est_*`` diagnostics a "controller diagnostics" view.

rerun's 2D view draws +y downwards (image convention) and 0.41.0 offers no y-up setting for
2D views, so by default the loops are stored as (u, -y) so that they read like the thesis's
figures; pass ``flip_loop_y=False`` to store (u, y) as measured. The time series always hold
the values as measured.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from workbench.markdown import pipe_table
from workbench.trace.columns import PART_RE as _PART_RE
from workbench.trace.columns import model_columns, normalise_trials

#: Application id of every recording the workbench writes.
APPLICATION_ID = "piezo-workbench"
#: The recording property that holds the run's provenance (``__properties/provenance``).
PROVENANCE_PROPERTY = "provenance"
#: Name of the timeline on which every series is logged (a duration, seconds).
TIMELINE = "t"
#: Entity-path roots.
TRIALS_ROOT = "trials"
IDENT_ROOT = "identification"

#: Estimates shown in the "estimated parameters" view (ARX θ̂ of AMPC, Eq. 4.10; α̂, β̂, γ̂ of
#: MRAC, Eq. 5.10); the other ``est_*`` diagnostics get a view of their own.
ESTIMATED_PARAMETERS = ("a1", "a2", "b1", "b2", "alpha", "beta", "gamma")
#: Columns a trial trace must have (docs/CONTRACTS.md, workbench.trials).
TRIAL_REQUIRED = ("t_s", "yd_um", "y_um", "e_um", "u_V")

# Series name, colour (RGB) per logged trial channel.
_TRIAL_STYLE: dict[str, tuple[str, tuple[int, int, int]]] = {
    "yd_um": ("reference y_d (µm)", (120, 120, 120)),
    "y_um": ("measured y (µm)", (31, 119, 180)),
    "e_um": ("error e = y_d - y (µm)", (214, 39, 40)),
    "u_V": ("command u (V, rel. offset)", (44, 160, 44)),
    "v_abs_V": ("applied drive (V, absolute)", (148, 103, 189)),
    "clipped": ("clipped (0/1)", (255, 127, 14)),
    "compute_us": ("controller compute time (µs)", (140, 86, 75)),
}
_IDENT_STYLE: dict[str, tuple[str, tuple[int, int, int]]] = {
    "u_V": ("input u (V)", (44, 160, 44)),
    "y_measured_um": ("measured y (µm)", (31, 119, 180)),
    "y_model_um": ("model y (µm)", (255, 127, 14)),
    "error_um": ("measured - model (µm)", (214, 39, 40)),
}
_EST_COLOURS = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
]


def _check_part(value: str, name: str) -> str:
    """Validate one entity-path part (controller, reference, identification name)."""
    if not isinstance(value, str) or not _PART_RE.match(value):
        raise ValueError(
            f"{name}: must be a non-empty string of letters, digits, '_', '.', '-', got {value!r}"
        )
    return value


def trial_entity(controller: str, reference: str) -> str:
    """Entity path of one trial: ``trials/<controller>/<reference>``."""
    return (
        f"{TRIALS_ROOT}/{_check_part(controller, 'controller')}/"
        f"{_check_part(reference, 'reference')}"
    )


def ident_entity(name: str) -> str:
    """Entity path of one identification data set: ``identification/<name>``."""
    return f"{IDENT_ROOT}/{_check_part(name, 'name')}"


def _time_axis(df: pd.DataFrame, name: str) -> np.ndarray:
    if "t_s" not in df.columns:
        raise ValueError(f"{name}: missing column 't_s'")
    t = np.asarray(df["t_s"], dtype=np.float64)
    if t.size == 0:
        raise ValueError(f"{name}: has no rows")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: column 't_s' must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError(f"{name}: column 't_s' must be non-decreasing")
    return t


def _column(df: pd.DataFrame, col: str, name: str) -> np.ndarray:
    """A column as float64; NaN is allowed (drawn as a gap), infinity is not."""
    try:
        v = np.asarray(df[col], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: column {col!r} must be numeric ({exc})") from None
    if np.any(np.isinf(v)):
        raise ValueError(f"{name}: column {col!r} contains infinity")
    return v


def _normalise_address(address: str) -> str:
    """``host:port`` or a bare port -> ``rerun+http://host:port/proxy``; URLs pass through."""
    if not isinstance(address, str) or not address.strip():
        raise ValueError("address: must be a non-empty string such as 127.0.0.1:9876")
    a = address.strip()
    if "://" in a:
        if not a.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise ValueError(f"address: scheme must be rerun:// or rerun+http(s)://, got {a!r}")
        return a
    if a.isdigit():
        return f"rerun+http://127.0.0.1:{a}/proxy"
    host, sep, port = a.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"address: expected host:port, a port or a rerun+http:// URL, got {a!r}")
    return f"rerun+http://{host}:{port}/proxy"


class RerunSink:
    """Write workbench traces to a rerun recording (a file or a live viewer).

    Parameters
    ----------
    application_id : str
        rerun application id (default ``"piezo-workbench"``).
    recording_id : str, optional
        rerun recording id; a fixed id makes rebuilt recordings of one run merge in the viewer.
    flip_loop_y : bool
        Store hysteresis loops as (u, -y) so that +y points up in rerun's 2D view (which
        draws +y downwards). Time series are never flipped.

    Examples
    --------
    >>> sink = RerunSink().open_file("reports/run/recording.rrd")   # doctest: +SKIP
    >>> sink.log_trial("mpc", "yd1", trace)                           # doctest: +SKIP
    >>> sink.send_blueprint(); sink.close()                           # doctest: +SKIP
    """

    def __init__(
        self,
        application_id: str = APPLICATION_ID,
        recording_id: str | None = None,
        *,
        flip_loop_y: bool = True,
    ) -> None:
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self._flip = bool(flip_loop_y)
        self._trials: dict[tuple[str, str], list[str]] = {}
        self._idents: dict[str, list[str]] = {}
        self._has_parameters = False
        self._closed = False
        self._sink_kind: str | None = None

    # ------------------------------------------------------------------ sinks
    def open_file(self, path: str | Path) -> RerunSink:
        """Stream everything logged from now on into the ``.rrd`` file ``path``."""
        p = Path(path)
        if p.suffix != ".rrd":
            raise ValueError(f"path: must end in .rrd, got {str(p)!r}")
        p.parent.mkdir(parents=True, exist_ok=True)
        self._rec.save(str(p))
        self._sink_kind = "file"
        return self

    def connect(self, address: str) -> RerunSink:
        """Stream live to a running viewer (``rerun`` started on that address).

        Parameters
        ----------
        address : str
            ``host:port``, a bare port (localhost) or a ``rerun+http://host:port/proxy`` URL;
            the viewer's default is ``127.0.0.1:9876``.
        """
        self._rec.connect_grpc(_normalise_address(address))
        self._sink_kind = "grpc"
        return self

    def _require_open(self) -> None:
        if self._closed:
            raise ValueError("sink: already closed")
        if self._sink_kind is None:
            raise ValueError("sink: call open_file(path) or connect(address) first")

    # ---------------------------------------------------------------- logging
    def _send_series(
        self,
        entity: str,
        t_s: np.ndarray,
        values: np.ndarray,
        label: str,
        colour: tuple[int, int, int],
    ) -> None:
        self._rec.log(entity, rr.SeriesLines(names=label, colors=[colour]), static=True)
        rr.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
            columns=rr.Scalars.columns(scalars=values),
            recording=self._rec,
        )

    def log_trial(self, controller: str, reference: str, trace_df: pd.DataFrame) -> dict[str, int]:
        """Log one closed-loop trial in bulk (one ``send_columns`` call per channel).

        Parameters
        ----------
        controller, reference : str
            Path parts, e.g. ``"ampc"``, ``"yd2"``.
        trace_df : pandas.DataFrame
            A trial trace (docs/CONTRACTS.md): ``t_s`` [s], ``yd_um``, ``y_um``, ``e_um`` [µm],
            ``u_V`` [V rel. offset], optional ``v_abs_V`` [V], ``clipped`` [bool],
            ``compute_ns`` [ns, logged as µs] and ``est_*`` columns (an ``est_*`` column that
            is NaN throughout is skipped: the trials artifact carries every controller's).

        Returns
        -------
        dict
            Entity path -> number of samples logged.
        """
        self._require_open()
        base = trial_entity(controller, reference)
        if not isinstance(trace_df, pd.DataFrame):
            raise ValueError("trace_df: must be a pandas DataFrame")
        missing = [c for c in TRIAL_REQUIRED if c not in trace_df.columns]
        if missing:
            raise ValueError(f"trace_df: missing columns {missing}")
        t = _time_axis(trace_df, "trace_df")
        logged: dict[str, int] = {}
        channels = ["yd_um", "y_um", "e_um", "u_V", "v_abs_V", "clipped"]
        for col in channels:
            if col not in trace_df.columns:
                continue
            label, colour = _TRIAL_STYLE[col]
            self._send_series(f"{base}/{col}", t, _column(trace_df, col, "trace_df"), label, colour)
            logged[f"{base}/{col}"] = t.size
        if "compute_ns" in trace_df.columns:
            us = _column(trace_df, "compute_ns", "trace_df") / 1000.0
            label, colour = _TRIAL_STYLE["compute_us"]
            self._send_series(f"{base}/compute_us", t, us, label, colour)
            logged[f"{base}/compute_us"] = t.size
        est_cols = [c for c in trace_df.columns if str(c).startswith("est_")]
        for i, col in enumerate(est_cols):
            short = _check_part(str(col)[4:], "trace_df estimate column")
            values = _column(trace_df, col, "trace_df")
            if not np.isfinite(values).any():
                continue  # another controller's estimate (NaN throughout in the artifact)
            colour = _EST_COLOURS[i % len(_EST_COLOURS)]
            self._send_series(f"{base}/est/{short}", t, values, short, colour)
            logged[f"{base}/est/{short}"] = t.size
        self._trials[(controller, reference)] = list(logged)
        return logged

    def log_identification(self, name: str, df_measured_vs_model: pd.DataFrame) -> dict[str, int]:
        """Log an identification data set: measured against model output, and its loop.

        Parameters
        ----------
        name : str
            e.g. ``"pi"`` (Figs. 2.1-2.4) or ``"arx"`` (Fig. 3.2).
        df_measured_vs_model : pandas.DataFrame
            Columns ``t_s`` [s], ``u_V`` [V], ``y_um`` (measured) [µm] and the model output
            ``y_model_um`` [µm], or several model outputs ``y_<model>_um`` (as in the identify
            stage's ``arx_fit_trace``), each logged as ``y_<model>_um``, ``error_<model>_um``
            and ``loop/<model>``.

        Returns
        -------
        dict
            Entity path -> number of samples (for the loops: number of points).
        """
        self._require_open()
        base = ident_entity(name)
        df = df_measured_vs_model
        if not isinstance(df, pd.DataFrame):
            raise ValueError("df_measured_vs_model: must be a pandas DataFrame")
        missing = [c for c in ("t_s", "u_V", "y_um") if c not in df.columns]
        if missing:
            raise ValueError(f"df_measured_vs_model: missing columns {missing}")
        models = model_columns(df)
        if not models:
            raise ValueError(
                "df_measured_vs_model: missing columns ['y_model_um'] (or y_<model>_um)"
            )
        t = _time_axis(df, "df_measured_vs_model")
        u = _column(df, "u_V", "df_measured_vs_model")
        y = _column(df, "y_um", "df_measured_vs_model")
        logged: dict[str, int] = {}
        for key, values in (("u_V", u), ("y_measured_um", y)):
            label, colour = _IDENT_STYLE[key]
            self._send_series(f"{base}/{key}", t, values, label, colour)
            logged[f"{base}/{key}"] = t.size
        loops = [("measured", y, (31, 119, 180))]
        for i, (model, col) in enumerate(models.items()):
            ym = _column(df, col, "df_measured_vs_model")
            colour = _EST_COLOURS[(i + 1) % len(_EST_COLOURS)]
            err = "error_um" if col == "y_model_um" else f"error_{model}_um"
            err_colour = _IDENT_STYLE["error_um"][1] if len(models) == 1 else colour
            self._send_series(f"{base}/{col}", t, ym, f"{model} y (µm)", colour)
            self._send_series(f"{base}/{err}", t, y - ym, f"measured - {model} (µm)", err_colour)
            logged[f"{base}/{col}"] = t.size
            logged[f"{base}/{err}"] = t.size
            loops.append((model, ym, colour))
        sign = -1.0 if self._flip else 1.0
        for key, values, colour in loops:
            ok = np.isfinite(u) & np.isfinite(values)
            pos = np.column_stack([u[ok], sign * values[ok]])
            self._rec.log(
                f"{base}/loop/{key}",
                rr.Points2D(pos, radii=[-1.5], colors=[colour]),
                static=True,
            )
            logged[f"{base}/loop/{key}"] = int(ok.sum())
        self._idents[name] = list(logged)
        return logged

    def log_parameters(self, parameters: Mapping[str, Any]) -> None:
        """Log the run's rig and parameters as a static Markdown document at ``run/parameters``."""
        self._require_open()
        if not isinstance(parameters, Mapping):
            raise ValueError("parameters: must be a mapping")
        table = pipe_table(["parameter", "value"], [[k, str(v)] for k, v in parameters.items()])
        self._rec.log(
            "run/parameters",
            rr.TextDocument(table, media_type="text/markdown"),
            static=True,
        )
        self._has_parameters = True

    def send_properties(
        self, name: str | None, properties: Mapping[str, str | bool | int | float]
    ) -> None:
        """Set the recording's name and its ``provenance`` property (rerun 0.41:
        ``send_recording_name``, ``send_property(name, rr.AnyValues(...))``): the facts of
        the run that wrote it (package version, commit, date, rig files, overrides,
        executor, seeds), shown in the viewer's recording properties."""
        self._require_open()
        if not isinstance(properties, Mapping):
            raise ValueError("properties: must be a mapping name -> str, bool, int or float")
        for k, v in properties.items():
            if not isinstance(v, str | bool | int | float):
                raise ValueError(f"properties: {k!r} must be a str, bool, int or float")
        if name:
            self._rec.send_recording_name(str(name))
        if properties:
            self._rec.send_property(PROVENANCE_PROPERTY, rr.AnyValues(**dict(properties)))

    # -------------------------------------------------------------- blueprint
    def blueprint(self) -> rrb.Blueprint:
        """The view layout for what has been logged so far.

        One tab for identification (measured vs model, error, input, and a 2D loop view per
        data set) and one tab per controller holding a tab per reference, each with time-series
        views for tracking (y_d and y), error, command, estimates and compute time.
        """
        tabs: list[Any] = []
        if self._idents:
            id_views = []
            for name, paths in self._idents.items():
                o = ident_entity(name)
                rel = [p[len(o) + 1 :] for p in paths]
                outputs = [p for p in rel if p.startswith("y_")]
                errors = [p for p in rel if p.startswith("error_")]
                id_views.append(
                    rrb.Vertical(
                        rrb.TimeSeriesView(
                            origin=o,
                            contents=[f"$origin/{p}" for p in outputs],
                            name=f"{name}: measured vs model (µm)",
                        ),
                        rrb.TimeSeriesView(
                            origin=o,
                            contents=[f"$origin/{p}" for p in errors],
                            name=f"{name}: error (µm)",
                        ),
                        rrb.TimeSeriesView(
                            origin=o, contents=["$origin/u_V"], name=f"{name}: input (V)"
                        ),
                        name=f"{name} over time",
                    )
                )
                flip = " (y drawn up: stored as -y)" if self._flip else ""
                id_views.append(
                    rrb.Spatial2DView(
                        origin=f"{o}/loop",
                        name=f"{name}: loop u (V) vs y (µm){flip}",
                    )
                )
            tabs.append(rrb.Grid(*id_views, name="identification"))
        controllers: dict[str, list[str]] = {}
        for c, r in self._trials:
            controllers.setdefault(c, []).append(r)
        for c, refs in controllers.items():
            ref_tabs = []
            for r in refs:
                o = trial_entity(c, r)
                paths = self._trials[(c, r)]
                views: list[Any] = [
                    rrb.TimeSeriesView(
                        origin=o,
                        contents=["$origin/yd_um", "$origin/y_um"],
                        name="tracking: y_d and y (µm)",
                    ),
                    rrb.TimeSeriesView(origin=o, contents=["$origin/e_um"], name="error (µm)"),
                    rrb.TimeSeriesView(
                        origin=o, contents=["$origin/u_V"], name="command u (V rel. offset)"
                    ),
                ]
                est = [p[len(o) + 1 :] for p in paths if "/est/" in p]
                params = [p for p in est if p.rsplit("/", 1)[-1] in ESTIMATED_PARAMETERS]
                others = [p for p in est if p not in params]
                if params:
                    views.append(
                        rrb.TimeSeriesView(
                            origin=o,
                            contents=[f"$origin/{p}" for p in params],
                            name="estimated parameters",
                        )
                    )
                if others:
                    views.append(
                        rrb.TimeSeriesView(
                            origin=o,
                            contents=[f"$origin/{p}" for p in others],
                            name="controller diagnostics (est_*)",
                        )
                    )
                if any(p.endswith("/compute_us") for p in paths):
                    views.append(
                        rrb.TimeSeriesView(
                            origin=o, contents=["$origin/compute_us"], name="compute time (µs)"
                        )
                    )
                ref_tabs.append(rrb.Vertical(*views, name=r))
            tabs.append(rrb.Tabs(*ref_tabs, name=c))
        if self._has_parameters:
            tabs.append(rrb.TextDocumentView(origin="run/parameters", name="parameters"))
        if not tabs:
            return rrb.Blueprint(auto_views=True, collapse_panels=False)
        return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=False)

    def send_blueprint(self) -> None:
        """Send :meth:`blueprint` (the layout of everything logged so far) to the sink."""
        self._require_open()
        self._rec.send_blueprint(self.blueprint())

    def close(self) -> None:
        """Flush and close the sink (idempotent). A file is complete after this returns."""
        if self._closed:
            return
        if self._sink_kind is not None:
            self._rec.flush()
        self._rec.disconnect()
        self._closed = True

    def __enter__(self) -> RerunSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def logged_trials(self) -> list[tuple[str, str]]:
        """(controller, reference) pairs logged so far."""
        return list(self._trials)


def build_recording(
    path: str | Path,
    trials: Mapping,
    identification: Mapping[str, pd.DataFrame],
    *,
    parameters: Mapping[str, Any] | None = None,
    recording_id: str | None = "piezo-workbench-report",
    flip_loop_y: bool = True,
    recording_name: str | None = None,
    properties: Mapping[str, str | bool | int | float] | None = None,
) -> Path:
    """Rebuild the whole ``.rrd`` recording of a run from its artifacts.

    Parameters
    ----------
    path : str or Path
        Output ``.rrd`` file (overwritten).
    trials : mapping
        ``{(controller, reference): trace_df}`` or ``{controller: {reference: trace_df}}``;
        traces as in :meth:`RerunSink.log_trial`.
    identification : mapping
        ``{name: df}`` with ``t_s, u_V, y_um, y_model_um`` (see
        :meth:`RerunSink.log_identification`).
    parameters : mapping, optional
        Rig and run parameters, logged as a Markdown table.
    recording_id : str, optional
        Fixed by default so that rebuilds of the same run are the same recording.
    flip_loop_y : bool
        See :class:`RerunSink`.
    recording_name : str, optional
        The name the viewer shows (the run's name).
    properties : mapping, optional
        The run's provenance, stored as the recording's ``provenance`` property
        (:meth:`RerunSink.send_properties`).

    Returns
    -------
    Path
        The written file.
    """
    tr = normalise_trials(trials)
    if not isinstance(identification, Mapping):
        raise ValueError("identification: must be a mapping name -> DataFrame")
    p = Path(path)
    with RerunSink(recording_id=recording_id, flip_loop_y=flip_loop_y).open_file(p) as sink:
        if recording_name or properties:
            sink.send_properties(recording_name, properties or {})
        if parameters:
            sink.log_parameters(parameters)
        for name, df in identification.items():
            sink.log_identification(str(name), df)
        for (c, r), df in tr.items():
            sink.log_trial(c, r, df)
        sink.send_blueprint()
    return p


def _scalar_chunks(path: Path):
    from rerun.chunk import RrdReader

    for chunk in RrdReader(str(path)).stream():
        ent = chunk.entity_path.lstrip("/")
        if ent.startswith("__"):
            continue
        yield ent, chunk, chunk.to_record_batch()


def read_recording_properties(path: str | Path) -> dict[str, Any]:
    """Read an ``.rrd``'s recording name and ``provenance`` property back:
    ``{"name": ..., <property>: value, ...}`` (the last value logged of each)."""
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such recording {str(p)!r}")
    out: dict[str, Any] = {}
    prop = f"/__properties/{PROVENANCE_PROPERTY}"
    for chunk in RrdReader(str(p)).stream():
        if chunk.entity_path not in ("/__properties", prop):
            continue
        for row in chunk.to_record_batch().to_pylist():
            for k, v in row.items():
                if k.startswith("rerun.") or not v:
                    continue
                key = "name" if k == "RecordingInfo:name" else k
                if chunk.entity_path == prop or key == "name":
                    out[key] = v[0]
    return out


def read_recording_summary(path: str | Path) -> dict[str, int]:
    """Read an ``.rrd`` back with rerun's own reader: entity path -> number of samples.

    For time series the count is the number of logged rows (one scalar each); for the static
    loop batches it is the number of points. Used by tests and by ``wb view`` to describe a
    file before opening it.
    """
    import pyarrow.compute as pc

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such recording {str(p)!r}")
    counts: dict[str, int] = {}
    for ent, chunk, batch in _scalar_chunks(p):
        n = 0
        names = batch.schema.names
        if "Scalars:scalars" in names:
            n = chunk.num_rows
        elif "Points2D:positions" in names:
            col = batch.column(names.index("Points2D:positions"))
            n = int(pc.sum(pc.list_value_length(col)).as_py() or 0)
        if n:
            counts[ent] = counts.get(ent, 0) + n
    return counts


def read_recording_series(path: str | Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """Read one scalar series back from an ``.rrd``: (t in s, values), sorted by time."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such recording {str(p)!r}")
    ent = entity.strip("/")
    ts: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    for e, _chunk, batch in _scalar_chunks(p):
        names = batch.schema.names
        if e != ent or "Scalars:scalars" not in names or TIMELINE not in names:
            continue
        t_ns = batch.column(names.index(TIMELINE)).cast("int64").to_numpy()
        vals = batch.column(names.index("Scalars:scalars")).flatten().to_numpy()
        ts.append(t_ns.astype(np.float64) * 1e-9)
        vs.append(np.asarray(vals, dtype=np.float64))
    if not ts:
        raise ValueError(f"entity: no scalar series {entity!r} in {str(p)!r}")
    t = np.concatenate(ts)
    v = np.concatenate(vs)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def open_viewer(
    path: str | Path,
    *,
    web: bool = False,
    bind: str = "127.0.0.1",
    ports: tuple[int, int] | None = None,
    executable: str | None = None,
) -> int:
    """Open an ``.rrd`` file in the rerun viewer (``rerun <file>``, or ``--web-viewer``).

    The viewer's servers (gRPC, and HTTP with ``web``) listen on ``bind`` only (rerun's
    ``--bind``, whose own default is all interfaces); ``ports`` = (gRPC, web) ports, default
    rerun's (9876, 9090). Blocks until the viewer exits and returns its exit code.
    """
    import shutil
    import subprocess
    import sys

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such recording {str(p)!r}")
    exe = executable or shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    cmd += ["--bind", bind]
    if ports is not None:
        cmd += ["--port", str(ports[0])]
    if web:
        cmd.append("--web-viewer")
        if ports is not None:
            cmd += ["--web-viewer-port", str(ports[1])]
    cmd.append(str(p))
    return subprocess.call(cmd)


__all__ = [
    "APPLICATION_ID",
    "PROVENANCE_PROPERTY",
    "TIMELINE",
    "RerunSink",
    "build_recording",
    "open_viewer",
    "read_recording_properties",
    "read_recording_series",
    "read_recording_summary",
    "trial_entity",
    "ident_entity",
]
