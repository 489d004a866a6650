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
    assert lines[0].startswith("error: ") and needle in lines[0]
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
    assert len(lines) == 1 and lines[0].startswith("error: path: "), res.output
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


# --- the issue-12 options: headerless files, skipped columns, offsets and limits ---------


def _headerless(tmp_path, n=N, index="", order=("t", "y", "u")):
    ref = _frame(n)
    cols = {"t": ref["t_s"], "y": ref["y_um"], "u": ref["u_V"]}
    src = tmp_path / "rec.csv"
    rows = [
        ",".join([index.format(k=k)] + [repr(float(cols[c][k])) for c in order]) for k in range(n)
    ]
    src.write_text("\n".join(rows) + "\n")
    return src, ref


def test_headerless_file_with_a_skipped_blank_index(tmp_path):
    src, ref = _headerless(tmp_path)
    out = tmp_path / "o.parquet"
    res = _run(
        ["--from", str(src), "--no-header", "--columns", "-,t_s,y_um,u_V", "--out", str(out)]
    )
    _check_good(res, out, ref)
    meta = read_artifact(out).attrs["workbench"]
    assert meta["columns"] == {"t_s": "t_s", "u_V": "u_V", "y_um": "y_um"}
    assert meta["rig"]["path"] == "rec.csv"  # the file name, not a checkout-dependent path


def test_headerless_file_refused_without_columns_and_with_a_hint(tmp_path):
    src, _ = _headerless(tmp_path, index="{k}")
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--no-header", "--out", str(out)])
    assert res.exit_code != 0 and "needs --columns" in res.output and not out.exists()
    res = _run(["--from", str(src), "--out", str(out)])  # read as if the first row named columns
    assert res.exit_code != 0 and not out.exists()
    res = _run(["--from", str(src), "--no-header", "--columns", "-,t_s,y_um", "--out", str(out)])
    assert res.exit_code != 0 and "ragged" in res.output and not out.exists()
    res = _run(["--from", str(src), "--no-header", "--columns", "-,t_s,t_s,u_V", "--out", str(out)])
    assert res.exit_code != 0 and "duplicate" in res.output and not out.exists()


def test_columns_with_unit_suffixes_convert_by_the_one_rule(tmp_path):
    ref = _frame()
    src = tmp_path / "rec.csv"
    rows = [
        f",{t * 1e3!r},{y * 1e-3!r},{u * 1e3!r}"
        for t, y, u in zip(ref["t_s"], ref["y_um"], ref["u_V"], strict=True)
    ]
    src.write_text("\n".join(rows) + "\n")
    out = tmp_path / "o.parquet"
    cols = ["--no-header", "--columns", "-,t_ms,y_mm,u_mV"]
    _check_good(_run(["--from", str(src), *cols, "--out", str(out)]), out, ref)
    out.unlink()
    res = _run(["--from", str(src), *cols, "--y-unit", "um", "--out", str(out)])
    assert res.exit_code != 0 and not out.exists()
    assert "y_unit: column 'y_mm' is in mm by its name's suffix" in res.output


def test_offset_and_limits_flag_without_rewriting(tmp_path):
    t = np.arange(8) * DT
    u = np.array([-160.0, -150.0, -149.0, 0.0, 100.0, 149.9, 150.0, 170.0])
    src = tmp_path / "m.csv"
    pd.DataFrame({"t_s": t, "u_V": u, "y_um": 0.1 * u}).to_csv(src, index=False)
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--offset-V", "0", "--limits-V", "-150,150", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "4 clipped" in res.output
    df = read_artifact(out)
    np.testing.assert_array_equal(df["u_V"], u)  # measured data are never rewritten
    np.testing.assert_array_equal(df["v_abs_V"], u)
    np.testing.assert_array_equal(
        df["clipped"], [True, True, False, False, False, False, True, True]
    )
    rig = df.attrs["workbench"]["rig"]
    assert rig["offset_V"] == 0.0 and rig["limits_V"] == [-150.0, 150.0]
    assert df.attrs["workbench"]["n_clipped"] == 4
    out.unlink()
    res = _run(
        ["--from", str(src), "--offset-V", "20", "--limits-V", "-130,170", "--out", str(out)]
    )
    df = read_artifact(out)
    np.testing.assert_array_equal(df["v_abs_V"], u + 20.0)
    assert int(df["clipped"].sum()) == 4


@pytest.mark.parametrize("bad", ["1", "5,1", "a,b", "0,inf", "1,2,3"])
def test_bad_limits_refused_on_one_line(tmp_path, bad):
    src = tmp_path / "m.csv"
    _frame().to_csv(src, index=False)
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--limits-V", bad, "--out", str(out)])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code != 0 and len(lines) == 1 and "limits_V" in lines[0], res.output
    assert not out.exists()


def test_import_options_need_from(tmp_path):
    out = tmp_path / "o.parquet"
    res = _run(["--signal", "pi", "--offset-V", "0", "--out", str(out)])
    assert res.exit_code != 0 and "--offset-V only apply with --from" in res.output
    assert not out.exists()


def test_max_bytes_limit_and_raising_it(tmp_path):
    src = tmp_path / "m.csv"
    _frame().to_csv(src, index=False)
    size = src.stat().st_size
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--max-bytes", str(size - 1), "--out", str(out)])
    assert res.exit_code != 0 and "over the limit" in res.output and not out.exists()
    res = _run(["--from", str(src), "--max-bytes", str(size), "--out", str(out)])
    assert res.exit_code == 0 and out.exists()


# --- bounded, honest import (issue 11 item 5): each refused in one line within 2 s ---------


#: Child process: import everything first, then time only the ``wb acquire`` call (its
#: elapsed seconds on stdout; click's one-line error on stderr).
_CHILD = """
import sys, time
import pandas, pyarrow.parquet, workbench.rigs.importer, workbench.pipeline.store
from workbench.cli import main
t0 = time.monotonic()
try:
    main(["acquire", *sys.argv[1:]])
except SystemExit as exc:
    code = exc.code
print(time.monotonic() - t0)
sys.exit(code)
"""


def _refused_quickly(args, tmp_path, needle):
    """Refused with one line and nothing written, the refusal itself within 2 s; a hang is
    cut off by the subprocess timeout (the test then fails)."""
    import subprocess
    import sys

    out = tmp_path / "o.parquet"
    res = subprocess.run(
        [sys.executable, "-c", _CHILD, *args, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], res.stderr
    assert not out.exists() or out.samefile(args[1])
    assert float(res.stdout.strip()) < 2.0


def test_dev_zero_fifo_overflow_and_out_equal_from_refused_within_2_s(tmp_path):
    import os

    zero = tmp_path / "zero.csv"
    zero.symlink_to("/dev/zero")
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)  # no writer: opening it for a blocking read would hang forever
    big = tmp_path / "big.csv"
    big.write_text("t_s,u_V,y\n0,1,1e305\n0.0005,1,1\n0.001,1,1\n")
    huge_t = tmp_path / "t.csv"
    huge_t.write_text("t_s,u_V,y_um\n-1e308,1,1\n1e308,1,1\n")
    src = tmp_path / "m.csv"
    _frame().to_csv(src, index=False)
    before = src.read_bytes()
    _refused_quickly(["--from", str(zero)], tmp_path, "character device")
    _refused_quickly(["--from", "/dev/zero"], tmp_path, "character device")
    _refused_quickly(["--from", str(fifo)], tmp_path, "a FIFO")
    _refused_quickly(
        ["--from", str(big), "--y-col", "y", "--y-unit", "m"],
        tmp_path,
        "not finite after conversion",
    )
    _refused_quickly(["--from", str(huge_t)], tmp_path, "time step at row 2 is not finite")
    out = tmp_path / "o.parquet"
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-c", _CHILD, "--from", str(src), "--out", str(src)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode != 0 and len(lines) == 1 and "is the input file" in lines[0]
    assert float(res.stdout.strip()) < 2.0
    assert src.read_bytes() == before and not out.exists()


def test_out_equal_to_from_through_another_spelling(tmp_path, monkeypatch):
    src = tmp_path / "m.csv"
    _frame().to_csv(src, index=False)
    before = src.read_bytes()
    monkeypatch.chdir(tmp_path)
    res = _run(["--from", "m.csv", "--out", str(tmp_path / "." / "m.csv")])
    assert res.exit_code != 0 and "is the input file" in res.output
    assert src.read_bytes() == before


def test_csv_field_over_128_kb_refused_on_one_line(tmp_path):
    src = tmp_path / "m.csv"
    src.write_text("t_s,u_V,y_um\n0,1,1\n" + '0.0005,"' + "9" * 200_000 + '",1\n')
    out = tmp_path / "o.parquet"
    res = _run(["--from", str(src), "--out", str(out)])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code != 0 and len(lines) == 1, res.output
    assert "field larger than field limit" in lines[0] and not out.exists()


def test_a_headerless_file_read_with_a_header_gets_a_hint(tmp_path):
    src, _ = _headerless(tmp_path)  # first row 0,0,0: duplicate names
    with pytest.raises(ValueError, match="duplicate .*a headerless file\\? use --no-header"):
        import_measured(src)
    src.write_text(",0,0.1,0.2\n,0.0005,0.2,0.3\n")  # distinct numbers as names
    with pytest.raises(ValueError, match="looks like data: a headerless file\\? use --no-header"):
        import_measured(src)
