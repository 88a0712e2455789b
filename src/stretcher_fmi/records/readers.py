"""The format readers behind `stretcher_fmi.records.read_record` (layouts: its docstring).

Each library is imported only when a file of its format is read; a missing one is named in
one line with the extra that installs it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from . import Channel, Record, make_channel, missing_library, unique_names
from . import units as U


def _finish(path, fmt: str, channels: list[Channel]) -> Record:
    if not channels:
        raise InputError(f"has no numeric channel to read ({fmt})", source=str(path))
    names = unique_names([(c.group, c.name) for c in channels])
    for c, n in zip(channels, names):
        c.name = n
    return Record(str(path), fmt, {c.name: c for c in channels})


def _numeric(a) -> bool:
    a = np.asarray(a)
    return a.dtype.kind in "iuf" and a.ndim == 1 and a.size >= 2


# ---- MDF (asammdf) ---------------------------------------------------------------------------
def read_mdf(path: Path) -> Record:
    try:
        from asammdf import MDF
    except ImportError:
        raise missing_library("asammdf", "MDF", path) from None
    try:
        mdf = MDF(str(path))
    except Exception as exc:  # asammdf raises many types for a file that is not MDF
        raise InputError(f"cannot read as ASAM MDF: {exc}", source=str(path)) from None
    items = []
    try:
        for gi, grp in enumerate(mdf.groups):
            cg = grp.channel_group
            label = (getattr(cg, "acq_name", "") or getattr(cg, "comment", "") or
                     f"group {gi}").strip() or f"group {gi}"
            master = mdf.masters_db.get(gi)
            for ci, ch in enumerate(grp.channels):
                if ci == master:
                    continue
                sig = mdf.get(group=gi, index=ci)
                if sig.samples.dtype.kind not in "iuf" or sig.samples.ndim != 1:
                    continue
                items.append((label, sig.name, sig.samples, sig.timestamps, sig.unit))
    finally:
        mdf.close()
    channels = []
    for (label, name, x, t, unit), uname in zip(items, unique_names(items)):
        channels.append(make_channel(path, uname, x, time=t, unit=unit, group=label))
    return _finish(path, "MDF", channels)


# ---- TDMS (npTDMS) ---------------------------------------------------------------------------
_TDMS_UNIT = ("unit_string", "NI_UnitDescription", "unit")


def read_tdms(path: Path) -> Record:
    try:
        from nptdms import TdmsFile
    except ImportError:
        raise missing_library("nptdms", "TDMS", path) from None
    try:
        f = TdmsFile.read(str(path))
    except Exception as exc:  # npTDMS raises ValueError, KeyError ... for a foreign file
        raise InputError(f"cannot read as TDMS: {exc}", source=str(path)) from None
    items = []
    for group in f.groups():
        chans = group.channels()
        tcol = next((c for c in chans if c.name.strip().lower() in ("time", "t")), None)
        ttime = None
        if tcol is not None:
            tunit = next((str(tcol.properties[k]) for k in _TDMS_UNIT if k in tcol.properties), "s")
            hit = U.lookup(tunit)
            ttime = np.asarray(tcol[:], float) * (hit[1] if hit and hit[0] == U.TIME else 1.0)
        for ch in chans:
            if ch is tcol or not _numeric(ch[:]):
                continue
            props = ch.properties
            unit = next((str(props[k]) for k in _TDMS_UNIT if k in props), None)
            items.append((group.name, ch.name, np.asarray(ch[:]), props, unit, ttime))
    channels = []
    for (g, name, x, props, unit, ttime), uname in zip(items, unique_names(items)):
        if "wf_increment" in props:
            inc = float(props["wf_increment"])
            if not inc > 0:
                raise InputError(f"channel {uname!r} (group {g!r}): wf_increment {inc:g} s is "
                                 "not positive", source=str(path))
            channels.append(make_channel(path, uname, x, fs=1.0 / inc,
                                         t0=float(props.get("wf_start_offset", 0.0)),
                                         unit=unit, group=g))
        elif ttime is not None:
            channels.append(make_channel(path, uname, x, time=ttime, unit=unit, group=g))
        else:
            raise InputError(f"channel {uname!r} (group {g!r}) has no time base (no "
                             "wf_increment property, no 'time' channel in its group)",
                             source=str(path))
    return _finish(path, "TDMS", channels)


# ---- MAT v5 (scipy.io) and v7.3 (h5py) -------------------------------------------------------
_DATA_KEYS = ("data", "values", "y", "signal")
_UNIT_KEYS = ("unit", "units", "Unit")
_TIME_KEYS = ("time", "t", "Time")
_FS_KEYS = ("fs", "Fs", "sample_rate", "sampling_rate")


def _h5_to_dict(node):
    import h5py
    out = {}
    for key, item in node.items():
        if key.startswith("#"):
            continue
        if isinstance(item, h5py.Group):
            out[key] = _h5_to_dict(item)
            continue
        cls = item.attrs.get("MATLAB_class", b"")
        cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        value = item[()]
        if cls == "char":
            out[key] = "".join(chr(c) for c in np.asarray(value).ravel())
        elif isinstance(value, bytes):
            out[key] = value.decode("utf-8", "replace")
        else:
            out[key] = np.asarray(value)
    return out


def _load_mat(path: Path) -> dict:
    try:
        import scipy.io
        from scipy.io.matlab import matfile_version
    except ImportError:
        raise missing_library("scipy", "MAT", path) from None
    try:
        major, _ = matfile_version(str(path))
    except Exception as exc:
        raise InputError(f"cannot read as a MATLAB file: {exc}", source=str(path)) from None
    if major == 2:  # v7.3: an HDF5 file
        try:
            import h5py
        except ImportError:
            raise missing_library("h5py", "MAT v7.3", path) from None
        try:
            with h5py.File(str(path), "r") as fh:
                return _h5_to_dict(fh)
        except OSError as exc:
            raise InputError(f"cannot read as a MATLAB v7.3 file: {exc}", source=str(path)) from None
    try:
        return scipy.io.loadmat(str(path), simplify_cells=True)
    except Exception as exc:
        raise InputError(f"cannot read as a MATLAB file: {exc}", source=str(path)) from None


def _scalar(v):
    a = np.asarray(v)
    return float(a.ravel()[0]) if a.dtype.kind in "iuf" and a.size == 1 else None


def _vector(v):
    a = np.asarray(v) if not isinstance(v, (str, dict)) else None
    if a is None or a.dtype.kind not in "iuf" or a.size < 2 or sum(d > 1 for d in a.shape) != 1:
        return None
    return a.ravel()


def _first(d: dict, keys):
    return next((d[k] for k in keys if k in d), None)


def read_mat(path: Path) -> Record:
    d = {k: v for k, v in _load_mat(path).items() if not k.startswith("__")}
    t_file = next((_vector(d[k]) for k in _TIME_KEYS if k in d and _vector(d[k]) is not None), None)
    fs_file = next((_scalar(d[k]) for k in _FS_KEYS if k in d and _scalar(d[k])), None)
    units = d.get("units") if isinstance(d.get("units"), dict) else {}
    channels = []
    for key, v in d.items():
        if key in _TIME_KEYS or key in _FS_KEYS or key == "units":
            continue
        if isinstance(v, dict):
            x = _vector(_first(v, _DATA_KEYS)) if _first(v, _DATA_KEYS) is not None else None
            if x is None:
                continue
            unit = _first(v, _UNIT_KEYS)
            unit = unit if isinstance(unit, str) else None
            t = _first(v, _TIME_KEYS)
            fs = _scalar(_first(v, _FS_KEYS)) if _first(v, _FS_KEYS) is not None else None
            dt = _scalar(v["dt"]) if "dt" in v else None
            if t is not None and _vector(t) is not None:
                channels.append(make_channel(path, key, x, time=_vector(t), unit=unit))
            elif fs or dt:
                channels.append(make_channel(path, key, x, fs=fs or 1.0 / dt,
                                             t0=_scalar(v.get("t0", 0.0)) or 0.0, unit=unit))
            else:
                raise InputError(f"channel {key!r} has no time base (a field fs, dt or time)",
                                 source=str(path))
            continue
        x = _vector(v)
        if x is None:
            continue
        unit = units.get(key) if isinstance(units.get(key), str) else None
        if t_file is not None:
            channels.append(make_channel(path, key, x, time=t_file, unit=unit))
        elif fs_file:
            channels.append(make_channel(path, key, x, fs=fs_file, unit=unit))
        else:
            raise InputError(f"channel {key!r} has no time base (the file has no 'time' or "
                             "'t' vector and no 'fs')", source=str(path))
    return _finish(path, "MAT", channels)


# ---- UFF dataset 58 (pyuff) -----------------------------------------------------------------
def read_uff(path: Path) -> Record:
    try:
        import pyuff
    except ImportError:
        raise missing_library("pyuff", "UFF", path) from None
    try:
        sets = pyuff.UFF(str(path)).read_sets()
    except Exception as exc:
        raise InputError(f"cannot read as Universal File Format: {exc}", source=str(path)) from None
    sets = [sets] if isinstance(sets, dict) else list(sets)
    found = [s for s in sets if s.get("type") == 58]
    timed = [s for s in found if int(s.get("func_type", 0)) == 1]
    if not found:
        raise InputError("has no dataset 58 (function at nodal DOF); datasets found: "
                         f"{', '.join(str(s.get('type')) for s in sets) or 'none'}",
                         source=str(path))
    if not timed:
        raise InputError("its datasets 58 hold no time response (function type 1); types "
                         f"found: {sorted({int(s.get('func_type', 0)) for s in found})}",
                         source=str(path))
    items = []
    for k, s in enumerate(timed):
        name = str(s.get("id1", "")).strip() or f"node{s.get('rsp_node')}:{s.get('rsp_dir')}"
        items.append((f"set {k + 1}", name, s))
    channels = []
    for (g, _, s), uname in zip(items, unique_names(items)):
        x = np.asarray(s["data"])
        if np.iscomplexobj(x):
            raise InputError(f"channel {uname!r} holds complex data, not a time history",
                             source=str(path))
        tscale = 1.0
        hit = U.lookup(str(s.get("abscissa_axis_units_lab", "s")) or "s")
        if hit and hit[0] == U.TIME:
            tscale = hit[1]
        unit = str(s.get("ordinate_axis_units_lab", "")).strip() or None
        if "x" in s and np.size(s["x"]) == x.size:
            channels.append(make_channel(path, uname, x, time=np.asarray(s["x"], float) * tscale,
                                         unit=unit))
        else:
            inc = float(s.get("abscissa_inc", 0.0)) * tscale
            channels.append(make_channel(path, uname, x, fs=1.0 / inc if inc > 0 else None,
                                         t0=float(s.get("abscissa_min", 0.0)) * tscale, unit=unit))
    return _finish(path, "UFF", channels)


# ---- CSV (stretcher_fmi.comfort.csvio) ------------------------------------------------------
def read_csv(path: Path, fs=None, time_column=None, f_low=None) -> Record:
    from ..comfort.csvio import read_signal_csv
    kw = {} if f_low is None else {"f_low": f_low}
    return table_record(read_signal_csv(path, fs=fs, time_column=time_column, **kw))


def table_record(table) -> Record:
    """A `comfort.csvio.SignalTable` (already in SI units) as a `Record`."""
    t0 = float(table.time[0]) if table.time is not None else 0.0
    channels = {}
    for name, x in table.columns.items():
        unit = table.units.get(name)
        hit = U.lookup(unit) if unit else None
        channels[name] = Channel(name, x, table.fs, t0, unit, hit[0] if hit else None)
    return Record(table.path, "CSV", channels)
