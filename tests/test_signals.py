"""Excitations (§2.2, §3.2), references y_d1..y_d4 (§2.4) and general test signals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.signals import (
    DEFAULT_EXCITATION_DURATION_S,
    Signal,
    arx_identification_excitation,
    chirp,
    multisine,
    pi_identification_excitation,
    reference,
    reference_amplitude_um,
    step,
    triangle,
)


def test_signal_dataclass():
    s = Signal("u", [0.0, 0.5, 1.0], [1.0, 2.0, 3.0], "V")
    assert s.dt_s == 0.5 and len(s) == 3 and s.label == "u"
    df = s.to_frame()
    assert list(df.columns) == ["t_s", "u_V"]
    np.testing.assert_array_equal(df["u_V"], [1.0, 2.0, 3.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.unit = "mV"  # type: ignore[misc]
    with pytest.raises(ValueError):  # arrays are read-only
        s.values[0] = 5.0
    for kwargs, arg in [
        (dict(name="u", t_s=[0.0, 1.0], values=[1.0], unit="V"), "values"),
        (dict(name="u", t_s=[0.0, 0.0], values=[1.0, 2.0], unit="V"), "t_s"),
        (dict(name="u", t_s=[0.0, np.nan], values=[1.0, 2.0], unit="V"), "t_s"),
        (dict(name="u", t_s=[0.0, 1.0], values=[1.0, np.inf], unit="V"), "values"),
        (dict(name="", t_s=[0.0], values=[1.0], unit="V"), "name"),
        (dict(name="u", t_s=[0.0], values=[1.0], unit=""), "unit"),
    ]:
        with pytest.raises(ValueError, match=rf"^{arg}:"):
            Signal(**kwargs)


def test_pi_identification_excitation_formula():
    """§2.2: u(k) = 20 (-0.06 k 0.001 + 1.1) sin(2 pi k 0.001 + 3 pi/2) + 1.1, dt = 1 ms."""
    s = pi_identification_excitation()
    assert s.unit == "V" and s.to_frame().columns[1] == "u_V"
    assert s.dt_s == pytest.approx(0.001, rel=1e-12)
    assert len(s) == round(DEFAULT_EXCITATION_DURATION_S / 0.001) == 15000
    for k in (0, 250, 1234, 14999):
        expected = 20 * (-0.06 * k * 0.001 + 1.1) * np.sin(2 * np.pi * k * 0.001 + 3 * np.pi / 2)
        assert s.values[k] == pytest.approx(expected + 1.1, abs=1e-12)
    assert s.values[0] == pytest.approx(-22.0 + 1.1, abs=1e-12)  # starts at the minimum
    # decaying envelope keeps minor loops: late peaks much smaller than early ones
    assert np.abs(s.values[-1000:] - 1.1).max() < 0.25 * np.abs(s.values[:1000] - 1.1).max()


def test_arx_identification_excitation():
    """§3.2: same formula at dt = 0.5 ms."""
    s = arx_identification_excitation(duration_s=2.0)
    assert len(s) == 4000 and s.dt_s == pytest.approx(0.0005, rel=1e-12)
    k = np.arange(4000)
    expected = 20 * (-0.06 * k * 0.0005 + 1.1) * np.sin(2 * np.pi * k * 0.0005 + 1.5 * np.pi)
    np.testing.assert_allclose(s.values, expected + 1.1, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("name", "fn"),
    [
        ("yd1", lambda t: 10 * np.sin(2 * np.pi * 1 * t)),
        ("yd2", lambda t: 10 * np.sin(2 * np.pi * 10 * t)),
        ("yd3", lambda t: 10 * np.sin(2 * np.pi * 30 * t)),
        ("yd4", lambda t: 7 * np.sin(2 * np.pi * 5 * t) + 3 * np.cos(2 * np.pi * 0.5 * t)),
    ],
)
def test_references_section_2_4(name, fn):
    s = reference(name)
    assert len(s) == 20000 and s.dt_s == pytest.approx(0.0005, rel=1e-12)
    assert s.label == name and list(s.to_frame().columns) == ["t_s", "yd_um"]
    t = 0.0005 * np.arange(20000)
    np.testing.assert_allclose(s.t_s, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.values, fn(t), rtol=0, atol=1e-12)
    amp = reference_amplitude_um(name)
    assert amp == 10.0
    assert np.abs(s.values).max() <= amp + 1e-12


def test_reference_names_and_yd4_peak():
    from workbench.reference.catalogue import REFERENCES

    assert tuple(REFERENCES) == ("yd1", "yd2", "yd3", "yd4")  # reference() accepts these names
    yd4 = reference("yd4", dt_s=0.0005, duration_s=2.0).values
    assert 9.9 < np.abs(yd4).max() <= 10.0
    with pytest.raises(ValueError, match=r"^name:"):
        reference("yd5")
    with pytest.raises(ValueError, match=r"^name:"):
        reference_amplitude_um("sine")


@pytest.mark.parametrize(
    ("call", "arg"),
    [
        (lambda: reference("yd1", dt_s=0.0), "dt_s"),
        (lambda: reference("yd1", dt_s=-1e-3), "dt_s"),
        (lambda: reference("yd1", duration_s=0.0), "duration_s"),
        (lambda: reference("yd1", duration_s=np.nan), "duration_s"),
        (lambda: reference("yd1", dt_s=0.01, duration_s=0.001), "duration_s"),
        (lambda: pi_identification_excitation(dt_s=0.0), "dt_s"),
        (lambda: arx_identification_excitation(duration_s=-1.0), "duration_s"),
        (lambda: multisine([1.0], [1.0, 2.0], dt_s=0.001, duration_s=1), "amplitudes"),
        (lambda: multisine([600.0], [1.0], dt_s=0.001, duration_s=1), "frequencies_hz"),
        (lambda: multisine([1.0], [1.0], [0.0, 1.0], dt_s=0.001, duration_s=1), "phases_rad"),
        (lambda: chirp(1, 600, 1, dt_s=0.001, duration_s=1), "f1_hz"),
        (lambda: chirp(-1, 10, 1, dt_s=0.001, duration_s=1), "f0_hz"),
        (lambda: chirp(1, 10, 1, dt_s=0.001, duration_s=1, method="cubic"), "method"),
        (lambda: triangle(0.0, 1.0, dt_s=0.001, duration_s=1), "frequency_hz"),
        (lambda: step(1.0, dt_s=0.001, duration_s=1, t_step_s=-1), "t_step_s"),
        (lambda: step(np.nan, dt_s=0.001, duration_s=1), "amplitude"),
    ],
)
def test_bad_arguments_name_the_argument(call, arg):
    with pytest.raises(ValueError, match=rf"^{arg}:"):
        call()


def test_multisine():
    s = multisine([1.0, 5.0], [2.0, 0.5], [0.0, np.pi / 2], dt_s=0.001, duration_s=2.0, offset=1)
    t = 0.001 * np.arange(2000)
    expected = 1 + 2 * np.sin(2 * np.pi * t) + 0.5 * np.sin(2 * np.pi * 5 * t + np.pi / 2)
    np.testing.assert_allclose(s.values, expected, rtol=0, atol=1e-12)
    assert s.unit == "V" and s.name == "u"
    y = multisine([2.0], [1.0], dt_s=0.001, duration_s=1.0, name="yd", unit="um")
    assert list(y.to_frame().columns) == ["t_s", "yd_um"]


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_instantaneous_frequency(method):
    """The sweep starts at f0 and ends at f1: count zero crossings near both ends."""
    f0, f1 = 2.0, 40.0
    s = chirp(f0, f1, 1.5, dt_s=0.0001, duration_s=4.0, method=method)
    v = s.values
    assert np.abs(v).max() <= 1.5 + 1e-12 and v[0] == 0.0

    def local_freq(seg):
        crossings = np.count_nonzero(np.diff(np.signbit(seg)))
        return crossings / 2 / (seg.size * 0.0001)

    assert local_freq(v[:5000]) < local_freq(v[-5000:])
    assert local_freq(v[-2000:]) == pytest.approx(f1, rel=0.15)


def test_triangle():
    s = triangle(2.0, 3.0, dt_s=0.0125, duration_s=1.0, offset=1.0)
    v = s.values - 1.0
    # period 0.5 s = 40 samples; 0 at t = 0 rising, +3 at 0.125 s, -3 at 0.375 s
    assert v[0] == pytest.approx(0.0, abs=1e-12)
    assert v[10] == pytest.approx(3.0, abs=1e-12) and v[30] == pytest.approx(-3.0, abs=1e-12)
    assert np.allclose(np.diff(v[:10]), 0.3, atol=1e-12)  # linear ramp 3 V per 10 samples
    np.testing.assert_allclose(v[40:], v[:40], atol=1e-12)


def test_step():
    s = step(2.5, dt_s=0.1, duration_s=1.0, t_step_s=0.3, initial=-1.0)
    np.testing.assert_array_equal(s.values, [-1, -1, -1, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5])
    assert len(s) == 10 and s.t_s[-1] == pytest.approx(0.9)
