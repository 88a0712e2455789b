"""The semi-active recommendation against its target, measured one change at a time on its
worst verification drive on the monolithic screen (`semi_physics`): an ideal valve, its
passive spring, the ideal skyhook on the same spring, the c_max lock (`lock_figures`), each
other command law at the best of a short scan of its gain (`LAW_SCANS`, `best_of_law`), and
the spring made softer (`SPRING_FACTORS`, `spring_row`): whether the stroke or the levelling
actuator holds it, and what a longer actuator buys (`actuator_need`). Figures for the report
(``design_report``), never fatal: a drive that cannot run is a row with its error.
"""
from __future__ import annotations

from .design_eval import EvalSpec
from .design_space import drive_rank
from .robust import DEFAULT_MASSES


def semi_physics(rec: dict, duration: float, masses=DEFAULT_MASSES) -> dict:
    """What holds the semi-active recommendation below its target, measured on its worst
    verification drive (its road, patient and road seed, the verification's duration) on
    the monolithic screen, each drive one change away from the design:

    - "design": the design as verified (the screen's figure beside the FMU's);
    - "ideal_valve": valve_tau = 0, the coefficient at its command at once: the lag's cost;
    - "passive": c_sky = 0, the valve held at c_min: the passive spring it contains, what
      the skyhook earns over it;
    - "ideal_skyhook": the same spring, damper and gain as a force that may also push
      (ActiveSkyhook: kz, cz, c_sky; no lag, no force or power limit): what a damper, which
      only dissipates and is clipped to [c_min, c_max], cannot give;
    - "laws": each other command law (``LAW_SCANS``) on the same spring, valve and
      [c_min, c_max], the best of a short scan of its own gain (contact-free first): what
      changing the law alone would give.
    - "springs": the design with its spring kz scaled by ``SPRING_FACTORS``, each on the
      worst drive (η) and on the verification drive that needed the most stroke (stroke,
      limiter contacts): whether a softer spring, which isolates more, fits the stroke.

    From the design's and its passive spring's records (``lock_figures``): the share of
    time the clipped command sits at c_max and the Wk-weighted deck acceleration variance
    10–80 Hz against the floor's (at each zero crossing of l̇ the command c_sky·v/l̇ runs
    to c_max and the valve ties the deck to the floor)."""
    wd = (rec.get("verification") or {}).get("worst_drive")
    if wd is None:
        return {"error": "no verification drive"}
    road, mass, seed, dur = wd["road"], wd["patient_mass"], wd["seed"], duration
    d = dict(rec["design"])
    from stretcher_fmi.isolators import VARIANTS
    cls = VARIANTS[rec["variant"]]
    get = lambda n: float(d.get(f"Isolator.{n}", cls.parameter_spec(n).default))  # noqa: E731
    sky = {"Isolator.kz": get("kz"), "Isolator.cz": get("cz"), "Isolator.c_sky": get("c_sky"),
           "Isolator.act_bandwidth": 0.0, "Isolator.act_force_max": 1e9,
           "Isolator.act_power_max": 1e9}
    cases = {"design": (rec["variant"], d),
             "ideal_valve": (rec["variant"], {**d, "Isolator.valve_tau": 0.0}),
             "passive": (rec["variant"], {**d, "Isolator.c_sky": 0.0}),
             "ideal_skyhook": ("ActiveSkyhook", sky)}
    out = {"road": road, "patient_mass": mass, "seed": seed, "duration_s": dur,
           "screen": "monolithic", "valve_tau_s": get("valve_tau"),
           "c_sky": get("c_sky"), "c_min": get("c_min"), "c_max": get("c_max"),
           "fmu_pelvis_eta_pct": wd["pelvis_efficiency_pct"],
           "fmu_eta_pct": wd["efficiency_pct"]}
    for name, (variant, design) in cases.items():
        row, dr = screen_drive_row(variant, design, road, mass, seed, dur)
        if name in ("design", "passive") and dr is not None:
            row.update(lock_figures(dr, get("c_sky") if name == "design" else 0.0,
                                    get("c_min"), get("c_max")))
        out[name] = row
    out["laws"] = [best_of_law(rec["variant"], d, law, label, settings(get), road, mass, seed,
                               dur)
                   for law, label, settings in LAW_SCANS if law != int(get("control_law"))]
    sd = (rec.get("verification") or {}).get("stroke_drive") or wd
    out["stroke_drive"] = {"road": sd["road"], "patient_mass": sd["patient_mass"],
                           "seed": sd["seed"]}
    masses = (rec.get("verification") or {}).get("masses") or masses
    out["springs"] = [spring_row(rec["variant"], d, f * get("kz"), f, wd, sd, dur, masses)
                      for f in SPRING_FACTORS]
    return out


def best_of_law(variant, design, law, label, settings, road, mass, seed, dur) -> dict:
    """The best (contact-free first, then pelvis η) of one command law's scan on the
    monolithic screen, on the worst verification drive."""
    best, tried = None, []
    for setting in settings:
        row, _ = screen_drive_row(variant, {**design, "Isolator.control_law": law, **setting},
                                   road, mass, seed, dur)
        row["setting"] = setting
        tried.append(row)
        if "error" not in row and (best is None or drive_rank(row) > drive_rank(best)):
            best = row
    return {"law": law, "label": label, "best": best, "tried": tried}


def screen_drive_row(variant, design, road, mass, seed, dur):
    """(figures, the drive) of one design on one drive (road, patient, road seed) on the
    monolithic screen: pelvis and deck η, stroke against the clearance, limiter contacts; a
    design that cannot be driven gives ({"error": ...}, None): a figure for the report, never
    fatal."""
    from .design_eval import drive, road_metrics, static_state
    spec = EvalSpec(isolator=variant, roads=(road,), duration=dur, backend="monolithic",
                    overrides=(("Road.seed", int(seed)),)).at_mass(mass)
    try:
        clr = static_state(spec, design)[1] * 1e-3
        dr = drive(spec, road, design)
    except Exception as exc:  # noqa: BLE001 - a figure for the report, never fatal
        return {"error": " ".join(str(exc).split())}, None
    m = road_metrics(dr, clr)
    row = {k: m[k] for k in ("pelvis_efficiency_pct", "efficiency_pct", "stroke_mm", "contacts")}
    row["clearance_mm"] = clr * 1e3
    return row, dr


# the spring of the semi-active recommendation scaled by these, beside it (``spring_row``)
SPRING_FACTORS = (0.7, 0.85, 1.0)


def spring_row(variant, design, kz, factor, worst, stroke, dur, masses=()) -> dict:
    """The design at spring `kz`: pelvis and deck η on the `worst` drive, stroke against the
    clearance and limiter contacts on the `stroke` drive (each a verification drive: road,
    patient_mass, seed), both on the monolithic screen; first its static state with each of
    the verification's patients (`masses`), which a spring too soft for one of them fails.
    A levelled support whose actuator cannot level the spring gets, beside its error, the
    same drives with the actuator it would need ("longer_actuator": `level_stroke` the
    largest static mount load / kz, rounded up to 10 mm): what a longer actuator buys."""
    from .design_eval import static_state
    d = {**design, "Isolator.kz": kz}
    for m in sorted(masses, reverse=True):  # the heaviest is the likeliest to fail
        try:
            static_state(EvalSpec(isolator=variant, roads=(stroke["road"],)).at_mass(m), d)
        except Exception as exc:  # noqa: BLE001 - a row of the report, never fatal
            row = {"factor": factor, "kz": kz,
                   "error": f"with the {m:g} kg patient: " + " ".join(str(exc).split())}
            need = actuator_need(variant, d, stroke["road"], masses)
            if need is not None and need > float(d.get("Isolator.level_stroke", 0.15)):
                longer = _spring_drives(variant, {**d, "Isolator.level_stroke": need}, worst,
                                        stroke, dur)
                row["longer_actuator"] = {"level_stroke_m": need, **longer}
            return row
    return {"factor": factor, "kz": kz, **_spring_drives(variant, d, worst, stroke, dur)}


def _spring_drives(variant, d, worst, stroke, dur) -> dict:
    on_worst, _ = screen_drive_row(variant, d, worst["road"], worst["patient_mass"],
                                    worst["seed"], dur)
    same = all(worst[k] == stroke[k] for k in ("road", "patient_mass", "seed"))
    st = on_worst if same else screen_drive_row(variant, d, stroke["road"],
                                                 stroke["patient_mass"], stroke["seed"], dur)[0]
    if "error" in on_worst or "error" in st:
        return {"error": on_worst.get("error") or st.get("error")}
    return {"pelvis_efficiency_pct": on_worst["pelvis_efficiency_pct"],
            "efficiency_pct": on_worst["efficiency_pct"], "stroke_mm": st["stroke_mm"],
            "clearance_mm": st["clearance_mm"], "contacts": st["contacts"]}


def actuator_need(variant, design, road, masses) -> float | None:
    """The levelling actuator stroke (m) the heaviest of `masses` needs on this design's
    spring — its largest static mount load / kz, rounded up to 10 mm — or None for a support
    that does not level (or a load that no actuator in `level_stroke`'s range holds)."""
    import math

    from stretcher_fmi.isolators import VARIANTS

    from ..cosim.scenario import prepare
    cls = VARIANTS[variant]
    if "level_stroke" not in {sp.name for sp in cls.parameter_specs()}:
        return None
    top = cls.parameter_spec("level_stroke").max
    need = 0.0
    for m in masses:
        spec = EvalSpec(isolator=variant, roads=(road,)).at_mass(m)
        try:
            _, params = prepare(spec.scenario(road, {**design, "Isolator.level_stroke": top},
                                              duration=1.0), check_step=False)
        except Exception:  # noqa: BLE001 - no actuator in range holds it
            return None
        iso = params["Isolator"]
        need = max([need] + [iso.get(f"static_load{j}", 0.0) / iso["kz"] for j in range(1, 5)])
    need = math.ceil(need * 100.0 - 1e-9) / 100.0
    return need if 0.0 < need <= top else None


# the other command laws of a semi-active damper (isolators.variants.SKYHOOK_PARAMS,
# control_law), each with the short scan of its own gain the report measures on the same
# spring: (law, label, settings(get) -> [{"Isolator.<gain>": value}, ...])
LAW_SCANS = (
    (0, "clipped skyhook", lambda get: [{}]),
    (1, "no-jerk skyhook (c = G·abs(v_deck))",
     lambda get: [{"Isolator.nojerk_gain": g} for g in (1500.0, 3000.0, 6000.0, 12000.0, 25000.0)]),
    (2, "band-limited skyhook (v_deck low-passed at 3 Hz)",
     lambda get: [{"Isolator.sky_band": 3.0, "Isolator.c_sky": f * get("c_sky")}
                  for f in (0.5, 1.0, 2.0)]),
    (3, "mixed skyhook / acceleration-driven damper",
     lambda get: [{"Isolator.shadd_alpha": a} for a in (0.0, 1.0, 2.0, 5.0, 20.0)]),
)


def lock_figures(drive, c_sky: float, c_min: float, c_max: float,
                 band=(10.0, 80.0), skip_s: float = 1.0) -> dict:
    """The clipped skyhook's lock in one record (mount 1; the first ``skip_s`` of fade-in left
    out): the share of time its command c_sky·v/l̇ (v the deck end's velocity, l̇ = v − the
    floor's, the levelling rate of a few mm/s neglected) sits at c_max, the share at c_min
    (below it, or of the wrong sign: the force the damper cannot give), and the Wk-weighted
    deck and floor acceleration variances in ``band`` (Welch, (m/s²)²)."""
    import numpy as np
    from scipy.signal import welch

    from stretcher_fmi.comfort.evaluate import apply_weighting
    t = np.asarray(drive.t)
    fs = 1.0 / (t[1] - t[0])
    keep = t >= skip_s
    out = {}
    v, vf = drive.get("Occupant.top1_vz"), drive.get("Vehicle.mount1_vz")
    if v is not None and vf is not None and c_sky > 0.0:
        v, vr = v[keep], (v - vf)[keep]
        with np.errstate(divide="ignore", invalid="ignore"):
            cmd = np.where(vr != 0.0, c_sky * v / vr, np.inf * np.sign(v))
        out["share_at_c_max"] = float(np.mean(cmd >= c_max))
        out["share_at_c_min"] = float(np.mean(cmd <= c_min))
    for key, label in (("deck", "Occupant.deck_az"), ("floor", "Vehicle.floor_az")):
        a = drive.get(label)
        if a is None:
            continue
        w = apply_weighting(np.asarray(a, float), fs, "Wk")[keep]
        f, P = welch(w - w.mean(), fs=fs, nperseg=min(len(w), 4096))
        m = (f >= band[0]) & (f <= band[1])
        out[f"{key}_var_{band[0]:g}_{band[1]:g}_hz"] = float(np.trapezoid(P[m], f[m]))
    return out
