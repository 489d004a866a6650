"""The rerun sink: the only module of the workbench that imports ``rerun``.

One concept, the boundary to rerun (writing, reading back and viewing recordings), kept in one
module on purpose so that exactly one file follows rerun's API changes; hence over 500 lines.

rerun's Python API changes from release to release (this module is written against
rerun-sdk 0.41.0, pinned in ``pyproject.toml``), so everything else in the workbench talks to
the viewer through :class:`RerunSink`. Parquet artifacts are the permanent record; an ``.rrd``
file is a *view* that :func:`build_recording` rebuilds from them at any time.

Storage, chosen for size (the default run's recording is smaller than its traces' Parquet;
``benchmarks/bench_recording.py`` measures both)
    * One row per sample, shared. rerun stores a row id (16 B) and the time (8 B) per row and
      per chunk; one entity per channel paid that for every channel of every trial. Here the
      trials of one reference are columns of one entity, ``trials/<reference>``: the
      component ``trial:<controller>`` of each trial is an Arrow struct with one field per
      channel, and :func:`build_recording` sends the trials that share a time axis in one
      ``send_columns`` call, so all of them share the row ids and times.
    * float32 channels. 24 bits of mantissa are a relative resolution of 6e-8: 0.6 pm at
      10 µm, 6 µV at 100 V, far below the sensor's nm resolution. ``compute_ns`` stays the
      exact integer (uint32) and ``clipped`` a boolean.
    * Duplicates stored once. The reference ``yd_um`` is the same for every controller on a
      reference: it is the component ``reference:samples`` of ``trials/<reference>`` (a trial
      whose ``yd_um`` differs keeps its own field). An ``est_*`` column equal sample for
      sample to a channel already stored (``est_e_um`` = ``e_um`` of the PI family,
      ``est_u_unsat_V`` = ``u_V`` when nothing saturates, an all-zero flag = ``clipped``) is
      not stored again: the static ``trial_same_as:<controller>`` lists ``"est_e_um=e_um"``,
      and the views draw the twin under the column's name.
    * Full rate: nothing is decimated.

    The time-series views plot struct fields through rerun's component mappings ("plot any
    scalar": ``Scalars:scalars`` sourced from ``trial:<controller>`` with the selector
    ``.y_um``). :func:`read_recording_trials` reads the trials back, undoing the sharing.

Entity layout (the file written by :func:`build_recording` and the live stream of
``wb pipeline --rerun-connect``, which sends each trial as it finishes, have the same layout);
all time series are on the ``t`` timeline, a duration in seconds from the trace's ``t_s``:

``trials/<reference>``
    ``reference:samples`` {``yd_um``}, and per trial ``trial:<controller>`` {``y_um``,
    ``e_um``, ``u_V``, ``v_abs_V``, ``clipped``, ``compute_ns`` and every ``est_<name>``
    column that is not NaN throughout}: the closed-loop traces of Figs. 2.6-2.13, 3.4-3.11,
    4.2-4.37 and 5.4-5.20. A labelled extra trial (the unstable PI, MPC "hold",
    "printed_n") has the controller part ``<controller>_<label>``
    (:func:`workbench.trace.columns.trial_controller_part`). Series paths (as
    :func:`read_recording_summary` names them): ``trials/<reference>/yd_um`` and
    ``trials/<reference>/<controller>/<channel>``.
``identification/<name>``
    ``trace:samples`` {``u_V``, ``y_measured_um``, ``y_model_um``, ``error_um`` (measured
    minus model)}; a frame with several model outputs ``y_<model>_um`` (the ARX fits) gets
    ``y_<model>_um`` and ``error_<model>_um`` per model.
``identification/<name>/loop/<series>``
    The hysteresis loop as one static :class:`rerun.Points2D` batch of (u in V, y in µm) per
    series (``measured`` and each model; Figs. 2.1-2.4, 3.2, 5.2), stored with the sign as
    measured. rerun's 2D view draws +y downwards and offers no y-up setting, so
    ``identification/<name>/loop`` carries a static :class:`rerun.Transform3D` with scale
    (1, -1, 1): a display transform that draws +y up and leaves the stored points as they are.
``run/parameters``
    The run's rig and parameters as a Markdown table.
``__properties/provenance`` (a recording property)
    The run's provenance (package version, commit, date, rig files, overrides, executor,
    seeds) and the recording's name, when :func:`build_recording` is given them.

Blueprint: a tab "compare <reference>" per reference with every controller's y (and y_d) in one
plot and every controller's error in another; a tab per controller with a tab per reference
(tracking, error, command, estimates, diagnostics, compute time); a tab with the identification
data and loops. Estimates named in :data:`ESTIMATED_PARAMETERS` get the "estimated parameters"
view; the other ``est_*`` diagnostics a "controller diagnostics" view.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import ComponentSourceKind, VisualizerComponentMapping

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
#: Components: the reference on ``trials/<reference>``, one trial (``trial:<controller>``),
#: the static duplicate list of a trial, and the samples of an identification data set.
REFERENCE_SAMPLES = "reference:samples"
TRIAL_ARCHETYPE = "trial"
SAME_AS_ARCHETYPE = "trial_same_as"
SAMPLES = "trace:samples"
#: A live sink re-sends the layout after a trial at most this often (seconds): building and
#: sending the blueprint of a full campaign takes a few tenths of a second.
LIVE_LAYOUT_S = 2.0
#: The dtype of every stored channel but ``compute_ns`` (uint32) and ``clipped`` (bool).
STORED_DTYPE = np.float32

#: Estimates shown in the "estimated parameters" view (ARX θ̂ of AMPC, Eq. 4.10; α̂, β̂, γ̂ of
#: MRAC, Eq. 5.10); the other ``est_*`` diagnostics get a view of their own.
ESTIMATED_PARAMETERS = ("a1", "a2", "b1", "b2", "alpha", "beta", "gamma")
#: Columns a trial trace must have (docs/CONTRACTS.md, workbench.trials).
TRIAL_REQUIRED = ("t_s", "yd_um", "y_um", "e_um", "u_V")
#: Trial channels stored as float32, in order (then ``clipped``, ``compute_ns``, ``est_*``).
_TRIAL_FLOATS = ("y_um", "e_um", "u_V", "v_abs_V")

# Series name, colour (RGB) per logged channel.
_STYLE: dict[str, tuple[str, tuple[int, int, int]]] = {
    "yd_um": ("reference y_d (µm)", (120, 120, 120)),
    "y_um": ("measured y (µm)", (31, 119, 180)),
    "e_um": ("error e = y_d - y (µm)", (214, 39, 40)),
    "u_V": ("command u (V, rel. offset)", (44, 160, 44)),
    "v_abs_V": ("applied drive (V, absolute)", (148, 103, 189)),
    "clipped": ("clipped (0/1)", (255, 127, 14)),
    "compute_ns": ("controller compute time (ns)", (140, 86, 75)),
    "y_measured_um": ("measured y (µm)", (31, 119, 180)),
    "error_um": ("measured - model (µm)", (214, 39, 40)),
}
_PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


def _check_part(value: str, name: str) -> str:
    """Validate one entity-path part (controller, reference, identification name)."""
    if not isinstance(value, str) or not _PART_RE.match(value):
        raise ValueError(
            f"{name}: must be a non-empty string of letters, digits, '_', '.', '-', got {value!r}"
        )
    return value


def reference_entity(reference: str) -> str:
    """Entity path of one reference and every trial on it: ``trials/<reference>``."""
    return f"{TRIALS_ROOT}/{_check_part(reference, 'reference')}"


def trial_path(controller: str, reference: str) -> str:
    """Series-path prefix of one trial: ``trials/<reference>/<controller>`` (its channels are
    the component ``trial:<controller>`` of the entity ``trials/<reference>``)."""
    return f"{reference_entity(reference)}/{_check_part(controller, 'controller')}"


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
    """A column as float64; NaN is allowed (drawn as a gap), infinity is not, nor a value
    beyond float32's range (the stored dtype)."""
    try:
        v = np.asarray(df[col], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: column {col!r} must be numeric ({exc})") from None
    if np.any(np.isinf(v)):
        raise ValueError(f"{name}: column {col!r} contains infinity")
    if np.any(np.abs(v[np.isfinite(v)]) > np.finfo(STORED_DTYPE).max):
        raise ValueError(f"{name}: column {col!r} exceeds the float32 range")
    return v


def _compute_ns(df: pd.DataFrame, name: str) -> np.ndarray:
    v = _column(df, "compute_ns", name)
    if not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(v > np.iinfo(np.uint32).max):
        raise ValueError(f"{name}: column 'compute_ns' must be whole nanoseconds in uint32 range")
    return v.astype(np.uint32)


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


def _struct(channels: Mapping[str, np.ndarray]) -> pa.StructArray:
    """One struct row per sample; float channels stored as float32, others as given."""
    fields = [
        pa.array(v.astype(STORED_DTYPE) if v.dtype.kind == "f" else v) for v in channels.values()
    ]
    return pa.StructArray.from_arrays(fields, names=list(channels))


#: A line of a plot: (entity, source component, channel, series name, colour).
Series = tuple[str, str, str, str, tuple[int, int, int]]


def _plot(name: str, series: list[Series]) -> Any:
    """A time-series view drawing each series' struct field through a component mapping."""
    overrides: dict[str, list[Any]] = {}
    for entity, source, channel, label, colour in series:
        line = rr.SeriesLines(names=label, colors=[colour]).visualizer(
            mappings=[
                VisualizerComponentMapping(
                    target="Scalars:scalars",
                    source_kind=ComponentSourceKind.SourceComponent,
                    source_component=source,
                    selector=f".{channel}",
                )
            ]
        )
        overrides.setdefault(entity, []).append(line)
    return rrb.TimeSeriesView(
        origin="/", contents=[f"/{e}" for e in overrides], overrides=overrides, name=name
    )


class _Trial:
    """One trial's stored channels (validated), before sending."""

    def __init__(self, controller: str, reference: str, trace_df: pd.DataFrame) -> None:
        _check_part(controller, "controller")
        _check_part(reference, "reference")
        if not isinstance(trace_df, pd.DataFrame):
            raise ValueError("trace_df: must be a pandas DataFrame")
        missing = [c for c in TRIAL_REQUIRED if c not in trace_df.columns]
        if missing:
            raise ValueError(f"trace_df: missing columns {missing}")
        self.controller, self.reference = controller, reference
        self.t = _time_axis(trace_df, "trace_df")
        self.yd = _column(trace_df, "yd_um", "trace_df")
        ch: dict[str, np.ndarray] = {
            c: _column(trace_df, c, "trace_df") for c in _TRIAL_FLOATS if c in trace_df.columns
        }
        if "clipped" in trace_df.columns:
            ch["clipped"] = np.asarray(trace_df["clipped"], dtype=bool)
        if "compute_ns" in trace_df.columns:
            ch["compute_ns"] = _compute_ns(trace_df, "trace_df")
        self.same_as: dict[str, str] = {}
        for col in (str(c) for c in trace_df.columns if str(c).startswith("est_")):
            _check_part(col, "trace_df estimate column")
            values = _column(trace_df, col, "trace_df")
            if not np.isfinite(values).any():
                continue  # another controller's estimate (NaN throughout in the artifact)
            twin = next(
                (k for k, v in ch.items() if v.dtype.kind == "f" and np.array_equal(v, values)),
                None,
            )
            if twin is None:
                ch[col] = values
            else:
                self.same_as[col] = twin
        self.channels = ch

    @property
    def component(self) -> str:
        return f"{TRIAL_ARCHETYPE}:{self.controller}"


class RerunSink:
    """Write workbench traces to a rerun recording (a file or a live viewer).

    Parameters
    ----------
    application_id : str
        rerun application id (default ``"piezo-workbench"``).
    recording_id : str, optional
        rerun recording id; a fixed id makes rebuilt recordings of one run merge in the viewer.

    A live sink (:meth:`connect`) re-sends the blueprint after a trial when the last one is
    :data:`LIVE_LAYOUT_S` old, so that the viewer lays out the trials as they arrive (the
    struct channels are drawn through the blueprint's component mappings); call
    :meth:`send_blueprint` once at the end for the complete layout.

    Examples
    --------
    >>> sink = RerunSink().open_file("reports/run/recording.rrd")   # doctest: +SKIP
    >>> sink.log_trial("mpc", "yd1", trace)                           # doctest: +SKIP
    >>> sink.send_blueprint(); sink.close()                           # doctest: +SKIP
    """

    def __init__(
        self, application_id: str = APPLICATION_ID, recording_id: str | None = None
    ) -> None:
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self._trials: dict[tuple[str, str], _Trial] = {}
        self._yd_shared: dict[tuple[str, str], bool] = {}
        self._idents: dict[str, list[str]] = {}
        self._references: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._has_parameters = False
        self._blueprint_sent = -np.inf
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
    def _send(self, entity: str, t_s: np.ndarray, components: Mapping[str, pa.Array]) -> None:
        """One ``send_columns`` call: a row per sample for all ``components`` (``arch:name``)."""
        columns: list[Any] = []
        for key, struct in components.items():
            arch, _, name = key.partition(":")
            columns += rr.DynamicArchetype.columns(archetype=arch, components={name: struct})
        rr.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
            columns=columns,
            recording=self._rec,
        )

    def _reference_rows(self, reference: str, t: np.ndarray, yd: np.ndarray) -> slice | None:
        """Which samples of ``yd`` still need storing as the shared reference: all of them
        (new reference), the part beyond the stored prefix, or none; ``None`` when ``yd``
        differs from the stored reference (the trial then keeps its own ``yd_um``)."""
        known = self._references.get(reference)
        if known is None:
            self._references[reference] = (t, yd)
            return slice(0, t.size)
        kt, ky = known
        n = min(t.size, kt.size)
        if not (np.array_equal(t[:n], kt[:n]) and np.array_equal(yd[:n], ky[:n], equal_nan=True)):
            return None
        if t.size > kt.size:
            self._references[reference] = (t, yd)
        return slice(n, max(n, t.size))

    def log_trials(self, reference: str, traces: Mapping[str, pd.DataFrame]) -> dict[str, int]:
        """Log every trial on one ``reference`` (``{controller: trace}``): trials with the
        same time axis go out in one ``send_columns`` call and share its rows.

        Traces as in :meth:`log_trial`. Returns series path -> number of samples stored.
        """
        self._require_open()
        if not isinstance(traces, Mapping):
            raise ValueError("traces: must be a mapping controller -> DataFrame")
        trials = [_Trial(str(c), reference, df) for c, df in traces.items()]
        entity = reference_entity(reference)
        groups: dict[bytes, list[_Trial]] = {}
        for tr in sorted(trials, key=lambda x: -x.t.size):
            groups.setdefault(tr.t.tobytes(), []).append(tr)
        logged: dict[str, int] = {}
        for members in groups.values():
            t = members[0].t
            comps: dict[str, pa.Array] = {}
            for tr in members:
                rows = self._reference_rows(reference, tr.t, tr.yd)
                shared = rows is not None
                self._yd_shared[(tr.controller, reference)] = shared
                if rows is not None and rows.stop > rows.start:
                    if rows.start == 0:
                        comps[REFERENCE_SAMPLES] = _struct({"yd_um": tr.yd})
                    else:  # a longer run of a reference stored before: its remaining samples
                        self._send(
                            entity, tr.t[rows], {REFERENCE_SAMPLES: _struct({"yd_um": tr.yd[rows]})}
                        )
                channels = tr.channels if shared else {"yd_um": tr.yd, **tr.channels}
                comps[tr.component] = _struct(channels)
                self._trials[(tr.controller, reference)] = tr
                base = trial_path(tr.controller, reference)
                logged.update({f"{base}/{c}": t.size for c in channels})
            self._send(entity, t, comps)
        same_as = {
            tr.controller: [f"{k}={v}" for k, v in tr.same_as.items()]
            for tr in trials
            if tr.same_as
        }
        if same_as:
            self._rec.log(
                entity, rr.DynamicArchetype(SAME_AS_ARCHETYPE, components=same_as), static=True
            )
        if reference in self._references:
            logged[f"{entity}/yd_um"] = self._references[reference][0].size
        if self._sink_kind == "grpc" and time.monotonic() - self._blueprint_sent >= LIVE_LAYOUT_S:
            self.send_blueprint()
        return logged

    def log_trial(self, controller: str, reference: str, trace_df: pd.DataFrame) -> dict[str, int]:
        """Log one closed-loop trial in bulk (one ``send_columns`` call for all its channels).

        Parameters
        ----------
        controller, reference : str
            Path parts, e.g. ``"ampc"``, ``"yd2"``.
        trace_df : pandas.DataFrame
            A trial trace (docs/CONTRACTS.md): ``t_s`` [s], ``yd_um``, ``y_um``, ``e_um`` [µm],
            ``u_V`` [V rel. offset], optional ``v_abs_V`` [V], ``clipped`` [bool],
            ``compute_ns`` [ns] and ``est_*`` columns (an ``est_*`` column that is NaN
            throughout is skipped: the trials artifact carries every controller's).

        Returns
        -------
        dict
            Series path (``trials/<reference>/<controller>/<channel>``, and
            ``trials/<reference>/yd_um`` for the shared reference) -> number of samples.
        """
        return self.log_trials(reference, {controller: trace_df})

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
            Series path -> number of samples (for the loops: number of points).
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
        channels = {"u_V": u, "y_measured_um": y}
        loops = [("measured", y, _STYLE["y_measured_um"][1])]
        for i, (model, col) in enumerate(models.items()):
            ym = _column(df, col, "df_measured_vs_model")
            channels[col] = ym
            channels["error_um" if col == "y_model_um" else f"error_{model}_um"] = y - ym
            loops.append((model, ym, _PALETTE[(i + 1) % len(_PALETTE)]))
        self._send(base, t, {SAMPLES: _struct(channels)})
        logged = {f"{base}/{c}": t.size for c in channels}
        self._rec.log(f"{base}/loop", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        for key, values, colour in loops:
            ok = np.isfinite(u) & np.isfinite(values)
            pos = np.column_stack([u[ok], values[ok]])
            self._rec.log(
                f"{base}/loop/{key}",
                rr.Points2D(pos, radii=[-1.5], colors=[colour]),
                static=True,
            )
            logged[f"{base}/loop/{key}"] = int(ok.sum())
        self._idents[name] = list(channels)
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
    def _series(self, controller: str, reference: str, cols: list[str]) -> list[Series]:
        """Lines of one trial's channels; an ``est_*`` column stored once as its twin is drawn
        from the twin under its own name, ``yd_um`` from the shared reference."""
        tr = self._trials[(controller, reference)]
        entity = reference_entity(reference)
        out: list[Series] = []
        for i, c in enumerate(cols):
            label, colour = _STYLE.get(c, (c[4:], _PALETTE[i % len(_PALETTE)]))
            if c == "yd_um" and self._yd_shared[(controller, reference)]:
                out.append((entity, REFERENCE_SAMPLES, c, label, colour))
            else:
                out.append((entity, tr.component, tr.same_as.get(c, c), label, colour))
        return out

    def _comparison_tab(self, reference: str, controllers: list[str]) -> Any:
        """Every controller on ``reference``: y (with y_d) in one plot, the error in another."""
        ys: list[Series] = self._series(controllers[0], reference, ["yd_um"])
        es: list[Series] = []
        for i, c in enumerate(controllers):
            colour = _PALETTE[i % len(_PALETTE)]
            (line,) = self._series(c, reference, ["y_um"])
            ys.append((*line[:3], f"{c}: y (µm)", colour))
            (line,) = self._series(c, reference, ["e_um"])
            es.append((*line[:3], f"{c}: e (µm)", colour))
        return rrb.Vertical(
            _plot(f"{reference}: y_d and y of every controller (µm)", ys),
            _plot(f"{reference}: error e of every controller (µm)", es),
            name=f"compare {reference}",
        )

    def _trial_views(self, controller: str, reference: str) -> Any:
        tr = self._trials[(controller, reference)]
        views = [
            _plot(
                "tracking: y_d and y (µm)", self._series(controller, reference, ["yd_um", "y_um"])
            ),
            _plot("error (µm)", self._series(controller, reference, ["e_um"])),
            _plot("command u (V rel. offset)", self._series(controller, reference, ["u_V"])),
        ]
        est = [c for c in [*tr.channels, *tr.same_as] if c.startswith("est_")]
        params = [c for c in est if c[4:] in ESTIMATED_PARAMETERS]
        others = [c for c in est if c not in params]
        if params:
            views.append(_plot("estimated parameters", self._series(controller, reference, params)))
        if others:
            views.append(
                _plot("controller diagnostics (est_*)", self._series(controller, reference, others))
            )
        if "compute_ns" in tr.channels:
            views.append(
                _plot("compute time (ns)", self._series(controller, reference, ["compute_ns"]))
            )
        return rrb.Vertical(*views, name=reference)

    def _identification_tab(self) -> Any:
        views = []
        for name, channels in self._idents.items():
            o = ident_entity(name)
            lines = {
                c: (o, SAMPLES, c, *_STYLE.get(c, (c, _PALETTE[(i + 1) % len(_PALETTE)])))
                for i, c in enumerate(channels)
            }
            views.append(
                rrb.Vertical(
                    _plot(
                        f"{name}: measured vs model (µm)",
                        [v for c, v in lines.items() if c.startswith("y_")],
                    ),
                    _plot(
                        f"{name}: error (µm)",
                        [v for c, v in lines.items() if c.startswith("error_")],
                    ),
                    _plot(f"{name}: input (V)", [lines["u_V"]]),
                    name=f"{name} over time",
                )
            )
            views.append(
                rrb.Spatial2DView(
                    origin=o, contents=["$origin/loop/**"], name=f"{name}: loop u (V) vs y (µm)"
                )
            )
        return rrb.Grid(*views, name="identification")

    def blueprint(self) -> rrb.Blueprint:
        """The view layout for what has been logged so far.

        A tab per reference comparing every controller (y with y_d in one plot, the error in
        another), a tab per controller holding a tab per reference (tracking, error, command,
        estimates, diagnostics, compute time), a tab for identification (measured vs model,
        error, input, and the 2D loop of each data set, drawn y up), and the parameters.
        """
        by_ref: dict[str, list[str]] = {}
        by_controller: dict[str, list[str]] = {}
        for c, r in self._trials:
            by_ref.setdefault(r, []).append(c)
            by_controller.setdefault(c, []).append(r)
        tabs: list[Any] = [self._comparison_tab(r, cs) for r, cs in by_ref.items()]
        for c, refs in by_controller.items():
            tabs.append(rrb.Tabs(*(self._trial_views(c, r) for r in refs), name=c))
        if self._idents:
            tabs.append(self._identification_tab())
        if self._has_parameters:
            tabs.append(rrb.TextDocumentView(origin="run/parameters", name="parameters"))
        if not tabs:
            return rrb.Blueprint(auto_views=True, collapse_panels=False)
        return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=False)

    def send_blueprint(self) -> None:
        """Send :meth:`blueprint` (the layout of everything logged so far) to the sink."""
        self._require_open()
        self._rec.send_blueprint(self.blueprint())
        self._blueprint_sent = time.monotonic()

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
    recording_name: str | None = None,
    properties: Mapping[str, str | bool | int | float] | None = None,
) -> Path:
    """Rebuild the whole ``.rrd`` recording of a run from its artifacts.

    Parameters
    ----------
    path : str or Path
        Output ``.rrd`` file, replaced only once the new one is complete (bad input leaves
        it as it was).
    trials : mapping
        ``{(controller, reference): trace_df}`` or ``{controller: {reference: trace_df}}``;
        traces as in :meth:`RerunSink.log_trial` (a labelled extra's controller part is
        ``<controller>_<label>``). The trials of one reference are sent together
        (:meth:`RerunSink.log_trials`).
    identification : mapping
        ``{name: df}`` with ``t_s, u_V, y_um, y_model_um`` (see
        :meth:`RerunSink.log_identification`).
    parameters : mapping, optional
        Rig and run parameters, logged as a Markdown table.
    recording_id : str, optional
        Fixed by default so that rebuilds of the same run are the same recording.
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
    by_ref: dict[str, dict[str, pd.DataFrame]] = {}
    for (c, r), df in tr.items():
        by_ref.setdefault(r, {})[c] = df
    p = Path(path)
    if p.suffix != ".rrd":
        raise ValueError(f"path: must end in .rrd, got {str(p)!r}")
    partial = p.with_name(f".{p.stem}.partial.rrd")  # renamed into place once complete
    try:
        with RerunSink(recording_id=recording_id).open_file(partial) as sink:
            if recording_name or properties:
                sink.send_properties(recording_name, properties or {})
            if parameters:
                sink.log_parameters(parameters)
            for name, df in identification.items():
                sink.log_identification(str(name), df)
            for r, traces in by_ref.items():
                sink.log_trials(r, traces)
            sink.send_blueprint()
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.replace(p)
    return p


# ------------------------------------------------------------------ reading back
def _existing(path: str | Path) -> Path:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such recording {str(p)!r}")
    return p


def _data_chunks(path: Path):
    """``(entity path, record batch)`` of every data chunk, read with rerun's own
    :class:`rerun.chunk.RrdReader`."""
    from rerun.chunk import RrdReader

    for chunk in RrdReader(str(path)).stream():
        ent = chunk.entity_path.strip("/")
        if not ent.startswith("__"):
            yield ent, chunk.to_record_batch()


def read_recording_properties(path: str | Path) -> dict[str, Any]:
    """Read an ``.rrd``'s recording name and ``provenance`` property back:
    ``{"name": ..., <property>: value, ...}`` (the last value logged of each)."""
    from rerun.chunk import RrdReader

    p = _existing(path)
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


def _series_prefix(entity: str, component: str) -> str:
    """The series-path prefix of a struct component: a trial's adds its controller."""
    arch, _, name = component.partition(":")
    return f"{entity}/{name}" if arch == TRIAL_ARCHETYPE else entity


def _read(p: Path) -> dict[str, Any]:
    """Everything stored, by series prefix: ``{"t": ns, "samples": {channel: values}}`` per
    struct component, ``"same_as"`` per trial, ``"points"`` per loop entity,
    ``"transform_scale"`` per transformed entity."""
    import pyarrow.compute as pc

    parts: dict[str, list[tuple[np.ndarray, pa.StructArray]]] = {}
    out: dict[str, Any] = {"same_as": {}, "points": {}, "transform_scale": {}}
    for ent, batch in _data_chunks(p):
        names = batch.schema.names
        for i, name in enumerate(names):
            col = batch.column(i)
            if (
                TIMELINE in names
                and pa.types.is_list(col.type)
                and pa.types.is_struct(col.type.value_type)
            ):
                t_ns = batch.column(names.index(TIMELINE)).cast(pa.int64()).to_numpy()
                present = pc.fill_null(pc.list_value_length(col), 0).to_numpy() > 0
                parts.setdefault(_series_prefix(ent, name), []).append(
                    (t_ns[present], pc.list_flatten(col))
                )
            elif name.startswith(f"{SAME_AS_ARCHETYPE}:"):
                pairs = col.to_pylist()[-1] or []
                out["same_as"][f"{ent}/{name.partition(':')[2]}"] = dict(
                    pair.split("=", 1) for pair in pairs
                )
            elif name == "Points2D:positions":
                pos = col.to_pylist()[-1]
                out["points"][ent] = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
            elif name == "Transform3D:scale":
                out["transform_scale"][ent] = np.asarray(
                    col.to_pylist()[-1], dtype=np.float64
                ).reshape(-1)
    series: dict[str, dict[str, Any]] = {}
    for prefix, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        order = np.argsort(t, kind="stable")
        fields = list(dict.fromkeys(f.name for _, s in chunks for f in s.type))
        series[prefix] = {
            "t": t[order],
            "samples": {
                f: np.concatenate([s.field(f).to_numpy(zero_copy_only=False) for _, s in chunks])[
                    order
                ]
                for f in fields
            },
        }
    out["series"] = series
    return out


def read_recording_summary(path: str | Path) -> dict[str, int]:
    """Read an ``.rrd`` back with rerun's own reader: series path -> number of samples.

    Series paths: ``trials/<reference>/<controller>/<channel>``, ``trials/<reference>/yd_um``,
    ``identification/<name>/<channel>``, and the static loop batches
    ``identification/<name>/loop/<series>`` (the number of points). A column stored once as
    its twin (``trial_same_as``) is listed with the twin's count. Used by tests and by
    ``wb view`` to describe a file before opening it.
    """
    stored = _read(_existing(path))
    counts: dict[str, int] = {}
    for prefix, rec in stored["series"].items():
        for f in rec["samples"]:
            counts[f"{prefix}/{f}"] = int(rec["t"].size)
        for name in stored["same_as"].get(prefix, {}):
            counts[f"{prefix}/{name}"] = int(rec["t"].size)
    for ent, pos in stored["points"].items():
        counts[ent] = int(pos.shape[0])
    return counts


def read_recording_series(path: str | Path, series: str) -> tuple[np.ndarray, np.ndarray]:
    """Read one series back (a path of :func:`read_recording_summary`; a ``same_as`` column
    reads its twin): (t in s, values as float64), sorted by time."""
    prefix, _, channel = series.strip("/").rpartition("/")
    stored = _read(_existing(path))
    rec = stored["series"].get(prefix, {})
    channel = stored["same_as"].get(prefix, {}).get(channel, channel)
    if channel not in rec.get("samples", {}):
        raise ValueError(f"series: no stored series {series!r} in {str(path)!r}")
    return rec["t"].astype(np.float64) * 1e-9, rec["samples"][channel].astype(np.float64)


def read_recording_trials(path: str | Path) -> dict[tuple[str, str], pd.DataFrame]:
    """Every trial back as a trace, ``{(controller, reference): trace}``: ``t_s`` and every
    channel as logged, ``yd_um`` from the shared reference (cut to the trial's samples) and
    the ``same_as`` columns restored. Values are the stored ones (float32, ``compute_ns``
    uint32, ``clipped`` bool)."""
    stored = _read(_existing(path))
    out: dict[tuple[str, str], pd.DataFrame] = {}
    for prefix, rec in stored["series"].items():
        root, reference, *rest = prefix.split("/")
        if root != TRIALS_ROOT or not rest:
            continue
        trace: dict[str, np.ndarray] = {"t_s": rec["t"].astype(np.float64) * 1e-9}
        trace.update(rec["samples"])
        if "yd_um" not in trace:
            ref = stored["series"][reference_entity(reference)]
            n = rec["t"].size
            if not np.array_equal(ref["t"][:n], rec["t"]):
                raise ValueError(f"trial: {prefix!r} and its reference differ in time")
            trace["yd_um"] = ref["samples"]["yd_um"][:n]
        for name, twin in stored["same_as"].get(prefix, {}).items():
            trace[name] = trace[twin]
        out[(rest[0], reference)] = pd.DataFrame(trace)
    return out


def read_recording_loop(path: str | Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """The (u in V, y in µm) points of one loop entity as stored, and the display scale of
    the ``Transform3D`` above them (``(1, -1, 1)``: drawn y up)."""
    stored = _read(_existing(path))
    ent = entity.strip("/")
    if ent not in stored["points"]:
        raise ValueError(f"entity: no loop {entity!r} in {str(path)!r}")
    scale = stored["transform_scale"].get(ent.rpartition("/")[0], np.ones(3))
    return stored["points"][ent], scale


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
    "REFERENCE_SAMPLES",
    "SAMPLES",
    "TIMELINE",
    "TRIAL_ARCHETYPE",
    "RerunSink",
    "build_recording",
    "ident_entity",
    "open_viewer",
    "read_recording_loop",
    "read_recording_properties",
    "read_recording_series",
    "read_recording_summary",
    "read_recording_trials",
    "reference_entity",
    "trial_path",
]
