"""Thesis figures from synthetic artifacts: registry completeness, valid files, titles.

The synthetic data follow docs/CONTRACTS.md: a sine reference, an output with lag, and a
hysteresis loop from a play-operator sum written here (test only).
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from workbench.pipeline import SerialExecutor
from workbench.reference.catalogue import VARIANTS
from workbench.report.figure_specs import FAMILIES, FIGURES, figure_spec, registry_frame
from workbench.report.plots import PLOTS
from workbench.report.render import FigureData
from workbench.report.render import write_figures as _write_figures


def write_figures(
    out_dir, *, trials=None, identification=None, simulations=None, learning=None, **kw
):
    """The one render path, through the serial executor."""
    data = FigureData(trials or {}, identification or {}, simulations or {}, learning or {})
    return _write_figures(out_dir, data, map_fn=SerialExecutor().map, **kw)


THESIS = Path("/work/shared/thesis/thesis.txt")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Thesis figures that are diagrams or photographs, not data (list of figures).
NON_DATA = {f"1.{i}" for i in range(1, 15)} | {"2.5", "3.3", "4.1"}
FREQ = {"yd1": 1.0, "yd2": 10.0, "yd3": 30.0}


def _play(u: np.ndarray, r: float) -> np.ndarray:
    w = np.empty_like(u)
    prev = 0.0
    for i, x in enumerate(u):
        prev = max(x - r, min(x + r, prev))
        w[i] = prev
    return w


def make_ident(n: int = 1500, dt_s: float = 0.001) -> pd.DataFrame:
    k = np.arange(n)
    t = k * dt_s
    # §2.2 excitation: decaying 1 Hz sine around +1.1 V.
    u = 20 * (-0.06 * t + 1.1) * np.sin(2 * np.pi * t + 3 * np.pi / 2) + 1.1
    y = 0.5 * u + 0.3 * _play(u, 1.0) + 0.2 * _play(u, 6.0) + 0.4 * _play(u, 12.0)
    ym = 0.52 * u + 0.28 * _play(u, 1.0) + 0.2 * _play(u, 6.0) + 0.39 * _play(u, 12.0)
    return pd.DataFrame({"t_s": t, "u_V": u, "y_um": y, "y_model_um": ym})


def make_sim(n: int) -> pd.DataFrame:
    """A §5.4 simulation frame: a trace with the Lyapunov function of both projections."""
    L = np.geomspace(1.0, 1e-9, n)
    return make_trace("yd1", n).assign(lyapunov_thesis=L, lyapunov_orthogonal=0.5 * L)


def make_trace(ref: str, n: int = 2000, est: tuple[str, ...] = ()) -> pd.DataFrame:
    k = np.arange(n)
    t = k * 0.0005
    f = FREQ.get(ref)

    def yd_of(tt):
        if f is not None:
            return 10 * np.sin(2 * np.pi * f * tt)
        return 10 / 3 * sum(np.sin(2 * np.pi * fi * tt) for fi in (1.0, 5.0, 10.0))

    yd = yd_of(t)
    y = yd_of(t - 0.002)
    d = {
        "k": k,
        "t_s": t,
        "yd_um": yd,
        "y_um": y,
        "e_um": yd - y,
        "u_V": y / 1.2,
        "v_abs_V": y / 1.2 + 30,
        "clipped": np.zeros(n, dtype=bool),
        "compute_ns": np.full(n, 3000.0) + 100 * np.sin(k),
    }
    for i, e in enumerate(est):
        d[f"est_{e}"] = 0.5 * np.exp(-t / (i + 1))
    return pd.DataFrame(d)


def assert_valid_png(path: Path) -> None:
    assert path.is_file(), path
    with path.open("rb") as fh:
        assert fh.read(8) == PNG_SIGNATURE, path
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(img[..., :3].std()) > 0.01  # not a blank canvas


def _thesis_figure_numbers() -> set[str]:
    text = THESIS.read_text(encoding="utf-8")
    start = text.index("List of Figures")
    end = text.index("List of Tables")
    return set(re.findall(r"^Fig\. (\d+\.\d+)", text[start:end], flags=re.M))


@pytest.mark.skipif(not THESIS.is_file(), reason="thesis text not available")
def test_registry_covers_every_data_figure_of_the_thesis():
    listed = _thesis_figure_numbers()
    assert len(listed) == 95  # Figs. 1.1-1.14, 2.1-2.13, 3.1-3.11, 4.1-4.37, 5.1-5.20
    ours = {s.number for s in FIGURES}
    assert ours == listed - NON_DATA
    assert len(FIGURES) == 78


def test_registry_follows_thesis_numbering():
    assert figure_spec("2.10").kind == "input" and figure_spec("2.10").reference == "yd3"
    assert figure_spec("3.11").kind == "tracking" and figure_spec("3.11").reference == "yd4"
    # AMPC N_p = 3: five per reference starting at 4.10; N_p = 5: two per reference from 4.30.
    kinds = [figure_spec(f"4.{n}").kind for n in range(15, 20)]
    assert kinds == ["input", "estimates", "tracking", "error", "compute"]
    assert all(figure_spec(f"4.{n}").reference == "yd2" for n in range(15, 20))
    assert figure_spec("4.36").controller == "ampc_np5" and figure_spec("4.36").kind == "error"
    assert figure_spec("4.37").kind == "compute" and figure_spec("4.37").reference == "yd4"
    # MRAC: 5.8 is the compute time (1 Hz); 10 Hz starts at 5.9.
    assert figure_spec("5.8").kind == "compute"
    assert [figure_spec(f"5.{n}").kind for n in (9, 10, 11, 12)] == [
        "input",
        "estimates",
        "tracking",
        "error",
    ]
    assert figure_spec("5.2").source == "ident:pi"
    df = registry_frame()
    assert df.file_stem.is_unique and df.number.is_unique
    assert set(df.kind) == set(PLOTS)  # one plotting function per kind, none unused
    assert set(df.controller.dropna()) <= set(VARIANTS)


def _one_per_kind() -> dict[str, str]:
    seen: dict[str, str] = {}
    for s in FIGURES:
        seen.setdefault(s.kind, s.number)
    return seen


def test_one_figure_of_every_kind_is_a_valid_png(tmp_path):
    numbers = set(_one_per_kind().values())
    specs = [s for s in FIGURES if s.number in numbers]
    trials = {}
    for s in specs:
        if s.source == "trial":
            est = ("a1", "a2", "b1", "b2") if s.controller.startswith("ampc") else ()
            trials[(s.controller, s.reference)] = make_trace(s.reference, est=est)
    u = np.linspace(0, 1, 500)
    sims = {
        "bouc_wen_loop": pd.DataFrame({"u": np.sin(2 * np.pi * 2 * u), "y": np.cos(u)}),
        "mrac_simulation": make_sim(600),
    }
    ident = {"pi": make_ident(), "arx": make_ident(dt_s=0.0005)}
    rep = write_figures(tmp_path, trials=trials, identification=ident, simulations=sims)
    written = {w.spec.number: w for w in rep.written}
    assert numbers <= set(written)
    for n in numbers:
        (p,) = written[n].paths
        assert p.name == f"{figure_spec(n).filename_stem}.png"
        assert_valid_png(p)


def test_missing_data_is_reported_not_drawn(tmp_path):
    rep = write_figures(tmp_path, trials={("mpc", "yd1"): make_trace("yd1", 400)})
    assert {w.spec.number for w in rep.written} == {"4.2", "4.3"}
    missing = {s.number: why for s, why in rep.missing}
    # the 76 other thesis figures, Fig. B.1 (no learning data), B.2-B.21 (no trials) and
    # B.22 (no §5.4 simulation)
    assert len(missing) == 98
    assert missing["B.1"] == "no learning['convergence']"
    assert missing["B.22"] == "no simulations['mrac_simulation']"
    assert missing["4.4"] == "no trial (mpc, yd2)"
    assert missing["2.1"] == "no identification['pi']"
    with pytest.raises(ValueError, match="^trials: Fig. 2.6 needs data"):
        write_figures(tmp_path, trials={}, families=["feedforward"], skip_missing=False)


def test_family_function_returns_paths_and_pdf_on_request(tmp_path):
    paths = write_figures(
        tmp_path,
        identification={"pi": make_ident(600)},
        formats=("png", "pdf"),
        families=["pi_identification"],
    ).paths()
    assert len(paths) == 8  # Figs. 2.1-2.4, two formats each
    for p in paths:
        if p.suffix == ".png":
            assert_valid_png(p)
        else:
            assert p.read_bytes()[:5] == b"%PDF-"
    assert sorted(p.stem for p in paths if p.suffix == ".png") == [
        "fig_2_01",
        "fig_2_02",
        "fig_2_03",
        "fig_2_04",
    ]


def test_subtitles_name_the_variant_and_reference_by_the_catalogue(tmp_path):
    from workbench.report.plots import draw

    spec = figure_spec("4.30")  # AMPC N_p = 5, y_d1
    fig = draw(spec, make_trace("yd1", 300))
    try:
        sub = fig.axes[0].get_title()
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    assert sub == f"this run: {VARIANTS['ampc_np5'].label}, reference yd1 (1 Hz)"


def test_bad_inputs_raise_named_errors(tmp_path):
    bad = make_trace("yd1", 100).drop(columns=["u_V"])
    with pytest.raises(ValueError, match=r"^trial \(Fig. 4.2\): missing columns \['u_V'\]"):
        write_figures(tmp_path, trials={("mpc", "yd1"): bad})
    with pytest.raises(ValueError, match="^formats:"):
        write_figures(tmp_path, formats="jpg")
    with pytest.raises(ValueError, match="^families:"):
        write_figures(tmp_path, families=["nope"])
    with pytest.raises(ValueError, match="^number:"):
        figure_spec("2.5")  # a block diagram, not data
    no_est = make_trace("yd1", 100)
    with pytest.raises(ValueError, match="no est_\\* columns"):
        write_figures(tmp_path, trials={("mrac", "yd1"): no_est}, families=["mrac"])


def test_titles_carry_the_thesis_number():
    for s in FIGURES:
        assert s.title.startswith(f"Fig. {s.number} — ")
        assert "$" not in s.caption  # plain text, also used in the index


def test_estimates_figure_shows_only_live_parameter_estimates(tmp_path):
    df = make_trace("yd1", 300, est=("alpha", "beta", "gamma", "a1", "epsilon", "u_x"))
    df["est_a1"] = np.nan  # another controller's estimate in the long artifact
    # est_epsilon, est_u_x: MRAC diagnostics, not parameter estimates (left to the recording)
    rep = write_figures(tmp_path, trials={("mrac", "yd1"): df}, families=["mrac"])
    fig5 = next(w for w in rep.written if w.spec.number == "5.5")
    img = mpimg.imread(fig5.paths[0])
    # One panel per estimate: 2.6 in per panel + 1 in, at 120 dpi -> 3 panels, not 4.
    assert img.shape[0] == round((2.6 * 3 + 1.0) * 120)


def test_arx_comparison_draws_every_model_column(tmp_path):
    """The identify stage's arx_fit_trace has y_<model>_um columns instead of y_model_um."""
    df = make_ident(600, dt_s=0.0005).rename(columns={"y_model_um": "y_least_squares_um"})
    df["y_output_error_um"] = df["y_um"] * 0.98
    rep = write_figures(tmp_path, identification={"arx": df}, families=["arx_identification"])
    assert {w.spec.number for w in rep.written} == {"3.1", "3.2"}
    for w in rep.written:
        assert_valid_png(w.paths[0])
    with pytest.raises(ValueError, match=r"missing columns \['y_model_um'\]"):
        write_figures(
            tmp_path,
            identification={"arx": df[["t_s", "u_V", "y_um"]]},
            families=["arx_identification"],
        )


def test_parallel_figure_tasks_in_a_process_pool_write_what_serial_writes(tmp_path):
    """The report stage's path: one task per family through a real process pool, files back
    as bytes; the same files (byte for byte) and the same FigureReport as the serial
    executor."""
    from workbench.pipeline import LocalPoolExecutor
    from workbench.report.render import figure_tasks

    trials = {
        ("feedforward", "yd1"): make_trace("yd1", 400),
        ("pi", "yd3"): make_trace("yd3", 400),
        ("ampc_np3", "yd2"): make_trace("yd2", 400, est=("a1", "a2", "b1", "b2")),
        ("mrac", "yd1"): make_trace("yd1", 400, est=("alpha", "beta", "gamma")),
    }
    data = FigureData(trials, {"pi": make_ident(600)}, {"mrac_simulation": make_sim(300)})

    tasks = figure_tasks(data)
    assert sorted(t.family for t in tasks) == sorted(FAMILIES)
    by_family = {t.family: t.data for t in tasks}
    # Each task carries only what its family draws.
    assert set(by_family["feedforward"].trials) == {("feedforward", "yd1")}
    assert set(by_family["mrac"].trials) == {("mrac", "yd1")}
    assert by_family["mrac"].identification == {} and by_family["mrac"].simulations == {}
    assert set(by_family["bouc_wen"].identification) == {"pi"}
    assert set(by_family["bouc_wen"].simulations) == {"mrac_simulation"}
    assert by_family["pi_identification"].trials == {}

    par_dir, ser_dir = tmp_path / "parallel", tmp_path / "serial"
    with LocalPoolExecutor(2) as pool:
        par = _write_figures(par_dir, data, map_fn=pool.map)
    ser = _write_figures(ser_dir, data, map_fn=SerialExecutor().map)

    def files(d):
        return {p.name: p.read_bytes() for p in sorted(d.iterdir())}

    # Figs. 2.1-2.4; 2 feedforward, 2 PI, 5 AMPC; 4 MRAC + 5.8; 5.2, 5.3 and B.22 (ident, sim).
    assert len(ser.written) == 4 + 2 + 2 + 5 + 5 + 3
    assert files(par_dir) == files(ser_dir)

    def summary(rep, d):
        return (
            [(w.spec, [p.relative_to(d).as_posix() for p in w.paths]) for w in rep.written],
            rep.missing,
        )

    assert summary(par, par_dir) == summary(ser, ser_dir)


def test_the_learning_convergence_figure_is_drawn_from_the_learning_stage_record(tmp_path):
    """Fig. B.1 (beyond the thesis): one curve per reference and its sensor floor."""
    conv = pd.DataFrame(
        {
            "reference": ["yd1"] * 3 + ["yd3"] * 3,
            "iteration": [1, 2, 3] * 2,
            "max_error_percent": [10.0, 1.0, 0.06, 50.0, 2.0, 0.07],
            "sensor_floor_percent": [0.04] * 6,
        }
    )
    rep = write_figures(tmp_path, learning={"convergence": conv}, families=["learning"])
    (w,) = rep.written
    assert w.spec.number == "B.1" and w.spec.family == "learning"
    (p,) = w.paths
    assert p.name == "fig_B_01.png"
    assert_valid_png(p)
    with pytest.raises(ValueError, match="sensor_floor_percent"):
        write_figures(
            tmp_path,
            learning={"convergence": conv.drop(columns="sensor_floor_percent")},
            families=["learning"],
        )


@pytest.mark.parametrize(
    ("number", "panels"),
    [("5.9", 2), ("5.12", 2), ("5.13", 2), ("5.16", 2), ("5.4", 1), ("5.20", 1), ("2.8", 2)],
)
def test_input_and_error_figures_zoom_at_10_and_30_hz_only(number, panels):
    """Issue 10: at the 10 Hz and 30 Hz references the start-up transient sets the scale of the
    input and error figures, so they get a zoom on the reference's last window
    (``REFERENCES[...].zoom_window_s``); 1 Hz and y_d4 keep one panel."""
    from workbench.reference.catalogue import REFERENCES

    spec = figure_spec(number)
    assert spec.kind in ("input", "error")
    df = make_trace(spec.reference, n=20000)
    fig, axes = PLOTS[spec.kind].draw(spec, df)
    assert len(axes) == panels
    if panels == 2:
        lo, hi = axes[1].get_xlim()
        window = REFERENCES[spec.reference].zoom_window_s
        assert hi - lo < 1.2 * window and hi >= float(df["t_s"].iloc[-1]) - 1e-9
        assert axes[1].get_title().startswith("zoom: last")
