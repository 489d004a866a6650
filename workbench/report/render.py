"""Drawing the registry's figures: one task per family, rendered through an executor's ``map``.

The one render path: :func:`figure_tasks` splits the figures into one :class:`FigureTask` per
family, each with only the data its figures draw (picklable, small);
:func:`render_figure_task` draws a task's figures with :func:`workbench.report.plots.draw` and
returns the files as bytes (so a worker in another process or machine writes nothing); and
:func:`write_rendered` writes them and returns the :class:`FigureReport`, in registry order.
:func:`write_figures` chains the three with any ``map`` (tests and scripts pass the serial
executor's), as :func:`plan_figures` (the tasks, those the figure cache holds split off) then
:func:`draw_planned` (drawing through ``map``, storing in the cache, writing); the report
(:func:`workbench.report.write.write_report`) calls the two apart, with ``ctx.map``, to plan
in its own thread before its other work.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from workbench.report.figure_cache import FigureCache, figure_key, frame_digest
from workbench.report.figure_specs import FAMILIES, REPORT_FIGURES, FigureSpec
from workbench.report.plots import FIGURE_DPI, draw, drawn_frame, savefig_options
from workbench.report.png import figure_png

#: ``map(fn, items) -> list`` in item order (``Executor.map``, ``StageContext.map``).
MapFn = Callable[[Callable, list], list]

FORMATS = ("png", "pdf", "svg")


def serial_map(fn: Callable, items: Iterable) -> list:
    """Run ``fn`` on every item in this process, in order."""
    return [fn(item) for item in items]


@dataclass(frozen=True)
class FigureData:
    """What the figures draw.

    Attributes
    ----------
    trials : dict
        ``{(controller, reference): trace}``, one trace per main-campaign trial
        (:func:`workbench.report.inputs.trials_from_artifacts` builds it).
    identification : dict
        ``{"pi": pi_fit_trace, "arx": arx_fit_trace}``.
    simulations : dict
        ``{"bouc_wen_loop": ..., "mrac_simulation": ...}`` (the simulate stage's outputs).
    learning : dict
        ``{"convergence": learning_convergence}`` (the learning stage's, beyond the thesis).
    """

    trials: Mapping[tuple[str, str], pd.DataFrame] = field(default_factory=dict)
    identification: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    simulations: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    learning: Mapping[str, pd.DataFrame] = field(default_factory=dict)

    def _pool(self, kind: str) -> tuple[Mapping[str, pd.DataFrame], str]:
        return {
            "ident": (self.identification, "identification"),
            "learning": (self.learning, "learning"),
        }.get(kind, (self.simulations, "simulations"))

    def lookup(self, spec: FigureSpec) -> tuple[pd.DataFrame | None, str]:
        """The frame figure ``spec`` draws, or None with the reason."""
        if spec.source == "trial":
            df = self.trials.get((spec.controller or "", spec.reference or ""))
            if df is None:
                return None, f"no trial ({spec.controller}, {spec.reference})"
            if spec.kind == "compute" and "compute_ns" not in df.columns:
                return None, (
                    f"compute time not measured for ({spec.controller}, {spec.reference}): "
                    "not among the trials stage's timed cases (trials.timing_reference, "
                    "trials.timing_controllers)"
                )
            return df, ""
        kind, _, name = spec.source.partition(":")
        pool, where = self._pool(kind)
        df = pool.get(name)
        return df, (f"no {where}[{name!r}]" if df is None else "")

    def subset(self, specs: Iterable[FigureSpec]) -> FigureData:
        """Only the frames ``specs`` draw, a trial's with only the columns they read
        (:func:`~workbench.report.plots.drawn_frame`; a task sends no more to its worker)."""
        t_cols: dict[tuple[str, str], set] = {}
        keys: dict[str, set] = {"ident": set(), "sim": set(), "learning": set()}
        for s in specs:
            if s.source == "trial":
                key = (s.controller or "", s.reference or "")
                if key in self.trials:
                    read = drawn_frame(s, self.trials[key]).columns
                    t_cols.setdefault(key, set()).update(read)
            else:
                kind, _, name = s.source.partition(":")
                keys[kind if kind in keys else "sim"].add(name)
        trials = {
            k: v[[c for c in v.columns if c in t_cols[k]]]
            for k, v in self.trials.items()
            if k in t_cols
        }
        return FigureData(
            trials,
            {k: v for k, v in self.identification.items() if k in keys["ident"]},
            {k: v for k, v in self.simulations.items() if k in keys["sim"]},
            {k: v for k, v in self.learning.items() if k in keys["learning"]},
        )


@dataclass(frozen=True)
class WrittenFigure:
    """A figure that was written: its registry entry and its files (one per format)."""

    spec: FigureSpec
    paths: tuple[Path, ...]


@dataclass
class FigureReport:
    """The figures written and those that could not be (with the reason), in registry order."""

    written: list[WrittenFigure] = field(default_factory=list)
    missing: list[tuple[FigureSpec, str]] = field(default_factory=list)

    def paths(self) -> list[Path]:
        return [p for w in self.written for p in w.paths]


@dataclass(frozen=True)
class FigureTask:
    """One family's figures with only the data they draw (picklable); ``numbers``, when
    given, the figures of the family to draw (the others come from the figure cache)."""

    family: str
    data: FigureData
    formats: tuple[str, ...]
    skip_missing: bool = True
    numbers: tuple[str, ...] | None = None

    def specs(self) -> list[FigureSpec]:
        """The registry entries this task draws, in registry order."""
        return [
            s
            for s in REPORT_FIGURES
            if s.family == self.family and (self.numbers is None or s.number in self.numbers)
        ]


@dataclass(frozen=True)
class RenderedFigures:
    """What :func:`render_figure_task` returns: the files' bytes by file name, and the
    written (spec, file names) and missing (spec, reason) figures, in registry order."""

    family: str
    files: dict[str, bytes]
    written: tuple[tuple[FigureSpec, tuple[str, ...]], ...]
    missing: tuple[tuple[FigureSpec, str], ...]


def _check_formats(formats: str | Sequence[str]) -> tuple[str, ...]:
    fmts = (formats,) if isinstance(formats, str) else tuple(formats)
    if not fmts:
        raise ValueError("formats: give at least one of 'png', 'pdf', 'svg'")
    for f in fmts:
        if f not in FORMATS:
            raise ValueError(f"formats: unsupported format {f!r}; use 'png', 'pdf' or 'svg'")
    return fmts


def figure_tasks(
    data: FigureData,
    *,
    formats: str | Sequence[str] = ("png",),
    families: Iterable[str] | None = None,
    skip_missing: bool = True,
) -> list[FigureTask]:
    """One task per family (of ``families``, default all), largest family first so that a
    pool finishes them evenly; :func:`write_rendered` restores the registry order."""
    if not isinstance(data, FigureData):
        raise ValueError(f"data: must be a FigureData, got {type(data).__name__}")
    fmts = _check_formats(formats)
    fam = set(FAMILIES if families is None else families)
    unknown = fam - set(FAMILIES)
    if unknown:
        raise ValueError(f"families: unknown {sorted(unknown)}; expected some of {FAMILIES}")
    tasks = []
    for family in (f for f in FAMILIES if f in fam):
        specs = [s for s in REPORT_FIGURES if s.family == family]
        tasks.append(FigureTask(family, data.subset(specs), fmts, skip_missing))
    count = {f: sum(s.family == f for s in REPORT_FIGURES) for f in FAMILIES}
    return sorted(tasks, key=lambda t: -count[t.family])  # stable: ties in FAMILIES order


def _save(fig, stem: str, formats: tuple[str, ...]) -> dict[str, bytes]:
    """The figure's files by name: PNG from its canvas at its dpi (:data:`FIGURE_DPI`,
    :func:`~workbench.report.png.figure_png`), the vector formats by ``savefig``."""
    files = {}
    try:
        for f in formats:
            if f == "png":
                files[f"{stem}.png"] = figure_png(fig)
                continue
            buf = io.BytesIO()
            fig.savefig(buf, format=f, **savefig_options(f, FIGURE_DPI))
            files[f"{stem}.{f}"] = buf.getvalue()
    finally:
        plt.close(fig)
    return files


def render_figure_task(task: FigureTask) -> RenderedFigures:
    """Draw one task's figures and return their files as bytes (module-level, so that an
    executor can run it in another process)."""
    files: dict[str, bytes] = {}
    written, missing = [], []
    for spec in task.specs():
        df, why = task.data.lookup(spec)
        if df is None:
            if not task.skip_missing:
                raise ValueError(f"trials: Fig. {spec.number} needs data: {why}")
            missing.append((spec, why))
            continue
        out = _save(draw(spec, df), spec.filename_stem, task.formats)
        files |= out
        written.append((spec, tuple(out)))
    return RenderedFigures(task.family, files, tuple(written), tuple(missing))


def write_rendered(out_dir: str | Path, rendered: Iterable[RenderedFigures]) -> FigureReport:
    """Write rendered tasks' files into ``out_dir`` (created); the report in registry order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    order = {s.number: i for i, s in enumerate(REPORT_FIGURES)}
    written: list[WrittenFigure] = []
    missing: list[tuple[FigureSpec, str]] = []
    for r in rendered:
        for name, data in r.files.items():
            (out / name).write_bytes(data)
        written += [WrittenFigure(spec, tuple(out / n for n in names)) for spec, names in r.written]
        missing += list(r.missing)
    written.sort(key=lambda w: order[w.spec.number])
    missing.sort(key=lambda m: order[m[0].number])
    return FigureReport(written, missing)


#: Figures drawn per pool task when the figure cache is in use (a re-render of one
#: controller's figures is then still spread over the workers).
FIGURES_PER_TASK = 6


def _from_cache(
    tasks: list[FigureTask], cache: FigureCache
) -> tuple[list[FigureTask], list[RenderedFigures], dict[str, str]]:
    """Split ``tasks``: the figures ``cache`` holds become :class:`RenderedFigures` (their
    stored bytes), the rest stay tasks (``numbers`` = what is left to draw). Also returns
    each figure's cache key (figure number -> key) for storing what gets drawn."""
    digests: dict[tuple, str] = {}
    keys: dict[str, str] = {}
    left: list[FigureTask] = []
    hits: list[RenderedFigures] = []
    for task in tasks:
        files: dict[str, bytes] = {}
        written, todo = [], []
        for spec in task.specs():
            df, _why = task.data.lookup(spec)
            if df is None:  # drawn by the task, which records why it is missing
                todo.append(spec.number)
                continue
            drawn = drawn_frame(spec, df)  # the key hashes what the figure reads
            memo = (id(df), tuple(drawn.columns))
            if memo not in digests:
                digests[memo] = frame_digest(drawn)
            key = keys[spec.number] = figure_key(spec, digests[memo], task.formats)
            stored = cache.load(key, task.formats)
            if stored is None:
                todo.append(spec.number)
                continue
            names = tuple(f"{spec.filename_stem}.{f}" for f in task.formats)
            files |= {n: stored[f] for n, f in zip(names, task.formats, strict=True)}
            written.append((spec, names))
        if written:
            hits.append(RenderedFigures(task.family, files, tuple(written), ()))
        for i in range(0, len(todo), FIGURES_PER_TASK):  # small tasks: both workers stay busy
            chunk = todo[i : i + FIGURES_PER_TASK]
            specs = [s for s in task.specs() if s.number in chunk]
            left.append(replace(task, data=task.data.subset(specs), numbers=tuple(chunk)))
    left.sort(key=lambda t: -len(t.numbers or ()))  # largest first (stable)
    return left, hits, keys


def _store(cache: FigureCache, keys: dict[str, str], rendered: RenderedFigures) -> None:
    for spec, names in rendered.written:
        cache.store(keys[spec.number], {n.rpartition(".")[2]: rendered.files[n] for n in names})


@dataclass(frozen=True)
class FigurePlan:
    """What :func:`plan_figures` found: the tasks left to draw, the figures the cache holds
    (as :class:`RenderedFigures`), each figure's cache key (figure number -> key; empty
    without a cache) and the cache the drawn figures go to (None: none)."""

    tasks: list[FigureTask]
    hits: list[RenderedFigures]
    keys: dict[str, str]
    cache: FigureCache | None


def plan_figures(
    data: FigureData,
    *,
    formats: str | Sequence[str] = ("png",),
    families: Iterable[str] | None = None,
    skip_missing: bool = True,
    cache: FigureCache | None = None,
) -> FigurePlan:
    """The figure tasks of :func:`write_figures`, those the ``cache`` holds split off."""
    tasks = figure_tasks(data, formats=formats, families=families, skip_missing=skip_missing)
    if cache is None:
        return FigurePlan(tasks, [], {}, None)
    return FigurePlan(*_from_cache(tasks, cache), cache)


def draw_planned(out_dir: str | Path, plan: FigurePlan, map_fn: MapFn = serial_map) -> FigureReport:
    """Draw ``plan``'s tasks through ``map_fn``, store them in its cache, and write every
    figure (drawn or from the cache) into ``out_dir``."""
    drawn = map_fn(render_figure_task, plan.tasks) if plan.tasks else []
    if plan.cache is not None:
        for r in drawn:
            _store(plan.cache, plan.keys, r)
    return write_rendered(out_dir, [*plan.hits, *drawn])


def write_figures(
    out_dir: str | Path,
    data: FigureData,
    *,
    formats: str | Sequence[str] = ("png",),
    families: Iterable[str] | None = None,
    skip_missing: bool = True,
    map_fn: MapFn = serial_map,
    cache: FigureCache | None = None,
) -> FigureReport:
    """Write every registry figure whose data ``data`` holds, as ``fig_<ch>_<nn>.<format>``
    in ``out_dir``, through ``map_fn`` (default: serially here). With ``skip_missing=False``
    the first figure without data raises ``ValueError``.

    With a ``cache`` (:class:`~workbench.report.figure_cache.FigureCache`), a figure whose
    key (its data, its registry entry, the drawing code, the formats) is stored is taken
    from it, and only the others are drawn (and then stored): the same files either way.
    :func:`plan_figures` then :func:`draw_planned`.
    """
    plan = plan_figures(
        data, formats=formats, families=families, skip_missing=skip_missing, cache=cache
    )
    return draw_planned(out_dir, plan, map_fn)


__all__ = [
    "FORMATS",
    "FigureData",
    "FigurePlan",
    "FigureReport",
    "FigureTask",
    "RenderedFigures",
    "WrittenFigure",
    "draw_planned",
    "figure_tasks",
    "plan_figures",
    "render_figure_task",
    "serial_map",
    "write_figures",
    "write_rendered",
]
