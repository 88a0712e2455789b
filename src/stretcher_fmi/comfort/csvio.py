"""Read measured acceleration signals from a CSV file, validating everything a user can get wrong.

Format: one header line of column names, then one row per sample; comma, semicolon or tab
separated (taken from the header); lines starting with '#' and blank lines are skipped. The
sample rate comes from a time column (seconds; uniform steps within 1 %) or is given as `fs`.

Every problem raises `stretcher_fmi.errors.InputError` with one line naming the file and the
column or line: unreadable file, empty file, duplicate or empty column names, ragged rows,
missing column, empty or non-numeric cells, NaN/inf, time that decreases or repeats, irregular
sampling, a frequency-domain table (a frequency column and no time), or a sample rate too low
for the lowest 1/3-octave band. A record shorter than that band needs (its bandwidth must hold
one FFT bin, `octave.min_duration`) is read: its lowest bands are unresolved, which the
caller reports (`octave.resolved`).
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .octave import HALF_BAND

TIME_NAMES = ("time", "t", "time_s", "t_s", "time[s]", "time (s)", "seconds")
FREQUENCY_NAMES = ("frequency_hz", "frequency", "freq", "freq_hz", "f_hz", "f (hz)")
SAMPLING_TOLERANCE = 0.01  # relative deviation of a time step from the median step


@dataclass
class SignalTable:
    """Signals read from one CSV file.

    Attributes
    ----------
    path : str
        The file read.
    fs : float
        Sample rate (Hz).
    columns : dict
        Column name -> numpy.ndarray of samples.
    time : numpy.ndarray or None
        The time column, if the file had one.
    time_column : str or None
        Its name.
    """

    path: str
    fs: float
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    time: np.ndarray | None = None
    time_column: str | None = None

    @property
    def n_samples(self) -> int:
        """Returns
        -------
        int
            Samples per column (0 without columns).
        """
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def duration(self) -> float:
        """Returns
        -------
        float
            n_samples / fs (s).
        """
        return self.n_samples / self.fs


def _fail(path, message, names=()):
    raise InputError(message, source=str(path), names=names)


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        _fail(path, "is not a UTF-8 text file")
    except OSError as exc:
        _fail(path, f"cannot read: {exc.strerror or exc}")
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        _fail(path, "is empty (no header line)")
    header_line = lines[0][1]
    delim = max((",", ";", "\t"), key=header_line.count)
    if header_line.count(delim) == 0:
        delim = ","
    parsed = csv.reader([ln for _, ln in lines], delimiter=delim)
    header = [h.strip() for h in next(parsed)]
    rows = [(lineno, row) for (lineno, _), row in zip(lines[1:], parsed)]
    for i, name in enumerate(header):
        if not name:
            _fail(path, f"column {i + 1} of the header has no name")
    seen = set()
    for name in header:
        if name in seen:
            _fail(path, f"column name {name!r} appears twice in the header")
        seen.add(name)
    for lineno, row in rows:
        if len(row) != len(header):
            _fail(path, f"line {lineno} has {len(row)} fields, the header has {len(header)}")
    return header, rows


# Largest magnitude an acceleration channel may hold: 1e4 m/s² (about 1000 g) is far beyond
# any vehicle shock (a pothole gives tens of g); a larger value is a corrupt cell.
ACCELERATION_LIMIT = 1e4
_PLAIN = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def _column(path, rows, index: int, name: str, limit: float | None = None) -> np.ndarray:
    cells = [row[index].strip() for _, row in rows]
    for (lineno, _), cell in zip(rows, cells):
        if not _PLAIN.fullmatch(cell):
            low = cell.lower().lstrip("+-")
            what = ("is empty" if not cell else
                    f"has {cell!r}, not a finite number" if low in ("nan", "inf", "infinity") else
                    f"has {cell!r}, not a plain decimal number")
            _fail(path, f"line {lineno}, column {name!r} {what}")
    values = np.array(cells, dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        lineno = rows[bad[0]][0]
        _fail(path, f"line {lineno}, column {name!r} has {cells[bad[0]]!r}, not a finite number")
    if limit is not None:
        big = np.flatnonzero(np.abs(values) > limit)
        if big.size:
            lineno = rows[big[0]][0]
            _fail(path, f"line {lineno}, column {name!r} has {cells[big[0]]!r}: beyond "
                        f"{limit:g} m/s², not an acceleration")
    return values


def _find_time_column(header) -> str | None:
    for name in header:
        if name.strip().lower() in TIME_NAMES:
            return name
    return None


def _sample_rate_from_time(path, rows, t: np.ndarray, name: str) -> float:
    dt = np.diff(t)
    nonpos = np.flatnonzero(dt <= 0.0)
    if nonpos.size:
        i = nonpos[0]
        what = "repeats" if dt[i] == 0.0 else "decreases"
        _fail(path, f"line {rows[i + 1][0]}, column {name!r}: time {what} "
                    f"({t[i + 1]:g} s after {t[i]:g} s)")
    med = float(np.median(dt))
    dev = np.abs(dt - med) > SAMPLING_TOLERANCE * med
    if np.any(dev):
        i = int(np.flatnonzero(dev)[0])
        _fail(path, f"line {rows[i + 1][0]}, column {name!r}: irregular sampling, step "
                    f"{dt[i]:.6g} s against a median of {med:.6g} s (resample, or give fs)",
              names=("fs",))
    return (t.size - 1) / (t[-1] - t[0])


def read_signal_csv(path, columns=None, fs: float | None = None,
                    time_column: str | None = None, f_low: float = 0.5,
                    select=None) -> SignalTable:
    """Read `columns` (default: all but the time column, or those `select(names)` returns)
    of a CSV file as a `SignalTable`.

    fs: sample rate in Hz, when the file has no usable time column; time_column: its name
    (default: a column called time, t, time_s …). f_low: lowest 1/3-octave band (Hz) that
    the sample rate must reach.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : list of str, optional
        Columns to read.
    fs : float, optional
        Sample rate (Hz) when the file has no usable time column.
    time_column : str, optional
        Name of the time column.
    f_low : float, optional
        Lowest 1/3-octave band (Hz, default 0.5).
    select : callable, optional
        select(names) -> the names to read, when `columns` is not given.

    Returns
    -------
    SignalTable

    Raises
    ------
    InputError
        Naming the file (and column or line) for an unreadable or malformed file.
    """
    path = Path(path)
    if fs is not None and time_column is not None:
        _fail(path, "give either a time column or a sample rate, not both")
    header, rows = _read_rows(path)
    if len(rows) < 2:
        _fail(path, f"has {len(rows)} data row(s); at least 2 are needed")

    if fs is not None:
        try:
            fs = float(fs)
        except (TypeError, ValueError):
            _fail(path, f"sample rate {fs!r} is not a number")
        if not math.isfinite(fs) or fs <= 0.0:
            _fail(path, f"sample rate must be positive and finite, got {fs:g} Hz")
        tname = _find_time_column(header) if time_column is None else None
    else:
        tname = time_column if time_column is not None else _find_time_column(header)
        freq = [h for h in header if h.strip().lower() in FREQUENCY_NAMES]
        if tname is None and freq:
            _fail(path, f"is a frequency-domain table (column {freq[0]!r}), not a record "
                        "sampled in time: evaluate weights acceleration time histories")
        if tname is None:
            _fail(path, "no time column (name one with time_column, or give fs); "
                        f"columns: {', '.join(header)}", names=("time_column", "fs"))
        if tname not in header:
            _fail(path, f"no time column {tname!r}; columns: {', '.join(header)}")

    if columns is None:
        names = [h for h in header if h != tname]
        if not names:
            _fail(path, "has no signal columns besides the time column")
        if select is not None:
            names = select(names)
    else:
        names = list(columns)
        for name in names:
            if name not in header:
                _fail(path, f"no column {name!r}; columns: {', '.join(header)}")
            if name == tname and fs is None:
                _fail(path, f"column {name!r} is the time column, not a signal")

    t = None
    if fs is None:
        t = _column(path, rows, header.index(tname), tname)
        fs = _sample_rate_from_time(path, rows, t, tname)
    data = {name: _column(path, rows, header.index(name), name, ACCELERATION_LIMIT) for name in names}

    if fs / 2.0 <= f_low * HALF_BAND:
        _fail(path, f"sample rate {fs:g} Hz is too low for the {f_low:g} Hz 1/3-octave band")
    return SignalTable(str(path), float(fs), data, t, tname if t is not None else None)
