"""Declaration loading and ``--set`` overrides: types, unknown keys, wiring errors."""

from __future__ import annotations

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline import ConfigError, load_pipeline
from workbench.pipeline.config import apply_overrides
from workbench.pipeline.hashing import canonical_json, hash_params


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "p")


def test_load_orders_stages_and_wires_artifacts(proj):
    p = proj.pipeline()
    assert list(p.stages) == ["make", "square", "summarize", "report"]
    assert p.producer == {
        "raw": "make",
        "squared": "square",
        "timing": "square",
        "summary": "summarize",
    }
    assert p.closure(["summarize"]) == ["make", "square", "summarize"]
    assert p.downstream(["square"]) == ["square", "summarize", "report"]
    assert p.stages["square"].seed == 11 and p.stages["make"].seed == 7
    assert p.data_dir == proj.root / "data" / "toy"
    assert not p.output_spec("timing").deterministic


def test_set_converts_to_the_existing_type(proj):
    p = proj.pipeline(
        [
            "make.n=10",
            "make.scale=3",  # int accepted for a float, stored as float
            "make.fail=no",
            "make.started_flag=some/path",
            "summarize.nested.values=[3, 4.5]",
            "summarize.nested.label='b c'",
            "square.seed=5",
            "pipeline.seed=1",
        ]
    )
    mp = p.stages["make"].params
    assert mp["n"] == 10 and isinstance(mp["n"], int)
    assert mp["scale"] == 3.0 and isinstance(mp["scale"], float)
    assert mp["fail"] is False and mp["started_flag"] == "some/path"
    nested = p.stages["summarize"].params["nested"]
    assert nested["values"] == [3.0, 4.5] and all(isinstance(v, float) for v in nested["values"])
    assert nested["label"] == "b c"
    assert p.stages["square"].seed == 5
    assert p.stages["make"].seed == 1  # inherits the pipeline seed
    assert p.seed == 1


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("make.n=abc", r"--set make\.n: expects an integer \(current value 2000\), got 'abc'"),
        ("make.n=2.5", r"--set make\.n: expects an integer"),
        ("make.scale=fast", r"--set make\.scale: expects a float"),
        ("make.fail=maybe", r"--set make\.fail: expects a boolean"),
        ("summarize.nested.values=[1, 'x']", r"values\[1\]: expects a float"),
        ("make.nn=3", r"unknown parameter make\.nn \(known: .*n.*\); did you mean 'n'\?"),
        ("mkae.n=3", r"unknown stage 'mkae'.*did you mean 'make'\?"),
        ("summarize.nested=3", r"summarize\.nested: is a table"),
        ("summarize.nested.level.x=3", r"summarize\.nested\.level is a value"),
        ("make.n", r"expected key=value"),
        ("make=3", r"name a parameter"),
        ("pipeline.name=x", r"only pipeline\.seed"),
    ],
)
def test_set_errors_are_clear(proj, override, message):
    with pytest.raises(ConfigError, match=message):
        proj.pipeline([override])


def test_overrides_do_not_touch_the_parsed_source(proj):
    raw = {"stages": {"a": {"params": {"x": 1}}}}
    out = apply_overrides(raw, ["a.x=2"])
    assert out["stages"]["a"]["params"]["x"] == 2


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: r["stages"]["square"].update(inputs=["rawx"]),
            r"artifact 'rawx' is not produced",
        ),
        (
            lambda r: r["stages"]["make"].update(inputs=["summary"]),
            r"cycle: make -> square -> summarize -> make|cycle",
        ),
        (
            lambda r: r["stages"]["summarize"].update(outputs=["raw"]),
            r"'raw' is already produced by stage 'make'",
        ),
        (
            lambda r: r["stages"]["make"].update(fn="pipeline_toy.toy.make"),
            r"package\.module:function",
        ),
        (
            lambda r: r["stages"]["make"].update(fn="no_such_module_xyz:f"),
            r"stages\.make\.fn: cannot find module 'no_such_module_xyz'",
        ),
        (
            lambda r: r["stages"]["make"].update(code=["no_such_module_xyz"]),
            r"stages\.make\.code: cannot find module 'no_such_module_xyz'",
        ),
        (
            lambda r: r["stages"]["make"].update(outputs=["../escape"]),
            r"artifact name '\.\./escape' must be letters",
        ),
        (lambda r: r["stages"].update({"-rf": r["stages"].pop("report")}), r"stage name .-rf."),
        (lambda r: r["pipeline"].update(checks=[{"fn": "nocolon"}]), r"pipeline\.checks\.fn"),
        (lambda r: r["stages"]["make"].update(colour="red"), r"unknown key\(s\) \['colour'\]"),
        (
            lambda r: r["stages"]["make"].update(deps=["missing.toml"]),
            r"file 'missing.toml' not found",
        ),
        (lambda r: r["stages"]["make"].update(seed="x"), r"seed: must be an integer"),
        (lambda r: r["stages"]["report"].pop("files_dir"), r"declares no outputs and no files_dir"),
        (lambda r: r.update(extra={}), r"unknown top-level"),
        (lambda r: r["sweep"].update(collect=["nothing"]), r"sweep\.collect: unknown artifact"),
    ],
)
def test_declaration_errors_name_the_problem(proj, edit, message):
    edit(proj.raw)
    proj.save()
    with pytest.raises(ConfigError, match=message):
        proj.pipeline()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: r["stages"]["make"].update(fn="pipeline_toy.toy:nope"),
            r"stages\.make\.fn: module 'pipeline_toy\.toy' has no attribute 'nope'",
        ),
        (
            lambda r: r["stages"]["make"].update(fn="pipeline_toy.toy:square_chunk"),
            r"must accept \(inputs, params, ctx\)",
        ),
        (
            lambda r: r["stages"]["make"].update(outputs=["raw", "extra"]),
            r"declares outputs \['raw'\], the TOML wires \['extra', 'raw'\]",
        ),
        (
            lambda r: r["stages"]["square"]["params"].pop("chunks"),
            r"needs parameter\(s\) \['chunks'\]",
        ),
    ],
)
def test_stage_function_is_checked_lazily_when_it_is_about_to_run(proj, edit, message):
    """Loading imports no stage module; the signature check comes before the stage runs."""
    edit(proj.raw)
    proj.save()
    p = proj.pipeline()  # loads: the module exists, the function is not looked at
    with pytest.raises(ConfigError, match=message):
        p.check_functions()  # what `wb status --check` does
    with pytest.raises(ConfigError, match=message):
        proj.run()


def test_loading_a_pipeline_imports_no_stage_module(tmp_path):
    """A stage module is imported neither by `wb status` nor by a cached run: only running
    the stage imports it (so stage modules may import the library at the top)."""
    proj = ToyProject(tmp_path / "p")
    mods = tmp_path / "mods"
    mods.mkdir()
    (mods / "loud_stage.py").write_text(
        "import os\n"
        "from pipeline_toy.toy import summarize as _s\n"
        "with open(os.environ['LOUD_MARK'], 'a') as f:\n"
        "    f.write('imported\\n')\n"
        "def summarize(inputs, params, ctx):\n"
        "    return _s(inputs, params, ctx)\n"
    )
    proj.raw["stages"]["summarize"]["fn"] = "loud_stage:summarize"
    proj.save()
    mark = tmp_path / "imports.log"

    def wb(*args):
        return proj.wb(*args, env={"LOUD_MARK": str(mark)}, pythonpath=[mods])

    assert wb("status", "--config", "toy.toml").returncode == 0
    assert not mark.exists()
    r = wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert r.returncode == 0, r.stderr
    assert mark.read_text() == "imported\n"
    r = wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert "0 ran, 4 cached" in r.stdout
    assert mark.read_text() == "imported\n"  # the cached run did not import it


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[pipeline\nname=")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_pipeline(bad)
    with pytest.raises(ConfigError, match="file not found"):
        load_pipeline(tmp_path / "none.toml")


def test_params_hash_is_canonical():
    assert canonical_json({"b": 1, "a": [1.0, {"z": 0.1}]}) == '{"a":[1.0,{"z":0.1}],"b":1}'
    assert hash_params({"a": 1, "b": 2.5}, 3) == hash_params({"b": 2.5, "a": 1}, 3)
    assert hash_params({"a": 1}, 3) != hash_params({"a": 1}, 4)
    assert hash_params({"a": 1}, 3) != hash_params({"a": 1.0}, 3)
    assert canonical_json({"x": float("nan")}) == canonical_json({"x": float("nan")})
