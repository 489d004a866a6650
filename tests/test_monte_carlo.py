"""Monte-Carlo sweeps (issue 15, item 2): the declaration, the sampled rigs, the chunked run
with its per-case cache, and the process pool and a real Dask LocalCluster.

The runs use a scratch project (a copy of the thesis pipeline and its rig file) with short
trials, so the repository's data/ is never touched.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scratch_project import scratch_project

from workbench.campaign.monte_carlo import (
    MonteCarloShared,
    bound_percent,
    meet_probability,
    parse_distribution,
    parse_monte_carlo,
    rig_params,
    run_chunk,
    sample_cases,
)
from workbench.campaign.runner import run_case
from workbench.cli import main
from workbench.pipeline import LocalPoolExecutor, Reporter, SerialExecutor
from workbench.pipeline.errors import ConfigError
from workbench.pipeline.monte_carlo import CASES_DIR, RESULT_NAME, run_monte_carlo
from workbench.pipeline.sweep import parse_sweep
from workbench.reference.catalogue import thesis_cell
from workbench.rigs.sim import BenchParams

ROOT = Path(__file__).resolve().parents[1]
#: Short trials and identification runs (as tests/test_pipeline_thesis.py).
SHORT = [
    "trials.duration_s=2.0",
    "metrics.steady_state_start_s=1.0",
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
]
PARAMS = """
[monte_carlo.params]
driver_tau_ms = { dist = "lognormal", median = 0.013, sigma = 0.7, low = 0.002, high = 0.14 }
hysteresis_scale = { dist = "uniform", low = 0.78, high = 1.22 }
sensor_noise_um = { dist = "uniform", low = 0.0005, high = 0.002 }
gain_scale = { dist = "normal", mean = 1.0, std = 0.05, low = 0.9, high = 1.1 }
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    return scratch_project(tmp_path_factory.mktemp("mc"), sweeps=True)


def _declaration(project: Path, name: str, cases: int, controllers: str, body: str = "") -> Path:
    sets = ", ".join(f"'{s}'" for s in SHORT)
    f = project / "pipelines" / "sweeps" / f"{name}.toml"
    f.write_text(
        f'[sweep]\npipeline = "../thesis.toml"\nname = "{name}"\nset = [{sets}]\n'
        f"[monte_carlo]\ncases = {cases}\nseed = 3\ncontrollers = {controllers}\n"
        f'references = ["yd1"]\n{body}{PARAMS}',
        encoding="utf-8",
    )
    return f


def _out(project: Path, name: str) -> Path:
    return project / "data" / "thesis" / "sweeps" / name


# ------------------------------------------------------------------ the declaration
def test_the_shipped_declaration_parses_to_1008_trials():
    decl = parse_sweep(ROOT / "pipelines" / "sweeps" / "monte_carlo.toml")
    mc = decl.monte_carlo
    assert mc.cases * len(mc.controllers) * len(mc.references) == 1008
    assert {d.key for d in mc.params} == {
        "driver_tau_ms",
        "hysteresis_scale",
        "creep_scale",
        "sensor_noise_um",
        "gain_scale",
    }
    assert decl.points == [] and decl.name == "monte_carlo"


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"cases": 0, "seed": 1, "params": {}}, r"monte_carlo.cases: must be an integer >= 1"),
        ({"cases": 2, "seed": 1}, r"monte_carlo: needs params"),
        ({"cases": 2, "seed": 1, "params": {"tau": {}}}, r"params.tau: unknown parameter"),
        (
            {"cases": 2, "seed": 1, "params": {"gain_scale": {"dist": "beta"}}},
            r"gain_scale: dist must be one of",
        ),
        (
            {"cases": 2, "seed": 1, "params": {"gain_scale": {"dist": "uniform", "low": 1.1}}},
            r"gain_scale: needs a finite number high",
        ),
        (
            {
                "cases": 2,
                "seed": 1,
                "params": {"gain_scale": {"dist": "uniform", "low": 1.1, "high": 0.9}},
            },
            r"gain_scale: needs low < high",
        ),
        (
            {
                "cases": 2,
                "seed": 1,
                "params": {
                    "driver_tau_ms": {"dist": "uniform", "low": 0.01, "high": 0.02},
                    "driver_R_ohm": {"dist": "uniform", "low": 1.0, "high": 2.0},
                },
            },
            r"driver_tau_ms or driver_R_ohm, not both",
        ),
        (
            {
                "cases": 2,
                "seed": 1,
                "bound_percent": -1.0,
                "params": {"gain_scale": {"dist": "uniform", "low": 0.9, "high": 1.1}},
            },
            r"bound_percent: must be > 0",
        ),
    ],
)
def test_bad_declarations_are_refused_naming_the_problem(table, message):
    with pytest.raises(ValueError, match=message):
        parse_monte_carlo(table)


def test_a_bad_declaration_is_one_line_on_stderr_and_writes_nothing(project):
    f = _declaration(project, "bad", 2, '["pi"]')
    f.write_text(f.read_text().replace('dist = "uniform", low = 0.78', 'dist = "uniform", low = 9'))
    r = CliRunner().invoke(main, ["sweep", "--from", str(f)])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "monte_carlo.params.hysteresis_scale: needs low < high" in lines[0]
    assert not _out(project, "bad").exists()


def test_a_drawn_rig_that_is_no_bench_is_refused_before_anything_runs(project):
    # hysteresis_scale 3 lowers a0 below zero (a0 + sum(w) is kept): refused by BenchParams.
    body = ""
    f = _declaration(project, "negative_a0", 2, '["pi"]', body)
    f.write_text(f.read_text().replace("low = 0.78, high = 1.22", "low = 2.9, high = 3.0"))
    with pytest.raises(ConfigError, match=r"monte_carlo case 0: a0_um_per_V"):
        run_monte_carlo(parse_sweep(f), SerialExecutor(), Reporter(quiet=True))
    assert not _out(project, "negative_a0").exists()


# ------------------------------------------------------------------ the sampled rigs
def test_case_i_does_not_depend_on_the_number_of_cases():
    table = {"cases": 3, "seed": 5, "params": {"gain_scale": _uniform(0.9, 1.1)}}
    three = sample_cases(parse_monte_carlo(table), BenchParams())
    five = sample_cases(parse_monte_carlo(table | {"cases": 5}), BenchParams())
    assert [c.sampled for c in three] == [c.sampled for c in five[:3]]
    assert [c.seed for c in three] == [c.seed for c in five[:3]]
    assert len({c.seed for c in five}) == 5


def _uniform(low, high):
    return {"dist": "uniform", "low": low, "high": high}


def test_truncated_distributions_stay_in_bounds_with_the_stated_centre():
    rng = np.random.default_rng(0)
    logn = parse_distribution("x", {"dist": "lognormal", "median": 2.0, "sigma": 0.5} | _b(0, 50))
    x = np.array([logn.draw(rng) for _ in range(4000)])
    # Median of 4000 draws: standard error ~ 1.25 * 0.5 * 2 / sqrt(4000) = 0.02 (2 %).
    assert abs(np.median(x) / 2.0 - 1.0) < 0.05
    norm = parse_distribution("y", {"dist": "normal", "mean": 1.0, "std": 1.0} | _b(0.5, 1.2))
    y = np.array([norm.draw(rng) for _ in range(2000)])
    assert y.min() >= 0.5 and y.max() <= 1.2
    far = parse_distribution("z", {"dist": "normal", "mean": 0.0, "std": 1e-3} | _b(5.0, 6.0))
    with pytest.raises(ValueError, match=r"monte_carlo.params.z: the bounds \[5, 6\] reject"):
        far.draw(rng)


def _b(low, high):
    return {"low": low, "high": high}


def test_rig_parameters_follow_their_definitions():
    base = BenchParams()
    p = rig_params(base, {"driver_tau_ms": 0.05})
    assert p.driver_R_ohm * p.capacitance_uF * 1e-3 == pytest.approx(0.05, rel=1e-12)
    p = rig_params(base, {"hysteresis_scale": 1.2})
    assert np.allclose(p.weights_um_per_V, np.array(base.weights_um_per_V) * 1.2, rtol=1e-12)
    total = base.a0_um_per_V + sum(base.weights_um_per_V)
    assert p.a0_um_per_V + sum(p.weights_um_per_V) == pytest.approx(total, rel=1e-12)
    p = rig_params(base, {"gain_scale": 0.9, "creep_scale": 2.0, "sensor_noise_um": 0.002})
    assert p.a0_um_per_V == pytest.approx(0.9 * base.a0_um_per_V, rel=1e-12)
    assert p.creep_gains == pytest.approx(tuple(2 * g for g in base.creep_gains), rel=1e-12)
    assert p.sensor_noise_um == 0.002


def test_bounds_are_table_6_1_times_the_factor_or_the_stated_percent():
    spec = parse_monte_carlo({"cases": 1, "seed": 0, "params": {"gain_scale": _uniform(0, 1)}})
    assert bound_percent(spec, "mrac", "yd2") == 2.0 * thesis_cell("mrac", "yd2")
    assert math.isnan(bound_percent(spec, "ff_pi", "yd1"))  # beyond the thesis: no cell
    fixed = dataclasses.replace(spec, bound_factor=None, bound_percent=1.5)
    assert bound_percent(fixed, "ff_pi", "yd1") == 1.5


def test_meet_probability_counts_failed_trials_as_not_meeting_the_bound():
    rows = pd.DataFrame(
        {
            "controller": ["pi"] * 4,
            "reference": ["yd1"] * 4,
            "status": ["ok", "ok", "ok", "diverged"],
            "max_ss_error_percent": [0.5, 1.0, 3.0, math.nan],
            "bound_percent": [2.0] * 4,
        }
    )
    s = meet_probability(rows).iloc[0]
    assert (s.n_cases, s.n_ok, s.p_meet_bound) == (4, 3, 0.5)
    assert s.median_error_percent == 1.0


# ------------------------------------------------------------------ runs
def test_a_chunk_gives_what_run_case_gives_on_a_freshly_built_rig(project):
    decl = parse_sweep(_declaration(project, "chunk", 2, '["pi", "mpc"]'))
    res = run_monte_carlo(decl, SerialExecutor(), Reporter(quiet=True))
    from workbench.stages.trials import resolve_rig

    rig = resolve_rig(
        {"rig": "hw/pft1110-sim.toml", "rig_overrides": {}, "sensor_noise_scale": 1.0}, project
    )
    case = sample_cases(decl.monte_carlo, rig.params)[1]
    spec = dataclasses.replace(rig, params=case.params, overrides={})
    row = res.table[(res.table["case"] == 1) & (res.table["controller"] == "mpc")].iloc[0]
    # the same trial through run_case, with a rig built from the spec (no prototype copy)
    shared_case = _template(decl, project, "mpc")
    _, metrics = run_case(dataclasses.replace(shared_case, rig=spec, seed=case.seed))
    assert row["max_ss_error_percent"] == metrics["max_ss_error_percent"]
    assert row["status"] == metrics["status"] == "ok"
    again = run_chunk(MonteCarloShared((shared_case,), rig), [case])
    assert again["max_ss_error_percent"].iloc[0] == metrics["max_ss_error_percent"]


def _template(decl, project, controller):
    """The campaign case of ``controller`` on yd1 as the Monte-Carlo run builds it."""
    from workbench.pipeline.declaration import load_pipeline
    from workbench.pipeline.runner import Runner
    from workbench.pipeline.store import read_artifact
    from workbench.stages.trials import build_cases, resolve_rig, resolve_variants

    p = load_pipeline(project / "pipelines" / "thesis.toml", SHORT)
    params = dict(p.stages["trials"].params) | {
        "controllers": [controller],
        "references": ["yd1"],
        "extra": [],
    }
    needs = {n for v in resolve_variants(params).values() for n in v.needs}
    arts = Runner(p, SerialExecutor(), Reporter(quiet=True)).run(["identify"]).artifacts
    inputs = {a: read_artifact(arts[a]) for a in needs}
    (case,) = build_cases(inputs, params, resolve_rig(params, project))
    return dataclasses.replace(case, steady_state_start_s=1.0)


def test_rows_carry_the_sampled_parameters_with_units_and_a_rerun_runs_nothing(project):
    f = _declaration(project, "rows", 3, '["pi", "mpc"]')
    csv = project / "rows.csv"
    r = CliRunner().invoke(main, ["sweep", "--from", str(f), "--executor", "serial"])
    assert r.exit_code == 0, r.output
    assert "0 from the cache, 3 to run (6 trials)" in r.output
    table = pd.read_parquet(_out(project, "rows") / RESULT_NAME)
    assert len(table) == 3 * 2
    assert {"driver_tau_ms", "hysteresis_scale", "sensor_noise_um", "gain_scale"} <= set(table)
    assert {"max_ss_error_percent", "bound_percent", "status", "case"} <= set(table)
    from workbench.pipeline.store import read_artifact

    units = read_artifact(_out(project, "rows") / RESULT_NAME).attrs["units"]
    assert units["driver_tau_ms"] == "ms" and units["max_ss_error_percent"] == "% of amplitude"
    r = CliRunner().invoke(
        main, ["sweep", "--from", str(f), "--executor", "serial", "--csv", str(csv)]
    )
    assert r.exit_code == 0, r.output
    assert "3 from the cache, 0 to run (0 trials)" in r.output
    pd.testing.assert_frame_equal(pd.read_parquet(_out(project, "rows") / RESULT_NAME), table)
    assert len(pd.read_csv(csv)) == len(table)


class _InterruptAfter(Reporter):
    """Ctrl-C (KeyboardInterrupt) once ``n`` chunks have finished."""

    def __init__(self, n: int):
        super().__init__(quiet=True)
        self.n = n

    def progress(self, done, total, what="items"):
        if done >= self.n:
            raise KeyboardInterrupt


def test_an_interrupted_sweep_resumes_from_its_finished_cases(project):
    decl = parse_sweep(_declaration(project, "resume", 8, '["pi"]'))
    with LocalPoolExecutor(2) as ex, pytest.raises(KeyboardInterrupt):
        run_monte_carlo(decl, ex, _InterruptAfter(3))
    out = _out(project, "resume")
    assert not (out / RESULT_NAME).exists()  # no partial result
    stored = pd.concat(pd.read_parquet(p) for p in (out / CASES_DIR).glob("*.parquet"))
    done = stored["case_key"].nunique()
    assert 1 <= done < 8
    with LocalPoolExecutor(2) as ex:
        res = run_monte_carlo(decl, ex, Reporter(quiet=True))
    assert (res.cases_cached, res.cases_run) == (done, 8 - done)
    assert sorted(res.table["case"]) == list(range(8))


def test_a_killed_wb_sweep_resumes_from_its_finished_cases(project):
    f = _declaration(project, "killed", 8, '["pi"]')
    cases = _out(project, "killed") / CASES_DIR
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "workbench", "sweep", "--from", str(f), "--jobs", "2"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (cases.is_dir() and any(cases.glob("*.parquet"))):
            assert proc.poll() is None, "wb sweep ended before its first chunk was stored"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    done = pd.concat(pd.read_parquet(p) for p in cases.glob("*.parquet"))["case_key"].nunique()
    assert 1 <= done < 8
    r = CliRunner().invoke(main, ["sweep", "--from", str(f), "--jobs", "2"])
    assert r.exit_code == 0, r.output
    assert f"{done} from the cache, {8 - done} to run" in r.output


#: Below the pickled size of the shared inputs of a two-controller study (the templates
#: with their models and the rig: 3 kB), above that of the graph of one chunk's task.
GRAPH_WARNING_THRESHOLD = "2kB"


def test_dask_local_cluster_gives_the_serial_rows_without_a_large_graph(project):
    import pickle

    import dask
    from distributed import Client, LocalCluster

    from workbench.pipeline import DaskExecutor

    decl = parse_sweep(_declaration(project, "serial_ref", 4, '["pi", "mpc"]'))
    serial = run_monte_carlo(decl, SerialExecutor(), Reporter(quiet=True)).table
    decl = parse_sweep(_declaration(project, "on_dask", 4, '["pi", "mpc"]'))
    templates = tuple(_template(decl, project, c) for c in ("pi", "mpc"))
    shared = MonteCarloShared(templates, templates[0].rig)
    assert len(pickle.dumps(shared)) > 2_000
    threshold = {"distributed.admin.large-graph-warning-threshold": GRAPH_WARNING_THRESHOLD}
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster,
        dask.config.set(threshold),
    ):
        with DaskExecutor(cluster.scheduler_address) as ex, warnings.catch_warnings():
            warnings.simplefilter("error")  # a large-graph warning fails the run
            res = run_monte_carlo(decl, ex, Reporter(quiet=True))
        # the check can fail: the same shared inputs embedded in a task do warn
        with Client(cluster) as client, pytest.warns(UserWarning, match="Sending large graph"):
            client.submit(run_chunk, shared, [], pure=False).result()
    cols = ["case", "controller", "reference", "status", "max_ss_error_percent"]
    pd.testing.assert_frame_equal(res.table[cols], serial[cols])


# ------------------------------------------------------------------ the report section
def test_the_report_section_draws_the_sweep_or_names_the_command(project, tmp_path):
    from workbench.report.document import Image, Paragraph, Table
    from workbench.report.monte_carlo import COMMAND, monte_carlo_section, read_monte_carlo

    sec, tables = monte_carlo_section(read_monte_carlo(tmp_path / "none.parquet"), tmp_path)
    assert tables == [] and COMMAND in sec.blocks[0].text
    f = _declaration(project, "report", 3, '["pi", "mpc"]')
    res = run_monte_carlo(parse_sweep(f), SerialExecutor(), Reporter(quiet=True))
    sec, (table,) = monte_carlo_section(read_monte_carlo(res.path), tmp_path)
    assert (tmp_path / "figures" / "monte_carlo.png").stat().st_size > 10_000
    bound = pd.read_csv(table.csv_path)
    assert len(bound) == 2 and set(bound["n_cases"]) == {3}
    expected = meet_probability(res.table)
    assert bound["p_meet_bound"].tolist() == expected["p_meet_bound"].tolist()
    assert [type(b) for b in sec.blocks] == [Paragraph, Image, Table]
    assert "hysteresis_scale uniform on [0.78, 1.22]" in str(sec.blocks[0].text)


def test_per_case_models_are_identified_on_each_drawn_rig(project):
    from workbench.pipeline.monte_carlo import _reidentify_plan, identified_models, pipeline_of
    from workbench.rigs.sim import BenchParams as BP

    # feedforward inverts the identified PI model (trials.feedforward_inverse = "identified")
    f = _declaration(project, "per_case", 2, '["feedforward"]', 'models = "per_case"\n')
    decl = parse_sweep(f)
    res = run_monte_carlo(decl, SerialExecutor(), Reporter(quiet=True))
    nominal = run_monte_carlo(
        parse_sweep(_declaration(project, "nominal_models", 2, '["feedforward"]')),
        SerialExecutor(),
        Reporter(quiet=True),
    )
    # the same drawn rigs and noise, other models: other errors
    assert res.table["case"].tolist() == nominal.table["case"].tolist()
    assert res.table["driver_tau_ms"].tolist() == nominal.table["driver_tau_ms"].tolist()
    assert (res.table["max_ss_error_percent"] != nominal.table["max_ss_error_percent"]).all()
    # the models are the identify stage's: on the nominal rig exactly the main store's, and
    # on a bench with 10 % more gain a steeper one, by at most 10 % (the rig's saturating
    # envelope X tanh(z/X) only compresses)
    from workbench.artifact_models import decode_artifacts
    from workbench.pipeline.runner import Runner
    from workbench.pipeline.store import read_artifact

    p = pipeline_of(decl)
    plan = _reidentify_plan(p, ["identify"], ["pi_model"])
    a = identified_models(plan, {})["pi_model"]
    stored = Runner(p, SerialExecutor(), Reporter(quiet=True)).run(["identify"]).artifacts
    main_store = decode_artifacts({"pi_model": read_artifact(stored["pi_model"])}, ["pi_model"])
    assert a.weights.tolist() == main_store["pi_model"].weights.tolist()
    assert a.A == main_store["pi_model"].A
    base = BP()
    scaled = {
        "a0_um_per_V": base.a0_um_per_V * 1.1,
        "weights_um_per_V": tuple(w * 1.1 for w in base.weights_um_per_V),
    }
    b = identified_models(plan, scaled)["pi_model"]
    slope = lambda m: m.A + float(np.sum(m.weights))  # noqa: E731  (Eq. 1.10's slope)
    assert 1.0 < slope(b) / slope(a) <= 1.1 + 1e-9


def test_wb_clean_all_removes_the_sweep_and_its_cached_cases(tmp_path_factory):
    root = tmp_path_factory.mktemp("mc_clean")
    scratch_project(root, sweeps=True)
    f = _declaration(root, "to_clean", 2, '["pi"]')
    run_monte_carlo(parse_sweep(f), SerialExecutor(), Reporter(quiet=True))
    out = _out(root, "to_clean")
    assert any((out / CASES_DIR).glob("*.parquet")) and (out / RESULT_NAME).is_file()
    r = CliRunner().invoke(
        main, ["clean", "--all", "--config", str(root / "pipelines" / "thesis.toml")]
    )
    assert r.exit_code == 0, r.output
    assert not out.exists()
