"""Code hashes from the import closure: an edit re-runs exactly the stages that can run it."""

from __future__ import annotations

import ast
import uuid
from pathlib import Path

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline import load_pipeline
from workbench.pipeline.cache import KeyBuilder
from workbench.pipeline.closure import (
    ImportClosure,
    ModuleFinder,
    ScanMemo,
    _Refs,
    module_ref_target,
    referenced_modules,
)
from workbench.pipeline.hashing import FileHashCache

ROOT = Path(__file__).resolve().parents[1]


def write_package(base: Path, name: str) -> Path:
    """A package whose stage reaches ``deeper`` only through an import inside a function."""
    pkg = base / name
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "stage.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "from pipeline_toy.toy import summarize as _toy_summarize\n"
        "if TYPE_CHECKING:\n"
        "    from .typing_only import Hint\n"
        "LATE = 'NAME.late:thing'\n"  # a registry entry: data, not an import
        "def _plugin():\n"
        "    import importlib\n"
        "    return importlib.import_module('NAME.plugin')\n".replace("NAME", name)
        + "def summarize(inputs, params, ctx):\n"
        "    from .deep import factor\n"
        "    out = _toy_summarize(inputs, {**params, 'gain': factor()}, ctx)\n"
        "    return out\n"
    )
    (pkg / "deep.py").write_text(
        "def factor():\n    from . import deeper\n    return deeper.FACTOR\n"
    )
    (pkg / "deeper.py").write_text("FACTOR = 1.0\n")
    (pkg / "late.py").write_text("def thing():\n    return 1\n")
    (pkg / "plugin.py").write_text("X = 1\n")
    (pkg / "typing_only.py").write_text("Hint = int\n")
    (pkg / "unrelated.py").write_text("X = 1\n")
    return pkg


@pytest.fixture
def proj(tmp_path, monkeypatch):
    name = f"clos_{uuid.uuid4().hex[:8]}"
    pkg = write_package(tmp_path / "src", name)
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    p = ToyProject(tmp_path / "proj")
    p.raw["stages"]["summarize"]["fn"] = f"{name}.stage:summarize"
    p.save()
    return p, pkg, name


def statuses(res):
    return {s.name: (s.status, s.reasons) for s in res.stages}


def test_editing_a_module_imported_inside_a_function_reruns_the_stage(proj):
    p, pkg, name = proj
    assert p.run()[0].ran == ["make", "square", "summarize", "report"]
    toml = p.config.read_bytes()
    (pkg / "deeper.py").write_text("FACTOR = 3.0\n")  # reached only via a function-level import
    res = p.run()[0]
    assert statuses(res)["summarize"] == ("ran", [f"code changed: {name}.deeper"])
    assert statuses(res)["report"] == ("ran", ["input changed: summary"])
    assert res.ran == ["summarize", "report"]
    assert p.config.read_bytes() == toml  # the declaration was not touched
    # a module imported by a literal name (importlib.import_module) counts too
    (pkg / "plugin.py").write_text("X = 2\n")
    assert statuses(p.run()[0])["summarize"] == ("ran", [f"code changed: {name}.plugin"])


def test_a_module_string_is_followed_as_a_stage_parameter_not_as_a_constant_in_code(proj):
    p, pkg, name = proj
    p.run()
    # the 'module:attribute' string in stage.py is data (a registry entry): editing the module
    # it names re-runs nothing
    (pkg / "late.py").write_text("def thing():\n    return 2\n")
    assert p.run()[0].ran == []
    # the same string as a stage parameter (a factory given with --set) is followed
    res = p.run(overrides=[f"summarize.nested.label={name}.late:thing"])[0]
    assert statuses(res)["summarize"] == (
        "ran",
        [f"code changed: {name}.late", "params changed: nested.label"],
    )
    (pkg / "late.py").write_text("def thing():\n    return 3\n")
    res = p.run(overrides=[f"summarize.nested.label={name}.late:thing"])[0]
    assert statuses(res)["summarize"] == ("ran", [f"code changed: {name}.late"])


def test_editing_an_unrelated_or_type_checking_only_module_reruns_nothing(proj):
    p, pkg, _ = proj
    p.run()
    (pkg / "unrelated.py").write_text("X = 2\n")
    (pkg / "typing_only.py").write_text("Hint = float\n")
    assert p.run()[0].ran == []
    assert all(s.fresh for s in p.status().values())


def test_status_names_the_edited_module_without_importing(proj):
    p, pkg, name = proj
    p.run()
    (pkg / "deep.py").write_text((pkg / "deep.py").read_text() + "# edited\n")
    st = p.status()
    assert st["summarize"].reasons == [f"code changed: {name}.deep"]
    assert st["report"].reasons == ["upstream will re-run: summarize"]
    assert st["make"].fresh and st["square"].fresh


def test_referenced_modules_covers_every_import_form():
    src = b"""
import a.b.c
from . import sib
from .. import up
from ..pkg2.mod import thing
from x.y import z as zz
def f():
    import inner_mod
    from .nested import deep
class C:
    def m(self):
        from meth.mod import k
if TYPE_CHECKING:
    import typing_only_mod
else:
    import runtime_mod
REF = "late.mod:factory"
BASE = "late.pkg"
PLAIN = "not a module"
def g():
    importlib.import_module("dyn.mod")
    return __import__("dyn2")
"""
    refs = set(referenced_modules(src, "top.pkg"))
    for want in (
        "a.b.c",
        "top.pkg",
        "top.pkg.sib",
        "top",
        "top.up",
        "top.pkg2.mod",
        "top.pkg2.mod.thing",
        "x.y",
        "x.y.z",
        "inner_mod",
        "top.pkg.nested",
        "top.pkg.nested.deep",
        "meth.mod",
        "runtime_mod",
        "dyn.mod",
        "dyn2",
    ):
        assert want in refs, want
    for data in ("typing_only_mod", "late.mod", "late.pkg"):  # string constants are data
        assert data not in refs, data


def _visited(src: bytes, package: str) -> list[str]:
    """What the full AST visitor collects (the scan for sources with import calls)."""
    refs = _Refs(package)
    refs.visit(ast.parse(src))
    return [*refs.names, *(m for b, n in refs.from_imports for m in (b, *(f"{b}.{x}" for x in n)))]


def test_the_statement_scan_finds_what_the_full_visit_finds():
    src = b"""
import a
try:
    import b
except ImportError:
    from . import c
else:
    import d
finally:
    import e
with open(x) as f:
    import g
for i in range(3):
    import h
while False:
    import k
match x:
    case 1:
        import m
@decorator(lambda: 0)
class C:
    if TYPE_CHECKING:
        import hidden
    elif OTHER:
        import n
    async def f(self):
        async with y:
            from ..p import q, r
"""
    assert b"import_module" not in src and b"__import__" not in src
    assert referenced_modules(src, "top.pkg") == _visited(src, "top.pkg")
    assert "hidden" not in _visited(src, "top.pkg")
    sources = sorted((ROOT / "workbench").rglob("*.py"))
    assert len(sources) > 100
    for path in sources:  # every real module, with or without import calls
        data = path.read_bytes()
        assert referenced_modules(data, "workbench.x") == _visited(data, "workbench.x"), path


def test_module_ref_strings():
    assert module_ref_target("workbench.campaign.variants") == "workbench.campaign.variants"
    assert module_ref_target("pkg.mod:build_pi") == "pkg.mod"
    assert module_ref_target("mod:f") == "mod"
    assert module_ref_target("plain") is None  # a bare word: too likely just a word
    assert module_ref_target("hw/pft1110-sim.toml") is None
    assert module_ref_target("rig.toml", require_colon=True) is None
    assert module_ref_target("pkg.mod:f", require_colon=True) == "pkg.mod"


def test_finder_imports_nothing(tmp_path, monkeypatch):
    name = f"noimp_{uuid.uuid4().hex[:8]}"
    pkg = tmp_path / name
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("raise RuntimeError('imported!')\n")
    (pkg / "sub" / "__init__.py").write_text("raise RuntimeError('imported!')\n")
    (pkg / "sub" / "leaf.py").write_text("from .. import sub\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    mods = ImportClosure().modules([f"{name}.sub.leaf"])
    assert list(mods) == [name, f"{name}.sub", f"{name}.sub.leaf"]
    assert ModuleFinder().find(f"{name}.missing") is None


def test_scan_memo_is_keyed_by_content(tmp_path, monkeypatch):
    name = f"memo_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text("import json\n")
    (tmp_path / f"{name}_dep.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    memo_path = tmp_path / "memo.json"
    memo = ScanMemo(memo_path)
    assert list(ImportClosure(memo=memo).modules([name])) == [name]
    memo.save()
    assert memo_path.is_file()
    # an edit adds an import: the memo (keyed by content) cannot answer from the old source
    (tmp_path / f"{name}.py").write_text(f"import json\nimport {name}_dep\n")
    again = ImportClosure(memo=ScanMemo(memo_path)).modules([name])
    assert list(again) == [name, f"{name}_dep"]
    memo_path.write_text("{not json")  # a damaged memo is ignored
    assert list(ImportClosure(memo=ScanMemo(memo_path)).modules([name])) == [name, f"{name}_dep"]


def test_syntax_error_in_an_imported_module_is_one_line(proj):
    from workbench.pipeline import ConfigError

    p, pkg, name = proj
    (pkg / "deeper.py").write_text("FACTOR = (\n")
    with pytest.raises(
        ConfigError, match=rf"stages\.summarize\.code: {name}\.deeper: cannot parse"
    ):
        p.run()


#: The module lists pipelines/thesis.toml kept by hand before the closure (commit 2200fdc had
#: to add workbench.campaign to the report's). The closure must cover all of them.
HAND_KEPT = {
    "acquire": ["workbench.rigs", "workbench.hysteresis", "workbench.signals"],
    "identify": ["workbench.ident", "workbench.hysteresis"],
    "invert": ["workbench.hysteresis"],
    "simulate": [
        "workbench.hysteresis",
        "workbench.controllers",
        "workbench.trials",
        "workbench.rigs.model_rig",
    ],
    "trials": [
        "workbench.campaign",
        "workbench.trials",
        "workbench.metrics",
        "workbench.controllers",
        "workbench.rigs",
        "workbench.hysteresis",
        "workbench.ident",
    ],  # (and workbench.stages.invert, which the trials stage no longer imports since d8ce35f)
    # metrics and report once needed workbench.campaign for main_campaign, which now lives in
    # the catalogue: they reach workbench.campaign no more (its builder strings are data)
    "metrics": ["workbench.metrics"],
    "report": [
        "workbench.report",
        "workbench.trace",
        "workbench.stages.claims",
        "workbench.controllers.mrac",
    ],
}


def test_thesis_closures_cover_the_lists_once_kept_by_hand():
    p = load_pipeline(ROOT / "pipelines" / "thesis.toml")
    keys = KeyBuilder(p.root, FileHashCache())
    finder = ModuleFinder()
    for stage, listed in HAND_KEPT.items():
        code = keys.code(p.stages[stage])
        assert "workbench.reference[data]" in code  # the data package stays declared
        for mod in listed:
            if finder.find(mod) is None:
                continue  # moved or split since; the rest still has to be covered
            assert mod in code, (stage, mod)
        assert not any(m.startswith("workbench.pipeline") for m in code), stage


def test_a_controller_is_in_the_code_of_the_stages_that_run_it_only():
    # the catalogue's "module:function" builders are strings every stage imports; a
    # controller edit must re-run the trials stage, not the identification stages
    p = load_pipeline(ROOT / "pipelines" / "thesis.toml")
    keys = KeyBuilder(p.root, FileHashCache())
    code = {name: keys.code(spec) for name, spec in p.stages.items()}
    for stage in ("acquire", "identify", "invert", "metrics"):
        assert not [m for m in code[stage] if m.startswith("workbench.controllers")], stage
    for ctrl in ("mrac", "mpc", "ampc", "pi", "feedforward", "zpetc", "repetitive"):
        assert f"workbench.controllers.{ctrl}" in code["trials"], ctrl
    assert "workbench.rigs.model_rig" in code["trials"]  # import_module("...") in the loader


def test_the_file_hash_memo_keeps_no_racy_entry(tmp_path, monkeypatch):
    """A file changed less than RACY_NS before the memo is saved is hashed again by the next
    command (a same-size rewrite within the timestamp tick would keep its stat key)."""
    import json

    from workbench.pipeline import hashing

    memo = tmp_path / "memo.json"
    f = tmp_path / "a.txt"
    f.write_text("one")
    cache = FileHashCache(memo)
    assert cache.get(f) == hashing.hash_file(f)
    cache.save()
    assert json.loads(memo.read_text()) == []  # just written: racy, not kept
    monkeypatch.setattr(hashing, "RACY_NS", -(10**12))  # as if saved long after the write
    cache.save()
    kept = json.loads(memo.read_text())
    assert len(kept) == 1 and kept[0][-1] == hashing.hash_file(f)
