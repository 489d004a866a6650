"""The variants registry (workbench.campaign.variants, catalogue.variant) and the trials stage's
case building: workbench keys, external factories, [[external]] tables, user options."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from workbench.campaign import CampaignCase, run_case
from workbench.reference.catalogue import VARIANTS, Variant, variant
from workbench.rigs import load_rig_spec
from workbench.stages.trials import build_cases, resolve_variants

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = str(ROOT / "examples" / "lead_lag")
PARAMS = {
    "controllers": ["pi", "mrac"],
    "references": ["yd1"],
    "duration_s": 0.2,
    "seed": 0,
    "feedforward_inverse": "table_2_1",
    "mpc_model": "table_3_1",
    "mrac_gain_scale": 1.0,
    "options": {"mrac": {"a_m": 0.9}},
    "extra": [{"controller": "pi", "reference": "yd2", "label": "x", "options": {"kp": 0.5}}],
}


@pytest.fixture
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(EXAMPLE)
    yield
    sys.modules.pop("lead_lag", None)


def test_every_catalogue_variant_names_an_importable_builder():
    import importlib

    for v in VARIANTS.values():
        module, _, fn = v.build.partition(":")
        assert callable(getattr(importlib.import_module(module), fn)), v.key


def test_user_options_reach_their_variant_only_and_extras_add_theirs():
    rig = load_rig_spec("hw/pft1110-sim.toml", root=ROOT)
    cases = build_cases({}, PARAMS, rig)
    by_id = {c.case_id: c for c in cases}
    assert set(by_id) == {"pi-yd1", "mrac-yd1", "pi-yd2-x"}
    assert by_id["mrac-yd1"].options == {"a_m": 0.9}
    assert by_id["pi-yd1"].options == {} and by_id["pi-yd2-x"].options == {"kp": 0.5}
    trace, row = run_case(by_id["mrac-yd1"])
    assert row["status"] == "ok" and trace.attrs["controller_settings"]["a_m"] == 0.9


def test_external_table_gives_key_label_and_options(example_on_path):
    params = PARAMS | {
        "controllers": ["ll"],
        "external": [
            {
                "build": "lead_lag:LeadLag",
                "key": "ll",
                "label": "my lead-lag",
                "options": {"k_V_per_um": 0.25},
            }
        ],
        "extra": [],
    }
    (v,) = resolve_variants(params).values()
    assert (v.key, v.label, v.origin, v.options) == (
        "ll",
        "my lead-lag",
        "external",
        {"k_V_per_um": 0.25},
    )
    (case,) = build_cases({}, params, load_rig_spec("hw/pft1110-sim.toml", root=ROOT))
    trace, row = run_case(case)
    assert row["status"] == "ok" and trace.attrs["controller_settings"]["k_V_per_um"] == 0.25
    assert variant("ll", {"ll": v.to_dict()}) == v and Variant.from_dict(v.to_dict()) == v


def test_factory_attributes_describe_a_bare_spec(example_on_path):
    v = variant("lead_lag:LeadLag")
    assert (v.key, v.label, v.needs) == ("lead_lag", "lead-lag + integral (example)", ())
    with pytest.raises(ValueError, match="^controller: external variant key 'pi'"):
        from workbench.reference.catalogue import external_variant

        external_variant("lead_lag:LeadLag", key="pi")


def test_a_variant_that_needs_a_missing_artifact_is_refused():
    params = PARAMS | {"controllers": ["feedforward"], "feedforward_inverse": "identified"}
    with pytest.raises(ValueError, match="needs \\['pi_model'\\]"):
        build_cases({}, params, load_rig_spec("hw/pft1110-sim.toml", root=ROOT))


def test_a_fixed_option_cannot_be_changed():
    _, row = run_case(CampaignCase("ampc_np3", "yd1", duration_s=0.1, options={"n_p": 5}))
    assert row["status"] == "failed" and "n_p is fixed" in row["reason"]
