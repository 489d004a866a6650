"""The whole report from synthetic artifacts: index.md/index.html, links, claims, recording."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from workbench.cli import main as wb
from workbench.report.index import (
    Claim,
    claims_from_table_6_1,
    resolve_recording,
    trials_from_artifacts,
    write_index,
    write_report,
)
from workbench.report.tables import parse_table_6_1_markdown, table_6_1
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


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("reports") / "run-a"
    trials = {
        ("mpc", "yd1"): _trace(1.0),
        ("mrac", "yd2"): _trace(10.0, est=("alpha", "beta", "gamma")),
    }
    out = write_report(
        run_dir,
        trials=trials,
        identification={"pi": _ident()},
        metrics=_metrics(),
        parameters={"rig": {"name": "pft1110-sim", "dt_s": 0.0005}, "seed": 7},
        claims=[
            Claim(
                "Feedforward error at 30 Hz exceeds 20 %",
                ">20 %",
                "not run",
                "not run",
                where="§2.5",
            )
        ],
    )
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
    # Figs. 2.1-2.4, 5.2 from identification; 4.2, 4.3 (mpc yd1); 5.9-5.12 (mrac yd2).
    expected = {"2_01", "2_02", "2_03", "2_04", "4_02", "4_03", "5_02"}
    expected |= {"5_09", "5_10", "5_11", "5_12"}
    assert {Path(f).stem.removeprefix("fig_") for f in figs} == expected
    for rel in links:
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
    assert "| rig.name | pft1110-sim |" in md and "| seed | 7 |" in md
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
    assert "Feedforward error at 30 Hz exceeds 20 %" in md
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
    assert counts["trials/mpc/yd1/y_um"] == 1000
    assert counts["trials/mrac/yd2/est/gamma"] == 1000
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
    assert "Error: run: no recording for 'nope'" in missing.output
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
    frame = table_6_1(m, tmp_path).frame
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
    frame = table_6_1(m, tmp_path).frame
    ranked = {c.claim: c for c in claims_from_table_6_1(frame) if c.claim.startswith("MRAC has")}
    yd1 = ranked["MRAC has the smallest tracking error (yd1)"]
    assert yd1.verdict == "does not reproduce"
    assert yd1.our_value == "best: pi (1.5 %); MRAC diverged"
    assert ranked["MRAC has the smallest tracking error (yd2)"].verdict == "reproduces"
    yd3 = ranked["MRAC has the smallest tracking error (yd3)"]
    assert yd3.verdict == "does not reproduce"
    assert yd3.our_value == "no controller ran ok; MRAC diverged"


def test_write_index_validates(tmp_path):
    with pytest.raises(ValueError, match="^claims: claim 'x' lacks"):
        write_index(tmp_path, claims=[{"claim": "x", "thesis_value": 1}])
    with pytest.raises(ValueError, match="^tables:"):
        write_index(tmp_path, tables=["table.md"])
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
