"""Measurements are data (workbench.pipeline.measurement), on a toy pipeline with a bench file.

The toy's ``measure`` stage has no inputs and a ``kind = "network"`` rig file: a measurement.
``trial`` reads the measurement and drives the same bench: a bench run. ``derive`` only
computes from the measurement. No bench is needed: the stages only read the rig file.
"""

from __future__ import annotations

import json
import uuid

import pytest

from workbench.pipeline import ConfigError, Reporter, Runner, load_pipeline
from workbench.pipeline.measurement import MeasurementPolicy

STAGES = """
import uuid
import pandas as pd

def measure(inputs, params, ctx):
    df = pd.DataFrame({"y_um": [float(params["n"])] * 3})
    record = {"id": uuid.uuid4().hex[:12], "measured_at": "2026-01-01T00:00:00Z",
              "deterministic": False}
    df.attrs["meta"] = {"measurement": record}
    return {"record": df}

def trial(inputs, params, ctx):
    return {"result": inputs["record"] * params["gain"]}

def derive(inputs, params, ctx):
    return {"derived": inputs["record"] + 1.0}
"""

PIPELINE = """
[pipeline]
name = "bench_toy"
[stages.measure]
fn = "{mod}:measure"
outputs = ["record"]
path_params = ["rig"]
[stages.measure.params]
rig = "bench.toml"
n = 1
[stages.trial]
fn = "{mod}:trial"
inputs = ["record"]
outputs = ["result"]
path_params = ["rig"]
[stages.trial.params]
rig = "bench.toml"
gain = 2.0
[stages.derive]
fn = "{mod}:derive"
inputs = ["record"]
outputs = ["derived"]
"""


@pytest.fixture
def toy(tmp_path, monkeypatch):
    mod = f"bench_toy_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{mod}.py").write_text(STAGES)
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'toy'\n")
    (tmp_path / "bench.toml").write_text('kind = "network"\n[bench]\ndescription = "toy"\n')
    (tmp_path / "pipeline.toml").write_text(PIPELINE.format(mod=mod))
    return tmp_path, mod


def run(root, overrides=(), force=(), **policy):
    p = load_pipeline(root / "pipeline.toml", list(overrides))
    runner = Runner(p, reporter=Reporter(live=False), measurements=MeasurementPolicy(**policy))
    res = runner.run(["all"], list(force))
    return {s.name: (s.status, s.reasons) for s in res.stages}


def status(root, overrides=()):
    p = load_pipeline(root / "pipeline.toml", list(overrides))
    return {s.name: s for s in Runner(p, reporter=Reporter(live=False)).status()}


def manifest(root):
    return json.loads((root / "data" / "bench_toy" / "wb.lock.json").read_text())["stages"]


def test_a_measurement_is_kept_until_remeasure_even_when_code_or_params_change(toy):
    root, mod = toy
    first = run(root, yes=True)
    assert [first[s][0] for s in ("measure", "trial", "derive")] == ["ran"] * 3
    m1 = manifest(root)["measure"]["measurement"]
    assert len(m1["id"]) == 12 and m1["measured_at"] == "2026-01-01T00:00:00Z"
    again = run(root)  # nothing asked: nothing drives the bench, everything cached
    assert again["measure"] == ("cached", [f"measured at {m1['measured_at']} ({m1['id']}), kept"])
    assert again["trial"] == ("cached", []) and again["derive"] == ("cached", [])
    st = status(root)["measure"]
    assert st.fresh and st.note.startswith("measured at 2026-01-01T00:00:00Z")
    # the stage's code and its parameters change: the measurement is still kept, and says so
    with open(root / f"{mod}.py", "a") as f:
        f.write("# edited\n")
    changed = run(root, overrides=["measure.n=2"])
    status_, (note,) = changed["measure"]
    assert status_ == "cached" and note.startswith(f"measured at {m1['measured_at']}")
    assert f"code changed: {mod}" in note and "params changed: n" in note
    forced = run(root, overrides=["measure.n=2"], force=["measure"])
    assert forced["measure"][0] == "cached"
    assert "--force does not re-measure" in forced["measure"][1][0]
    assert manifest(root)["measure"]["measurement"] == m1
    # --remeasure takes a new one; the readers then follow its new hash
    new = run(root, remeasure=frozenset({"measure"}), yes=True)
    assert new["measure"] == ("ran", ["--remeasure: new measurement on bench.toml"])
    assert new["derive"] == ("ran", ["input changed: record"])
    assert manifest(root)["measure"]["measurement"]["id"] != m1["id"]


def test_force_re_takes_a_measurement_whose_artifact_is_gone(toy):
    """--force keeps an intact measurement, but one whose artifact was deleted is taken
    again (else the readers would meet a missing file)."""
    root, _ = toy
    run(root, yes=True)
    m1 = manifest(root)["measure"]["measurement"]
    next((root / "data" / "bench_toy" / "measure").glob("*.parquet")).unlink()
    forced = run(root, force=["measure"], yes=True)
    assert forced["measure"][0] == "ran" and "forced" in forced["measure"][1]
    assert manifest(root)["measure"]["measurement"]["id"] != m1["id"]


def test_a_bench_run_is_stale_but_kept_until_asked(toy):
    root, _ = toy
    run(root, yes=True)
    st = status(root, ["trial.gain=3"])["trial"]
    assert not st.fresh and st.reasons[0] == "params changed: gain"
    assert "runs again only with --yes or --remeasure trial" in st.reasons[-1]
    kept = run(root, overrides=["trial.gain=3"])  # not asked (no --yes, nobody to prompt)
    assert kept["trial"][0] == "cached" and kept["trial"][1][0].startswith("stale, kept")
    asked = []
    declined = run(root, overrides=["trial.gain=3"], confirm=lambda q: asked.append(q) or False)
    assert declined["trial"][0] == "cached" and "run its trials on the bench" in asked[0]
    ran = run(root, overrides=["trial.gain=3"], confirm=lambda q: True)
    assert ran["trial"] == ("ran", ["params changed: gain"])
    assert run(root, overrides=["trial.gain=3"], remeasure=frozenset({"trial"}))["trial"][0] == (
        "ran"
    )


def test_never_built_bench_stages_refuse_to_run_unasked_and_remeasure_is_checked(toy):
    root, _ = toy
    with pytest.raises(ConfigError, match="^measure: drives the bench of bench.toml"):
        run(root)
    assert not (root / "data" / "bench_toy" / "measure").exists()
    with pytest.raises(ConfigError, match="--remeasure: stage 'derive' drives no bench"):
        run(root, remeasure=frozenset({"derive"}), yes=True)
    with pytest.raises(ConfigError, match="--remeasure: unknown stage 'nope'"):
        run(root, remeasure=frozenset({"nope"}), yes=True)


def test_a_bench_stage_is_never_fetched_from_a_cache_store(toy, tmp_path_factory):
    """A second checkout with the first one's store: what only computes is fetched, but the
    measurement is not taken from the store: that checkout must measure (and be asked)."""
    import shutil

    root, _ = toy
    run(root, yes=True)
    store = tmp_path_factory.mktemp("store")
    p = load_pipeline(root / "pipeline.toml", [])
    pushed = dict(Runner(p, reporter=Reporter(live=False)).push(str(store)))
    assert pushed["measure"] == "pushed"
    other = tmp_path_factory.mktemp("clone") / "proj"
    other.mkdir()
    for f in ("pyproject.toml", "bench.toml", "pipeline.toml"):
        shutil.copy(root / f, other / f)
    q = load_pipeline(other / "pipeline.toml", [])
    with pytest.raises(ConfigError, match="^measure: drives the bench of bench.toml"):
        Runner(q, reporter=Reporter(live=False), cache_from=[str(store)]).run(["all"])
    res = Runner(
        q,
        reporter=Reporter(live=False),
        cache_from=[str(store)],
        measurements=MeasurementPolicy(yes=True),
    ).run(["all"])
    assert res["measure"].status == "ran" and res["trial"].status == "ran"
    assert manifest(other)["measure"]["measurement"] != manifest(root)["measure"]["measurement"]
