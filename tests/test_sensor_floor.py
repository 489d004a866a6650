"""The sensor floor of each rig (workbench.learning.sensor_floor), against a bound derived from
the rig file's noise and quantisation (not a tuned number).

At the safe command after RESET (and a 5 s settle, the slowest creep time constant of the rig
files) the stack is at rest, so the reading is ``y = q round((x + n)/q)`` with ``n ~ N(0, σ²)``
(``sensor_noise_um``) and ``q`` the ADC step (``adc_lsb_um``). Over a 5 s window
(m = 10000 samples) the floor ``max |y - mean(y)|`` then lies in

    [3 σ - q,  5.5 σ + q]:

rounding moves each sample by at most q/2 and the mean by at most q/2; the largest of m
Gaussian samples is below 3σ with probability (1 - 0.0027)^m ≈ e^-27, and any exceeds 5.5σ
with probability below m · 3.8e-8 = 4e-4.
"""

from __future__ import annotations

import pytest

from workbench.learning import sensor_floor
from workbench.rigs.sim import SimulatedBench, params_from_toml


@pytest.mark.parametrize(
    "rig_file", ["hw/pft1110-sim.toml", "hw/pft1110-slow.toml", "hw/pft1110-fast.toml"]
)
@pytest.mark.parametrize("noise_scale", [1.0, 3.0])
def test_sensor_floor_is_noise_and_quantisation_only(rig_file, noise_scale):
    p = params_from_toml(rig_file)
    p = p.replace(sensor_noise_um=p.sensor_noise_um * noise_scale)
    sigma, q = p.sensor_noise_um, p.adc_lsb_um
    floor = sensor_floor(SimulatedBench(p), seed=0, settle_s=5.0, window_s=5.0)
    assert 3.0 * sigma - q <= floor <= 5.5 * sigma + q
    print(f"{rig_file} noise x {noise_scale}: floor {floor * 1e3:.2f} nm = {floor * 10:.4f} %")
