"""Ratios of a response to its excitation (isolation efficiency, shock efficiency,
transmissibility, SEAT), undefined when there is no excitation.

Such a ratio is information only while the excitation is a vibration. On a flat road the
floor and deck a_w are round-off of the static equilibrium (about 1e-15 m/s²: the rounding
of g-sized terms, ε·g ≈ 2e-15), and their ratio is a random number (a flat run printed an
"efficiency" of −102.7 %). Below EXCITATION_FLOOR the ratio is None ("n/a" in text, null in
JSON).

EXCITATION_FLOOR = 1e-6 m/s², the reference acceleration of ISO 1683 (0 dB; the
`level_db` reference): nine orders above that round-off, three below the gentlest road this
tool drives (ISO 8608 class A at 1 km/h: floor a_w,z ≈ 1e-3 m/s²; gravel ≈ 0.8 m/s²), and
four below the threshold of perception (ISO 2631-1 Annex C: a Wk-weighted peak of about
0.015 m/s²). The same floor serves weighted r.m.s. values, peaks and sine amplitudes, all in
m/s².
"""
from __future__ import annotations

import math

from .metrics import LEVEL_REFERENCE

EXCITATION_FLOOR = LEVEL_REFERENCE  # 1e-6 m/s², ISO 1683 (module docstring)


def has_excitation(excitation, floor: float = EXCITATION_FLOOR) -> bool:
    """Whether an excitation magnitude (a_w, peak or amplitude, m/s²; complex: its modulus)
    is a vibration a ratio can be taken against: finite and at least `floor`.

    Parameters
    ----------
    excitation : float or complex
        The magnitude.
    floor : float, optional
        Smallest excitation (m/s², default EXCITATION_FLOOR = 1e-6).

    Returns
    -------
    bool
    """
    x = abs(excitation)
    return bool(math.isfinite(x) and x >= floor)


def response_ratio(response: float, excitation: float,
                   floor: float = EXCITATION_FLOOR) -> float | None:
    """|response| / |excitation|, or None when the excitation is below `floor` (or not a
    finite number): then the ratio carries no information.

    Parameters
    ----------
    response, excitation : float
        Magnitudes (m/s²).
    floor : float, optional
        Smallest excitation (m/s², default EXCITATION_FLOOR = 1e-6).

    Returns
    -------
    float or None
    """
    if not has_excitation(excitation, floor) or not math.isfinite(abs(response)):
        return None
    return abs(response) / abs(excitation)


def efficiency_pct(response: float, excitation: float,
                   floor: float = EXCITATION_FLOOR) -> float | None:
    """(1 − response / excitation) × 100 %, or None below the excitation floor.

    Parameters
    ----------
    response, excitation : float
        Magnitudes (m/s²).
    floor : float, optional
        Smallest excitation (m/s², default EXCITATION_FLOOR = 1e-6).

    Returns
    -------
    float or None
        (%).
    """
    r = response_ratio(response, excitation, floor)
    return None if r is None else (1.0 - r) * 100.0


def no_excitation_note(what: str, excitation: float, floor: float = EXCITATION_FLOOR) -> str:
    """The one-line reason an undefined ratio is shown as n/a.

    Parameters
    ----------
    what : str
        The ratio's name.
    excitation : float
        Its excitation (m/s²).
    floor : float, optional
        Smallest excitation (m/s², default EXCITATION_FLOOR = 1e-6).

    Returns
    -------
    str
    """
    x = abs(float(excitation))
    if not math.isfinite(x):
        return f"n/a (no {what} recorded)"
    return f"n/a ({what} {x:.2g} m/s² is below {floor:g} m/s²: no excitation to isolate)"
