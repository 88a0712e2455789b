"""Units of measured channels: recognised from their spelling, converted to SI.

Standard library only (the Road FMU's CSV replay uses it). Every unit maps to a quantity and a
factor to its SI unit (value_SI = factor × value):

- acceleration, SI m/s²: ``m/s²`` (also ``m/s^2``, ``m/s2``, ``m s^-2``, ``m*s^-2``,
  ``m/sec^2``), ``mm/s²``, ``cm/s²``, ``g`` (also ``g0``, ``gn``, ``G``; standard gravity
  9.80665 m/s², ISO 80000-3 / CGPM 1901), ``mg`` (10⁻³ g);
- displacement, SI m: ``m``, ``cm``, ``mm``, ``µm`` (also ``um``);
- time, SI s: ``s`` (also ``sec``), ``ms``, ``µs`` (also ``us``), ``min``, ``h``.

A header carries its unit at its end in brackets or parentheses (``Acc Z [m/s²]``,
``acc_z (g)``, ``Time [ms]``): `split_name_unit`.
"""
from __future__ import annotations

import re

STANDARD_GRAVITY = 9.80665  # m/s², ISO 80000-3 (3rd CGPM, 1901)

ACCELERATION, DISPLACEMENT, TIME = "acceleration", "displacement", "time"
SI = {ACCELERATION: "m/s²", DISPLACEMENT: "m", TIME: "s"}

_ACC = {"m/s²": 1.0, "mm/s²": 1e-3, "cm/s²": 1e-2, "g": STANDARD_GRAVITY,
        "mg": 1e-3 * STANDARD_GRAVITY}
_DISP = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "µm": 1e-6}
_TIME = {"s": 1.0, "ms": 1e-3, "µs": 1e-6, "min": 60.0, "h": 3600.0}
_ALIASES = {"g0": "g", "gn": "g", "sec": "s", "us": "µs", "um": "µm", "μs": "µs", "μm": "µm"}
_UNIT_AT_END = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\[\]]*)\]|\((?P<p>[^()]*)\))\s*$")


def normalise(unit: str) -> str:
    """A unit's spelling reduced to the keys of this module: ``m/s^2``, ``m/s2``, ``m s-2``,
    ``m*s^-2`` → ``m/s²``; ``G``, ``g0`` → ``g``; white space and case of the prefix dropped
    where unambiguous (``MM`` stays unknown: mega-metre is not mm).

    Parameters
    ----------
    unit : str
        The unit as written.

    Returns
    -------
    str
    """
    u = unit.strip().replace("μ", "µ")
    if u in ("G",):
        return "g"
    u = re.sub(r"\s+", "", u)
    u = u.replace("sec", "s") if u not in ("sec",) else u
    u = re.sub(r"/s(\^?2|²)$", "/s²", u)
    u = re.sub(r"[*·.]?s(\^?-2|⁻²)$", "/s²", u)
    return _ALIASES.get(u, u)


def lookup(unit: str) -> tuple[str, float] | None:
    """(quantity, factor to SI) of a unit, None for one not known here (V, °C, km/h, ...).

    Parameters
    ----------
    unit : str
        The unit as written.

    Returns
    -------
    tuple or None
    """
    u = normalise(unit)
    for quantity, table in ((ACCELERATION, _ACC), (DISPLACEMENT, _DISP), (TIME, _TIME)):
        if u in table:
            return quantity, table[u]
    return None


def split_name_unit(header: str) -> tuple[str, str | None]:
    """A header's name and the unit at its end in brackets or parentheses
    (``'Acc Z [m/s²]'`` → ``('Acc Z', 'm/s²')``, ``'acc_z (g)'`` → ``('acc_z', 'g')``);
    (header, None) without one. Only a known unit is split off (``'pelvis (left)'`` stays
    whole) unless it is written in square brackets.

    Parameters
    ----------
    header : str
        Column header.

    Returns
    -------
    tuple
        (name, unit or None).
    """
    text = header.strip()
    m = _UNIT_AT_END.match(text)
    if not m or not m.group("name"):
        return text, None
    unit = m.group("b") if m.group("b") is not None else m.group("p")
    if m.group("p") is not None and lookup(unit) is None:
        return text, None
    return m.group("name").strip(), unit.strip()


def describe(quantity: str) -> str:
    """The units accepted for a quantity, for messages (``m/s², mm/s², cm/s², g, mg``)."""
    table = {ACCELERATION: _ACC, DISPLACEMENT: _DISP, TIME: _TIME}[quantity]
    return ", ".join(table)
