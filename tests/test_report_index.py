"""The whole report from synthetic artifacts: index.md/index.html, links, claims, recording."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from workbench import comparison
from workbench.cli import main as wb
from workbench.pipeline import SerialExecutor
from workbench.reference import load_table
from workbench.report.campaign_tables import parse_table_6_1_markdown
from workbench.report.claims import Claim, claims_from_table_6_1
from workbench.report.index import resolve_recording, write_index
from workbench.report.inputs import ReportInputs, trials_from_artifacts
from workbench.report.write import ReportOptions, write_report
from workbench.stages.report import mrac_settings_frame
from workbench.trace import read_recording_summary

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _play(u: np.ndarray, r: float) -> np.ndarray:
    w = np.empty_like(u)
    prev = 0.0
    for i, x in enumerate(u):
        prev = max(x - r, min(x + r, prev))
        w[i] = prev
    return w


def _ident(n: int = 1000) -> pd.DataFrame:
    t = np.arange(n) * 0.001
    u = 20 * (-0.06 * t + 1.1) * np.sin(2 * np.pi * t + 3 * np.pi / 2) + 1.1
    y = 0.5 * u + 0.3 * _play(u, 1.0) + 0.4 * _play(u, 10.0)
    ym = 0.51 * u + 0.3 * _play(u, 1.0) + 0.39 * _play(u, 10.0)
    return pd.DataFrame({"t_s": t, "u_V": u, "y_um": y, "y_model_um": ym})


def _trace(f_hz: float, n: int = 1000, est: tuple[str, ...] = ()) -> pd.DataFrame:
    k = np.arange(n)
    t = k * 0.0005
    yd = 10 * np.sin(2 * np.pi * f_hz * t)
    y = 10 * np.sin(2 * np.pi * f_hz * (t - 0.001))
    d = {
        "k": k,
        "t_s": t,
        "yd_um": yd,
        "y_um": y,
        "e_um": yd - y,
        "u_V": y / 1.2,
        "v_abs_V": y / 1.2 + 30,
        "clipped": np.zeros(n, dtype=bool),
        "compute_ns": np.full(n, 4000.0),
    }
    for e in est:
        d[f"est_{e}"] = np.linspace(0.5, 0.2, n)
    return pd.DataFrame(d)


def _metrics() -> pd.DataFrame:
    # Chosen so that the verdicts are known: mpc yd1 within x2 of 3 %, mrac yd1 far above 0.2 %.
    return pd.DataFrame(
        [
            {"controller": "mpc", "reference": "yd1", "max_ss_error_percent": 3.7182818},
            {"controller": "mpc", "reference": "yd2", "max_ss_error_percent": 1.1},
            {"controller": "mrac", "reference": "yd1", "max_ss_error_percent": 2.5},
            {"controller": "mrac", "reference": "yd2", "max_ss_error_percent": 0.9},
        ]
    )


def _case_metrics() -> pd.DataFrame:
    m = _metrics().assign(label="", status="ok", transient_s=0.2)
    return m.assign(
        compute_mean_ns=4000.0,
        compute_median_ns=4000.0,
        compute_p99_ns=4000.0,
        compute_max_ns=4000.0,
        deadline_misses=0,
    )


def _inputs(trials: dict) -> ReportInputs:
    """Synthetic artifacts with the pipeline's columns (docs/CONTRACTS.md)."""
    pi = load_table("table_2_1_pi_model").rename(columns={"threshold_r": "r_V", "weight_mu": "mu"})
    pi.attrs["meta"] = {"A_um_per_V": 0.61}
    printed = load_table("table_2_2_inverse_pi_as_printed")
    inv = pd.DataFrame(
        {
            "i": printed.i,
            "r_hat_computed": printed.threshold_r_hat * 1.3,
            "mu_hat_computed": -printed.weight_mu_hat,
            "r_hat_printed": printed.threshold_r_hat,
            "mu_hat_printed": printed.weight_mu_hat,
            "r_hat_agrees_4dp": False,
            "mu_hat_agrees_4dp": False,
        }
    )
    inverse_pi = inv.rename(
        columns={"r_hat_computed": "r_hat_um", "mu_hat_computed": "mu_hat_V_per_um"}
    )
    arx = pd.DataFrame(
        {
            "model": ["least_squares", "output_error", "thesis_table_3_1_a2_minus",
                      "thesis_table_3_1_a2_plus"],
            "a1": [-0.95, -0.955, -0.9549, -0.9549],
            "a2": [-0.02, -0.017, -0.01666, 0.01666],
            "b1": [0.026, 0.0262, 0.02623, 0.02623],
            "b2": [0.0076, 0.0076, 0.007647, 0.007647],
            "dc_gain_um_per_V": [1.1, 1.2, 1.19, 0.55],
            "sim_rmse_um": [0.5, 0.4, 0.45, 3.0],
            "pole1_abs": 0.97,
            "pole2_abs": 0.02,
            "fit_percent": [90.0, 92.0, 91.0, 40.0],
        }
    )  # fmt: skip
    summary = pd.DataFrame(
        {"method": ["nnls", "asymmetric_deg2"], "fit_error_percent": [3.0, 2.0],
         "rms_error_percent": [1.0, 0.5]}
    )  # fmt: skip
    parts, times, status = [], [], []
    for (c, r), df in trials.items():
        cid = f"{c}-{r}"
        parts.append(df.drop(columns=["compute_ns"]).assign(case_id=cid, controller=c, reference=r))
        times.append(pd.DataFrame({"case_id": cid, "k": df.k, "compute_ns": df.compute_ns}))
        status.append({"case_id": cid, "controller": c, "reference": r, "label": "",
                       "status": "ok", "reason": ""})  # fmt: skip
    trial_status = pd.DataFrame(status)
    trial_status.attrs["meta"] = {"seed": 7}
    run = _ident()
    run.attrs["meta"] = {"rig": {"name": "pft1110-sim", "dt_s": 0.0005}}
    m = _case_metrics()
    return ReportInputs(
        pi_ident_run=run,
        pi_model=pi,
        pi_fit_summary=summary,
        pi_fit_trace=_ident(),
        arx_fit_trace=_ident().rename(columns={"y_model_um": "y_least_squares_um"}),
        arx_models=arx,
        inverse_pi=inverse_pi,
        inverse_table_2_2=inv,
        bouc_wen_loop=pd.DataFrame(
            {"u": np.sin(np.linspace(0, 6, 200)), "y": np.linspace(0, 1, 200)}
        ),
        mrac_simulation=_trace(1.0, 600).assign(  # L(k) of Eq. (5.25), both projections
            lyapunov_thesis=np.geomspace(1.0, 1e-9, 600),
            lyapunov_orthogonal=np.geomspace(1.0, 1e-10, 600),
        ),
        traces=pd.concat(parts, ignore_index=True),
        compute_times=pd.concat(times, ignore_index=True),
        trial_status=trial_status,
        table_6_1=comparison.table_6_1(m),
        case_metrics=m,
        compute_time=comparison.compute_time_table(m),
        mrac_settings=mrac_settings_frame(),
    )


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("reports") / "run-a"
    trials = {
        ("mpc", "yd1"): _trace(1.0),
        ("mrac", "yd2"): _trace(10.0, est=("alpha", "beta", "gamma")),
    }
    out = write_report(run_dir, _inputs(trials), ReportOptions(), map_fn=SerialExecutor().map)
    return run_dir, out


def _md_links(text: str) -> list[str]:
    return re.findall(r"\]\(([^)]+)\)", text)


def _html_links(text: str) -> list[str]:
    return re.findall(r'(?:href|src)="([^"]+)"', text)


def test_every_linked_file_exists_and_figures_are_pngs(report):
    run_dir, out = report
    md = out.index_md.read_text(encoding="utf-8")
    links = _md_links(md)
    figs = [x for x in links if x.startswith("figures/")]
    # Figs. 2.1-2.4, 5.2 from identification, 3.1-3.2 (ARX), 5.1 and 5.3 (simulations);
    # 4.2, 4.3 (mpc yd1); 5.9-5.12 (mrac yd2).
    expected = {"2_01", "2_02", "2_03", "2_04", "3_01", "3_02", "4_02", "4_03", "5_02"}
    expected |= {"5_01", "5_03", "B_22"}  # B.22: the §5.4 Lyapunov function
    expected |= {"5_09", "5_10", "5_11", "5_12"}
    assert {Path(f).stem.removeprefix("fig_") for f in figs} == expected
    anchors = set(re.findall(r'<a id="([^"]+)"></a>', md))
    for rel in links:
        if rel.startswith("#"):  # a table-of-contents link: an anchor of this page
            assert rel[1:] in anchors, rel
            continue
        p = run_dir / rel
        assert p.is_file(), rel
    for rel in set(figs):
        p = run_dir / rel
        assert p.read_bytes()[:8] == PNG_SIGNATURE
        img = mpimg.imread(p)
        assert img.shape[0] > 100 and img.shape[1] > 100
    # Every written figure is linked.
    assert {p.relative_to(run_dir).as_posix() for p in out.figures.paths()} == set(figs)


def test_html_and_markdown_link_the_same_files(report):
    _, out = report
    md_links = set(_md_links(out.index_md.read_text(encoding="utf-8")))
    html = out.index_html.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    assert set(_html_links(html)) == md_links


def test_index_states_rig_parameters_and_verdicts(report):
    _, out = report
    md = out.index_md.read_text(encoding="utf-8")
    assert "| rig.name | pft1110-sim |" in md and "| trials.seed | 7 |" in md
    assert "## Does it reproduce?" in md
    # mpc yd1: 3.718 % vs 3 % -> within x2; mrac yd1: 2.5 % vs 0.2 % -> does not reproduce.
    assert re.search(
        r"\| mpc max steady-state error, yd1 \| Table 6\.1 \| 3 % \| 3\.718 % \| reproduces", md
    )
    assert re.search(
        r"mrac max steady-state error, yd1 .*\| 0\.2 % \| 2\.5 % \| does not reproduce", md
    )
    # The disagreement is also listed in words.
    assert "thesis 0.2 %, this run 2.5 % — does not reproduce" in md
    assert "| Table 2.2 follows from Table 2.1 by Eqs. (2.2)-(2.4) |" in md
    # Table 3.1's coefficients, read from the shipped CSV.
    assert "0.02623, 0.007647, −0.9549, ±0.01666" in md
    assert "| AMPC computation time per sample (N_p = 3 / 5) |" not in md  # no AMPC trial
    # MRAC is the best of the two at yd1 (2.5 % < 3.72 %) and at yd2 (0.9 % < 1.1 %).
    assert re.search(r"MRAC has the smallest tracking error \(yd1\) .*\| reproduces \|", md)
    assert "best: mrac (0.9 %); MRAC 0.9 %" in md
    assert "Figures not produced" in md and "no trial (feedforward, yd1)" in md


def test_report_table_6_1_equals_metrics(report):
    run_dir, out = report
    t61 = next(t for t in out.tables if t.number == "6.1")
    parsed = parse_table_6_1_markdown(t61.md_path.read_text(encoding="utf-8"))
    m = _metrics().merge(parsed, on=["controller", "reference"], validate="one_to_one")
    np.testing.assert_array_equal(m.ours, np.round(m.max_ss_error_percent, 2))
    csv = pd.read_csv(run_dir / "tables" / "table_6_1.csv")
    m2 = _metrics().merge(csv, on=["controller", "reference"], validate="one_to_one")
    np.testing.assert_array_equal(m2.ours_percent, m2.max_ss_error_percent)


def test_report_recording_holds_the_trials(report):
    run_dir, out = report
    assert out.recording == run_dir / "recording.rrd"
    counts = read_recording_summary(out.recording)
    assert counts["trials/yd1/mpc/y_um"] == 1000
    assert counts["trials/yd2/mrac/est_gamma"] == 1000
    assert counts["identification/pi/loop/measured"] == 1000
    assert resolve_recording(None, reports_dir=run_dir.parent) == out.recording
    assert resolve_recording("run-a", reports_dir=run_dir.parent) == out.recording


def test_wb_view_resolves_and_explains(report, tmp_path):
    run_dir, _ = report
    runner = CliRunner()
    ok = runner.invoke(wb, ["view", "run-a", "--reports-dir", str(run_dir.parent), "--print-path"])
    assert ok.exit_code == 0, ok.output
    assert ok.output.strip() == str(run_dir / "recording.rrd")
    latest = runner.invoke(wb, ["view", "--reports-dir", str(run_dir.parent), "--print-path"])
    assert latest.exit_code == 0 and latest.output.strip().endswith("run-a/recording.rrd")
    missing = runner.invoke(wb, ["view", "nope", "--reports-dir", str(run_dir.parent)])
    assert missing.exit_code != 0
    assert "error: run: no recording for 'nope'" in missing.output
    empty = runner.invoke(wb, ["view", "--reports-dir", str(tmp_path)])
    assert empty.exit_code != 0 and "run `wb pipeline all` first" in empty.output
    bad_file = runner.invoke(wb, ["view", str(tmp_path / "x.rrd")])
    assert bad_file.exit_code != 0 and "does not exist" in bad_file.output


def test_claims_from_table_6_1_verdict_bands(tmp_path):
    m = pd.DataFrame(
        [
            {"controller": "pi", "reference": "yd1", "max_ss_error_percent": 1.9},  # thesis 1
            {"controller": "pi", "reference": "yd2", "max_ss_error_percent": 2.9},  # thesis 6
            {"controller": "pi", "reference": "yd3", "max_ss_error_percent": 41.0},  # thesis 20
            {"controller": "mpc_hold", "reference": "yd1", "max_ss_error_percent": 1.0},
        ]
    )
    frame = comparison.table_6_1(m.assign(status="ok"))
    v = {c.claim: c.verdict for c in claims_from_table_6_1(frame, factor=2.0)}
    assert v == {
        "pi max steady-state error, yd1": "reproduces",
        "pi max steady-state error, yd2": "better than the thesis",
        "pi max steady-state error, yd3": "does not reproduce",
    }
    with pytest.raises(ValueError, match="^factor:"):
        claims_from_table_6_1(frame, factor=1.0)


def test_mrac_ranking_counts_a_diverged_trial_as_the_worst(tmp_path):
    # yd1: MRAC's diverged trial stopped early with a small number; it must not rank best.
    # yd2: MRAC ok and smallest. yd3: every trial diverged or failed, so nobody is best.
    rows = [
        ("mpc", "yd1", 3.0, "ok"),
        ("pi", "yd1", 1.5, "ok"),
        ("mrac", "yd1", 0.01, "diverged"),
        ("mpc", "yd2", 4.0, "ok"),
        ("mrac", "yd2", 0.5, "ok"),
        ("mpc", "yd3", 0.3, "failed"),
        ("mrac", "yd3", 0.1, "diverged"),
    ]
    m = pd.DataFrame(rows, columns=["controller", "reference", "max_ss_error_percent", "status"])
    frame = comparison.table_6_1(m)
    ranked = {c.claim: c for c in claims_from_table_6_1(frame) if c.claim.startswith("MRAC has")}
    yd1 = ranked["MRAC has the smallest tracking error (yd1)"]
    assert yd1.verdict == "does not reproduce"
    assert yd1.our_value == "best: pi (1.5 %); MRAC diverged"
    assert ranked["MRAC has the smallest tracking error (yd2)"].verdict == "reproduces"
    yd3 = ranked["MRAC has the smallest tracking error (yd3)"]
    assert yd3.verdict == "does not reproduce"
    assert yd3.our_value == "no controller ran ok; MRAC diverged"


def test_write_index_validates(tmp_path):
    with pytest.raises(ValueError, match="^claims: expected Claim items"):
        write_index(tmp_path, claims=[{"claim": "x", "thesis_value": 1}])
    with pytest.raises(ValueError, match="^inputs: must be a ReportInputs"):
        write_report(tmp_path, {"traces": pd.DataFrame()})
    with pytest.raises(ValueError, match="^traces: must be a pandas DataFrame"):
        ReportInputs(**{**_inputs({("mpc", "yd1"): _trace(1.0, 50)}).__dict__, "traces": None})
    with pytest.raises(ValueError, match="^tables:"):
        write_index(tmp_path, tables=["table.md"])
    one = Claim("Feedforward error at 30 Hz exceeds 20 %", ">20 %", "not run", "not run", "§2.5")
    md, _ = write_index(tmp_path / "one", claims=[one])
    assert "| Feedforward error at 30 Hz exceeds 20 % | §2.5 | >20 % | not run | not run |" in (
        md.read_text(encoding="utf-8")
    )
    md, html = write_index(tmp_path, parameters={}, claims=[])
    assert "No claims were given" in md.read_text(encoding="utf-8")
    assert "No claims were given" in html.read_text(encoding="utf-8")


def test_trials_from_artifacts_splits_the_long_trace():
    a = _trace(1.0, 30, est=("alpha",))
    b = _trace(10.0, 20)
    b["est_alpha"] = np.nan  # the artifact carries every controller's est_* columns
    c = _trace(1.0, 10, est=("alpha",))
    parts = []
    for case, ctrl, ref, df in (("c1", "mrac", "yd1", a), ("c2", "pi", "yd2", b),
                                ("c3", "mrac", "yd1", c)):  # fmt: skip
        df = df.drop(columns=["compute_ns"]).iloc[::-1]  # out of order on purpose
        parts.append(df.assign(case_id=case, controller=ctrl, reference=ref))
    traces = pd.concat(parts, ignore_index=True)
    times = pd.concat(
        [
            pd.DataFrame({"case_id": cid, "k": np.arange(n), "compute_ns": np.arange(n) * 10.0})
            for cid, n in (("c1", 30), ("c2", 20), ("c3", 10))
        ]
    )
    status = pd.DataFrame({"case_id": ["c1", "c2", "c3"], "label": ["", "", "gain x2"]})
    out = trials_from_artifacts(traces, compute_times=times, trial_status=status)
    assert set(out) == {("mrac", "yd1"), ("pi", "yd2")}
    m = out[("mrac", "yd1")]
    assert len(m) == 30 and (np.diff(m.k) == 1).all()
    np.testing.assert_array_equal(m.compute_ns, np.arange(30) * 10.0)
    np.testing.assert_array_equal(m.y_um, a.y_um)
    assert "est_alpha" in m.columns and "est_alpha" not in out[("pi", "yd2")].columns
    assert "case_id" not in m.columns
    extra = trials_from_artifacts(traces, trial_status=status, label="gain x2")
    assert set(extra) == {("mrac", "yd1")} and len(extra[("mrac", "yd1")]) == 10
    with pytest.raises(ValueError, match=r"^traces: two cases for \(mrac, yd1\)"):
        trials_from_artifacts(traces)


def test_html_is_well_formed_and_says_what_the_markdown_says(report):
    from html.parser import HTMLParser

    _, out = report
    void = {"meta", "img", "br", "hr", "link", "input"}

    class Checker(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack: list[str] = []
            self.text: list[str] = []

        def handle_starttag(self, tag, attrs):
            if tag not in void:
                self.stack.append(tag)

        def handle_endtag(self, tag):
            assert self.stack and self.stack[-1] == tag, (tag, self.stack[-3:])
            self.stack.pop()

        def handle_data(self, data):
            self.text.append(data)

    c = Checker()
    c.feed(out.index_html.read_text(encoding="utf-8"))
    c.close()
    assert c.stack == []
    text = " ".join(c.text)
    for claim in out.claims:
        assert claim.claim in text and claim.verdict in text
    assert text.count("Fig. ") >= len(out.figures.written)


# ------------------------------------------------------------------ navigation (issue 14)
def test_every_figure_and_table_has_its_stable_anchor(report):
    _, out = report
    md = out.index_md.read_text(encoding="utf-8")
    page = out.index_html.read_text(encoding="utf-8")
    for w in out.figures.written:
        anchor = "fig-" + w.spec.number.replace(".", "-").lower()
        assert f'<figure id="{anchor}">' in page, anchor
        assert f'<a id="{anchor}"></a>' in md, anchor
    assert '<figure id="fig-5-10">' in page  # linkable as index.html#fig-5-10
    for anchor in ("table-2-1", "table-2-2", "table-3-1", "table-5-1", "table-6-1"):
        assert f'id="{anchor}"' in page and f'<a id="{anchor}"></a>' in md
    assert 'id="table-sec-4-4"' in page
    ids = re.findall(r' id="([^"]+)"', page)
    assert len(ids) == len(set(ids)), "an id is used twice"


def test_anchors_come_from_thesis_numbers_and_are_unique():
    from workbench.report.figure_specs import REPORT_FIGURES
    from workbench.report.navigation import figure_anchor, table_anchor

    anchors = [figure_anchor(s.number) for s in REPORT_FIGURES]
    assert len(set(anchors)) == len(anchors) == len(REPORT_FIGURES)
    assert figure_anchor("4.12") == "fig-4-12" and figure_anchor("B.1") == "fig-b-1"
    assert table_anchor("6.1") == "table-6-1" and table_anchor("§4.4") == "table-sec-4-4"


def test_a_duplicate_or_malformed_anchor_is_refused():
    from workbench.report.document import Document, Paragraph, Section, check_anchors

    doc = Document("t", [Section("A", "ch-2"), Section("B", "ch-2")])
    with pytest.raises(ValueError, match="'ch-2' is used twice"):
        check_anchors(doc)
    doc = Document("t", [Section("A", "Fig 4.12", blocks=[Paragraph("x")])])
    with pytest.raises(ValueError, match="must match"):
        check_anchors(doc)


def test_contents_lead_by_chapter_then_beyond_and_reproduce(report):
    _, out = report
    md = out.index_md.read_text(encoding="utf-8")
    contents = md.split("**Contents**", 1)[1].split("\n## ", 1)[0]
    tops = re.findall(r"^- \[([^\]]+)\]\(#([a-z0-9-]+)\)", contents, re.M)
    assert [a for _, a in tops] == ["ch-2", "ch-3", "ch-4", "ch-5", "ch-6", "reproduce", "run"]
    assert tops[0][0] == "Chapter 2 — Feedforward compensation"
    page = out.index_html.read_text(encoding="utf-8")
    toc = page.split('<nav class="toc">', 1)[1].split("</nav>", 1)[0]
    ids = set(re.findall(r' id="([^"]+)"', page))
    hrefs = re.findall(r'href="#([^"]+)"', toc)
    assert len(hrefs) > 10 and set(hrefs) <= ids
    # Every chapter is a collapsed section: the first screen is the summary, provenance, contents.
    for _, a in tops:
        assert f'<details id="{a}">' in page
    assert page.index('<nav class="toc">') < page.index("<details ")


def test_captions_add_to_the_title(report):
    from workbench.report.navigation import figure_anchor

    _, out = report
    page = out.index_html.read_text(encoding="utf-8")
    captions = dict(
        re.findall(r'<figure id="([^"]+)">.*?<span class="caption">(.*?)</span>', page, re.S)
    )
    assert set(captions) == {figure_anchor(w.spec.number) for w in out.figures.written}
    for w in out.figures.written:
        cap = captions[figure_anchor(w.spec.number)]
        assert cap and cap not in w.spec.title and w.spec.caption not in cap
    # mpc on yd1 (Fig. 4.3): what ran, on which rig, and the headline number beside the thesis.
    assert captions["fig-4-3"].startswith("MPC (N_p = 3) on y_d1 1 Hz:")
    assert (
        "Max steady-state error 3.72 % (thesis Table 6.1: 3 %; ×1.2, within 2×)"
        in (captions["fig-4-3"])
    )
    assert "ARX model" in captions["fig-4-3"]


def test_no_negative_zero_is_printed_anywhere(report):
    run_dir, out = report
    pages = [out.index_md, out.index_html, *sorted((run_dir / "tables").glob("*.md"))]
    for p in pages:
        bad = re.findall(r"-0(?:\.0+)?(?![0-9.])", p.read_text(encoding="utf-8"))
        assert bad == [], (p.name, bad)


def test_traces_split_per_case_whether_or_not_each_case_is_one_block():
    """``trials_from_artifacts`` gives the same trials when a case's rows are one block (the
    trials stage's artifact: each trial a slice) and when they are interleaved (grouped)."""
    from workbench.report.inputs import trials_from_artifacts

    def case(cid, c, r, n, est):
        return pd.DataFrame(
            {
                "case_id": cid,
                "controller": c,
                "reference": r,
                "k": np.arange(n),
                "t_s": np.arange(n) * 5e-4,
                "y_um": np.linspace(0.0, 1.0, n),
                "est_a1": np.full(n, est),
            }
        )

    parts = [case("a/1", "a", "yd1", 4, 0.5), case("b/1", "b", "yd1", 3, np.nan)]
    block = pd.concat(parts, ignore_index=True).astype({"case_id": "str"})
    mixed = block.iloc[[0, 4, 1, 5, 2, 6, 3]].reset_index(drop=True)
    one, two = trials_from_artifacts(block), trials_from_artifacts(mixed)
    assert list(one) == [("a", "yd1"), ("b", "yd1")] == list(two)
    for key in one:
        pd.testing.assert_frame_equal(one[key], two[key], check_exact=True)
    assert "est_a1" in one[("a", "yd1")] and "est_a1" not in one[("b", "yd1")]
    assert len(one[("a", "yd1")]) == 4 and one[("b", "yd1")]["k"].tolist() == [0, 1, 2]


def test_a_case_that_is_one_block_is_a_slice_and_others_are_grouped():
    """``_cases``: one block per case gives slices of the traces (no copy); a case whose rows
    come back later (A A B A) or a missing case id is grouped, as ``groupby`` would."""
    from workbench.report.inputs import _cases

    traces = pd.DataFrame(
        {"case_id": pd.Series(["a", "a", "b"], dtype="str"), "y_um": [1.0, 2.0, 3.0]}
    )
    split = dict(_cases(traces))
    assert list(split) == ["a", "b"]
    assert np.shares_memory(split["a"]["y_um"].to_numpy(), traces["y_um"].to_numpy())
    again = pd.DataFrame(
        {"case_id": pd.Series(["a", "a", "b", "a"], dtype="str"), "y_um": [1.0, 2.0, 3.0, 4.0]}
    )
    grouped = {c: g["y_um"].tolist() for c, g in _cases(again)}
    assert grouped == {"a": [1.0, 2.0, 4.0], "b": [3.0]}
    missing = pd.DataFrame(
        {"case_id": pd.Series(["a", None, "b"], dtype="str"), "y_um": [1.0, 2.0, 3.0]}
    )
    assert {c: g["y_um"].tolist() for c, g in _cases(missing)} == {"a": [1.0], "b": [3.0]}
