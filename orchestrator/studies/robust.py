"""Robust evaluation: one design judged over a set of conditions.

A stretcher carries patients of 50 to 110 kg; a design is only as good as its worst patient.
``design_eval.evaluate`` with ``EvalSpec.masses`` drives the design once per patient mass (the
Occupant's ``patient_mass``; the runner derives each mount's static load from it) on every road
and the bump, and ``aggregate`` folds the per-mass metrics into one value per road and metric:

- the WORST over the masses (default): lowest efficiency, highest a_w, VDV, stroke, power;
- or a stated quantile q (``EvalSpec.quantile``, 0 < q ≤ 0.5) of the unfavourable tail:
  numpy's linearly interpolated q-quantile of an efficiency, the (1 − q)-quantile of a
  quantity to minimise. q → 0 is the worst case; with three masses q = 0.5 is the median.
- counts (limiter contacts) are summed: a contact with any patient is a contact.

An objective without a road then takes the worst road of these (``Objective.value``), so
"efficiency" is the worst road at the worst patient. The static deflection of a design is its
largest over the masses (the heaviest patient, for every passive spring). Which mass was the
worst is kept per road (``worst_mass``), because a designer wants to know who suffers.
"""
from __future__ import annotations

import math

import numpy as np

from stretcher_fmi.errors import InputError

DEFAULT_MASSES = (50.0, 75.0, 110.0)  # kg, the patients an ambulance stretcher carries

# metric key -> +1 larger is better, −1 smaller is better, 0 summed (counts)
ROAD_SENSE = {"efficiency_pct": +1, "pelvis_efficiency_pct": +1, "aw_floor": -1, "aw_deck": -1,
              "aw_pelvis": -1, "aw_head": -1, "vdv_pelvis": -1, "stroke_mm": -1,
              "power_w": -1, "peak_power_w": -1, "contacts": 0}
BUMP_SENSE = {"shock_efficiency_pct": +1, "peak_floor": -1, "peak_deck": -1,
              "settling_time_s": -1, "stroke_mm": -1, "contacts": 0}


def check_masses(masses) -> tuple:
    """The patient masses as floats, refused (one line, exit 2) when empty or not physical."""
    out = tuple(float(m) for m in masses)
    if not out:
        raise InputError("masses: name at least one patient mass", names=("masses",))
    bad = [m for m in out if not (math.isfinite(m) and 0.0 <= m <= 300.0)]
    if bad:
        raise InputError(f"masses: {bad[0]:g} kg is outside 0..300 kg (Occupant.patient_mass)",
                         names=("masses",))
    if len(set(out)) != len(out):
        raise InputError("masses: a patient mass is named twice", names=("masses",))
    return out


def check_quantile(q) -> float | None:
    if q is None:
        return None
    if not (isinstance(q, (int, float)) and 0.0 < q <= 0.5):
        raise InputError(f"quantile must lie in (0, 0.5] (the unfavourable tail; omit it for "
                         f"the worst case), got {q}", names=("quantile",))
    return float(q)


def fold(values: list, sense: int, quantile: float | None):
    """One value from the per-condition values (module docstring); None when none is known."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None
    if sense == 0:
        total = sum(vals)
        return int(total) if all(isinstance(v, int) for v in values if v is not None) else total
    if quantile is None:
        return max(vals) if sense < 0 else min(vals)
    return float(np.quantile(vals, quantile if sense > 0 else 1.0 - quantile))


def _fold_dicts(dicts: list[dict], senses: dict, quantile) -> dict:
    keys = [k for k in dicts[0] if k in senses] if dicts else []
    out = {k: fold([d.get(k) for d in dicts], senses[k], quantile) for k in keys}
    for k in dicts[0] if dicts else ():
        out.setdefault(k, dicts[0][k])  # keys without a sense (labels) from the first
    return out


def aggregate(conditions: list[dict], quantile: float | None) -> dict:
    """{"roads", "bump", "static_mm", "worst_mass"} folded over the conditions (each an
    evaluation of one mass: {"patient_mass", "roads", "bump", "static_mm"})."""
    roads = {}
    worst_mass = {}
    for road in conditions[0]["roads"]:
        per = [c["roads"][road] for c in conditions if road in c["roads"]]
        roads[road] = _fold_dicts(per, ROAD_SENSE, quantile)
        effs = [(c["roads"][road].get("efficiency_pct"), c["patient_mass"]) for c in conditions
                if road in c["roads"] and c["roads"][road].get("efficiency_pct") is not None]
        if effs:
            worst_mass[road] = min(effs)[1]
    bumps = [c["bump"] for c in conditions if c.get("bump")]
    static = [c["static_mm"] for c in conditions if math.isfinite(c["static_mm"])]
    return {"roads": roads, "bump": _fold_dicts(bumps, BUMP_SENSE, quantile) if bumps else None,
            "static_mm": max(static) if static else math.nan, "worst_mass": worst_mass}
