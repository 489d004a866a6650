"""The shipped thesis tables load through importlib.resources and hold the printed values."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.reference import TABLE_2_1_A, TABLE_2_2_A_HAT, TABLE_NAMES, load_table


@pytest.mark.parametrize("name", TABLE_NAMES)
def test_every_table_loads(name):
    df = load_table(name)
    assert len(df) > 0
    assert df.attrs["source"] == f"{name}.csv"
    assert load_table(name + ".csv").equals(df)


def test_table_2_1_values():
    """Table 2.1: r_i = i, 16 weights, A = 0.5 (printed in the table's last column)."""
    df = load_table("table_2_1_pi_model")
    assert list(df.columns) == ["i", "threshold_r", "weight_mu"]
    np.testing.assert_array_equal(df["threshold_r"], np.arange(1, 17))
    assert df["weight_mu"].iloc[0] == 0.3209 and df["weight_mu"].iloc[11] == 0.5591
    assert df["weight_mu"].sum() == pytest.approx(1.1187, abs=1e-9)  # summed by hand
    assert TABLE_2_1_A == 0.5


def test_table_2_2_values_as_printed():
    df = load_table("table_2_2_inverse_pi_as_printed")
    assert len(df) == 16
    assert df["threshold_r_hat"].iloc[1] == 1.0011  # ERRATA 1: (2.2) gives 1.3209
    assert df["weight_mu_hat"].iloc[0] == 0.4762  # ERRATA 1: (2.4) gives -0.7818
    assert (df["weight_mu_hat"] > 0).all()  # printed without the minus sign of (2.4)
    assert TABLE_2_2_A_HAT == 1 / TABLE_2_1_A  # Eq. (2.3)


def test_other_tables_spot_values():
    arx = load_table("table_3_1_arx").set_index("parameter")["value"]
    assert arx["a2"] == 0.01666 and arx["b1"] == 0.02623  # as printed (ERRATA 2)
    t51 = load_table("table_5_1_mrac_settings")
    assert t51["sampling_time_s_as_printed"].tolist() == [0.0005, 0.0005, 0.005, 0.005]
    t61 = load_table("table_6_1_max_error_percent").set_index("controller")
    assert t61.loc["mpc", "yd3_30Hz"] == 18  # ERRATA 9: text says 8


def test_unknown_table():
    with pytest.raises(ValueError, match=r"^name:"):
        load_table("table_9_9")
    with pytest.raises(ValueError, match=r"^name:"):
        load_table(3)  # type: ignore[arg-type]
