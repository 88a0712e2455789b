"""Read measured acceleration signals from a CSV file, validating everything a user can get wrong.

Format: one header line of column names, then one row per sample; comma, semicolon or tab
separated (taken from the header); lines starting with '#' and blank lines are skipped. The
sample rate comes from a time column (uniform steps within 1 %) or is given as `fs`.

The shapes a data logger's export takes are recognised:

- a unit at the end of a header, in brackets or parentheses: ``Time [s]``, ``Acc Z [m/s²]``,
  ``acc_z (g)`` (the column is then called ``Acc Z``, ``acc_z``);
- a units row right under the header (``s;g;m/s²``, also bracketed: ``[s];[g]``);
- decimal commas (``0,981``) with a ``;`` or tab separator (or in quoted cells);
- a time column in ms, µs, min or h (from its unit, or a name ending in ``_ms``), converted to s;
- accelerations in g, mg, mm/s² or cm/s² converted to m/s², displacements in mm, cm, µm to m
  (`stretcher_fmi.records.units`); a column without a unit is taken as SI (m/s², s).

A shape that cannot be read unambiguously is refused in one line that says which shapes were
seen: decimal commas with a ``,`` separator (unquoted: the fields split), cells mixing decimal
commas and points, a units row that disagrees with the header's units, a time unit that is
not one of s, ms, µs, min, h.

Every problem raises `stretcher_fmi.errors.InputError` with one line naming the file and the
column or line: unreadable file, empty file, duplicate or empty column names, ragged rows,
missing column, empty or non-numeric cells, NaN/inf, time that decreases or repeats, irregular
sampling, a frequency-domain table (a frequency column and no time), or a sample rate too low
for the lowest 1/3-octave band. A record shorter than that band needs (its bandwidth must hold
one FFT bin, `octave.min_duration`) is read: its lowest bands are unresolved, which the
caller reports (`octave.resolved`).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..records import units as U
from ..records.dialect import read_logger_csv
from .octave import HALF_BAND

TIME_NAMES = ("time", "t", "time_s", "t_s", "time[s]", "time (s)", "seconds", "zeit",
              "time_ms", "t_ms")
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
    units: dict[str, str] = field(default_factory=dict)  # column -> unit as in the file
    shape: str = ""   # the logger shapes seen ("';' separator, decimal commas, ..."), or ""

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


def _read_rows(path: Path):
    """(header names, units per name, data rows [(line, cells)], shapes seen)."""
    return read_logger_csv(path)


# Largest magnitude an acceleration channel may hold: 1e4 m/s² (about 1000 g) is far beyond
# any vehicle shock (a pothole gives tens of g); a larger value is a corrupt cell.
ACCELERATION_LIMIT = 1e4
_PLAIN = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def _column(path, rows, index: int, name: str, limit: float | None = None,
            factor: float = 1.0) -> np.ndarray:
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
    values = values * factor
    if limit is not None:
        big = np.flatnonzero(np.abs(values) > limit)
        if big.size:
            lineno = rows[big[0]][0]
            _fail(path, f"line {lineno}, column {name!r} has {cells[big[0]]!r}"
                        f"{' (' + U.SI[U.ACCELERATION] + ' after conversion)' if factor != 1 else ''}"
                        f": beyond {limit:g} m/s², not an acceleration")
    return values


def _find_time_column(header, units=None) -> str | None:
    for name in header:
        if name.strip().lower() in TIME_NAMES:
            return name
    for name in header:  # a column in a time unit: 'Zeitstempel [ms]'
        hit = U.lookup((units or {}).get(name, ""))
        if hit and hit[0] == U.TIME:
            return name
    return None


def _time_factor(path, name: str, units: dict) -> float:
    """Seconds per unit of the time column: its unit, else a name ending in _ms."""
    unit = units.get(name)
    if unit is None:
        return 1e-3 if name.strip().lower().endswith("_ms") else 1.0
    hit = U.lookup(unit)
    if not hit or hit[0] != U.TIME:
        _fail(path, f"time column {name!r} is in {unit!r}, not a time unit "
                    f"({U.describe(U.TIME)})")
    return hit[1]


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
    header, units, rows, shape = _read_rows(path)
    try:
        return _read_table(path, header, units, rows, shape, columns, fs, time_column, f_low,
                           select)
    except InputError as exc:
        if not shape or "seen:" in str(exc):
            raise
        raise InputError(f"{exc} (seen: {shape})", names=exc.names) from None


def _strip_unit(name, header):
    """A name as given (``'Acc Z [g]'``) or as the header holds it (``'Acc Z'``)."""
    if name is None or name in header:
        return name
    return U.split_name_unit(name)[0]


def _read_table(path, header, units, rows, shape, columns, fs, time_column, f_low, select):
    if len(rows) < 2:
        _fail(path, f"has {len(rows)} data row(s); at least 2 are needed")
    time_column = _strip_unit(time_column, header)
    if fs is not None:
        try:
            fs = float(fs)
        except (TypeError, ValueError):
            _fail(path, f"sample rate {fs!r} is not a number")
        if not math.isfinite(fs) or fs <= 0.0:
            _fail(path, f"sample rate must be positive and finite, got {fs:g} Hz")
        tname = _find_time_column(header, units) if time_column is None else None
    else:
        tname = time_column if time_column is not None else _find_time_column(header, units)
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
            names = select(names, {n: units[n] for n in names if n in units}) \
                if getattr(select, "takes_units", False) else select(names)
    else:
        names = [_strip_unit(n, header) for n in columns]
        for name in names:
            if name not in header:
                _fail(path, f"no column {name!r}; columns: {', '.join(header)}")
            if name == tname and fs is None:
                _fail(path, f"column {name!r} is the time column, not a signal")

    t = None
    if fs is None:
        t = _column(path, rows, header.index(tname), tname,
                    factor=_time_factor(path, tname, units))
        fs = _sample_rate_from_time(path, rows, t, tname)
    data = {}
    for name in names:
        hit = U.lookup(units[name]) if name in units else None
        limit = ACCELERATION_LIMIT if name not in units or (hit and hit[0] == U.ACCELERATION) \
            else None
        data[name] = _column(path, rows, header.index(name), name, limit,
                             factor=hit[1] if hit else 1.0)

    if fs / 2.0 <= f_low * HALF_BAND:
        _fail(path, f"sample rate {fs:g} Hz is too low for the {f_low:g} Hz 1/3-octave band")
    return SignalTable(str(path), float(fs), data, t, tname if t is not None else None,
                       {n: units[n] for n in list(data) + ([tname] if tname else [])
                        if n in units}, shape)
