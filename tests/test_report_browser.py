"""The report as a reader sees it: index.html of a short real pipeline run, rendered in
headless Chromium (the operating system's package; no selenium). Issue 14, item 5.

A copy of index.html with a checking script (``_browser_check.html``, in the same directory so
that every relative link is the page's own) opens every ``<details>``, loads every image
eagerly, and after the page's load event writes what it found into the DOM, which
``chromium --dump-dom`` prints: every image must decode (``naturalWidth > 0``) and every
table-of-contents link must name an element id. A second load follows a figure's anchor and
checks that the collapsed chapter holding it was opened. The module also checks the
provenance of that run: ``run.json`` names the run's ``--set`` overrides, and neither its date
nor its commit is in any stage artifact.

Skipped, saying why, where no Chromium is installed (``.ci/run`` installs it).
"""

from __future__ import annotations

import hashlib
import html
import json
import re
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from scratch_project import scratch_project
from test_report_run_settings import SHORT  # the short campaign, given as --set

from workbench.cli import main
from workbench.report.provenance import read_run_record

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
    None,
)
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium found (chromium, chromium-browser or google-chrome on PATH); "
    ".ci/run installs the OS package",
)
_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--allow-file-access-from-files",
)
#: Injected before </body>: open every section, load every image, report after "load".
_CHECK = """
<script>
document.querySelectorAll('details').forEach(function (d) { d.open = true; });
document.querySelectorAll('img').forEach(function (i) { i.loading = 'eager'; });
window.addEventListener('load', function () {
  var imgs = Array.from(document.images).map(function (i) {
    var ok = i.complete && i.naturalWidth > 0;
    return {src: i.getAttribute('src'), width: i.naturalWidth, ok: ok};
  });
  var toc = Array.from(document.querySelectorAll('nav.toc a[href^="#"]')).map(function (a) {
    var id = decodeURIComponent(a.getAttribute('href').slice(1));
    return {href: a.getAttribute('href'), ok: document.getElementById(id) !== null};
  });
  var pre = document.createElement('pre');
  pre.id = 'wb-check';
  pre.textContent = JSON.stringify({images: imgs, toc: toc});
  document.body.appendChild(pre);
});
</script>
"""


def _chromium(*args: str, timeout_s: float = 120.0) -> str:
    with tempfile.TemporaryDirectory() as profile:
        done = subprocess.run(
            [CHROMIUM, *_FLAGS, f"--user-data-dir={profile}", *args],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def _dump_dom(url: str) -> str:
    return _chromium("--virtual-time-budget=30000", "--dump-dom", url)


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    scratch_project(root)
    sets = [x for k, v in SHORT.items() for x in ("--set", f"{k}={v}")]
    cfg = ["--config", str(root / "pipelines" / "thesis.toml")]
    r = CliRunner().invoke(main, ["pipeline", *cfg, "all", "--jobs", "2", *sets])
    assert r.exit_code == 0, r.output
    return root


@needs_chromium
def test_every_image_decodes_and_every_contents_link_resolves(built: Path):
    run_dir = built / "reports" / "thesis"
    page = (run_dir / "index.html").read_text(encoding="utf-8")
    check = run_dir / "_browser_check.html"
    check.write_text(page.replace("</body>", _CHECK + "</body>"), encoding="utf-8")
    try:
        dom = _dump_dom(check.as_uri())
    finally:
        check.unlink()
    m = re.search(r'<pre id="wb-check">(.*?)</pre>', dom, re.S)
    assert m, "the checking script did not run (no #wb-check in the dumped DOM)"
    found = json.loads(html.unescape(m.group(1)))
    images = found["images"]
    assert len(images) == page.count("<img "), "an image of the page was not seen"
    assert len(images) >= 10
    assert [i["src"] for i in images if not i["ok"]] == []
    toc = found["toc"]
    assert len(toc) >= 10
    assert [t["href"] for t in toc if not t["ok"]] == []
    assert {"#ch-2", "#ch-6", "#beyond", "#reproduce"} <= {t["href"] for t in toc}


@needs_chromium
def test_following_a_figure_anchor_opens_its_collapsed_chapter(built: Path):
    run_dir = built / "reports" / "thesis"
    page = (run_dir / "index.html").read_text(encoding="utf-8")
    assert '<details id="ch-5">' in page  # closed as written
    assert '<figure id="fig-5-6">' in page
    dom = _dump_dom(run_dir.joinpath("index.html").as_uri() + "#fig-5-6")
    assert re.search(r'<details id="ch-5" open(="")?>', dom), "chapter 5 stayed closed"
    assert not re.search(r'<details id="ch-3" open', dom), "an unrelated chapter was opened"


@needs_chromium
def test_the_first_screen_renders(built: Path, tmp_path: Path):
    shot = tmp_path / "first-screen.png"
    index = built / "reports" / "thesis" / "index.html"
    _chromium(f"--screenshot={shot}", "--window-size=1280,900", index.as_uri())
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == (1280, 900)


def test_the_run_record_states_the_overrides_and_stays_out_of_the_artifacts(built: Path):
    record = read_run_record(built / "reports" / "thesis")
    assert record.run == "thesis"
    assert set(record.overrides) == set(SHORT)
    assert record.overrides["trials.duration_s"] == 2.0
    rig_sha = hashlib.sha256((built / "hw" / "pft1110-sim.toml").read_bytes()).hexdigest()
    assert record.rig_files == {"hw/pft1110-sim.toml": rig_sha}
    assert record.seeds["trials"] == 0
    assert record.executor.startswith("local process pool")
    index = (built / "reports" / "thesis" / "index.md").read_text(encoding="utf-8")
    assert record.date_utc in index and "trials.duration_s=2.0" in index
    # The date, commit and executor are the report's alone: no stage artifact holds them.
    report_only = [record.date_utc.encode(), b"process pool"]
    if record.git_commit is not None:
        report_only.append(record.git_commit.encode())
    for p in (built / "data").rglob("*.parquet"):
        raw = p.read_bytes()
        assert [x for x in report_only if x in raw] == [], p
