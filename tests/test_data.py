"""load_transmission_error: CSV format, unit scaling, and line-numbered errors."""

import importlib
import importlib.util
import math
import re

import numpy as np
import pytest

_data = importlib.import_module("gearjax._data")
load_transmission_error = _data.load_transmission_error
TransmissionErrorData = _data.TransmissionErrorData


def _write(tmp_path, text, name="te.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _rows(n, start=0.0, dt=0.1, extra=""):
    return "".join(f"{start + i * dt:.6g},{math.sin(i):.6g}{extra}\n" for i in range(n))


def _raises(path, *fragments, **kwargs):
    with pytest.raises(ValueError) as info:
        load_transmission_error(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert re.search(fragment, message), (fragment, message)
    return message


def test_round_trip(tmp_path):
    t = np.linspace(0.0, 2.0, 12)
    te = np.cos(3 * t)
    sigma = 0.01 + 0.001 * np.arange(12)
    lines = ["# a measured record", "t,te,sigma,note"]
    lines += [f"{float(a)!r},{float(b)!r},{float(c)!r},run {i}"
              for i, (a, b, c) in enumerate(zip(t, te, sigma))]
    path = _write(tmp_path, "\n".join(lines) + "\n\n")
    data = load_transmission_error(path)
    assert isinstance(data, TransmissionErrorData)
    assert len(data) == 12
    np.testing.assert_array_equal(data.t, t)
    np.testing.assert_array_equal(data.te, te)
    np.testing.assert_array_equal(data.sigma, sigma)
    assert data.t.dtype == np.float64
    assert data.source == str(path)
    with pytest.raises(ValueError):
        data.t[0] = 1.0  # read-only arrays


def test_without_uncertainty_columns(tmp_path):
    path = _write(tmp_path, " t , te \n" + _rows(10))
    data = load_transmission_error(path)
    assert data.sigma is None
    assert data.t[1] == pytest.approx(0.1)


def test_weight_column_is_inverse_variance(tmp_path):
    path = _write(tmp_path, "t,te,weight\n" + _rows(10, extra=",4"))
    data = load_transmission_error(path)
    np.testing.assert_allclose(data.sigma, 0.5)


def test_unit_scaling(tmp_path):
    path = _write(tmp_path, "t,te,sigma\n" + "".join(
        f"{i * 0.5},{2.0 * i},{0.2}\n" for i in range(10)))
    # Columns already in seconds and in the unit of te_scale.
    data = load_transmission_error(path, time_scale=0.25, te_scale=4.0)
    np.testing.assert_allclose(data.t, np.arange(10) * 2.0)
    np.testing.assert_allclose(data.te, np.arange(10) * 0.5)
    np.testing.assert_allclose(data.sigma, 0.05)
    # t in ms and te in um; the scales in s and m.
    data = load_transmission_error(path, time_scale=1e-4, time_unit="ms", te_scale=5e-6,
                                   te_unit="um")
    np.testing.assert_allclose(data.t, np.arange(10) * 0.5e-3 / 1e-4)
    np.testing.assert_allclose(data.te, np.arange(10) * 2e-6 / 5e-6)
    np.testing.assert_allclose(data.sigma, 0.2e-6 / 5e-6)
    # Dimensionless by default.
    np.testing.assert_allclose(load_transmission_error(path).t, np.arange(10) * 0.5)


def test_empty_file(tmp_path):
    _raises(_write(tmp_path, ""), r"line 1\b", "empty")


def test_only_comments_is_empty(tmp_path):
    _raises(_write(tmp_path, "# nothing\n\n"), r"line 1\b", "empty")


def test_missing_header(tmp_path):
    _raises(_write(tmp_path, _rows(12)), r"line 1\b", "missing header")


def test_missing_column_te(tmp_path):
    _raises(_write(tmp_path, "t,value\n" + _rows(12)), r"line 1\b", "missing column 'te'")


def test_missing_column_t(tmp_path):
    _raises(_write(tmp_path, "tau,te\n" + _rows(12)), r"line 1\b", "missing column 't'")


def test_header_line_counts_comments(tmp_path):
    _raises(_write(tmp_path, "# c1\n# c2\nt,x\n" + _rows(12)), r"line 3\b", "'te'")


def test_non_numeric_value(tmp_path):
    text = "t,te\n0.0,1.0\n0.1,2.0\n0.2,abc\n" + _rows(10, start=0.3)
    _raises(_write(tmp_path, text), r"line 4\b", "'te'", "abc")


def test_non_numeric_time(tmp_path):
    text = "t,te\n0.0,1.0\nx,2.0\n" + _rows(10, start=0.3)
    _raises(_write(tmp_path, text), r"line 3\b", "'t'")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_non_finite_value(tmp_path, bad):
    text = f"t,te\n0.0,1.0\n0.1,{bad}\n" + _rows(10, start=0.2)
    _raises(_write(tmp_path, text), r"line 3\b", "non-finite")


def test_non_finite_sigma(tmp_path):
    text = "t,te,sigma\n0.0,1.0,0.1\n0.1,1.0,inf\n" + _rows(10, start=0.2, extra=",0.1")
    _raises(_write(tmp_path, text), r"line 3\b", "'sigma'", "non-finite")


def test_non_positive_sigma(tmp_path):
    text = "t,te,sigma\n0.0,1.0,0.1\n0.1,1.0,0\n" + _rows(10, start=0.2, extra=",0.1")
    _raises(_write(tmp_path, text), r"line 3\b", "sigma > 0")


def test_decreasing_time(tmp_path):
    text = "t,te\n0.0,1.0\n0.1,1.0\n0.3,1.0\n0.2,1.0\n" + _rows(10, start=0.4)
    message = _raises(_write(tmp_path, text), r"line 5\b", "does not increase")
    assert "0.2" in message and "0.3" in message and "line 4" in message


def test_repeated_time(tmp_path):
    text = "t,te\n0.0,1.0\n0.1,1.0\n0.1,2.0\n" + _rows(10, start=0.2)
    _raises(_write(tmp_path, text), r"line 4\b", r"line 3\b", "does not increase")


def test_too_few_samples(tmp_path):
    path = _write(tmp_path, "t,te\n" + _rows(5))
    _raises(path, r"line 6\b", "5 samples", "min_samples = 10")
    assert len(load_transmission_error(path, min_samples=5)) == 5


def test_ragged_row(tmp_path):
    text = "t,te,sigma\n0.0,1.0,0.1\n0.1,1.0\n" + _rows(10, start=0.2, extra=",0.1")
    _raises(_write(tmp_path, text), r"line 3\b", "ragged", "2 fields", "3")


def test_sigma_and_weight_together(tmp_path):
    _raises(_write(tmp_path, "t,te,sigma,weight\n" + _rows(10, extra=",1,1")), r"line 1\b",
            "sigma", "weight")


def test_duplicated_column(tmp_path):
    _raises(_write(tmp_path, "t,te,t\n" + _rows(10, extra=",1")), r"line 1\b", "duplicated")


@pytest.mark.parametrize("kwargs, name", [
    (dict(time_unit="ms"), "time_unit"),
    (dict(te_unit="um"), "te_unit"),
    (dict(time_scale=1.0, time_unit="min"), "time_unit"),
    (dict(te_scale=1.0, te_unit="inch"), "te_unit"),
    (dict(time_scale=0.0), "time_scale"),
    (dict(te_scale=-1.0), "te_scale"),
    (dict(te_scale=float("nan")), "te_scale"),
    (dict(min_samples=1), "min_samples"),
])
def test_bad_arguments(tmp_path, kwargs, name):
    path = _write(tmp_path, "t,te\n" + _rows(10))
    with pytest.raises(ValueError, match=rf"\b{name} = "):
        load_transmission_error(path, **kwargs)


# -- headers, units, delimiters and encodings as measured files come ----------------------


def _record(sep, header, n=12):
    t = 0.5 * np.arange(n)
    te = np.cos(t)
    lines = [sep.join(header)] + [sep.join([repr(float(a)), repr(float(b))])
                                  for a, b in zip(t, te)]
    return "\n".join(lines) + "\n", t, te


@pytest.mark.parametrize("header", [("T", "TE"), ("time", " te"), ("Time", "Te"),
                                    ("t [-]", "te (1)")])
def test_header_names_are_case_insensitive(tmp_path, header):
    text, t, te = _record(",", header)
    data = load_transmission_error(_write(tmp_path, text))
    np.testing.assert_array_equal(data.t, t)
    np.testing.assert_array_equal(data.te, te)


@pytest.mark.parametrize("sep, name", [(",", "comma"), (";", "semicolon"), ("\t", "tab")])
def test_delimiter_is_detected(tmp_path, sep, name):
    text, t, te = _record(sep, ("t", "te", "note"))
    text = text.replace("\n", sep + "x\n", text.count("\n")).replace("note" + sep + "x",
                                                                       "note", 1)
    path = _write(tmp_path, "# comment, with; separators\t of all kinds\n" + text)
    data = load_transmission_error(path)
    np.testing.assert_array_equal(data.t, t)
    np.testing.assert_array_equal(data.te, te)
    # Given explicitly, the same; a wrong one is named in the error.
    np.testing.assert_array_equal(load_transmission_error(path, delimiter=sep).te, te)
    other = ";" if sep != ";" else ","
    _raises(path, r"line 2\b", "one column", delimiter=other)


def test_bad_delimiter_argument(tmp_path):
    path = _write(tmp_path, "t,te\n" + _rows(10))
    with pytest.raises(ValueError, match=r"delimiter = ' ' is not allowed"):
        load_transmission_error(path, delimiter=" ")


def test_units_in_the_header(tmp_path):
    rows = "".join(f"{i * 0.5},{2.0 * i},0.2\n" for i in range(10))
    # Brackets and parentheses; the units act as time_unit and te_unit.
    path = _write(tmp_path, "t [ms],TE (um),sigma [um]\n" + rows)
    data = load_transmission_error(path, time_scale=1e-4, te_scale=5e-6)
    np.testing.assert_allclose(data.t, np.arange(10) * 0.5e-3 / 1e-4)
    np.testing.assert_allclose(data.te, np.arange(10) * 2e-6 / 5e-6)
    np.testing.assert_allclose(data.sigma, 0.2e-6 / 5e-6)
    # The same as given by the arguments (agreeing with the header is fine).
    same = load_transmission_error(path, time_scale=1e-4, te_scale=5e-6, time_unit="ms",
                                   te_unit="um")
    np.testing.assert_array_equal(same.t, data.t)
    # A physical unit without its scale, a conflicting argument, an unknown unit: errors.
    _raises(path, r"line 1\b", "'ms'", "needs time_scale", te_scale=5e-6)
    _raises(path, r"line 1\b", "time_unit = 's'", "'ms'", time_scale=1e-4, te_scale=5e-6,
            time_unit="s")
    bad = _write(tmp_path, "t [min],te\n" + _rows(10), name="bad.csv")
    _raises(bad, r"line 1\b", "unknown unit 'min'", "'s'", time_scale=1.0)
    sig = _write(tmp_path, "t,te [um],sigma [nm]\n" + _rows(10, extra=",1"), name="sig.csv")
    _raises(sig, r"line 1\b", "'sigma' in 'nm'", te_scale=1e-6)


def test_columns_by_name_and_index(tmp_path):
    rows = "".join(f"{i},{0.1 * i},{float(i * i)}\n" for i in range(10))
    path = _write(tmp_path, "# c\nsample,Zeit [s],TE2\n" + rows)
    by_name = load_transmission_error(path, time_column="zeit", te_column="te2",
                                      time_scale=0.01)
    by_index = load_transmission_error(path, time_column=1, te_column=2, time_scale=0.01)
    np.testing.assert_allclose(by_name.t, 10 * np.arange(10))
    np.testing.assert_allclose(by_name.te, np.arange(10) ** 2)
    np.testing.assert_array_equal(by_index.t, by_name.t)
    np.testing.assert_array_equal(by_index.te, by_name.te)
    # The unit of a column chosen by index is still read (and needs its scale).
    _raises(path, r"line 2\b", "unit 's'", "needs time_scale", time_column=1, te_column=2)
    _raises(path, r"line 2\b", "missing column 'time' \\(time_column\\)", time_column="time",
            te_column="te2")
    _raises(path, r"line 2\b", "time_column = 5 is out of range", time_column=5, te_column=2)
    # Both given by index: a file without a header.
    bare = _write(tmp_path, rows, name="bare.csv")
    np.testing.assert_allclose(
        load_transmission_error(bare, time_column=1, te_column=2).te, np.arange(10) ** 2)
    _raises(bare, r"line 1\b", "missing header")
    with pytest.raises(ValueError, match=r"time_column = -1 is not allowed"):
        load_transmission_error(bare, time_column=-1, te_column=2)


@pytest.mark.parametrize("content, what, line", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not a UTF-8 text file", 1),
    ("t,te\n0.0,1.0\n".encode("utf-16"), "not a UTF-8 text file", 1),
    ("t,te\n0.0,1.5\n0.1,caf\u00e9\n".encode("latin-1"), "not a UTF-8 text file", 3),
    (b"t,te\n0.0,1.0\n0.1,\x002.0\n", "NUL byte", 3),
])
def test_binary_or_non_utf8_file(tmp_path, content, what, line):
    path = tmp_path / "te.bin"
    path.write_bytes(content)
    _raises(path, what, rf"line {line}\b")
