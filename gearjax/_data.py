r"""Measured transmission-error records: a CSV reader with line-numbered errors.

The format is described in `docs/data.md`: a header naming the columns, with `t` and `te`
required, optional per-sample uncertainty (`sigma`, or an inverse-variance `weight`), other
columns ignored. The model's variables are dimensionless; a record in physical units is
converted with the natural time scale $1/\omega$ and the length scale $\delta$ of the pair
(`SpurGearPair.scales`):

$$t_{dl} = \frac{t\,u_t}{t_{scale}},\qquad te_{dl} = \frac{te\,u_{te}}{te_{scale}},$$

with $u_t$, $u_{te}$ the unit factors of the columns (1 when no unit is named).
"""

import csv
import dataclasses
import io
import math
import os
import re

import numpy as np

# "µ" is the micro sign (U+00B5), "μ" the Greek letter mu (U+03BC); files use both.
_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6}
_LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "nm": 1e-9}


@dataclasses.dataclass(frozen=True, eq=False)
class TransmissionErrorData:
    """A transmission-error record in the model's dimensionless units.

    **Arguments:**

    - `t`: sample times, strictly increasing (read-only float64 array).
    - `te`: transmission error at those times (read-only float64 array).
    - `sigma`: per-sample standard uncertainty of `te`, in the units of `te`, or `None`.
    - `source`: the file it was read from.
    """

    t: np.ndarray
    te: np.ndarray
    sigma: np.ndarray | None
    source: str

    def __len__(self) -> int:
        return self.t.shape[0]


def _frozen(values: list[float]) -> np.ndarray:
    out = np.asarray(values, dtype=np.float64)
    out.flags.writeable = False
    return out


def _unit_factor(unit, table, scale, scale_name, origin):
    """The factor of `unit` (None: 1); `origin` names where the unit came from."""
    if unit is None:
        return 1.0
    if scale is None:
        raise ValueError(f"{origin} needs {scale_name} (the unit names the column's unit for "
                         f"the conversion by {scale_name})")
    return table[unit]


def _check_scale(name, value):
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} is not allowed; allowed: a finite number > 0")


_TIME_NAMES = ("t", "time")
_TE_NAMES = ("te",)
_DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab"}
_DIMENSIONLESS = ("", "-", "1")
# `name [unit]` or `name (unit)`; the name is matched case-insensitively.
_HEADER_CELL = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\]]*)\]|\((?P<p>[^)]*)\))$")


def _split_cell(cell: str) -> tuple[str, str | None]:
    """`'TE (um)'` -> `('te', 'um')`; `'t'` -> `('t', None)`."""
    match = _HEADER_CELL.match(cell)
    if match is None or not match["name"]:
        return cell.lower(), None
    unit = match["b"] if match["b"] is not None else match["p"]
    return match["name"].lower(), unit.strip()


def _check_column(name, value):
    if value is None or isinstance(value, str):
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} = {value!r} is not allowed; allowed: a column name (str, "
                         "matched case-insensitively, without its unit) or a 0-based column "
                         "index (int >= 0)")


def _read_text(source: str) -> str:
    with open(source, "rb") as handle:
        raw = handle.read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise ValueError(f"{source}, line {line}: not a UTF-8 text file (byte "
                         f"0x{raw[e.start]:02x} at offset {e.start}); expected a CSV text "
                         "file in UTF-8") from None
    if "\x00" in text:
        line = text[:text.index("\x00")].count("\n") + 1
        raise ValueError(f"{source}, line {line}: a NUL byte: a binary file, not a CSV text "
                         "file")
    return text


def _detect_delimiter(text: str) -> str:
    """The most frequent of `,`, `;`, tab on the first line that is neither blank nor a
    comment (the header); a comma if it has none of them."""
    for line in text.splitlines():
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            counts = {d: line.count(d) for d in _DELIMITERS}
            best = max(counts, key=counts.get)
            return best if counts[best] else ","
    return ","


def load_transmission_error(path, time_column=None, te_column=None, delimiter=None, *,
                            time_scale=None, te_scale=None, time_unit=None, te_unit=None,
                            min_samples=10) -> TransmissionErrorData:
    r"""Read a transmission-error record from a CSV file.

    UTF-8 text (a byte-order mark is accepted), comma-, semicolon- or tab-separated (detected
    from the header line: the most frequent of the three), the first non-comment line a header;
    lines whose first cell starts with `#` and blank lines are skipped (they still count for
    line numbers). Header names are matched case-insensitively and may carry a unit in brackets
    or parentheses: `t`, `T`, `time`, `t [s]`, `Time (ms)`; `te`, `TE`, `TE (um)`. Required
    columns: the time (`t` or `time`) and the transmission error (`te`), or the columns named
    by `time_column` and `te_column`; optional `sigma` (standard uncertainty of `te`, > 0) or
    `weight` (inverse variance $1/\sigma^2$, > 0; read as $\sigma = 1/\sqrt{w}$); any other
    column is ignored and not parsed.

    Without scales the columns are taken to be dimensionless already. With scales:

    $$t_{dl} = t \cdot u_t / t_{scale},\qquad te_{dl} = te \cdot u_{te} / te_{scale},\qquad
    \sigma_{dl} = \sigma \cdot u_{te} / te_{scale}$$

    A unit in the header acts as `time_unit` / `te_unit` (and needs the scale as they do);
    `[-]`, `[1]` and `[]` mean dimensionless. A header unit and an argument that differ are an
    error; so is a `sigma` unit other than the `te` unit (a `weight` unit is not read).

    **Arguments:**

    - `path`: the CSV file.
    - `time_column`, `te_column`: the time and transmission-error columns, by name (matched
      case-insensitively, without the unit) or by 0-based index (default: `t`/`time` and
      `te`). With both given as indices a file whose first line is numeric has no header.
    - `delimiter`: `","`, `";"` or `"\t"` (default: detected).
    - `time_scale`: seconds per dimensionless time unit ($1/\omega_n$; `scales()["time_scale"]`
      of a `SpurGearPair`). The time column is then in seconds, or in `time_unit`.
    - `te_scale`: the length scale $\delta_{st}$. Without a TE unit (argument or header) it is
      in the unit of the TE column; with one, in metres (`scales()["delta_ref"]`).
    - `time_unit`: unit of the time column: `"s"`, `"ms"`, `"us"` (or `"µs"`); needs
      `time_scale`.
    - `te_unit`: unit of the TE (and `sigma`) column: `"m"`, `"mm"`, `"um"` (or `"µm"`),
      `"nm"`; needs `te_scale`.
    - `min_samples`: the fewest samples accepted (an integer ≥ 2, default 10).

    **Returns:** a `TransmissionErrorData`.

    Raises `ValueError` naming the file and the 1-based line (the header is line 1 of a file
    without comments) for: a binary or non-UTF-8 file, an empty file, a missing header or a
    missing time/TE column, an unknown unit in the header, a ragged row, a non-numeric or
    non-finite value, time that does not increase, too few samples.
    """
    _check_scale("time_scale", time_scale)
    _check_scale("te_scale", te_scale)
    _check_column("time_column", time_column)
    _check_column("te_column", te_column)
    if delimiter is not None and delimiter not in _DELIMITERS:
        raise ValueError(f"delimiter = {delimiter!r} is not allowed; allowed: None (detect), "
                         + ", ".join(repr(d) for d in _DELIMITERS))
    for name, unit, table, scale, scale_name in (
            ("time_unit", time_unit, _TIME_UNITS, time_scale, "time_scale"),
            ("te_unit", te_unit, _LENGTH_UNITS, te_scale, "te_scale")):
        if unit is not None and unit not in table:
            raise ValueError(f"{name} = {unit!r} is not a known unit; allowed: "
                             + ", ".join(map(repr, table)))
        _unit_factor(unit, table, scale, scale_name, f"{name} = {unit!r}")
    if isinstance(min_samples, bool) or not isinstance(min_samples, int) or min_samples < 2:
        raise ValueError(f"min_samples = {min_samples!r} is not allowed; allowed: an integer "
                         ">= 2")
    source = os.fspath(path)

    def error(line, message):
        return ValueError(f"{source}, line {line}: {message}")

    text = _read_text(source)
    if delimiter is None:
        delimiter = _detect_delimiter(text)
    headerless = isinstance(time_column, int) and isinstance(te_column, int)

    t, te, sigma = [], [], []
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    header = None
    header_line = None
    last_time = None  # (value, line)
    width = None
    try:
        for row in reader:
            line = reader.line_num
            cells = [cell.strip() for cell in row]
            if not any(cells) or cells[0].startswith("#"):
                continue
            if header is None:
                if headerless and all(_is_number(c) for c in cells if c):
                    header, header_line = [], None
                    width = len(cells)
                else:
                    header, header_line = cells, line
                    width = len(header)
                layout = _layout(header, width, time_column, te_column, delimiter)
                if isinstance(layout, str):
                    raise error(line, layout)
                (i_t, i_te, i_sigma, i_weight, units) = layout
                try:
                    time_factor, te_factor = _factors(units, time_unit, te_unit, time_scale,
                                                      te_scale)
                except ValueError as e:
                    raise error(line, str(e)) from None
                names = {"t": _name(header, i_t, "t"), "te": _name(header, i_te, "te")}
                if header_line is not None:
                    continue
            if len(cells) != width:
                where = (f"the header on line {header_line} has" if header_line is not None
                         else "the first row has")
                raise error(line, f"ragged row: {len(cells)} fields, {where} {width}")
            t_value = _number(cells[i_t], names["t"], line, error)
            te.append(_number(cells[i_te], names["te"], line, error))
            if i_sigma is not None:
                s = _number(cells[i_sigma], "sigma", line, error)
                if s <= 0:
                    raise error(line, f"column 'sigma' = {cells[i_sigma]!r}: allowed sigma > 0")
                sigma.append(s)
            elif i_weight is not None:
                w = _number(cells[i_weight], "weight", line, error)
                if w <= 0:
                    raise error(line, f"column 'weight' = {cells[i_weight]!r}: allowed "
                                "weight > 0")
                sigma.append(1.0 / math.sqrt(w))
            if last_time is not None and not t_value > last_time[0]:
                raise error(line, f"time does not increase: t = {t_value!r} on line {line} "
                            f"after t = {last_time[0]!r} on line {last_time[1]}")
            last_time = (t_value, line)
            t.append(t_value)
    except csv.Error as e:
        raise error(reader.line_num, f"not a readable CSV file ({e})") from None

    if header is None:
        raise error(1, "empty file: no header (expected columns 't' and 'te')")
    if len(t) < min_samples:
        after = (f"after the header on line {header_line}" if header_line is not None
                 else "(no header)")
        raise error(reader.line_num, f"{len(t)} samples {after}; at least min_samples = "
                    f"{min_samples} needed")

    t_arr = np.asarray(t) * time_factor
    if time_scale is not None:
        t_arr = t_arr / time_scale
    te_div = te_scale if te_scale is not None else 1.0
    te_arr = np.asarray(te) * te_factor / te_div
    sigma_arr = np.asarray(sigma) * te_factor / te_div if sigma else None
    return TransmissionErrorData(
        t=_frozen(t_arr), te=_frozen(te_arr),
        sigma=None if sigma_arr is None else _frozen(sigma_arr), source=source)


def _name(header, index, default):
    return header[index] if header else default


def _find(names, column, aliases, what, shown):
    """Index of the column `column` (name, index or None: one of `aliases`), or an error
    message."""
    if isinstance(column, int):
        if column >= len(names):
            return f"{what} = {column} is out of range: the file has {len(names)} columns"
        return column
    wanted = aliases if column is None else (_split_cell(column.strip())[0],)
    found = [k for k, n in enumerate(names) if n in wanted]
    if not found:
        if column is None:
            required = " or ".join(map(repr, aliases))
            return (f"missing column {required} in the header {shown} "
                    f"(required: a time column 't' or 'time' and a column 'te'; or name "
                    f"them with time_column and te_column)")
        return f"missing column {column!r} ({what}) in the header {shown}"
    if len(found) > 1:
        return f"duplicated column {names[found[0]]!r} in the header"
    return found[0]


def _layout(header, width, time_column, te_column, delimiter):
    """(i_t, i_te, i_sigma, i_weight, units) of a header, or an error message."""
    if header and all(_is_number(cell) for cell in header if cell):
        return ("missing header: the first line holds numbers; expected a header naming the "
                "columns 't' and 'te' (or give time_column and te_column as indices)")
    split = [_split_cell(cell) for cell in header] if header else [("", None)] * width
    names = [n for n, _ in split]
    if header and width == 1:
        return (f"the header {header[0]!r} has one column with the delimiter "
                f"{_DELIMITERS[delimiter]} ({delimiter!r}); pass delimiter= for another one")
    shown = ", ".join(header)
    i_t = _find(names, time_column, _TIME_NAMES, "time_column", shown)
    if isinstance(i_t, str):
        return i_t
    i_te = _find(names, te_column, _TE_NAMES, "te_column", shown)
    if isinstance(i_te, str):
        return i_te
    if i_t == i_te:
        return f"the time and te columns are the same column ({i_t})"
    duplicated = sorted({n for n in names if n and names.count(n) > 1})
    if duplicated:
        return f"duplicated column {', '.join(map(repr, duplicated))} in the header"
    i_sigma = names.index("sigma") if "sigma" in names else None
    i_weight = names.index("weight") if "weight" in names else None
    if i_sigma is not None and i_weight is not None:
        return "both 'sigma' and 'weight' columns: give one of them"
    units = {"t": split[i_t][1], "te": split[i_te][1],
             "sigma": None if i_sigma is None else split[i_sigma][1]}
    return i_t, i_te, i_sigma, i_weight, units


def _header_unit(unit, argument, arg_name, column, table):
    """The unit of a column: from the header or the argument (they must agree)."""
    if unit is not None:
        if unit in _DIMENSIONLESS:
            unit = None
        elif unit not in table:
            raise ValueError(f"unknown unit {unit!r} of column {column!r} in the header; "
                             "allowed: " + ", ".join(map(repr, table)) + " or [-] "
                             "(dimensionless)")
    if argument is not None and unit is not None and argument != unit:
        raise ValueError(f"{arg_name} = {argument!r} but the header gives column {column!r} "
                         f"in {unit!r}")
    return argument if argument is not None else unit


def _factors(units, time_unit, te_unit, time_scale, te_scale):
    u_t = _header_unit(units["t"], time_unit, "time_unit", "t", _TIME_UNITS)
    u_te = _header_unit(units["te"], te_unit, "te_unit", "te", _LENGTH_UNITS)
    if units["sigma"] is not None and units["sigma"] not in _DIMENSIONLESS \
            and units["sigma"] != u_te:
        raise ValueError(f"the header gives 'sigma' in {units['sigma']!r} but 'te' in "
                         f"{u_te!r}; give sigma in the unit of te")
    time_from = (f"time_unit = {u_t!r}" if time_unit is not None
                 else f"the header's unit {u_t!r} of column 't'")
    te_from = (f"te_unit = {u_te!r}" if te_unit is not None
               else f"the header's unit {u_te!r} of column 'te'")
    return (_unit_factor(u_t, _TIME_UNITS, time_scale, "time_scale", time_from),
            _unit_factor(u_te, _LENGTH_UNITS, te_scale, "te_scale", te_from))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(text: str, column: str, line: int, error) -> float:
    try:
        value = float(text)
    except ValueError:
        raise error(line, f"column {column!r}: non-numeric value {text!r}") from None
    if not math.isfinite(value):
        raise error(line, f"column {column!r}: non-finite value {text!r}")
    return value
