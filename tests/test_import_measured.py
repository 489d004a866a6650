"""Import of measured files through the real CLI: good forms accepted, bad files refused.

A refused file gives a non-zero exit, one error line naming the problem, no traceback and no
output file.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.pipeline.store import read_artifact
from workbench.rigs.importer import import_measured

N = 50
DT = 0.0005


def _frame(n=N):
    t = np.arange(n) * DT
    return pd.DataFrame({"t_s": t, "u_V": 5 * np.sin(40 * t), "y_um": 6 * np.sin(40 * t - 0.1)})


def _run(args):
    return CliRunner().invoke(main, ["acquire", *args])


def _check_good(res, out, ref):
    assert res.exit_code == 0, res.output
    df = read_artifact(out)
    assert list(df.columns) == ["t_s", "u_V", "v_abs_V", "y_um", "clipped"]
    np.testing.assert_allclose(df["t_s"], ref["t_s"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["u_V"], ref["u_V"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["y_um"], ref["y_um"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(df["v_abs_V"], ref["u_V"] + 30.0, rtol=0, atol=1e-12)
    assert df.attrs["workbench"]["rig"]["rig"] == "imported"
    assert len(df.attrs["workbench"]["rig"]["sha256"]) == 64


def test_csv_with_names(tmp_path):
    ref = _frame()
    src = tmp_path / "m.csv"
    ref.to_csv(src, index=False, float_format="%.17g")
    out = tmp_path / "o.parquet"
    _check_good(_run(["--from", str(src), "--out", str(out)]), out, ref)


def test_csv_with_unnamed_index_column(tmp_path):
    ref = _frame()
    src = tmp_path / "m.csv"
    ref.to_csv(src, float_format="%.17g")  # pandas default: leading unnamed index column
    assert src.read_text().startswith(",t_s,")
    out = tmp_path / "o.parquet"
    _check_good(_run(["--from", str(src), "--out", str(out)]), out, ref)


def test_parquet_with_index(tmp_path):
    ref = _frame()
    src = tmp_path / "m.parquet"
    ref.set_index(pd.Index(np.arange(N) + 100, name=None)).to_parquet(src)
    out = tmp_path / "o.parquet"
    _check_good(_run(["--from", str(src), "--out", str(out)]), out, ref)


def test_csv_ms_mm_units_and_column_mapping(tmp_path):
    ref = _frame()
    src = tmp_path / "m.csv"
    pd.DataFrame({"time": ref["t_s"] * 1e3, "volts": ref["u_V"], "disp": ref["y_um"] / 1e3}).to_csv(
        src, index=False, float_format="%.17g"
    )
    out = tmp_path / "o.parquet"
    args = ["--from", str(src), "--time-col", "time", "--u-col", "volts", "--y-col", "disp"]
    args += ["--time-unit", "ms", "--y-unit", "mm", "--out", str(out)]
    _check_good(_run(args), out, ref)


def _csv_text(rows, header="t_s,u_V,y_um"):
    return header + "\n" + "\n".join(rows) + "\n"


GOOD_ROWS = [f"{k * DT},{k * 0.1},{k * 0.2}" for k in range(6)]

BAD_FILES = {
    "missing_column": (_csv_text(["0,1", "0.0005,2"], header="t_s,u_V"), "y_col"),
    "nan": (_csv_text([*GOOD_ROWS[:3], "0.0015,nan,1", *GOOD_ROWS[4:]]), "NaN"),
    "inf": (_csv_text([*GOOD_ROWS[:3], "0.0015,1,inf", *GOOD_ROWS[4:]]), "NaN or inf"),
    "time_not_increasing": (
        _csv_text(["0,1,1", "0.001,1,1", "0.0005,1,1", "0.0015,1,1"]),
        "not strictly increasing",
    ),
    "time_irregular": (
        _csv_text(["0,1,1", "0.0005,1,1", "0.001,1,1", "0.0022,1,1", "0.0027,1,1"]),
        "irregular",
    ),
    "empty": ("", "empty"),
    "header_only": ("t_s,u_V,y_um\n", "need at least 2"),
    "one_row": (_csv_text(["0,1,1"]), "need at least 2"),
    "non_numeric": (_csv_text([*GOOD_ROWS[:2], "0.001,abc,1", *GOOD_ROWS[3:]]), "non-numeric"),
    "empty_cell": (_csv_text([*GOOD_ROWS[:2], "0.001,,1", *GOOD_ROWS[3:]]), "empty cell"),
    "ragged_long": (_csv_text([*GOOD_ROWS[:2], "0.001,1,1,9", *GOOD_ROWS[3:]]), "ragged"),
    "ragged_short": (_csv_text([*GOOD_ROWS[:2], "0.001,1", *GOOD_ROWS[3:]]), "ragged"),
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_csv_refused_on_one_line(tmp_path, kind):
    text, needle = BAD_FILES[kind]
    src = tmp_path / f"{kind}.csv"
    src.write_text(text)
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--out", str(out)])
    assert res.exit_code != 0
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("Error: ") and needle in lines[0]
    assert "Traceback" not in res.output
    assert isinstance(res.exception, SystemExit)  # click's clean exit, not a crash
    assert not out.exists()
    assert not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize(
    "name,data",
    [
        ("junk.csv", bytes(range(256)) * 8),
        ("junk.bin", b"\x89PNG\r\n\x1a\n" + bytes(200)),
        ("junk.parquet", b"PAR1" + b"\xff" * 100),
        ("latin.csv", b"t_s,u_V,y_um\n0,1,\xe9\n"),
    ],
)
def test_binary_junk_refused(tmp_path, name, data):
    src = tmp_path / name
    src.write_bytes(data)
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--out", str(out)])
    assert res.exit_code != 0
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: path: "), res.output
    assert "Traceback" not in res.output
    assert not out.exists()


def test_missing_file_and_option_conflicts(tmp_path):
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(tmp_path / "nope.csv"), "--out", str(out)])
    assert res.exit_code != 0 and "file not found" in res.output and not out.exists()
    src = tmp_path / "m.csv"
    _frame().to_csv(src, index=False)
    res = _run(["--from", str(src), "--signal", "pi", "--out", str(out)])
    assert res.exit_code != 0 and "cannot be combined" in res.output and not out.exists()


def test_parquet_non_numeric_column_refused(tmp_path):
    src = tmp_path / "m.parquet"
    df = _frame()
    df["y_um"] = "x"
    df.to_parquet(src)
    with pytest.raises(ValueError, match="^y_col: .*non-numeric"):
        import_measured(src)


def test_metres_and_millivolts_from_name_suffixes(tmp_path):
    ref = _frame()
    src = tmp_path / "m.csv"
    pd.DataFrame(
        {"t_ms": ref["t_s"] * 1e3, "u_mV": ref["u_V"] * 1e3, "y_m": ref["y_um"] * 1e-6}
    ).to_csv(src, index=False, float_format="%.17g")
    df, meta = import_measured(src)  # the suffixes say the units: no option needed
    np.testing.assert_allclose(df["t_s"], ref["t_s"], rtol=1e-12)
    np.testing.assert_allclose(df["y_um"], ref["y_um"], rtol=1e-12)
    np.testing.assert_allclose(df["u_V"], ref["u_V"], rtol=1e-12)
    assert meta["units_in"] == {"time": "ms", "u": "mV", "y": "m"}
    assert meta["columns"] == {"t_s": "t_ms", "u_V": "u_mV", "y_um": "y_m"}
    assert meta["dt_s"] == pytest.approx(DT, rel=1e-9)
    df2, _ = import_measured(src, y_unit="m", u_unit="mV", time_unit="ms")  # agreeing options
    pd.testing.assert_frame_equal(df, df2)
