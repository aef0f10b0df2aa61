"""Delimited text tables (CSV, semicolon, tab or blank separated) of acceleration samples.

* The sample rate comes from a time column (``time_s``, ``time``, ``t``, ``time (s)``) with
  even steps, or from ``fs_Hz`` (``--fs``).
* Channels: the columns named like ``accel_x_m_s2``, ``acc_y_g``, ``az (m/s²)`` when there are
  any (axis and unit from the name); otherwise every other numeric column (axis guessed from
  the name where it states one).
* Units: from the column name; else ``unit`` (``--unit g``); else m/s² (a note says so).
* ``#`` starts a comment line; a header may itself be a comment just before the data
  (``#time,accel_x,accel_y,accel_z``: Klipper's ADXL345 CSV, whose values are in mm/s²); a
  semicolon- or tab-separated file may use decimal commas.

Options
-------
fs_Hz : float
unit : str
"""

from __future__ import annotations

import os
import re
import warnings
from typing import Any

import numpy as np

from fieldlog.accel._common import AccelChannel, AccelData, guess_axis, uniform_rate, unit_factor
from fieldlog.formats import Sniff, accept, refuse
from fieldlog.errors import ParseError

FORMAT = "csv"
DESCRIPTION = "CSV / delimited text table"
OPTIONS = frozenset({"fs_Hz", "unit"})

_TIME = re.compile(r"^\s*(time_s|time|t|t_s|times?|zeit|time\s*[\(\[]\s*s\s*[\)\]])\s*$", re.I)
_ACCEL = re.compile(r"^\s*(?:accel|acc|a)[_\s\-]*(?P<axis>[xyz])(?:[_\s\-]*[\(\[]?\s*(?P<unit>m_s2|m/s2|m/s²|m/s\^2|"
                    r"g|mg|mm_s2|mm/s2|mm/s²)\s*[\)\]]?)?\s*$", re.I)
_UNIT_IN_NAME = re.compile(r"[\(\[]\s*(?P<u>[^\)\]]+?)\s*[\)\]]\s*$|_(?P<u2>m_s2|g|mg|mm_s2)$", re.I)
_INDEX = re.compile(r"^\s*(index|idx|sample|samples|n|no|nr|#)\s*$", re.I)
_NUM = re.compile(r"^[\s+\-]*(\d+([.,]\d*)?|[.,]\d+)([eE][+\-]?\d+)?\s*$")


def _text_head(head: bytes) -> str | None:
    if b"\x00" in head:
        return None
    for enc in ("utf-8-sig", "cp1252"):
        try:
            return head.decode(enc)
        except UnicodeDecodeError:
            continue
    return None


KLIPPER_HEADER = ["time", "accel_x", "accel_y", "accel_z"]     # klippy/extras/adxl345.py and its kin, mm/s²


def commented_header(lines: list[str]) -> tuple[int, list[str]] | None:
    """A header written as a comment (``#time,accel_x,accel_y,accel_z``) just before the first data row:
    (its line index, its cells), or None.  ``##`` lines (Klipper's statistics) are plain comments."""
    for i, ln in enumerate(lines):
        t = ln.strip()
        if not t:
            continue
        if not t.startswith("#"):
            return None
        if t.startswith("##"):
            continue
        cells = [c.strip() for c in re.split(r"[,;\t]", t[1:])]
        nxt = next((x for x in lines[i + 1:] if x.strip()), "")
        if len(cells) > 1 and not any(_NUM.match(c) for c in cells if c) and nxt and not nxt.lstrip().startswith("#") \
                and len(re.split(r"[,;\t]", nxt.strip())) == len(cells):
            return i, cells
    return None


def _layout(lines: list[str]) -> tuple[int, str, str, bool] | None:
    """(header line index, delimiter, decimal, has_header) from the first lines, or None."""
    body = [(i, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    ch = commented_header(lines)
    if ch is not None:
        body.insert(0, (ch[0], lines[ch[0]].lstrip()[1:]))
    if len(body) < 2:
        return None
    i0, first = body[0]
    counts = {d: first.count(d) for d in (",", ";", "\t")}
    delim = max(counts, key=counts.get)
    if counts[delim] == 0:
        delim = r"\s+" if len(first.split()) > 1 else ","
    _, second = body[1]

    def cells(ln: str) -> list[str]:
        return re.split(delim, ln.strip()) if delim == r"\s+" else [c.strip() for c in ln.strip().split(delim)]

    decimal = "."
    if delim in (";", "\t") and any(re.fullmatch(r"[+\-]?\d+,\d+([eE][+\-]?\d+)?", c) for c in cells(second)):
        decimal = ","
    head_cells = cells(first)
    has_header = not all(_NUM.match(c) for c in head_cells if c)
    row = cells(second)
    if not any(_NUM.match(c) for c in row) and not (len(row) == len(head_cells) > 1):
        return None                 # neither numbers nor a table of words with a consistent layout
    return i0, delim, decimal, has_header


def sniff(path: str | os.PathLike[str], head: bytes) -> Sniff:
    """Accept text whose first non-comment lines are a header (or numbers) and a row with numbers."""
    text = _text_head(head)
    if text is None:
        return refuse("binary content (not a text table)")
    lines = text.splitlines()[:50]
    if lines and lines[0].strip() == "-1":
        return refuse("looks like a UFF file")
    lay = _layout(lines[:-1] if len(lines) > 2 else lines)
    if lay is None:
        return refuse("no header line followed by a row of numbers or of as many cells")
    return accept(f"delimiter {lay[1]!r}")


def _unit_of(name: str) -> str | None:
    m = _ACCEL.match(name)
    if m and m.group("unit"):
        return m.group("unit").replace("_", "/", 1) if m.group("unit").lower() in ("m_s2", "mm_s2") else m.group("unit")
    m = _UNIT_IN_NAME.search(name)
    if m:
        u = m.group("u") or m.group("u2")
        return u.replace("_", "/", 1) if u.lower() in ("m_s2", "mm_s2") else u
    return None


def read(path: str | os.PathLike[str], *, fs_Hz: float | None = None, unit: str | None = None, **_: Any) -> AccelData:
    """Read the acceleration columns of a delimited text table.

    Returns
    -------
    AccelData

    Raises
    ------
    ParseError
        No header/data rows, no numeric column, a non-numeric or empty cell in a channel
        (names the line), no time column and no ``fs_Hz``, an uneven time column, or a time
        column that contradicts ``fs_Hz``.
    """
    p = os.fspath(path)
    with open(p, "rb") as f:
        head = f.read(65536)
    text = _text_head(head)
    if text is None:
        raise ParseError("binary content: not a text table", path=p)
    enc = "utf-8-sig"
    try:
        head.decode("utf-8-sig")
    except UnicodeDecodeError:
        enc = "cp1252"
    lines = text.splitlines()
    lay = _layout(lines[:-1] if len(lines) > 2 else lines)
    if lay is None:
        raise ParseError("the columns cannot be understood: no header line followed by a row of numbers", path=p)
    i0, delim, decimal, has_header = lay
    ch = commented_header(lines)
    fast = _read_numeric(p, lines, lay, ch, enc)
    if fast is not None:
        columns, numeric = fast
        bad_cells: dict[str, int] = {}
        df = None
    else:
        df, columns, numeric, bad_cells = _read_cells(p, lay, ch, enc)
    header_line = i0 + 1                       # 1-based line of the header
    notes: list[str] = []
    if not numeric:
        raise ParseError("the columns cannot be understood: none holds numbers (columns: "
                         + ", ".join(columns) + ")", path=p)
    time_col = next((c for c in columns if _TIME.match(c) and c in numeric), None)
    accel_cols = [c for c in numeric if c != time_col and _ACCEL.match(c)]
    if not accel_cols:
        accel_cols = [c for c in numeric if c != time_col and not _INDEX.match(c)]
        if not accel_cols:
            raise ParseError("the columns cannot be understood: no acceleration column besides the time "
                             f"(columns: {', '.join(columns)})", path=p)
        if not has_header:
            notes.append("no header: every column taken as an acceleration channel")
    ignored = [c for c in columns if c not in accel_cols and c != time_col]
    if ignored:
        notes.append("columns not used: " + ", ".join(ignored))
    for c in [time_col] + accel_cols if time_col else accel_cols:
        if c in bad_cells:
            row = bad_cells[c]
            line = _line_of_row(p, enc, row, has_header and ch is None)
            raw = df[c].iloc[row] if df is not None else ""
            raise ParseError(f"column {c!r}: {'an empty cell' if not str(raw).strip() else repr(raw)} is not a "
                             "number", path=p, line=line, where=c)
    fs, t0 = _sample_rate(numeric, time_col, fs_Hz, p, header_line)
    klipper = ch is not None and [c.lower() for c in ch[1]] == KLIPPER_HEADER
    if klipper and not unit:
        notes.append("Klipper's accelerometer CSV (#time,accel_x,accel_y,accel_z): values in mm/s², as Klipper "
                     "writes them (--unit overrides)")
    channels = _channels(numeric, accel_cols, unit, klipper, fs, t0, p, notes)
    return AccelData(path=p, format=FORMAT, channels=channels, notes=notes)


def _sample_rate(numeric: dict[str, np.ndarray], time_col: str | None, fs_Hz: float | None, p: str,
                 header_line: int) -> tuple[float, float]:
    """(fs_Hz, t0_s): from the time column, checked against ``fs_Hz`` when both are given, else ``fs_Hz``."""
    if time_col is not None:
        fs_t = uniform_rate(numeric[time_col], path=p, where=time_col)
        if fs_Hz is not None:
            if abs(float(fs_Hz) / fs_t - 1) > 0.01:
                raise ParseError(f"--fs {float(fs_Hz):g} Hz contradicts the time column ({fs_t:.6g} Hz)", path=p,
                                 where=time_col)
            return float(fs_Hz), float(numeric[time_col][0])
        return fs_t, float(numeric[time_col][0])
    if fs_Hz is not None:
        if not float(fs_Hz) > 0:
            raise ParseError(f"--fs must be positive, got {fs_Hz!r}", path=p)
        return float(fs_Hz), 0.0
    raise ParseError("no time column (time_s) and no sample rate: give --fs", path=p, line=header_line)


def _channels(numeric: dict[str, np.ndarray], accel_cols: list[str], unit: str | None, klipper: bool, fs: float,
              t0: float, p: str, notes: list[str]) -> list[AccelChannel]:
    """The acceleration channels in m/s², each with its unit (from ``--unit``, its name, or Klipper's mm/s²)."""
    channels = []
    for c in accel_cols:
        u_name = _unit_of(c) or ("mm/s²" if klipper else None)
        if unit and u_name and u_name.lower().replace("²", "2") != unit.lower().replace("²", "2"):
            notes.append(f"column {c!r} names {u_name!r}, --unit says {unit!r}: using {unit!r}")
        u = unit or u_name
        if u is None:
            u = "m/s²"
            notes.append(f"column {c!r} names no unit: taken as m/s² (use --unit g for data in g)")
        k = unit_factor(u, path=p, where=c)
        m = _ACCEL.match(c)
        axis = m.group("axis").lower() if m else guess_axis(c)
        channels.append(AccelChannel(name=c, axis=axis, values=numeric[c] * k, fs_Hz=fs, unit=u, path=p, t0_s=t0))
    return channels


def _read_numeric(p: str, lines: list[str], lay: tuple[int, str, str, bool], ch: tuple[int, list[str]] | None,
                  enc: str) -> tuple[list[str], dict[str, np.ndarray]] | None:
    """The common case, fast: every cell a number with a decimal point, one delimiter, no quotes.

    numpy's C parser (``np.loadtxt``) reads it in a tenth of the time pandas takes to import; any
    other table (decimal commas, quoted cells, a text or empty cell, ragged rows, a NaN) returns
    None and goes through :func:`_read_cells`, which names the offending cell."""
    i0, delim, decimal, has_header = lay
    if decimal != "." or any('"' in ln for ln in lines):
        return None
    if ch is not None:
        names, skip = [c.strip() for c in ch[1]], 0
    elif has_header:
        head = lines[i0].strip()
        names = re.split(delim, head) if delim == r"\s+" else [c.strip() for c in head.split(delim)]
        skip = i0 + 1
    else:
        names, skip = None, 0
    if names is not None and (len(set(names)) != len(names) or not all(names)):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # an empty file's warning: the cell path explains it
            a = np.loadtxt(p, delimiter=None if delim == r"\s+" else delim, comments="#", skiprows=skip,
                           ndmin=2, encoding=enc, dtype=np.float64)
    except (ValueError, IndexError):
        return None
    if a.shape[0] < 1 or not np.isfinite(a).all() or (names is not None and a.shape[1] != len(names)):
        return None
    if names is None:
        names = [f"column {j + 1}" for j in range(a.shape[1])]
    return names, {c: np.ascontiguousarray(a[:, j]) for j, c in enumerate(names)}


def _read_cells(p: str, lay: tuple[int, str, str, bool], ch: tuple[int, list[str]] | None, enc: str
                ) -> tuple[Any, list[str], dict[str, np.ndarray], dict[str, int]]:
    """Any table pandas' parser reads, cell by cell as text: the columns, the numeric ones and, per column,
    the first row whose cell is not a number."""
    import pandas as pd

    _i0, delim, decimal, has_header = lay
    try:
        if ch is not None:
            df = pd.read_csv(p, sep=delim, decimal=decimal, comment="#", header=None, names=ch[1],
                             skip_blank_lines=True, encoding=enc, skipinitialspace=True, engine="c", dtype=str,
                             keep_default_na=False)
        else:
            df = pd.read_csv(p, sep=delim, decimal=decimal, comment="#", header=0 if has_header else None,
                             skip_blank_lines=True, encoding=enc, skipinitialspace=True,
                             engine="c", dtype=str,
                             keep_default_na=False)
    except Exception as exc:
        raise ParseError(f"the table cannot be read: {exc}", path=p) from None
    if not has_header:
        df.columns = [f"column {j + 1}" for j in range(df.shape[1])]
    df.columns = [str(c).strip() for c in df.columns]
    numeric: dict[str, np.ndarray] = {}
    bad_cells: dict[str, int] = {}
    for c in df.columns:
        col = df[c].str.strip()
        v = pd.to_numeric(col.str.replace(",", ".", regex=False) if decimal == "," else col, errors="coerce")
        arr = v.to_numpy(dtype=np.float64)
        ok = np.isfinite(arr)
        if ok.any():
            numeric[c] = arr
            if not ok.all():
                bad_cells[c] = int(np.flatnonzero(~ok)[0])
    return df, list(df.columns), numeric, bad_cells


def _line_of_row(path: str, enc: str, row: int, has_header: bool) -> int | None:
    """1-based file line of data row ``row`` (comments and blank lines skipped), for error messages."""
    seen = -1 if has_header else 0
    with open(path, encoding=enc, errors="replace") as f:
        for ln, text in enumerate(f, start=1):
            if not text.strip() or text.lstrip().startswith("#"):
                continue
            if seen == row:
                return ln
            seen += 1
    return None
