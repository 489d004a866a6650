"""The one rig loader (workbench.rigs.load_rig): a missing file is an error on every path."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.rigs import load_rig, load_rig_spec
from workbench.rigs.sim import DEFAULT_RIG_FILE, SimulatedBench, params_from_toml

ROOT = Path(__file__).resolve().parents[1]


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="^rig: no rig file missing.toml$"):
        load_rig("missing.toml", root=tmp_path)
    with pytest.raises(FileNotFoundError, match="^rig: no rig file"):
        load_rig(tmp_path / "missing.toml")
    with pytest.raises(FileNotFoundError):
        SimulatedBench.from_toml(tmp_path / "missing.toml")


def test_spec_is_frozen_picklable_and_records_the_path_relative_to_the_root():
    spec = load_rig_spec("hw/pft1110-sim.toml", {"sensor_noise_um": 0.0}, root=ROOT)
    assert spec.kind == "simulated" and spec.source == "hw/pft1110-sim.toml"
    assert spec.params == params_from_toml(DEFAULT_RIG_FILE).replace(sensor_noise_um=0.0)
    assert pickle.loads(pickle.dumps(spec)) == spec
    rig = spec.build()
    assert rig.describe()["source"] == "hw/pft1110-sim.toml"
    assert rig.params.sensor_noise_um == 0.0


def test_bad_kind_and_bad_overrides_are_one_line_errors(tmp_path):
    text = DEFAULT_RIG_FILE.read_text(encoding="utf-8")
    # a simulated bench's sections in a network rig file are refused by name
    for kind, message in (("network", r"unknown section \[rig\]"), ("quantum", "kind must be")):
        f = tmp_path / f"{kind}.toml"
        f.write_text(f'kind = "{kind}"\n' + text, encoding="utf-8")
        with pytest.raises(ValueError, match=message):
            load_rig(f)
    f = tmp_path / "sim.toml"
    f.write_text('kind = "simulated"\n' + text, encoding="utf-8")
    assert load_rig(f).params == params_from_toml(DEFAULT_RIG_FILE)
    with pytest.raises(ValueError, match="^rig overrides: unknown BenchParams field"):
        load_rig(f, {"warp_factor": 9})


def test_wb_acquire_with_a_missing_rig_fails_with_one_line(tmp_path):
    out = tmp_path / "run.parquet"
    r = CliRunner().invoke(
        main,
        ["acquire", "--rig", str(tmp_path / "missing.toml"), "--signal", "pi", "--out", str(out)],
    )
    assert r.exit_code != 0 and not out.exists()
    assert "no rig file" in r.output and len(r.output.strip().splitlines()) == 1


def test_pipeline_with_a_missing_rig_fails(tmp_path):
    (tmp_path / "pipelines").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", tmp_path / "pipelines" / "thesis.toml")
    (tmp_path / "hw").mkdir()
    shutil.copy(DEFAULT_RIG_FILE, tmp_path / "hw" / "pft1110-sim.toml")
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    cfg = ["--config", str(tmp_path / "pipelines" / "thesis.toml")]
    r = CliRunner().invoke(main, ["pipeline", *cfg, "trials", "--set", "trials.rig=missing.toml"])
    assert r.exit_code != 0
    assert "missing.toml" in r.output
    assert not (tmp_path / "data" / "thesis" / "trials").exists()


def test_a_network_rig_file_is_read_into_a_picklable_spec_with_its_bench(tmp_path):
    spec = load_rig_spec("hw/bench-network.toml", {"port": 47111}, root=ROOT)
    assert spec.kind == "network" and spec.is_hardware and spec.source == "hw/bench-network.toml"
    assert spec.bench.address == "udp://127.0.0.1:47111"
    assert spec.bench.limits.offset_V == 30.0 and spec.bench.dt_s == 0.0005
    assert spec.bench.safe_settle_s == 0.2 and spec.bench.deadline_flag_fraction == 0.05
    assert pickle.loads(pickle.dumps(spec)) == spec
    assert not load_rig_spec("hw/pft1110-sim.toml", root=ROOT).is_hardware


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("port = 47110", "port = 47110\nspeed = 9"), r"unknown key bench.speed"),
        (('description = "PFT', 'name = "PFT'), r"unknown key bench.name"),
        (('host = "127.0.0.1"', 'host = "10.0.0.5"'), r"127.0.0.1 only"),
        (("deadline_flag_fraction = 0.05", "deadline_flag_fraction = 2"), r"in \[0, 1\]"),
        (("v_max_V = 150.0", "v_max_V = -1.0"), r"v_min_V: must be below v_max_V"),
    ],
)
def test_a_bad_network_rig_file_is_one_line_naming_the_file(tmp_path, edit, message):
    text = (ROOT / "hw" / "bench-network.toml").read_text(encoding="utf-8")
    assert edit[0] in text
    f = tmp_path / "bench.toml"
    f.write_text(text.replace(edit[0], edit[1], 1), encoding="utf-8")
    with pytest.raises(ValueError, match=message) as err:
        load_rig_spec(f)
    assert str(f.as_posix()) in str(err.value) and len(str(err.value).splitlines()) == 1
    with pytest.raises(ValueError, match="unknown network rig key"):
        load_rig_spec(ROOT / "hw" / "bench-network.toml", {"sensor_noise_um": 0.0})


def test_wb_rig_serve_refuses_a_network_rig_file_in_one_line():
    r = CliRunner().invoke(main, ["rig", "serve", "--rig", str(ROOT / "hw" / "bench-network.toml")])
    assert r.exit_code != 0
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "serves simulated rigs only" in lines[0]


def test_wb_acquire_on_a_network_rig_without_a_server_fails_with_one_line(tmp_path):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a port nobody serves
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = tmp_path / "bench.toml"
    text = (ROOT / "hw" / "bench-network.toml").read_text(encoding="utf-8")
    f.write_text(text.replace("port = 47110", f"port = {port}\ntimeout_s = 0.05"), "utf-8")
    out = tmp_path / "run.parquet"
    r = CliRunner().invoke(main, ["acquire", "--rig", str(f), "--signal", "arx", "--out", str(out)])
    assert r.exit_code != 0 and not out.exists()
    assert len(r.output.strip().splitlines()) == 1, r.output
