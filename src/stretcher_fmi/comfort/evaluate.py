"""Comfort evaluation of a recumbent patient and a seated attendant; isolation and shock figures.

Postures (`POSTURES`: location_axis → (weighting, axis factor k)); axes are the vehicle's
(x forward, y left, z up), so "z" is vertical whatever the body's own axes are:

- recumbent, after ISO 2631-1:1997 Tables 1 and 2 and 8.2: under the pelvis Wd, Wd, Wk for
  x, y, z with k = 1 (Table 1: "horizontal recumbent" Wd, "vertical recumbent (except head)"
  Wk); under the head Wj vertical (Table 2); at the feet Wk vertical ("vertical recumbent").
  The total value a_v combines the pelvis axes only; head and feet are reported on their own,
  as ISO 2631-1 gives no factors to add them. GB/T 18368-2001 (comfort evaluation of
  whole-body vibration in the recumbent position) is the standard the thesis used for this; we
  have no copy, so its locations, factors and any head/feet combination could not be
  confirmed and are not used.
- seated, ISO 2631-1:1997 8.2 (comfort): seat surface x, y, z Wd, Wd, Wk with k = 1, 1, 1;
  seat-back x Wc (k = 0.8), y, z Wd (k = 0.5, 0.4); feet x, y, z Wk (k = 0.25, 0.25, 0.4).
  Point totals per location and the overall total √Σ(point totals²) (8.2).
  GB/T 4970-1996 and QC/T 677-2001 (random-input running tests: cars, sleeper buses) follow
  ISO 2631-1 per the thesis; their own factors could not be confirmed (no copy).

Isolation efficiency η = (1 − a_w,deck / a_w,floor) × 100 %, design target ≥ 30 % (thesis);
undefined (None) below a floor a_w of 1e-6 m/s² (`ratios`).
Shock (thesis, Simulink bump/pit study): peak accelerations, shock efficiency
(1 − peak deck / peak floor) × 100 %, peak relative displacement, settling time of the response
to 5 % of its peak (time from the peak until it stays within ±5 % of the peak value; "not
settled" — inf, None in summaries — unless that quiet tail lasts ≥ 10 % of the record).
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping

import numpy as np

from ..errors import InputError
from . import metrics as m
from .csvio import read_signal_csv  # noqa: F401  (the loader lives in csvio; re-exported here)
from .octave import resolved, third_octave
from .ratios import efficiency_pct
from .weighting import apply_weighting, get_weighting

POSTURES: dict[str, dict[str, tuple[str, float]]] = {
    "recumbent": {
        "pelvis_x": ("Wd", 1.0), "pelvis_y": ("Wd", 1.0), "pelvis_z": ("Wk", 1.0),
        "head_z": ("Wj", 1.0), "feet_z": ("Wk", 1.0),
    },
    "seated": {
        "seat_x": ("Wd", 1.0), "seat_y": ("Wd", 1.0), "seat_z": ("Wk", 1.0),
        "back_x": ("Wc", 0.8), "back_y": ("Wd", 0.5), "back_z": ("Wd", 0.4),
        "feet_x": ("Wk", 0.25), "feet_y": ("Wk", 0.25), "feet_z": ("Wk", 0.4),
    },
}
# locations whose axes form the total value a_v of each posture
TOTAL_LOCATIONS = {"recumbent": ("pelvis",), "seated": ("seat", "back", "feet")}
ISOLATION_TARGET = 30.0  # %, the thesis's design requirement

_NAME = re.compile(r"^(?P<loc>[a-z][a-z0-9]*?)(?:_?a)?_?(?P<axis>[xyz])$")
# the project's compare.csv: deck_az_WireRope (an acceleration marked "_a", then a label)
_LABELLED = re.compile(r"^(?P<loc>[a-z][a-z0-9]*?)_a(?P<axis>[xyz])_[a-z]\w*$")
# locations that name another quantity along an axis (the Isolator's defl1_z, force1_z)
_NOT_ACCELERATION = re.compile(
    r"^(defl|deflection|disp|displacement|force|stroke|travel|pos|position|vel|velocity|"
    r"angle|rot|rotation|moment|torque)\d*$")


STANDARD_GRAVITY = 9.80665  # m/s² per g (ISO 80000-3)
# a column whose name ends in a unit of g holds g, not m/s²: converted, and said so
_G_UNITS = {"g": STANDARD_GRAVITY, "mg": 1e-3 * STANDARD_GRAVITY}
_UNIT_SUFFIX = re.compile(r"^[a-z][a-z0-9]*?_?a?_?[xyz]_(?P<unit>g|mg)$")


def g_unit(name: str) -> tuple[str, float] | None:
    """(unit, factor to m/s²) of an acceleration column named in g (deck_az_g,
    Occupant.pelvis_ax_mg); None for one in m/s² (every name without such a suffix).

    Parameters
    ----------
    name : str
        Column name.

    Returns
    -------
    tuple of (str, float) or None
    """
    mt = _UNIT_SUFFIX.match(channel_base(name))
    return (mt.group("unit"), _G_UNITS[mt.group("unit")]) if mt else None


def channel_base(name: str) -> str:
    """A column name without the FMU instance ('Occupant.deck_az' → 'deck_az'), a logger's
    channel group ('Floor/acc_z' → 'acc_z') and a ':label' suffix (shock.csv's
    'deck_az:Damped'), in lower case, blanks and hyphens as '_' ('Acc Z' → 'acc_z').

    Parameters
    ----------
    name : str
        Column name.

    Returns
    -------
    str
    """
    base = name.strip().split(":", 1)[0]
    base = base.rsplit("/", 1)[-1]  # a logger's group/name
    return re.sub(r"[\s\-]+", "_", base.rsplit(".", 1)[-1].strip().lower())


def parse_channel(name: str) -> tuple[str, str] | None:
    """(location, axis) of an acceleration from names like pelvis_az, seat_z, back_x, headaz,
    Occupant.deck_az, deck_az:Damped, deck_az_WireRope; None if the name has no axis or
    names another quantity (defl1_z, force1_z).

    Parameters
    ----------
    name : str
        Column name.

    Returns
    -------
    tuple of str or None
        (location, axis), axis one of "x", "y", "z".
    """
    base = channel_base(name)
    mt = _NAME.match(base) or _LABELLED.match(base)
    if not mt or _NOT_ACCELERATION.match(mt.group("loc")):
        return None
    return mt.group("loc"), mt.group("axis")


def default_weighting(name: str, posture: str = "recumbent") -> str:
    """Weighting for a channel name: the posture's table, else head* → Wj, *z → Wk, *x/*y → Wd.

    Parameters
    ----------
    name : str
        Channel name.
    posture : str, optional
        "recumbent" (default) or another posture of ``POSTURES``.

    Returns
    -------
    str
        Weighting name.
    """
    key = canonical_key(name)
    table = POSTURES[_posture(posture)]
    if key in table:
        return table[key][0]
    parsed = parse_channel(name)
    if parsed is None:
        raise InputError(f"cannot infer a weighting for column {name!r}: "
                         f"give it as columns {name}=Wk (or Wd, Wj ...)", names=("columns",))
    if parsed[0].startswith("head"):
        return "Wj"
    return "Wk" if parsed[1] == "z" else "Wd"


def canonical_key(name: str) -> str | None:
    """The channel's "location_axis" key (e.g. 'Occupant.pelvis_az' → 'pelvis_z').

    Parameters
    ----------
    name : str
        Column name.

    Returns
    -------
    str or None
        None when ``parse_channel`` finds no acceleration.
    """
    parsed = parse_channel(name)
    return f"{parsed[0]}_{parsed[1]}" if parsed else None


def _posture(posture: str) -> str:
    if posture not in POSTURES:
        raise InputError(f"unknown posture {posture!r} (use {' or '.join(POSTURES)})")
    return posture


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def weighted_rms(signal, fs: float, weighting, method: str = "fft") -> float:
    """Frequency-weighted r.m.s. a_w (m/s²) of an acceleration signal (ISO 2631-1 6.1).

    Parameters
    ----------
    signal : array_like
        Acceleration (m/s²).
    fs : float
        Sample rate (Hz).
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    method : {"fft", "sos"}, optional
        As in ``weighting.apply_weighting`` (default "fft").

    Returns
    -------
    float
        a_w (m/s²).
    """
    return m.rms(apply_weighting(signal, fs, weighting, method))


def summarize_channel(signal, fs: float, weighting, method: str = "fft", tau: float = 1.0,
                      f_low: float = 0.5, f_high: float = 80.0) -> dict:
    """All comfort figures of one acceleration channel, JSON-ready (None for ±inf/NaN).

    method: "fft" (exact analog weighting, default) or "sos" (causal digital filter), see
    `stretcher_fmi.comfort.weighting.apply_weighting`.

    Keys: weighting, aw, vdv, mtvv, crest_factor, comfort, level_db, msdv, peak_weighted,
    duration_s, adequacy {…}, aw_third_octave, third_octave {centre_hz, rms, weighted_rms,
    resolved}. `third_octave.rms` is the unweighted band r.m.s.; aw_third_octave the
    band-method a_w; `resolved` False for a band narrower than the record's 1/T.

    Parameters
    ----------
    signal : array_like
        Acceleration (m/s²).
    fs : float
        Sample rate (Hz).
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    method : {"fft", "sos"}, optional
        Weighting method (default "fft").
    tau : float, optional
        Integration time τ of the running r.m.s. (s, default 1).
    f_low, f_high : float, optional
        1/3-octave range (Hz, default 0.5 to 80).

    Returns
    -------
    dict
        The keys above.
    """
    w = get_weighting(weighting)
    x = np.asarray(signal, dtype=float)
    aw_t = apply_weighting(x, fs, w, method)
    aw = m.rms(aw_t)
    bands = third_octave(x, fs, f_low, f_high)
    return {
        "weighting": w.name,
        "aw": aw,
        "vdv": m.vdv(aw_t, fs),
        "mtvv": m.mtvv(aw_t, fs, tau),
        "crest_factor": m.crest_factor(aw_t),
        "comfort": m.comfort_label(aw),
        "level_db": _finite(m.level_db(aw)),
        "msdv": m.msdv(aw_t, fs),
        "peak_weighted": float(np.max(np.abs(aw_t))),
        "duration_s": x.size / float(fs),
        "adequacy": m.adequacy(aw_t, fs, tau),
        "aw_third_octave": bands.aw(w),
        "third_octave": {"centre_hz": bands.centre_hz.tolist(), "rms": bands.rms.tolist(),
                         "weighted_rms": bands.weighted(w).tolist(),
                         "resolved": resolved(bands.band, x.size / float(fs)).tolist()},
    }


def evaluate_posture(signals: Mapping[str, np.ndarray], fs: float, posture: str = "recumbent",
                     method: str = "fft") -> dict:
    """Evaluate channels named by location and axis (pelvis_az, seat_x, ...) for a posture.

    Returns {"posture", "channels": {name: summary + "k"}, "point_values": {location: a_v},
    "total_value", "total_comfort"}; names the posture does not know raise InputError.

    Parameters
    ----------
    signals : mapping
        Channel name -> acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).
    posture : str, optional
        Posture (default "recumbent").
    method : {"fft", "sos"}, optional
        Weighting method (default "fft").

    Returns
    -------
    dict
        As above.

    Raises
    ------
    InputError
        For an unknown posture or a channel it does not know.
    """
    table = POSTURES[_posture(posture)]
    channels, by_location = {}, {}
    for name, sig in signals.items():
        key = canonical_key(name)
        if key not in table:
            raise InputError(f"channel {name!r} is not a {posture} location/axis "
                             f"(known: {', '.join(table)})")
        weighting, k = table[key]
        summary = summarize_channel(sig, fs, weighting, method)
        summary["k"] = k
        channels[name] = summary
        loc = key.split("_")[0]
        if loc in TOTAL_LOCATIONS[posture]:
            by_location.setdefault(loc, {})[key] = summary["aw"]
    points = {loc: m.total_value(vals, {kk: table[kk][1] for kk in vals})
              for loc, vals in by_location.items()}
    total = math.sqrt(sum(v * v for v in points.values())) if points else None
    return {"posture": posture, "channels": channels, "point_values": points,
            "total_value": total,
            "total_comfort": m.comfort_label(total) if total is not None else None}


def isolation_efficiency(aw_deck: float, aw_floor: float) -> float | None:
    """η = (1 − a_w,deck / a_w,floor) × 100 %; None when the floor a_w is below the
    excitation floor (`ratios.EXCITATION_FLOOR`, 1e-6 m/s²): no vibration to isolate.

    Parameters
    ----------
    aw_deck, aw_floor : float
        Weighted r.m.s. of deck and floor (m/s²).

    Returns
    -------
    float or None
        η (%).
    """
    return efficiency_pct(aw_deck, aw_floor)


def isolation_report(deck, floor, fs: float, weighting="Wk", target: float = ISOLATION_TARGET,
                     method: str = "fft") -> dict:
    """Weighted r.m.s. of deck and floor accelerations, η and whether it meets the target.

    Parameters
    ----------
    deck, floor : array_like
        Accelerations (m/s²).
    fs : float
        Sample rate (Hz).
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object. (default "Wk").
    target : float, optional
        Required η (%, default ISOLATION_TARGET).
    method : {"fft", "sos"}, optional
        Weighting method (default "fft").

    Returns
    -------
    dict
        ``weighting``, ``aw_deck``, ``aw_floor`` (m/s²), ``efficiency_percent``,
        ``target_percent``, ``meets_target`` (None when η is undefined).
    """
    aw_deck = weighted_rms(deck, fs, weighting, method)
    aw_floor = weighted_rms(floor, fs, weighting, method)
    eta = isolation_efficiency(aw_deck, aw_floor)
    return {"weighting": get_weighting(weighting).name, "aw_deck": aw_deck,
            "aw_floor": aw_floor, "efficiency_percent": eta, "target_percent": float(target),
            "meets_target": None if eta is None else eta >= target}


def settling_time(signal, fs: float, fraction: float = 0.05, min_quiet: float = 0.1) -> float:
    """Seconds from the peak of |signal| until it stays within fraction × peak.

    inf when it has not settled: the quiet tail after the last excursion must last at least
    `min_quiet` × the record length (so a record cut off mid-ringing is not called settled).

    Parameters
    ----------
    signal : array_like
        The response.
    fs : float
        Sample rate (Hz).
    fraction : float, optional
        Band, as a fraction of the peak (default 0.05).
    min_quiet : float, optional
        Shortest quiet tail, as a fraction of the record (default 0.1).

    Returns
    -------
    float
        Settling time (s), or inf.
    """
    x = np.abs(np.asarray(signal, dtype=float))
    if x.size == 0:
        raise InputError("settling time of an empty signal")
    p = int(np.argmax(x))
    if x[p] == 0.0:
        return 0.0
    last = int(np.flatnonzero(x > fraction * x[p])[-1])
    if x.size - 1 - last < min_quiet * x.size:
        return math.inf
    return (last + 1 - p) / float(fs)


def shock_metrics(floor_acc, deck_acc, fs: float, relative_displacement=None,
                  fraction: float = 0.05) -> dict:
    """Peak accelerations, shock efficiency (None when the floor's peak is below the
    excitation floor), peak relative displacement, settling time.

    Parameters
    ----------
    floor_acc, deck_acc : array_like
        Accelerations (m/s²).
    fs : float
        Sample rate (Hz).
    relative_displacement : array_like, optional
        Deck minus floor displacement (m).
    fraction : float, optional
        Settling band (default 0.05).

    Returns
    -------
    dict
        ``peak_floor``, ``peak_deck`` (m/s²), ``shock_efficiency_percent``,
        ``settling_time_s`` (None if not settled), ``peak_relative_displacement`` (m or None).
    """
    floor_acc = np.asarray(floor_acc, dtype=float)
    deck_acc = np.asarray(deck_acc, dtype=float)
    peak_floor = float(np.max(np.abs(floor_acc)))
    peak_deck = float(np.max(np.abs(deck_acc)))
    out = {"peak_floor": peak_floor, "peak_deck": peak_deck,
           "shock_efficiency_percent": efficiency_pct(peak_deck, peak_floor),
           "settling_time_s": _finite(settling_time(deck_acc, fs, fraction)),
           "peak_relative_displacement": None}
    if relative_displacement is not None:
        out["peak_relative_displacement"] = float(np.max(np.abs(
            np.asarray(relative_displacement, dtype=float))))
    return out
