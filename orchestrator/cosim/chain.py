"""The stretcher chain Road -> Vehicle <-> Isolator <-> Occupant as the engine knows it (the
master itself names no instance): the parameters the chain derives (one mount layout for
Vehicle, Isolator and Occupant, the static load of each mount, the Occupant's coupling
tangents), the instances its summary reads, a wiring that differs from the default chain's,
what a run records of it, its rest after initialisation, and its comfort figures (a_w of
floor, deck, pelvis and head, isolation efficiency, deflection, stroke, limiter contacts,
the actuators' supply) with the speed driven."""
from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np

from stretcher_fmi import ports
from stretcher_fmi.errors import InputError
from stretcher_fmi.layout import DEFAULT_MOUNTS, static_mount_loads

from .checks import Physics
from .components import physics_class
from .coupling_check import (ERROR_WARN_PCT, ETA_WARN_POINTS, contact_warning, estimate,
                             eta_shift, linear_chain, round_down, step_for)
from .contract import contract_ports, parameter_names
from .fmu_file import model_description
from .system import System, differs_from_default


def derive_parameters(system: System, params: dict, user: dict, foreign: dict) -> Physics:
    """What the chain derives from the validated parameters (in place), and its physics set up
    once: one mount layout for Vehicle, Isolator and Occupant, then, for an occupant on an
    isolator, each mount's static load; the Isolator set up on those, the Occupant's coupling
    tangents read off it, then the other components. What the user set (`user`, instance ->
    name -> value) is kept; `foreign` (source -> path) are the user's FMUs. A derived value
    is checked once, where it is derived (checks.Physics.build).

    Returns
    -------
    checks.Physics
        Raises InputError naming every instance that could not be set up.
    """
    checked = {inst: dict(values) for inst, values in params.items()}
    share_layout(system, params, user, foreign)
    on_isolator = "Isolator" in params and "Occupant" in params
    if on_isolator:
        static_loads(system, params, user, foreign)
    physics = Physics(system)

    def build(inst):
        mine = checked.get(inst, {})
        physics.build(inst, params[inst], [k for k, v in params[inst].items()
                                           if k not in mine or mine[k] != v])
    if "Isolator" in params:
        build("Isolator")
    for inst in params:
        if inst == "Occupant" and on_isolator:
            coupling_tangents(system, params, user, physics.get("Isolator"))
        if inst != "Isolator":
            build(inst)
    physics.check()
    return physics


def coupling_tangents(system, params, user, isolator) -> None:
    """The Occupant takes the deck's share of each mount's vertical damping force implicitly
    within a step (stretcher_fmi.implicit_coupling) on the tangent of our isolator at rest
    (`isolator`, its physics as set up; SemiActive: the deck moving, as its deck heave is
    read); a user's isolator FMU, or values the user set, are left as they are (0: explicit
    coupling)."""
    from stretcher_fmi.reference.linear_chain import vertical_tangents  # deferred: the references
    occ_cls = physics_class(system.elements["Occupant"].source)
    iso_source = system.elements["Isolator"].source
    if occ_cls is None or isolator is None or \
            "coupling_c1" not in {s.name for s in occ_cls.parameter_specs()}:
        return
    mine = user.get("Occupant", {})
    if any(k.startswith("coupling_") for k in mine):
        return
    with warnings.catch_warnings():  # the design warnings are the set-up isolator's, shown once
        warnings.simplefilter("ignore", RuntimeWarning)
        _, c = vertical_tangents(iso_source, params["Isolator"], moving=True, component=isolator)
    for i in range(ports.N_MOUNTS):
        params["Occupant"][f"coupling_c{i + 1}"] = max(0.0, c[i])

# the instances the run's recording and comfort summary read (RECORDED, summarize)
SUMMARY_INSTANCES = ("Vehicle", "Isolator", "Occupant")


def check_instances(system: System) -> None:
    """A system whose chain lacks an instance the summary reads would run and print '-':
    refused, naming the missing instance and the ones there are."""
    missing = [n for n in SUMMARY_INSTANCES if n not in system.elements]
    if missing:
        raise InputError(f"system '{system.name}' has no component named "
                         f"{' or '.join(repr(m) for m in missing)}: the comfort summary reads "
                         f"{', '.join(SUMMARY_INSTANCES)} (its components: "
                         f"{', '.join(system.elements)})")

def _declares(system, inst, foreign, key) -> bool:
    source = system.elements[inst].source
    if source in foreign:
        return key in parameter_names(foreign[source])
    return physics_class(source) is not None


def share_layout(system, params, user, foreign=None):
    """The mount layout is one parameter set of Vehicle, Isolator and Occupant together:
    a layout value given for one of them applies to all three (a user's FMU where it
    declares the parameter)."""
    keys = {k for inst in user.values() for k in inst if k.startswith("mount") and k.endswith(("_dx", "_dy"))}
    for key in keys:
        value = next(user[i][key] for i in user if key in user[i])
        for inst in ("Vehicle", "Isolator", "Occupant"):
            if inst in params and _declares(system, inst, foreign or {}, key):
                params[inst][key] = value


def static_loads(system, params, user, foreign=None):
    foreign = foreign or {}
    occ_cls = physics_class(system.elements["Occupant"].source)
    iso_source = system.elements["Isolator"].source
    iso_cls = physics_class(iso_source)
    if occ_cls is None or (iso_cls is None and iso_source not in foreign):
        return
    names = lambda cls: {s.name for s in cls.parameter_specs()}  # noqa: E731
    if iso_cls is not None:
        iso_names = names(iso_cls)
        iso = {s.name: s.default for s in iso_cls.parameter_specs()}
    else:  # a user's FMU: its declared parameters and their start values
        iso = _start_values(foreign[iso_source])
        iso_names = set(iso)
    if not {"deck_mass", "patient_mass"} <= names(occ_cls) or "static_load1" not in iso_names:
        return  # not an occupant on an isolator (a system of the user's own): its ports tell

    occ = {s.name: s.default for s in occ_cls.parameter_specs()}
    occ.update(params["Occupant"])
    iso.update(params["Isolator"])
    for key in [k for k in occ if k.startswith("mount") and k.endswith(("_dx", "_dy"))]:
        iso.setdefault(key, occ[key])  # an FMU without the layout sits on the Occupant's
    active = [i for i in range(1, ports.N_MOUNTS + 1) if iso.get(f"mount{i}_active", 1)]
    if len(active) < 3:
        raise InputError(f"at least 3 active mounts are needed to carry the deck, got {len(active)}")
    dx = [iso.get(f"mount{i}_dx", DEFAULT_MOUNTS[i - 1][0]) for i in active]
    dy = [iso.get(f"mount{i}_dy", DEFAULT_MOUNTS[i - 1][1]) for i in active]
    total = occ["deck_mass"] + occ["patient_mass"]
    cg_dx = occ["patient_mass"] * occ.get("patient_dx", 0.0) / total
    cg_dy = occ["patient_mass"] * occ.get("patient_dy", 0.0) / total
    loads = static_mount_loads(dx, dy, total, cg_dx, cg_dy, occ.get("g", 9.81))
    # a CG exactly on a support-triangle edge leaves one mount unloaded: 0, not -1e-14 N
    loads = [0.0 if abs(v) < 1e-9 * total * occ.get("g", 9.81) else v for v in loads]
    pulling = [(i, v) for i, v in zip(active, loads)
               if v < 0.0 and f"static_load{i}" not in user.get("Isolator", {})]
    if pulling:
        i, v = pulling[0]
        raise InputError(
            f"the centre of gravity of deck + patient (x = {cg_dx:+.3f} m, y = {cg_dy:+.3f} m "
            f"from the stretcher centre) lies outside the support of mounts "
            f"{', '.join(map(str, active))}: mount {i} would have to pull {-v:.0f} N; move "
            f"Occupant.patient_dx/patient_dy or the mounts (Isolator.mount<i>_dx/dy, _active)")
    for i in range(1, ports.N_MOUNTS + 1):
        key = f"static_load{i}"
        if key in user.get("Isolator", {}):
            continue
        params["Isolator"][key] = loads[active.index(i)] if i in active else 0.0


def _start_values(path: Path) -> dict:
    out = {}
    for v in model_description(path).modelVariables:
        if v.causality == "parameter":
            try:
                out[v.name] = float(v.start) if v.start is not None else None
            except (TypeError, ValueError):
                out[v.name] = v.start
    return out

def wiring_warnings(system: System) -> list[str]:
    """A what-if wiring runs, but its figures are not the stretcher chain's: one line."""
    differ = differs_from_default(system)
    if not differ:
        return []
    more = f" (+{len(differ) - 1} more)" if len(differ) > 1 else ""
    return [f"the system's connections differ from the default chain's: {differ[0]}"
            f"{more}; its figures are those of this wiring"]

RECORDED = (
    ["Vehicle.floor_az"] + [f"Vehicle.mount{i}_a{a}" for i in range(1, 5) for a in "xyz"]
    + [f"Occupant.deck_a{a}" for a in "xyz"] + [f"Occupant.pelvis_a{a}" for a in "xyz"]
    + ["Occupant.head_az", "Occupant.feet_az"]
    + [f"Isolator.defl{i}_z" for i in range(1, 5)] + [f"Isolator.force{i}_z" for i in range(1, 5)]
    + [f"Isolator.limiter{i}_contact" for i in range(1, 5)]
)


def extra_isolator_outputs(fmu) -> list[str]:
    """The Isolator's outputs beyond the contract (an active variant's actuator power and
    force, or a user's FMU's own), as "Isolator.name" in model order; recorded by every run.

    Parameters
    ----------
    fmu : master's FMU handle or None
        The Isolator instance (None: no isolator in the system).

    Returns
    -------
    list of str
    """
    if fmu is None:
        return []
    shared = {name for name, *_ in contract_ports()}
    return [f"Isolator.{v.name}" for v in fmu.md.modelVariables
            if v.causality == "output" and v.name not in shared]

# Deck acceleration at t = 0 that still counts as rest: far above the round-off of the
# built-in chain (~1e-14 m/s²) and far below any road's response (a_w ~ 0.1 m/s² and more).
AT_REST_LIMIT = 1e-3  # m/s²


def check_at_rest(master, params: dict, scenario: Scenario) -> list[str]:
    """After initialisation, with the floor still at rest, the deck must be at rest too: each
    mount's vertical force equal to the static load the master set. A chain that is not
    (an isolator that ignores `static_load{i}` or adds a force of its own) is refused with the
    imbalance per mount; where the user set the static loads, it is a warning.

    Parameters
    ----------
    master : Master
        Initialised.
    params : dict
        The parameters the master set.
    scenario : Scenario

    Returns
    -------
    list of str
        The warnings (empty when at rest).

    Raises
    ------
    InputError
        The chain is not at rest and the static loads are not the user's.
    """
    iso, occ = master.by_name.get("Isolator"), master.by_name.get("Occupant")
    if iso is None or occ is None or "deck_az" not in occ.out_index:
        return []
    bases = [k for n, k in iso.in_index.items() if n.startswith("base")]
    if not bases or np.abs(iso.in_buf[bases]).max() > 1e-9:
        return []  # the excitation already moves the floor at t = 0 (a replayed record)
    deck_az = float(occ.out_buf[occ.out_index["deck_az"]])
    if abs(deck_az) <= AT_REST_LIMIT:
        return []
    iso_params = params.get("Isolator", {})
    rows = []
    for i in range(1, ports.N_MOUNTS + 1):
        name = f"force{i}_z"
        if name in iso.out_index and f"static_load{i}" in iso_params:
            f = float(iso.out_buf[iso.out_index[name]])
            rows.append(f"mount {i} {f:.1f} N (static load {iso_params[f'static_load{i}']:.1f} N)")
    iso_ok = all(abs(float(iso.out_buf[iso.out_index[f"force{i}_z"]]) - iso_params[f"static_load{i}"]) < 1e-6
                 * max(1.0, abs(iso_params[f"static_load{i}"]))
                 for i in range(1, ports.N_MOUNTS + 1)
                 if f"force{i}_z" in iso.out_index and f"static_load{i}" in iso_params)
    scaled = [c for c in master.system.connections if c.factor != 1.0 and c.end_element == "Occupant"]
    if rows and iso_ok and scaled:  # the isolator is right: the wiring is what is not
        c = scaled[0]
        cause = (f"the isolator carries its static loads, but connection {c.label()} scales "
                 f"the force by {c.factor:g}, so the deck does not get it")
    else:
        cause = ("the isolator must give force{i}_z = static_load{i} at zero deflection "
                 "(`stretcher-fmi params --contract`)")
    msg = (f"the chain is not at rest after initialisation: deck a_z = {deck_az:.4g} m/s² at "
           f"t = 0 (at most {AT_REST_LIMIT:g}) on a floor at rest; vertical mount forces: "
           f"{'; '.join(rows) or 'not available'} — {cause}")
    if any(k.startswith("Isolator.static_load") for k in scenario.overrides):
        return [msg + " (static loads set by --set: running anyway)"]
    raise InputError(msg)

def comfort_figures(t: np.ndarray, col) -> dict:
    """The chain's comfort figures of a run: ISO 2631-1 frequency-weighted r.m.s.
    accelerations a_w = sqrt(1/T ∫ a_w(t)² dt) (Wk vertical, Wd horizontal, Wj head) of the
    floor (mean of the mount points), deck, pelvis and head; isolation efficiency
    100 (1 − a_w,deck / a_w,floor) % (target ≥ 30 %); static deflection and maximum stroke
    of the mounts; limiter contacts (rising edges); for a variant with actuators the power
    they draw (``actuator_supply``).

    Parameters
    ----------
    t : ndarray
        The sample times (s).
    col : callable
        "Instance.variable" -> its recorded array, or None if not recorded.

    Returns
    -------
    dict
        floor, deck, pelvis, head (a_w per axis), isolation_efficiency_pct (None: no floor
        vibration), isolation_target_met, static_deflection_mm, max_stroke_mm,
        limiter_contacts, actuator_power_W.
    """
    from stretcher_fmi.comfort.evaluate import isolation_efficiency, weighted_rms  # deferred: scipy
    fs = 1.0 / (t[1] - t[0]) if len(t) > 1 else 1.0

    def aw(sig, w):
        return float(weighted_rms(sig, fs, w)) if sig is not None and len(sig) > 16 else float("nan")

    def mean_of(labels):
        arrs = [col(x) for x in labels if col(x) is not None]
        return np.mean(arrs, axis=0) if arrs else None

    floor = {"aw_x": aw(mean_of([f"Vehicle.mount{i}_ax" for i in range(1, 5)]), "Wd"),
             "aw_y": aw(mean_of([f"Vehicle.mount{i}_ay" for i in range(1, 5)]), "Wd"),
             "aw_z": aw(col("Vehicle.floor_az"), "Wk")}
    deck = {f"aw_{a}": aw(col(f"Occupant.deck_a{a}"), "Wk" if a == "z" else "Wd") for a in "xyz"}
    pelvis = {f"aw_{a}": aw(col(f"Occupant.pelvis_a{a}"), "Wk" if a == "z" else "Wd") for a in "xyz"}
    head = {"aw_z": aw(col("Occupant.head_az"), "Wj")}
    defl = [col(f"Isolator.defl{i}_z") for i in range(1, 5) if col(f"Isolator.defl{i}_z") is not None]
    static = [-d[0] for d in defl]
    stroke = [float(np.max(np.abs(d - d[0]))) for d in defl]
    contacts = 0
    for i in range(1, 5):
        c = col(f"Isolator.limiter{i}_contact")
        if c is not None:
            contacts += int(np.sum((c[1:] > 0.5) & (c[:-1] <= 0.5)))
    eff = isolation_efficiency(deck["aw_z"], floor["aw_z"])  # None: no floor vibration
    return {
        "floor": floor, "deck": deck, "pelvis": pelvis, "head": head,
        "isolation_efficiency_pct": eff,
        # the patient's: what the design study judges (the deck flatters passive supports)
        "pelvis_efficiency_pct": isolation_efficiency(pelvis["aw_z"], floor["aw_z"]),
        # a support that reaches the target only by riding on its stops does not pass
        "isolation_target_met": None if eff is None else bool(eff >= 30.0 and contacts == 0),
        "static_deflection_mm": float(np.mean(static) * 1000.0) if static else float("nan"),
        "max_stroke_mm": float(max(stroke) * 1000.0) if stroke else float("nan"),
        "limiter_contacts": contacts,
        "actuator_power_W": actuator_supply(col),
    }


def actuator_supply(get) -> dict | None:
    """The power the isolator's actuators draw, p(t) = Σ_i max(P_i(t), 0) over the mounts'
    ``actuator{i}_power`` (an actuator absorbing energy is assumed to return none to the
    supply): its mean and peak (W).

    Parameters
    ----------
    get : callable
        "Isolator.actuator{i}_power" -> array over time, or None if not recorded.

    Returns
    -------
    dict or None
        ``mean`` and ``peak`` (W); None for a variant without actuators.
    """
    power = [get(f"Isolator.actuator{i}_power") for i in range(1, ports.N_MOUNTS + 1)]
    if any(p is None for p in power):
        return None
    p = np.sum(np.maximum(power, 0.0), axis=0)
    return {"mean": float(np.mean(p)), "peak": float(np.max(p))}


def driven_speed(params: dict) -> float | None:
    """The speed the Road drives at (km/h), as the run sets it (the speed_kmh setting, the
    road preset, the system's .ssv, else the Road's default).

    Parameters
    ----------
    params : dict
        Parameters per instance.

    Returns
    -------
    float or None
        None for a system without a Road (rig, table).
    """
    if "Road" not in params:
        return None
    from stretcher_fmi.road import Road
    return float(params["Road"].get("speed_kmh", Road.parameter_spec("speed_kmh").default))


# variants whose law switches, so that the linear model of the coupling sees only its
# tangent: their estimate comes from the run's first span again at half the step
SWITCHING = {name: ("the skyhook switches its damper, which the linearised chain does not "
                    "see: estimated from the run's first {span:g} s again at half the step, "
                    "e = (a_w(h)/a_w(h/2) − 1)·4/3 (coupling_check.halved_step_errors)")
             for name in ("SemiActive", "LevelledSemiActive")}
_LOWER_BOUND = ("the skyhook switches its damper, which the linearised chain does not see; "
                "without the half-step estimate (Gauss–Seidel only, Scenario.coupling_halving) "
                "this is the linear chain's, a lower bound")


def coupling_summary(system, params: dict, scenario, road, contacts: int = 0,
                     halving: dict | None = None, summary: dict | None = None,
                     physics=None) -> dict:
    """``coupling_error_pct`` (deck a_w,z, %), the pelvis and floor beside it, how long the
    estimate took, and a warning where deck, pelvis or floor exceeds
    coupling_check.ERROR_WARN_PCT or the deck's or pelvis's η would move by more than
    ETA_WARN_POINTS, naming a step that meets it; None with ``coupling_error_note`` where
    there is no model of the chain. A switching isolator's estimate is its half-step one
    (``halving``, the runner's half-step run), the linear chain's kept beside it; `physics`
    (checks.Physics of these parameters) is what the linear chain is made of where it is
    not kept from the run's check before."""
    t0 = time.perf_counter()
    chain, why = linear_chain(system, params, scenario.algorithm, physics)
    if chain is None or not road.ok or road.count < 64:
        return {"coupling_error_pct": None,
                "coupling_error_note": why or "too few road samples to estimate from"}
    R = road.R[:road.count]
    est = estimate(chain, R, scenario.step, scenario.algorithm)
    if not math.isfinite(est["deck"]):  # a ratio of nothing to nothing
        return {"coupling_error_pct": None,
                "coupling_error_note": "the road excites nothing: no coupling error to estimate"}
    out = {"coupling_error_note": "estimate of the chain linearised at rest "
                                  "(stretcher_fmi.reference.coupling_error)",
           "coupling_error_lower_bound": False}
    if chain.isolator in SWITCHING:
        if halving is not None:
            out["coupling_error_linear"] = dict(est)
            est = dict(halving["errors"])
            out["coupling_error_note"] = SWITCHING[chain.isolator].format(span=halving["span_s"])
        else:
            out["coupling_error_lower_bound"] = True
            out["coupling_error_note"] = _LOWER_BOUND
    out["coupling_error_pct"] = est["deck"]
    out["coupling_error"] = dict(est)
    summary = summary or {}
    eff = summary.get("isolation_efficiency_pct")
    eta = {"deck": eta_shift(eff, est, "deck")}
    floor = summary.get("floor", {}).get("aw_z")
    if eff is not None and floor and summary.get("pelvis"):
        eta["pelvis"] = eta_shift(100.0 * (1.0 - summary["pelvis"]["aw_z"] / floor), est,
                                  "pelvis")
    out["coupling_eta_shift_points"] = eta
    over = [f"{k} a_w,z {v:+.2f} %" for k, v in est.items() if abs(v) > ERROR_WARN_PCT]
    over += [f"{k} η {v:+.1f} points" for k, v in eta.items() if abs(v) > ETA_WARN_POINTS]
    if over:
        if halving is not None:  # no model to search with: the error taken ∝ h² (as above)
            worst = max([abs(v) / ERROR_WARN_PCT for v in est.values() if math.isfinite(v)]
                        + [abs(v) / ETA_WARN_POINTS for v in eta.values() if math.isfinite(v)])
            better = round_down(scenario.step * math.sqrt(0.8 / worst))
        else:
            better = step_for(chain, R, scenario.step, scenario.algorithm)
        hint = (f"step {better:g} s keeps it within {ERROR_WARN_PCT:g} %" if better else
                f"no step down to {scenario.step / 20:g} s keeps it within {ERROR_WARN_PCT:g} %")
        out["coupling_warning"] = (f"coupling error estimate {', '.join(over)} at step "
                                   f"{scenario.step:g} s ({scenario.algorithm}); {hint}")
    # a caller that turned the half-step estimate off (a study reading a_w alone) keeps the
    # lower-bound mark in the summary without a warning on every drive
    if out["coupling_error_lower_bound"] and scenario.coupling_halving:
        out["coupling_warning"] = "; ".join(filter(None, [
            out.get("coupling_warning"),
            f"step {scenario.step:g} s ({scenario.algorithm}): the coupling error estimate of "
            f"{chain.isolator} ({est['deck']:+.2f} % on deck a_w,z) is a lower bound: the "
            f"linearised chain does not see the skyhook's switching (summary.json "
            f"coupling_error_note)"]))
    if contacts:
        extra = contact_warning(chain, params, scenario.step, scenario.algorithm, contacts)
        if extra:
            out["coupling_warning"] = "; ".join(filter(None, [out.get("coupling_warning"), *extra]))
    out["coupling_estimate_s"] = time.perf_counter() - t0 + (halving or {}).get("wall_s", 0.0)
    return out
