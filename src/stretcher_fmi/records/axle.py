"""A measured record of any format as the axle replay's CSV (`stretcher_fmi.road_csv`).

The Road FMU reads CSV with numpy and the standard library only, so an MDF, TDMS, MAT or UFF
record is converted first: its four axle channels (``fl``, ``fr``, ``rl``, ``rr``, also with
a prefix: ``acc_fl``, ``Axle/z_rr``; `road_csv` matches them) and every other channel on the
same time base (the responses `identify` fits) are written in SI units as
``time,fl,fr,rl,rr,...`` to a cache folder, named by a hash of the file's bytes.
"""
from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import FORMATS, read_record
from . import units as U

CONVERTER_VERSION = "2"


def needs_conversion(path) -> bool:
    """True for a format the Road FMU does not read itself (anything but CSV)."""
    return FORMATS.get(Path(path).suffix.lower(), "CSV") != "CSV"


def _axle_names(record):
    from ..ports import WHEELS
    out = []
    for w in WHEELS:
        hit = [n for n in record.channels
               if re.fullmatch(rf"(.*[_\-. /])?{w}", n.strip().lower())]
        if not hit:
            raise InputError(f"no axle channel '{w}' (or '*_{w}'); channels: "
                             f"{', '.join(record.channels)}", source=record.path)
        if len(hit) > 1:
            raise InputError(f"channels {hit} all match axle channel '{w}'", source=record.path)
        out.append(hit[0])
    return out


def _describe(record, axles, kind) -> str:
    """'axle channels acc_fl, acc_fr, acc_rl, acc_rr in g, converted to m/s²'."""
    units = {record.channels[a].source_unit for a in axles}
    names = ", ".join(axles)
    if units == {None}:
        return f"axle channels {names} without units, taken as SI"
    if len(units) == 1 and not any(record.channels[a].converted for a in axles):
        return f"axle channels {names} in {units.pop()}"
    within = ", ".join(f"{record.channels[a].source_unit}" for a in axles) if len(units) > 1 \
        else units.pop()
    return f"axle channels {names} in {within}, converted to {U.SI[kind]}"


def replay_note(path) -> str | None:
    """What the replay CSV `path` says of its conversion (its first comment line), or for a
    CSV with units on its axle columns, which they are."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8-sig") as fh:
            first = fh.readline().strip()
    except (OSError, UnicodeDecodeError):
        return None
    if first.startswith("# converted from "):
        return first[2:]
    from ..road_csv import _match_columns, _read_table
    try:
        header, units, _ = _read_table(path, str(path))
        cols = _match_columns(header, str(path))
    except InputError:
        return None
    axle = [(header[i], units.get(header[i])) for i in cols[1:]]
    if not any(u for _, u in axle):
        return None
    return f"{path.name}: axle channels " + ", ".join(
        f"{n} [{u}]" if u else f"{n} (no unit: SI)" for n, u in axle) + ", converted to SI"


def replay_csv(path, cache_dir) -> tuple[Path, str | None]:
    """(The CSV the Road FMU replays, the kind its axle channels' units say: "acceleration",
    "displacement" or None); a CSV is returned as it is.

    Parameters
    ----------
    path : str or Path
        The measured record.
    cache_dir : str or Path
        Folder for the converted CSV.

    Returns
    -------
    tuple
    """
    path = Path(path)
    if not needs_conversion(path):
        return path, None
    digest = hashlib.sha256(CONVERTER_VERSION.encode() + path.read_bytes()).hexdigest()[:20]
    record = read_record(path)
    axles = _axle_names(record)
    fs = record.common_rate(axles, "the four axle channels")
    n = {record.channels[a].data.size for a in axles}
    if len(n) > 1:
        raise InputError(f"the four axle channels differ in length ({sorted(n)} samples)",
                         source=str(path))
    n = n.pop()
    kinds = {record.channels[a].quantity for a in axles} - {None}
    bad = kinds - {U.ACCELERATION, U.DISPLACEMENT}
    if bad or len(kinds) > 1:
        raise InputError("the axle channels must be all accelerations or all displacements: "
                         + ", ".join(f"{a} [{record.channels[a].source_unit}]" for a in axles),
                         source=str(path))
    kind = kinds.pop() if kinds else None
    t0 = record.channels[axles[0]].t0
    extra = [c for name, c in record.channels.items() if name not in axles
             and c.data.size == n and abs(c.fs - fs) <= 1e-6 * fs
             and (c.quantity == U.ACCELERATION or c.source_unit is None)]
    names = ["time", "fl", "fr", "rl", "rr"] + [re.sub(r"[,;\t\s]+", "_", c.name.rsplit("/", 1)[-1])
                                                for c in extra]
    if len(set(names)) != len(names):
        extra_names = [c.name for c in extra]
        raise InputError(f"channels {extra_names} share a name once their group is dropped",
                         source=str(path))
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    out = cache / f"{path.stem}-{digest}.csv"
    if out.is_file():
        return out, kind
    cols = [t0 + np.arange(n) / fs] + [record.channels[a].data for a in axles] + \
        [c.data for c in extra]
    units = ["s"] + [U.SI[kind] if kind else "" for _ in axles] + \
        [U.SI[U.ACCELERATION] if c.quantity else "" for c in extra]
    header = ",".join(f"{nm} [{u}]" if u else nm for nm, u in zip(names, units))
    body = np.column_stack(cols)
    fd, tmp = tempfile.mkstemp(dir=cache, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(f"# converted from {path.name} ({record.format}): "
                     f"{_describe(record, axles, kind)}\n{header}\n")
            np.savetxt(fh, body, delimiter=",", fmt="%.12g")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out, kind
