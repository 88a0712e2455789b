"""Frequency weightings against the tabulated factors of ISO 2631-1:1997 (Tables 3 and 4).

The factors below are the standard's (× 1000, at the nominal 1/3-octave centres), not values
computed by the code. Notes on the tables:
- Wd at 10 Hz: the printed factor 212 contradicts the printed level −13.91 dB (= 0.202) and its
  neighbours; the level column is held here (0.202).
- We and Wj are held from 0.1 to 80 Hz only, and Wj at 4 Hz is left out: we are not sure of
  those printed values.
- Wb is not in ISO 2631-1:1997 (ISO 2631-4 / BS 6841); we do not hold its table, so Wb is
  checked against the BS 6841 asymptotic definition (0.4 below 2 Hz, f/5 to 5 Hz, 1 to 16 Hz,
  16/f above) at points away from the corners, within ±1 dB, and its digital form against its
  analog formula only.
Tolerances: analog ±0.1 dB everywhere (the tables round to 3 significant digits, ≤ 0.05 dB);
digital the same ±0.1 dB, besides the ISO 8041 ±1 dB from 0.63 to 63 Hz.
"""
import math

import numpy as np
import pytest

from stretcher_fmi.comfort import weighting as W
from stretcher_fmi.errors import InputError

NOMINAL = [0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5,
           3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0,
           80.0, 100.0, 125.0, 160.0, 200.0, 250.0, 315.0, 400.0]

TABLE = {
    # ISO 2631-1:1997 Table 3
    "Wk": [31.2, 48.6, 79.0, 121, 182, 263, 352, 418, 459, 477, 482, 484, 494, 531, 631, 804,
           967, 1039, 1054, 1036, 988, 902, 768, 636, 513, 405, 314, 246, 186, 132, 88.7, 54.0,
           28.5, 15.2, 7.90, 3.98, 1.95],
    "Wd": [62.4, 97.3, 158, 243, 365, 530, 713, 853, 944, 992, 1011, 1008, 968, 890, 776, 642,
           512, 409, 323, 253, 202, 161, 125, 100, 80.0, 63.2, 49.4, 38.8, 29.5, 21.1, 14.1,
           8.63, 4.55, 2.43, 1.26, 0.64, 0.31],
    # ISO 2631-1:1997 Table 4
    "Wc": [62.4, 97.2, 158, 243, 364, 527, 708, 843, 929, 972, 991, 1000, 1007, 1012, 1017,
           1022, 1024, 1013, 974, 891, 776, 647, 512, 409, 325, 256, 199, 156, 118, 84.4, 56.7,
           34.5, 18.2, 9.71, 5.06, 2.55, 1.25],
    "We": [62.5, 97.5, 159, 245, 368, 536, 723, 862, 939, 941, 880, 772, 632, 512, 409, 323,
           253, 202, 160, 125, 100, 80.1, 62.5, 50.0, 39.9, 31.6, 24.7, 19.4, 14.8, 10.5],
    "Wj": [31.0, 48.3, 78.5, 120, 181, 262, 351, 417, 458, 478, 484, 485, 483, 482, 489, 524,
           None, 793, 946, 1017, 1030, 1026, 1018, 1012, 1007, 1001, 991, 972, 931, 843],
}
# Wf (motion sickness), ISO 2631-1:1997 Table 3, 0.02-4 Hz
WF_FREQ = [0.02, 0.025, 0.0315, 0.04, 0.05, 0.063, 0.08, 0.1, 0.125, 0.16, 0.2, 0.25, 0.315,
           0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0]
WF = [24.2, 37.7, 59.7, 97.1, 157, 267, 461, 695, 895, 1006, 992, 854, 619, 384, 224, 116,
      53.0, 23.5, 9.98, 3.77, 1.55, 0.64, 0.25, 0.097]


def table_points(name):
    if name == "Wf":
        return np.array(WF_FREQ), np.array(WF) / 1000.0
    pts = [(f, v) for f, v in zip(NOMINAL, TABLE[name]) if v is not None]
    f, v = zip(*pts)
    return np.array(f), np.array(v) / 1000.0


def db(x):
    return 20.0 * np.log10(x)


TABLED = ["Wk", "Wd", "Wc", "We", "Wj", "Wf"]


@pytest.mark.parametrize("name", TABLED)
def test_analog_matches_iso_table(name):
    f, tab = table_points(name)
    err = db(W.magnitude(name, f) / tab)
    assert np.max(np.abs(err)) < 0.1, dict(zip(f[np.abs(err) >= 0.1], err[np.abs(err) >= 0.1]))


@pytest.mark.parametrize("fs", [100.0, 10000.0])
@pytest.mark.parametrize("name", TABLED)
def test_digital_matches_iso_table(name, fs):
    f, tab = table_points(name)
    keep = f < 0.9 * fs / 2  # 100 Hz: up to 40 Hz
    f, tab = f[keep], tab[keep]
    err = db(np.abs(W.digital_response(name, fs, f)) / tab)
    assert np.max(np.abs(err)) < 0.1
    iso = (f >= 0.63) & (f <= 63.0)
    assert np.all(np.abs(err[iso]) <= 1.0)  # ISO 8041 tolerance


# BS 6841 asymptotic Wb, at points away from its corners (2, 5, 16 Hz)
WB_ASYMPTOTE = [(1.0, 0.4), (1.6, 0.4), (3.15, 3.15 / 5), (6.3, 1.0), (8.0, 1.0), (10.0, 1.0),
                (31.5, 16 / 31.5), (40.0, 0.4), (50.0, 16 / 50)]


def test_wb_analog_near_bs6841_asymptotes():
    f, asym = np.array(WB_ASYMPTOTE).T
    assert np.all(np.abs(db(W.magnitude("Wb", f) / asym)) <= 1.0)


@pytest.mark.parametrize("name", list(W.WEIGHTINGS))
@pytest.mark.parametrize("fs, lo, hi, bound_db", [(100.0, 0.5, 45.0, 0.005),
                                                   (10000.0, 0.1, 400.0, 0.0001)])
def test_digital_error_stated_in_docstring(name, fs, lo, hi, bound_db):
    if name == "Wf":
        lo, hi = 0.02, 4.0
    f = np.geomspace(lo, hi, 3000)
    err = db(np.abs(W.digital_response(name, fs, f)) / W.magnitude(name, f))
    assert np.max(np.abs(err)) <= bound_db


@pytest.mark.parametrize("fs", [50.0, 100.0, 128.0, 256.0, 512.0, 1000.0, 2000.0, 48000.0])
@pytest.mark.parametrize("name", list(W.WEIGHTINGS))
def test_digital_stable_and_within_iso8041_at_other_rates(name, fs):
    sos = W.digital_sos(name, fs)
    for row in sos:
        assert np.all(np.abs(np.roots(row[3:])) < 1.0)
    lo, hi = (0.63, min(63.0, 0.9 * fs / 2)) if name != "Wf" else (0.02, 4.0)
    f = np.geomspace(lo, hi, 400)
    err = db(np.abs(W.digital_response(name, fs, f)) / W.magnitude(name, f))
    assert np.max(np.abs(err)) < 0.05


def test_band_limits_are_butterworth():
    # Hh and Hl are 2nd-order Butterworth: |H| = 1/√2 at f1 and f2 (before the other factors)
    w = W.WEIGHTINGS["Wd"]
    hh, hl = w.sections()[:2]
    for (_, b, a), f in ((hh, w.f1), (hl, w.f2)):
        s = 2j * math.pi * f
        assert abs(np.polyval(b, s) / np.polyval(a, s)) == pytest.approx(1 / math.sqrt(2), 1e-12)


def test_dc_is_blocked_exactly():
    assert W.magnitude("Wk", 0.0) == 0.0
    x = np.full(5000, 3.7)  # a sensor offset: the filter starts in steady state, no ringing
    for method in ("sos", "fft"):
        assert np.max(np.abs(W.apply_weighting(x, 500.0, "Wk", method))) < 1e-9


def test_names_and_errors():
    assert W.get_weighting("wk").name == "Wk"
    assert W.get_weighting("j").name == "Wj"
    with pytest.raises(InputError, match="unknown frequency weighting"):
        W.get_weighting("Wz")
    with pytest.raises(InputError, match="sample rate"):
        W.digital_sos("Wk", 0.0)
    with pytest.raises(InputError, match="method"):
        W.apply_weighting(np.ones(10), 100.0, "Wk", method="fir")
