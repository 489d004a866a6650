"""Per-figure caching of the report (workbench.report.figure_cache, issue 15 item 4): a real
render stores every figure; a second render with the same data draws none and writes the
same bytes; a change to one trial re-draws only the figures of that trial."""

from __future__ import annotations

from pathlib import Path

from test_report_figures import make_trace

from workbench.report.figure_cache import FigureCache, figure_key, frame_digest
from workbench.report.figure_specs import REPORT_FIGURES
from workbench.report.render import FigureData, render_figure_task, write_figures

FAMILIES = ["pi_control", "mpc"]  # PI and MPC on all four references: 18 figures


def _trials(scale_mpc_yd2: float = 1.0) -> dict:
    out = {}
    for c in ("pi", "mpc"):
        for r in ("yd1", "yd2", "yd3", "yd4"):
            df = make_trace(r, 800)
            if (c, r) == ("mpc", "yd2"):
                df = df.assign(y_um=df["y_um"] * scale_mpc_yd2, u_V=df["u_V"] * scale_mpc_yd2)
            out[(c, r)] = df
    return out


class CountingMap:
    """A serial ``map`` that records the figures each call was asked to draw."""

    def __init__(self) -> None:
        self.drawn: list[str] = []

    def __call__(self, fn, items):
        for task in items:
            self.drawn += [s.number for s in task.specs()]
        return [fn(item) for item in items]


def _render(out: Path, cache: FigureCache | None, trials: dict) -> tuple[dict, list[str]]:
    counting = CountingMap()
    rep = write_figures(
        out, FigureData(trials=trials), families=FAMILIES, map_fn=counting, cache=cache
    )
    files = {p.name: p.read_bytes() for p in rep.paths()}
    return files, sorted(counting.drawn)


def _numbers(families) -> list[str]:
    return sorted(s.number for s in REPORT_FIGURES if s.family in families)


def test_a_cached_render_draws_nothing_and_writes_the_same_bytes(tmp_path):
    cache = FigureCache(tmp_path / "cache")
    plain, drawn_plain = _render(tmp_path / "plain", None, _trials())
    cold, drawn_cold = _render(tmp_path / "cold", cache, _trials())
    warm, drawn_warm = _render(tmp_path / "warm", cache, _trials())
    assert drawn_plain == drawn_cold == _numbers(FAMILIES)
    assert drawn_warm == []  # every figure from the cache
    assert len(plain) == len(drawn_plain) and plain == cold == warm  # byte-identical files
    assert len(list((tmp_path / "cache").glob("*.png"))) == len(plain)


def test_a_changed_trial_redraws_only_its_figures(tmp_path):
    cache = FigureCache(tmp_path / "cache")
    _render(tmp_path / "a", cache, _trials())
    changed, drawn = _render(tmp_path / "b", cache, _trials(scale_mpc_yd2=1.01))
    expect = sorted(
        s.number
        for s in REPORT_FIGURES
        if s.family in FAMILIES and (s.controller, s.reference) == ("mpc", "yd2")
    )
    assert drawn == expect and len(expect) >= 2
    fresh, _ = _render(tmp_path / "c", None, _trials(scale_mpc_yd2=1.01))
    assert changed == fresh  # hits and new drawings together: what a full render writes


def test_the_key_follows_the_data_the_spec_and_the_formats():
    spec = next(s for s in REPORT_FIGURES if s.kind == "tracking")
    other = next(s for s in REPORT_FIGURES if s.kind == "tracking" and s != spec)
    df = make_trace("yd1", 200)
    d = frame_digest(df)
    assert frame_digest(df.copy()) == d
    assert frame_digest(df.assign(y_um=df["y_um"] + 1e-12)) != d
    assert frame_digest(df.rename(columns={"y_um": "y2_um"})) != d
    assert frame_digest(df.astype({"k": "float64"})) != d
    key = figure_key(spec, d, ("png",))
    assert key == figure_key(spec, d, ("png",))
    assert len({key, figure_key(other, d, ("png",)), figure_key(spec, d, ("png", "svg"))}) == 3


def test_a_partly_stored_figure_is_drawn_again(tmp_path):
    """A figure is a hit only when every requested format is stored."""
    cache = FigureCache(tmp_path / "cache")
    trials = _trials()
    write_figures(tmp_path / "a", FigureData(trials=trials), families=["mpc"], cache=cache)
    counting = CountingMap()
    write_figures(
        tmp_path / "b",
        FigureData(trials=trials),
        families=["mpc"],
        formats=("png", "svg"),
        map_fn=counting,
        cache=cache,
    )
    assert sorted(counting.drawn) == _numbers(["mpc"])


def test_a_figure_without_data_is_reported_missing_through_the_cache(tmp_path):
    trials = _trials()
    del trials[("mpc", "yd3")]
    rep = write_figures(
        tmp_path / "a",
        FigureData(trials=trials),
        families=["mpc"],
        map_fn=lambda fn, items: [render_figure_task(t) for t in items],
        cache=FigureCache(tmp_path / "cache"),
    )
    missing = {s.number for s, _why in rep.missing}
    assert missing == {
        s.number for s in REPORT_FIGURES if (s.controller, s.reference) == ("mpc", "yd3")
    }


def test_a_change_in_a_column_no_figure_reads_redraws_nothing(tmp_path):
    cache = FigureCache(tmp_path / "cache")
    _render(tmp_path / "a", cache, _trials())
    trials = {k: v.assign(v_abs_V=v["v_abs_V"] + 1.0) for k, v in _trials().items()}
    _, drawn = _render(tmp_path / "b", cache, trials)
    assert drawn == []


def test_every_trial_kind_draws_the_same_from_the_columns_it_reads():
    """What a task sends its worker (plots.drawn_frame) draws what the whole trace draws."""
    import matplotlib.pyplot as plt

    from workbench.report.plots import PLOTS, draw, drawn_frame
    from workbench.report.png import figure_png

    kinds = {s.kind: s for s in REPORT_FIGURES if s.source == "trial" and s.controller != "mrac"}
    assert {"input", "error", "tracking", "estimates", "compute"} <= set(kinds)
    full = make_trace("yd2", 4000, est=("a1", "a2", "b1", "b2", "saturated"))
    full.loc[100:140, "clipped"] = True
    full = full.assign(est_degenerate=(full["k"] % 500 < 50).astype(float))
    for kind, spec in kinds.items():
        read = drawn_frame(spec, full)
        assert PLOTS[kind].reads is not None and len(read.columns) < len(full.columns)
        pngs = []
        for df in (full, read):
            fig = draw(spec, df)
            try:
                pngs.append(figure_png(fig))
            finally:
                plt.close(fig)
        assert pngs[0] == pngs[1], kind
