"""Per-case caching of the trials stage (workbench.campaign.case_cache): a sweep of
``trials.mrac_gain_scale`` runs only the MRAC cases, and cached outputs equal a full run."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.campaign.case_cache import CaseCache, case_key
from workbench.code_closure import closure_files
from workbench.pipeline.context import StageContext
from workbench.pipeline.executors import LocalPoolExecutor
from workbench.rigs import load_rig_spec
from workbench.stages.trials import build_cases, trials

ROOT = Path(__file__).resolve().parents[1]
PARAMS = {
    "rig": "hw/pft1110-sim.toml",
    "sensor_noise_scale": 1.0,
    "controllers": ["pi", "ampc_np3", "mrac"],
    "references": ["yd1", "yd2"],
    "duration_s": 0.2,
    "seed": 0,
    "feedforward_inverse": "table_2_1",
    "mpc_model": "table_3_1",
    "mrac_gain_scale": 1.0,
    "extra": [{"controller": "pi", "reference": "yd1", "label": "x", "options": {"kp": 0.5}}],
}


@pytest.fixture(scope="module")
def pool():
    with LocalPoolExecutor(2) as ex:
        yield ex


def _ctx(tmp: Path, executor, cache: bool = True) -> StageContext:
    out = tmp / "staging"
    out.mkdir(parents=True, exist_ok=True)
    return StageContext(
        stage="trials",
        seed=0,
        executor=executor,
        output_dir=out,
        pipeline="test",
        root=ROOT,
        cache_dir=tmp / "trials" if cache else None,
    )


def _stored(tmp: Path) -> set[str]:
    return {p.name for p in (tmp / "trials" / "cases").glob("*.parquet")}


def _assert_same(a: dict, b: dict) -> None:
    for name in ("traces", "trial_status"):
        x, y = a[name], b[name]
        assert list(x.columns) == list(y.columns) and len(x) == len(y), name
        for col in x.columns:
            assert x[col].dtype == y[col].dtype, (name, col)
            if x[col].dtype.kind in "biuf":
                assert x[col].to_numpy().tobytes() == y[col].to_numpy().tobytes(), (name, col)
            else:
                assert x[col].tolist() == y[col].tolist(), (name, col)
        assert x.attrs == y.attrs, name
    assert list(a["compute_times"].columns) == list(b["compute_times"].columns)
    assert len(a["compute_times"]) == len(b["compute_times"])


def test_a_gain_sweep_runs_only_the_mrac_cases_and_assembles_the_same_outputs(tmp_path, pool):
    first = trials({}, PARAMS, _ctx(tmp_path, pool))
    stored = _stored(tmp_path)
    assert len(stored) == 7  # 3 variants x 2 references + 1 extra, all run once
    run_per_value = []
    for scale in (0.5, 1.0, 2.0):
        before = _stored(tmp_path)
        out = trials({}, PARAMS | {"mrac_gain_scale": scale}, _ctx(tmp_path, pool))
        new = _stored(tmp_path) - before
        run_per_value.append(len(new))
        full = trials({}, PARAMS | {"mrac_gain_scale": scale}, _ctx(tmp_path / "full", pool, False))
        _assert_same(out, full)
    assert run_per_value == [2, 0, 2]  # only mrac-yd1 and mrac-yd2, and 1.0 is the first run
    _assert_same(first, trials({}, PARAMS, _ctx(tmp_path, pool)))


def test_the_key_follows_what_a_case_depends_on():
    rig = load_rig_spec("hw/pft1110-sim.toml", root=ROOT)
    base = {c.case_id: case_key(c) for c in build_cases({}, PARAMS, rig)}
    scaled = {c.case_id: case_key(c) for c in build_cases({}, PARAMS | {"mrac_gain_scale": 2}, rig)}
    assert {i for i in base if base[i] != scaled[i]} == {"mrac-yd1", "mrac-yd2"}
    noisy_rig = load_rig_spec("hw/pft1110-sim.toml", {"sensor_noise_um": 0.002}, root=ROOT)
    noisy = {c.case_id: case_key(c) for c in build_cases({}, PARAMS, noisy_rig)}
    assert all(noisy[i] != base[i] for i in base)
    longer = {c.case_id: case_key(c) for c in build_cases({}, PARAMS | {"seed": 1}, rig)}
    assert all(longer[i] != base[i] for i in base)


def test_the_code_part_of_the_key_reaches_the_loop_and_the_controllers():
    names = dict(closure_files(("workbench.campaign.variants", "workbench.campaign.runner")))
    for m in (
        "workbench.controllers.mrac",
        "workbench.trials",
        "workbench.fused_loop",
        "workbench.rigs.truth",
        "workbench.hysteresis.play",
    ):
        assert m in names, m
    assert not any(n.startswith(("numpy", "pandas")) for n in names)


def test_an_unreadable_stored_case_is_a_miss(tmp_path):
    cache = CaseCache(tmp_path)
    (tmp_path / "abc.parquet").write_bytes(b"not parquet")
    assert cache.load("abc") is None and cache.load("absent") is None


def test_long_frame_is_the_concatenation_of_the_parts_with_nan_where_a_part_lacks_a_column():
    """``long_frame`` gives the frame ``pd.concat`` of the parts would (a missing float
    column NaN there, columns in order of first appearance), and refuses a missing integer
    column or a column whose dtype differs between parts, naming it."""
    import numpy as np
    import pandas as pd
    import pytest

    from workbench.stages.trials import long_frame

    parts = [
        {"k": np.arange(3), "y_um": np.array([0.1, 0.2, 0.3]), "est_a1": np.ones(3)},
        {"k": np.arange(2), "y_um": np.array([1.0, -0.0]), "est_alpha": np.full(2, 2.0)},
    ]
    got = long_frame({"case_id": ["a", "b"]}, parts)
    frames = [
        pd.DataFrame({"case_id": pd.Series([c] * len(p["k"]), dtype="str")} | p)
        for c, p in zip("ab", parts, strict=True)
    ]
    want = pd.concat(frames, ignore_index=True)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert list(got.columns) == ["case_id", "k", "y_um", "est_a1", "est_alpha"]
    with pytest.raises(ValueError, match="'n' .* missing from some cases"):
        long_frame({"case_id": ["a", "b"]}, [{"n": np.arange(2)}, {"x": np.zeros(2)}])
    with pytest.raises(ValueError, match="'x' has the dtypes"):
        long_frame({"case_id": ["a", "b"]}, [{"x": np.arange(2)}, {"x": np.zeros(2)}])
    with pytest.raises(ValueError, match="'y' has 1 rows in a 3-row case"):
        long_frame({"case_id": ["a"]}, [{"k": np.arange(3), "y": np.array([7.0])}])
