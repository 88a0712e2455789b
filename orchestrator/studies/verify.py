"""A recommendation verified on long drives: every patient × road × road seed through the FMUs.

One road record is one sample of its ISO 8608 class: a 20 s drive's η scatters by several
points from seed to seed, and a design that stays off its limiter for 20 s may meet it in a
minute. So each recommended design is driven ``duration`` s on every road, for every patient
mass and ``seeds`` road seeds (the Road's ``seed``), and judged by

- per road and patient: the mean over the seeds and the worst seed;
- the verdict's figure: the worst drive (the lowest pelvis η over roads, patients and seeds);
- a pass only if that worst drive meets the target and no verification drive touched a
  limiter (``passes``).

The worst drive is re-runnable: ``run_line`` is the `stretcher-fmi run` command that drives it.

When a recommendation fails its verification the study verifies the next-best screened
designs of its class and recommends by ``choose``: the best one that passes (``acceptable``),
or, when none does, the best verified one, with ``shortfalls`` naming each drive that fails
it (road × patient × seed, target against achieved, limiter contacts).
"""
from __future__ import annotations

import math

from .design_eval import EvalSpec, evaluate_task, fmu_step

SEEDS = (1, 2, 3)
KEYS = ("efficiency_pct", "pelvis_efficiency_pct", "aw_head", "aw_pelvis", "aw_deck",
        "aw_floor", "stroke_mm", "contacts", "power_w")


def drive_specs(variant: str, masses, roads, seeds, duration: float, step: float = 1e-3):
    """[(patient mass, road, seed, EvalSpec)] of the verification drives (module docstring)."""
    out = []
    for road in roads:
        for m in masses:
            for s in seeds:
                spec = EvalSpec(isolator=variant, roads=(road,), duration=duration, step=step,
                                overrides=(("Road.seed", int(s)),), backend="fmu").at_mass(m)
                out.append((float(m), road, int(s), spec))
    return out


def verify(variant: str, design: dict, executor, masses, roads, seeds=SEEDS,
           duration: float = 60.0) -> dict:
    """Drive the design on every (patient, road, seed) through the FMUs (module docstring)."""
    specs = drive_specs(variant, masses, roads, seeds, duration)
    results = executor.map(evaluate_task, [(design, s) for *_, s in specs])
    drives = []
    for (m, road, seed, spec), res in zip(specs, results):
        row = {"patient_mass": m, "road": road, "seed": seed, "ok": bool(res.get("ok")),
               "error": res.get("error"), "notes": res.get("notes", [])}
        if res.get("ok"):
            row.update({k: res["roads"][road].get(k) for k in KEYS})
            row["step_s"] = fmu_step(spec.scenario(road, design))
        drives.append(row)
    return summarize({"variant": variant, "design": dict(design), "duration_s": duration,
                      "seeds": list(seeds), "masses": [float(m) for m in masses],
                      "roads": list(roads), "drives": drives})


def summarize(ver: dict) -> dict:
    """Per road: mean over seeds of each patient's figure and the worst seed; the worst
    drive; the contacts summed over every drive."""
    drives = ver["drives"]
    ok = [d for d in drives if d["ok"]]
    ver["failed"] = [d for d in drives if not d["ok"]]
    ver["contacts"] = sum(int(d.get("contacts") or 0) for d in ok)
    per_road = {}
    for road in ver["roads"]:
        rows = [d for d in ok if d["road"] == road]
        if not rows:
            continue
        entry = {}
        for key, sense in (("efficiency_pct", +1), ("pelvis_efficiency_pct", +1),
                           ("aw_head", -1)):
            vals = [d[key] for d in rows if d.get(key) is not None]
            if not vals:
                continue
            by_mass = {}
            for d in rows:
                by_mass.setdefault(d["patient_mass"], []).append(d[key])
            # the mean of the patient that is worst on average, and the single worst drive
            means = {m: sum(v) / len(v) for m, v in by_mass.items()}
            pick = min if sense > 0 else max
            entry[key] = {"mean": pick(means.values()), "worst": pick(vals)}
        entry["stroke_mm"] = max(d["stroke_mm"] for d in rows)
        entry["contacts"] = sum(int(d.get("contacts") or 0) for d in rows)
        per_road[road] = entry
    ver["per_road"] = per_road
    ver["worst_drive"] = (min(ok, key=lambda d: d["pelvis_efficiency_pct"]) if ok else None)
    ver["worst_deck_drive"] = (min(ok, key=lambda d: d["efficiency_pct"]) if ok else None)
    ver["stroke_drive"] = (max(ok, key=lambda d: d["stroke_mm"] or 0.0) if ok else None)
    return ver


def worst(ver: dict, key: str) -> float:
    """The worst drive's figure of `key` over every road, patient and seed (nan if none)."""
    vals = [r[key]["worst"] for r in ver.get("per_road", {}).values() if key in r]
    if not vals:
        return math.nan
    return max(vals) if key == "aw_head" else min(vals)


def passes(ver: dict, pelvis_target: float | None, deck_target: float | None = None) -> bool:
    """The target met: every drive ran, none touched a limiter, and the worst drive's pelvis
    η (or, where the class has one, its deck η) reaches the target."""
    if pelvis_target is None or ver.get("failed") or ver.get("contacts") or not ver["drives"]:
        return False
    if worst(ver, "pelvis_efficiency_pct") >= pelvis_target:
        return True
    return deck_target is not None and worst(ver, "efficiency_pct") >= deck_target


def acceptable(ver: dict | None, pelvis_target: float | None,
               deck_target: float | None = None) -> bool:
    """``passes`` for a class with a target; for a class that is reported, not judged (no
    target), every drive ran and none touched a limiter."""
    if ver is None:
        return False
    if pelvis_target is None:
        return bool(ver["drives"]) and not ver.get("failed") and not ver.get("contacts")
    return passes(ver, pelvis_target, deck_target)


def margin(ver: dict | None, pelvis_target: float | None,
           deck_target: float | None = None) -> float:
    """Points by which the worst drive clears the target (negative: misses it); with a deck
    target the better of the two margins; without a target the worst pelvis η itself."""
    if ver is None or not ver.get("drives"):
        return -math.inf
    p = worst(ver, "pelvis_efficiency_pct")
    if pelvis_target is None:
        return p
    m = p - pelvis_target
    if deck_target is not None:
        m = max(m, worst(ver, "efficiency_pct") - deck_target)
    return m if math.isfinite(m) else -math.inf


def shortfalls(ver: dict | None, pelvis_target: float | None,
               deck_target: float | None = None, limit: int = 4) -> list[str]:
    """Why a verification is no pass, one phrase per cause naming its drives (road, patient,
    seed): failed drives, limiter contacts (count, stroke), the worst seed against the
    target. [] when it passes (``acceptable``)."""
    if ver is None:
        return ["not verified"]
    if acceptable(ver, pelvis_target, deck_target):
        return []
    out = []
    name = lambda d: f"{d['road']} {d['patient_mass']:g} kg seed {d['seed']}"  # noqa: E731
    failed = ver.get("failed") or []
    if failed:
        first = " ".join(str(failed[0].get("error") or "").split())[:120]
        out.append(f"{len(failed)} drives failed ({name(failed[0])}: {first})")
    touched = [d for d in ver["drives"] if d.get("ok") and d.get("contacts")]
    if touched:
        cells = [f"{name(d)} ({int(d['contacts'])}×, stroke {d['stroke_mm']:.1f} mm)"
                 for d in touched[:limit]]
        more = f" and {len(touched) - limit} more drives" if len(touched) > limit else ""
        n = sum(int(d["contacts"]) for d in touched)
        out.append(f"{n} limiter contact{'s' if n > 1 else ''} on {', '.join(cells)}{more}")
    if pelvis_target is not None and ver.get("worst_drive"):
        w = ver["worst_drive"]
        p = w["pelvis_efficiency_pct"]
        if p < pelvis_target:
            text = (f"worst seed {name(w)}: pelvis η {p:.1f} % against the "
                    f"{pelvis_target:g} % target")
            wd = ver.get("worst_deck_drive")
            if deck_target is not None and wd is not None:
                text += (f", deck η {wd['efficiency_pct']:.1f} % ({name(wd)}) against "
                         f"{deck_target:g} %")
            out.append(text)
    return out or ["no drive"]


def choose(tried: list[dict], pelvis_target: float | None,
           deck_target: float | None = None) -> tuple[int, bool]:
    """(index, met) of the candidate to recommend among verified candidates ``tried`` (each
    {"verification", "feasible"}, in screened order): the best passing one (largest
    margin; feasible on the FMU check and ``acceptable``), else the best verified one:
    feasible first, then every drive run, then no limiter contact, then the margin."""
    if not tried:
        raise ValueError("choose: no candidate")

    def ok(c):
        return bool(c.get("feasible")) and acceptable(c.get("verification"), pelvis_target,
                                                      deck_target)

    def key(j):
        c = tried[j]
        ver = c.get("verification")
        return (ok(c), bool(c.get("feasible")), ver is not None and not ver.get("failed"),
                ver is not None and not ver.get("contacts"),
                margin(ver, pelvis_target, deck_target), -j)
    k = max(range(len(tried)), key=key)
    return k, ok(tried[k])


def run_line(variant: str, design: dict, drive: dict, duration: float) -> str:
    """The `stretcher-fmi run` command that drives one verification drive again."""
    sets = " ".join(f"--set {k}={_num(v)}" for k, v in design.items())
    return (f"stretcher-fmi run --isolator {variant} {sets} --set Occupant.patient_mass="
            f"{_num(drive['patient_mass'])} --set Road.seed={drive['seed']} --road "
            f"{drive['road']} --duration {duration:g} --step {drive['step_s']:.10g}")


def _num(v) -> str:
    """A value as the shortest text that reads back to the same float (repr)."""
    if isinstance(v, bool) or isinstance(v, int):
        return str(int(v))
    return repr(float(v))


__all__ = ["verify", "summarize", "passes", "worst", "run_line", "acceptable", "margin",
           "shortfalls", "choose", "SEEDS"]
