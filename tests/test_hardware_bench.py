"""Trials and acquisition on a bench: the C reference server (hw/bench-server) on loopback.

Real processes only: the server (its simulated plant, bounded by ``--duration``), a client
process that receives a real SIGINT, and the real ``wb pipeline`` on a short configuration.
Trials are sub-second at 0.5 ms; the server's watchdog is long (1 s) because this machine is
shared and a client paced in Python misses ticks under load (README, "Running on a real
bench": what is and is not real time).
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from net_servers import SERVER_KINDS, serve
from pipeline_toy.project import run_wb

from workbench.pipeline import read_artifact
from workbench.rigs import load_rig_spec
from workbench.rigs.guarded import BenchAbort

ROOT = Path(__file__).resolve().parents[1]
BENCH_FILE = ROOT / "hw" / "bench-network.toml"
WATCHDOG = 2000  # 1 s at 0.5 ms, below the 10 s session timeout


@pytest.fixture
def c_bench(tmp_path):
    """The C server on a free UDP port, its event log in a file."""
    log = tmp_path / "bench-events.log"
    served = serve("c", watchdog=WATCHDOG, duration=120, extra=("--log", str(log)))
    try:
        yield served, log
    finally:
        served.stop()


def events(log: Path) -> list[str]:
    return [line.split(" rig-server: ", 1)[1] for line in log.read_text().splitlines()]


def test_a_bench_announcing_other_limits_is_refused_before_anything_moves(tmp_path):
    log = tmp_path / "events.log"
    served = serve("c", watchdog=WATCHDOG, duration=60, extra=("--slew", "1000", "--log", str(log)))
    try:
        spec = load_rig_spec(BENCH_FILE, {"port": served.port})
        with pytest.raises(ValueError) as err:
            spec.build()
    finally:
        served.stop()
    msg = str(err.value)
    assert "slew_V_per_s 1000 (bench) != 0 (file)" in msg and "refused before anything" in msg
    assert len(msg.splitlines()) == 1
    seen = events(log)
    assert any(e.startswith("session open") for e in seen)
    assert not any(e.startswith(("clock start", "safe:")) for e in seen)  # no STEP, no RESET


def test_a_command_outside_the_limits_is_not_sent(c_bench):
    served, log = c_bench
    bench = load_rig_spec(BENCH_FILE, {"port": served.port}).build()
    try:
        bench.reset(0)
        bench.step(1.0)
        with pytest.raises(BenchAbort, match="limit violation: command 500 V outside"):
            bench.step(500.0)
        stats = bench.client.server_stats()
    finally:
        bench.close()
    assert stats["steps"] == 1  # the refused command never reached the server
    assert bench.clamps == 0
    assert bench.abort_reason.startswith("limit violation")


CLIENT = """
import sys
from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import bench_loop_checks, run_cases_on_bench
from workbench.ident.arx import ARXModel
from workbench.reference.catalogue import variant
from workbench.rigs import load_rig_spec

spec = load_rig_spec(sys.argv[1], {"port": int(sys.argv[2]), "safe_settle_s": 0.0})
case = CampaignCase("pi", "yd1", variant=variant("pi"), duration_s=20.0, rig=spec)
checks = bench_loop_checks([case], ARXModel.table_3_1(a2_sign=-1), "table_3_1")
((trace, row),) = run_cases_on_bench([case], spec, checks, log=lambda s: print(s, flush=True))
print("RESULT", row["status"], "|", row["reason"], "|", len(trace), flush=True)
"""


@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_sigint_mid_trial_sends_safe_applied_on_the_next_tick_and_no_step_follows(kind, tmp_path):
    """Both servers (``wb rig serve`` and hw/bench-server) apply SAFE on the tick after it
    arrives (hw/README.md, "Watchdog and safe voltage"), and the log shows it."""
    log = tmp_path / "bench-events.log"
    served = serve(kind, watchdog=WATCHDOG, duration=120, extra=("--log", str(log)))
    client = subprocess.Popen(
        [sys.executable, "-c", CLIENT, str(BENCH_FILE), str(served.port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and client.poll() is None:  # wait for the trial
            if log.exists() and any(e.startswith("clock start") for e in events(log)):
                break
            time.sleep(0.05)
        time.sleep(0.3)  # mid-trial: 600 periods in
        assert client.poll() is None, client.communicate()
        client.send_signal(signal.SIGINT)
        out, err = client.communicate(timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
        served.stop()
    assert client.returncode == 0, err
    result = next(line for line in out.splitlines() if line.startswith("RESULT"))
    status, reason, n = (x.strip() for x in result[len("RESULT") :].split("|"))
    assert status == "aborted" and reason == "interrupted (SIGINT)"
    assert 0 < int(n) < 40000  # stopped mid-trial
    seen = events(log)
    starts = [i for i, e in enumerate(seen) if e.startswith("clock start")]
    safe = [
        (
            i,
            re.match(
                r"safe: SAFE seq \d+ arrived after tick (\d+), applied at tick (\d+).*steps (\d+)",
                e,
            ),
        )
        for i, e in enumerate(seen)
    ]
    applied = [(i, m) for i, m in safe if m]
    assert len(starts) == 1 and applied, seen
    i_safe, m = applied[0]
    arrived, at, steps = (int(g) for g in m.groups())
    assert at == arrived + 1  # applied at the tick after it arrived
    assert starts[0] < i_safe and not [i for i in starts if i > i_safe]  # no STEP after SAFE
    final = json.loads(next(e for e in seen if e.startswith("stop:"))[len("stop:") :])
    assert final["steps"] == steps  # the server applied no STEP after SAFE
    assert steps == int(n)  # every trace row is a STEP the server applied before SAFE


SHORT = [
    "--set", "acquire.pi_duration_s=0.6", "--set", "acquire.arx_duration_s=0.6",
    "--set", "acquire.lag_duration_s=1.0",
    "--set", "learning.references=[yd1]", "--set", "learning.iterations=1",
    "--set", "trials.controllers=[pi,feedforward]", "--set", "trials.references=[yd1]",
    "--set", "trials.extra=[]", "--set", "trials.duration_s=0.6",
    "--set", "metrics.steady_state_start_s=0.3",
]  # fmt: skip


def test_the_pipeline_on_the_bench_measures_once_and_runs_trials_within_the_limits(
    c_bench, tmp_path
):
    served, log = c_bench
    proj = tmp_path / "proj"
    (proj / "pipelines").mkdir(parents=True)
    (proj / "hw").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", proj / "pipelines" / "thesis.toml")
    text = BENCH_FILE.read_text().replace("port = 47110", f"port = {served.port}")
    (proj / "hw" / "bench-network.toml").write_text(text)
    shutil.copy(ROOT / "hw" / "pft1110-sim.toml", proj / "hw" / "pft1110-sim.toml")
    (proj / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    on_bench = ["--set", "acquire.rig=hw/bench-network.toml"]
    on_bench += ["--set", "trials.rig=hw/bench-network.toml", *SHORT]
    refused = run_wb(proj, "pipeline", "metrics", *on_bench, timeout=300)
    assert refused.returncode == 2 and "nothing moved: run with --yes" in refused.stderr
    first = run_wb(proj, "pipeline", "metrics", *on_bench, "--yes", timeout=600)
    assert first.returncode == 0, first.stdout + first.stderr
    assert "trials    ran" in first.stdout and "server clamps 0" in first.stdout
    data = proj / "data" / "thesis"
    lock = json.loads((data / "wb.lock.json").read_text())["stages"]
    m1 = lock["acquire"]["measurement"]
    run = read_artifact(data / "acquire" / "arx_ident_run.parquet")
    meta = run.attrs["workbench"]["meta"]
    assert meta["measurement"]["id"] == m1["id"] and meta["measurement"]["deterministic"] is False
    assert meta["rig"]["hello"]["description"]["rig"] == "bench-server"  # the HELLO reply
    status = read_artifact(data / "trials" / "trial_status.parquet")
    assert list(status["status"]) == ["ok", "ok"] and (status["bench_clamps"] == 0).all()
    assert (status["bench_ticks"] > status["n_steps"]).all()
    traces = read_artifact(data / "trials" / "traces.parquet")
    assert traces["u_V"].between(-30.0, 120.0).all() and not traces["clipped"].any()
    t61 = read_artifact(data / "metrics" / "table_6_1.parquet")
    assert "deadline_flag" in t61.columns
    metrics = read_artifact(data / "metrics" / "case_metrics.parquet")
    assert metrics["bench_miss_fraction"].between(0, 1).all()
    again = run_wb(proj, "pipeline", "metrics", *on_bench, "--yes", timeout=300)
    assert again.returncode == 0 and " ran (" not in again.stdout, again.stdout
    assert f"measured at {m1['measured_at']} ({m1['id']}), kept" in again.stdout
    st = run_wb(proj, "status", *on_bench, timeout=120)
    assert f"acquire   measured at {m1['measured_at']} ({m1['id']}), kept" in st.stdout
    new = run_wb(proj, "pipeline", "acquire", *on_bench, "--remeasure", "acquire", timeout=300)
    assert new.returncode == 0 and "ran (--remeasure: new measurement" in new.stdout
    m2 = json.loads((data / "wb.lock.json").read_text())["stages"]["acquire"]["measurement"]
    assert m2["id"] != m1["id"]
    st = run_wb(proj, "status", *on_bench, timeout=120)
    assert "trials    stale" in st.stdout and "--remeasure trials" in st.stdout
