"""Acquisition of the §2.2/§3.2 excitations on the simulated bench, and the CLI command."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.pipeline.store import read_artifact
from workbench.rigs.acquire import acquire, hold_factor
from workbench.rigs.sim import DEFAULT_RIG_FILE, BenchParams, SimulatedBench
from workbench.signals import Signal, arx_identification_excitation, pi_identification_excitation


class _SteppedOnly:
    """A rig without the whole-sequence form (forces the per-step path of acquire)."""

    def __init__(self, bench):
        self._b = bench
        self.dt_s = bench.dt_s
        self.limits = bench.limits

    def reset(self, seed=None):
        return self._b.reset(seed)

    def step(self, u):
        return self._b.step(u)

    @property
    def last_step(self):
        return self._b.last_step

    def close(self):
        self._b.close()

    def describe(self):
        return self._b.describe()


def test_acquire_frame_columns_alignment_and_metadata():
    sig = pi_identification_excitation(duration_s=2.0)  # 1 ms on a 0.5 ms rig: hold 2
    df, meta = acquire(SimulatedBench(), sig, seed=3)
    assert list(df.columns) == ["t_s", "u_V", "v_abs_V", "y_um", "clipped"]
    assert len(df) == len(sig) and meta["hold"] == 2 and meta["seed"] == 3
    assert meta["rig"]["rig"] == "SimulatedBench"
    assert df["y_um"].iloc[0] == SimulatedBench().reset(3)  # y(0) is the reset reading
    np.testing.assert_allclose(df["v_abs_V"], df["u_V"] + 30.0, atol=150 / 65535)
    # the whole-sequence path and the per-step path give identical frames
    df2, _ = acquire(_SteppedOnly(SimulatedBench()), sig, seed=3)
    pd.testing.assert_frame_equal(df, df2, check_exact=True)


def test_hold_factor_refuses_non_multiples():
    assert hold_factor(0.001, 0.0005) == 2
    with pytest.raises(ValueError, match="^signal"):
        hold_factor(0.0007, 0.0005)


@pytest.mark.parametrize("bad", [0.0, -0.0005, float("nan")])
def test_hold_factor_refuses_bad_periods(bad):
    with pytest.raises(ValueError, match="^rig_dt_s:"):
        hold_factor(0.001, bad)
    with pytest.raises(ValueError, match="^signal_dt_s:"):
        hold_factor(bad, 0.0005)


def test_last_unapplied_row_is_what_the_limits_would_apply():
    """The last command is not applied; its v_abs_V/clipped are the limits' (range, slew, DAC)
    result held for m periods, i.e. what one more held command would have applied."""
    params = BenchParams().replace(limits={"slew_V_per_s": 2000.0})
    sig = pi_identification_excitation(duration_s=2.0)  # hold 2
    u = np.asarray(sig.values).copy()
    u[-1] = 200.0  # beyond the range and the slew limit
    sig = Signal(sig.name, sig.t_s, u, "V", sig.label)
    for rig in (SimulatedBench(params), _SteppedOnly(SimulatedBench(params))):
        df, _ = acquire(rig, sig, seed=3)
        ref = SimulatedBench(params)
        ref.reset(3)
        _, rec = ref.simulate(np.repeat(u, 2))
        assert df["v_abs_V"].dtype == np.float64
        assert df["v_abs_V"].iloc[-1] == rec.v_abs_V[-1]
        assert df["v_abs_V"].iloc[-1] < 150.0  # slew-limited, not the clip formula's 150 V
        assert bool(df["clipped"].iloc[-1]) == bool(rec.clipped[-2:].any()) is True


def test_acquire_refuses_non_voltage_signal():
    sig = Signal("yd", np.arange(10) * 5e-4, np.zeros(10), "um")
    with pytest.raises(ValueError, match="^signal"):
        acquire(SimulatedBench(), sig)


def test_pi_fit_on_rig_data_has_thesis_pattern_and_few_percent_error():
    """§2.2: fit the 16-threshold PI model (r = 1..16 V) to the rig's identification data.

    On hw/pft1110-slow.toml (8 % loop), where the fit shares Table 2.1's pattern; the derived
    default rig's 15 % loop spreads the weights (docs/acquisition.md)."""
    from workbench.ident.pi_fit import fit_pi

    slow = SimulatedBench.from_toml(DEFAULT_RIG_FILE.with_name("pft1110-slow.toml"))
    df, _ = acquire(slow, pi_identification_excitation(), seed=0)
    # acquire() reads y(k) before u(k) acts: y(k+1) answers u(k) (as the identify stage pairs
    # them).
    u, y_next = df["u_V"].to_numpy()[:-1], df["y_um"].to_numpy()[1:]
    fit = fit_pi(u, y_next, np.arange(1.0, 17.0))
    w = fit.weights
    total = fit.A + w.sum()
    # Table 2.1's pattern: the smallest threshold carries the largest weight, most weights
    # are (near) zero, thresholds >= 13 V carry almost nothing, total slope 1.62 µm/V.
    assert w[0] == w.max() and w[0] > w[1:].sum()
    assert np.sum(w < 0.01) >= 6
    assert w[12:].sum() < 0.05 * total
    assert 1.0 < total < 2.2
    assert 0.6 < fit.A + w[0] < 1.3  # Table 2.1: A + mu_1 = 0.82 µm/V
    # "a few %" of the output range (issue: calibration), RMS; the peak after the first
    # second (the start-up transient from rest) within 10 %.
    assert fit.rms_error_percent < 5.0
    assert 100 * np.abs(fit.residuals_um[1000:]).max() / np.ptp(y_next) < 10.0


def test_arx_ls_on_rig_data_is_stable_with_gain_near_thesis():
    """§3.2 / ERRATA 2-3: LS finds a stable model with DC gain in the 1.2 µm/V range.

    On hw/pft1110-slow.toml; on the derived default rig (τ = 0.013 ms) LS puts a pole just
    outside z = 1 (docs/acquisition.md)."""
    from workbench.ident.arx_fit import fit_arx_ls

    slow = SimulatedBench.from_toml(DEFAULT_RIG_FILE.with_name("pft1110-slow.toml"))
    df, _ = acquire(slow, arx_identification_excitation(), seed=0)
    fit = fit_arx_ls(df["u_V"].to_numpy(), df["y_um"].to_numpy())
    assert fit.model.is_stable
    assert 1.0 < fit.model.dc_gain < 1.6
    assert fit.validation.fit_percent > 70.0


def test_cli_acquire_writes_parquet_with_metadata(tmp_path):
    out = tmp_path / "arx.parquet"
    res = CliRunner().invoke(main, ["acquire", "--signal", "arx", "--out", str(out)])
    assert res.exit_code == 0, res.output
    df = read_artifact(out)
    assert len(df) == len(arx_identification_excitation())
    assert df.attrs["workbench"]["rig"]["name"] == "pft1110-sim"
    assert df.attrs["units"]["y_um"] == "um"
    assert b"workbench" in pq.read_schema(out).metadata
    assert not list(tmp_path.glob(".*tmp*"))


def test_cli_acquire_bad_rig_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rig]\nnot_a_key = { value = 1, unit = '-', source = 'x' }\n")
    out = tmp_path / "o.parquet"
    res = CliRunner().invoke(
        main, ["acquire", "--rig", str(bad), "--signal", "pi", "--out", str(out)]
    )
    assert res.exit_code != 0
    assert "unknown key" in res.output and "Traceback" not in res.output
    assert not out.exists()


def test_rig_file_dt_override_keeps_other_parameters():
    p = BenchParams().replace(dt_s=0.001)
    assert p.n_sub == 50 and p.substep_s == pytest.approx(2e-5)
