"""`study design`: which stretcher support holds for every patient.

An ambulance carries patients of 50 to 110 kg on gravel and on asphalt, over bumps. Per class
of support (passive, adjustable passive, semi-active, active) every variant of the class is
optimised for its WORST patient (``robust``: patient masses ``masses`` × both roads, the default
bump), under the constraints of ``optimize``: static deflection at the heaviest patient ≤ 30 mm,
stroke within the limiter clearance on the roads (no limiter contact) and on the bump. The
objective is the worst-case isolation efficiency η at the patient's pelvis (Wk): the patient
is who the support is for, and the deck's η overstates it by several points where the
patient's own modes ride on the deck. The deck's η and the head's a_w (Wj) are reported beside.

Steps:
1. one robust GA per variant (``CLASSES``) on a screen: the linearised chain for the linear and
   levelled variants (with its linearity check, which re-drives a design on the monolithic
   screen where a mount leaves its linear range), the monolithic reference for the switching,
   saturating and QZS laws. Its first generation holds the variant's shipped defaults and the
   designs of the variants it contains (``_contained_starts``: a semi-active damper with
   c_sky = 0 is its passive spring and damper; with a skyhook start beside it);
2. Nelder–Mead from the GA's best on the same objective (``refine``, ``Budget.refine``
   evaluations): the GA spreads its few designs over the box, the simplex walks into the
   optimum near the best of them;
3. every variant's best screened design through the FMU chain, robustly (all masses, both
   roads, the bump): the class's recommendation is its best FMU-checked feasible design;
4. the recommendation verified on long drives (``verify``: ``Budget.verify_duration`` s, every
   patient × road × ``Budget.verify_seeds`` road seeds): mean and worst seed, the target met
   only if the worst drive meets it and no drive touches a limiter;
5. a recommendation that fails its verification falls back (``DesignStudy._fallback``): up to
   ``Budget.alternates`` next-best screened designs of its class, each distinct from those
   before it (``alternates``, ``DISTINCT``) and screened within ``HOPELESS_POINTS`` of the
   target (``within_reach``), FMU-checked and verified in screened order until
   one passes; the class recommends the best that passes, or, if none does, the best verified
   one, labelled as not meeting the target with the drives that fail it (``verify.choose``,
   ``verify.shortfalls``). A class without a target (active) falls back only on a limiter
   contact or a failed drive;
6. the recommendation's sensitivity: each design parameter ±20 % (screen, robust);
7. per recommendation the signals of the plots (``design_figures.design_detail``), at the
   patient mass that limits it; a levelled support's loading transient (empty → heaviest
   patient, ``stretcher_fmi.loading``);
8. a semi-active recommendation that misses its target measured one change at a time on its
   worst verification drive (``semi_physics``): an ideal valve, its passive spring, the ideal
   skyhook at the same spring, the c_max lock, each other command law on the same spring at
   the best of a short scan of its gain, and the spring made softer;
9. the verdict against the targets (``TARGETS``) with the passive heave bound from the
   model's expected floor PSD (``design_bounds.expected_bound``).

Every number in the report is the FMU chain's unless it says "screened".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .design_bounds import expected_bound
from .design_eval import EvalSpec, evaluate_task
from .design_space import (ALTERNATE_POOL, CLASSES, CONTAINS, DECK_TARGETS, DISTINCT,
                           HOPELESS_POINTS, LIMIT_MM, OBJECTIVE, REFERENCES, ROADS, TARGETS,
                           best_screened, deck_eta, eta, limiting_mass, violations,
                           worst)
from .optimize import OptimizeConfig, optimize, parse_objectives, parse_var
from .robust import DEFAULT_MASSES

@dataclass(frozen=True)
class Budget:
    name: str
    duration: float      # s per road drive
    pop: int             # linear-screen GA
    gens: int
    pop_nl: int          # monolithic-screen GA
    gens_nl: int
    verify_all: bool     # FMU-check every variant's best (else each class's screened best)
    detail_duration: float
    refine: int = 30             # Nelder–Mead evaluations from the GA's best
    verify_duration: float = 60.0  # s per verification drive
    verify_seeds: tuple = (1, 2, 3)
    alternates: int = 2            # more designs verified per class when the first fails

    @property
    def screen_only(self) -> bool:
        """True for a budget whose verification is shorter than the 60 s drives a verdict
        needs: its output is a screen."""
        return self.verify_duration < 60.0


FULL = Budget("full", 20.0, 12, 6, 8, 5, True, 20.0, 30, 60.0, (1, 2, 3))
QUICK = Budget("quick", 8.0, 6, 2, 4, 2, False, 10.0, 8, 20.0, (1, 2, 3))
# every step of the study on the least that exercises it: a check of an installation or of a
# change end to end in a few minutes, none of its figures a result. 4 s search drives (3 s
# after the road's 1 s fade-in), populations of 4 (linear screen) and 2 (monolithic: the
# shipped and the contained designs), 2 Nelder–Mead evaluations, verification on 4 s drives
# with the 3 road seeds, the figures' spectra from 8 s drives
SMOKE = Budget("smoke", 4.0, 4, 1, 2, 1, False, 8.0, 2, 4.0, (1, 2, 3))
BUDGETS = {b.name: b for b in (FULL, QUICK, SMOKE)}


class DesignStudy:
    def __init__(self, budget: Budget, executor, seed: int = 1, progress=None,
                 masses=DEFAULT_MASSES, quantile=None, classes=CLASSES):
        self.b, self.ex, self.seed = budget, executor, seed
        self.masses, self.quantile, self.classes = tuple(masses), quantile, classes
        self.progress = progress or (lambda msg: None)

    def spec(self, variant: str, backend: str) -> EvalSpec:
        return EvalSpec(isolator=variant, roads=ROADS, duration=self.b.duration, backend=backend,
                        bump=True, masses=self.masses, quantile=self.quantile)

    def search(self) -> dict:
        """Steps 1 and 2 for every variant of ``classes``: {variant: {"class", "screen",
        "report" (the GA's), "refined" (Nelder–Mead's)}}."""
        runs = {}
        for cls, variant, screen, variables in self.classes:
            self.progress(f"optimise {variant} ({cls}) for {len(self.masses)} patients")
            cfg = self.config(variant, screen, variables, runs)
            rep = optimize(cfg, self.ex, rerun=False)
            runs[variant] = {"class": cls, "screen": screen, "report": rep}
            runs[variant]["refined"] = self._refine(cfg, rep, variant)
        return runs

    def config(self, variant: str, screen: str, variables, runs: dict) -> OptimizeConfig:
        """The robust GA of one variant, seeded from its defaults and from the best design of
        the variant it contains (in ``runs``)."""
        nl = screen == "monolithic"
        parsed = [parse_var(v, variant) for v in variables]
        return OptimizeConfig(
            isolator=variant, variables=parsed, start=_defaults(variant, parsed),
            starts=_contained_starts(variant, runs),
            objectives=parse_objectives(OBJECTIVE), roads=ROADS,
            duration=self.b.duration, max_static_mm=LIMIT_MM, check_bump=True,
            pop=self.b.pop_nl if nl else self.b.pop, gens=self.b.gens_nl if nl else self.b.gens,
            seed=self.seed, screen=screen, masses=self.masses, quantile=self.quantile)

    def run(self) -> dict:
        runs = self.search()
        candidates = self._candidates(runs)
        self.progress(f"FMU runs of {len(candidates)} designs x {len(self.masses)} patients")
        self._fmu_check(candidates)
        recommended = self._recommend(candidates)
        n = len(recommended) * len(self.masses) * len(ROADS) * len(self.b.verify_seeds)
        self.progress(f"verification: {n} FMU drives of {self.b.verify_duration:g} s "
                      f"({len(self.b.verify_seeds)} road seeds per road and patient)")
        for rec in recommended.values():
            rec["verification"] = self._verify(rec)
        self.progress(f"alternates for a recommendation that fails its verification (up to "
                      f"{self.b.alternates} more per class)")
        for cls in list(recommended):
            recommended[cls] = self._fallback(recommended[cls], runs, candidates)
        from stretcher_fmi.occupant import Occupant
        m_deck = float(Occupant.parameter_spec("deck_mass").default)
        study = {"budget": {**self.b.__dict__, "verify_seeds": list(self.b.verify_seeds),
                            "screen_only": self.b.screen_only},
                 "seed": self.seed, "masses": list(self.masses),
                 "quantile": self.quantile, "targets": TARGETS, "deck_targets": DECK_TARGETS,
                 "objective": OBJECTIVE, "limit_mm": LIMIT_MM,
                 "executor": self.ex.describe(), "runs": runs, "candidates": candidates,
                 "recommended": recommended, "references": self._references(runs),
                 "passive_bound": expected_bound(m_deck, min(self.masses), max(self.masses)),
                 "partial": None}
        # the verdicts stand from here on: a stop signal keeps them (marked partial)
        step = "the sensitivity of the recommended designs"
        try:
            self.progress("sensitivity of the recommended designs (±20 % each parameter)")
            for rec in recommended.values():
                rec["sensitivity"] = self._sensitivity(rec, runs[rec["variant"]]["screen"])
            step = "the signals of the plots"
            self.progress("signals of the plots")
            from .design_figures import design_detail
            for rec in recommended.values():
                mass = limiting_mass(rec["fmu"])
                rec["detail_mass"] = mass
                rec["detail"] = design_detail(rec["variant"], rec["design"],
                                              {"Occupant.patient_mass": mass},
                                              duration=self.b.detail_duration,
                                              backend="monolithic")
            step = "the loading transients"
            self.progress("loading transients of the levelled supports (empty -> heaviest)")
            for rec in recommended.values():
                rec["loading"] = _loading(rec, m_deck, max(self.masses))
            step = "the semi-active class's passivity check"
            semi = recommended.get("semi-active")
            if semi is not None:
                semi["passivity"] = self._passivity(semi)
                step = "the semi-active class's physics"
                if not semi["selection"]["met"]:
                    self.progress("the semi-active physics on its worst drive (valve lag, "
                                  "c_max lock, ideal skyhook)")
                    semi["physics"] = self._semi_physics(semi)
        except KeyboardInterrupt:
            study["partial"] = f"interrupted during {step}"
        return study

    # ---- steps --------------------------------------------------------------------------
    def _fmu_check(self, candidates) -> None:
        """Each candidate's screened drives again through the FMUs (robust, the bump): its
        "fmu" result."""
        specs = [self.spec(c["variant"], "fmu") for c in candidates]
        for c, res in zip(candidates, self.ex.map(evaluate_task, [(c["design"], s) for c, s in
                                                                   zip(candidates, specs)])):
            c["fmu"] = res
            c["feasible"] = bool(res.get("ok") and _feasible(res))

    def _verify(self, rec) -> dict:
        from .verify import verify
        return verify(rec["variant"], rec["design"], self.ex, self.masses, ROADS,
                      self.b.verify_seeds, self.b.verify_duration)

    def _fallback(self, rec, runs, candidates) -> dict:
        """The class's recommendation after its verification: the first choice if it passes;
        else up to ``Budget.alternates`` next-best distinct screened designs of the class
        (``alternates``), each FMU-checked and verified in screened order until one passes,
        and the pick of ``verify.choose`` among all verified (the best that passes, or the best
        verified, labelled as not meeting the target). The pick carries "selection": every
        candidate tried with its outcome."""
        from .verify import acceptable, choose
        cls = rec["class"]
        target, deck = TARGETS[cls], DECK_TARGETS.get(cls)
        tried = [rec]
        if not (rec["feasible"] and acceptable(rec["verification"], target, deck)):
            first = eta(rec["screened"]) if rec.get("screened") else None
            pool = alternates(runs, cls, [rec], self.b.alternates, self._bounds(),
                              checked=candidates,
                              keep=lambda c: within_reach(c, target, deck, first))
            for alt in pool:
                self.progress(f"{cls}: verify alternate {len(tried)} ({alt['variant']}, "
                              f"{alt['found_by']})")
                if "fmu" not in alt:
                    self._fmu_check([alt])
                alt["verification"] = self._verify(alt) if alt["feasible"] else None
                tried.append(alt)
                if alt["feasible"] and acceptable(alt["verification"], target, deck):
                    break
        k, met = choose(tried, target, deck)
        pick = tried[k]
        pick["selection"] = {"chosen": k, "met": met, "max_alternates": self.b.alternates,
                             "hopeless_points": HOPELESS_POINTS,
                             "tried": [_tried_summary(c, j, target, deck)
                                       for j, c in enumerate(tried)]}
        return pick

    def _bounds(self) -> dict:
        """variant -> {parameter: (lo, hi)} of its design variables (``classes``)."""
        out = {}
        for _, variant, _, variables in self.classes:
            out[variant] = {}
            for v in variables:
                dv = parse_var(v, variant)
                for k, _ in dv.keys:
                    out[variant][k] = (dv.lo, dv.hi)
        return out

    def _candidates(self, runs) -> list[dict]:
        """Every variant's best feasible screened design (full), or only each class's best
        screened one (quick); a variant with no feasible design is listed without one."""
        out = []
        for variant, run in runs.items():
            best = best_screened(run)
            out.append({"class": run["class"], "variant": variant,
                        "design": best["design"] if best else None,
                        "screened": best["screen"] if best else None,
                        "found_by": best["found_by"] if best else None})
        if not self.b.verify_all:
            keep = {}
            for c in out:
                if c["design"] is None:
                    continue
                k = c["class"]
                if k not in keep or eta(c["screened"]) > eta(keep[k]["screened"]):
                    keep[k] = c
            out = list(keep.values())
        return [c for c in out if c["design"] is not None]

    def _refine(self, cfg, rep, variant) -> dict | None:
        """Nelder–Mead from the GA's best feasible design (or its best, if none is) on the
        GA's objective, ``Budget.refine`` evaluations."""
        from .refine import refine
        if self.b.refine <= 0:
            return None
        best = rep["best"][0]["design"] if rep["best"] else None
        if best is None:
            evals = [e for e in rep["evaluations"] if e["ok"] and not e["skipped"]]
            if not evals:
                return None
            best = max(evals, key=lambda e: e.get(OBJECTIVE) or -math.inf)["design"]
        self.progress(f"refine {variant} (Nelder-Mead, {self.b.refine} evaluations)")
        r = refine(cfg, best, self.ex, self.b.refine)
        from .optimize import feasible
        res = r["best_result"]
        # the simplex's other feasible designs, best first: alternates should the best fail
        others = sorted((e for e in r["evaluations"] if e is not res and feasible(cfg, e)),
                        key=lambda e: -eta(e))[:ALTERNATE_POOL]
        return {"start": r["start"], "design": r["best"], "nfev": r["nfev"],
                "feasible": feasible(cfg, res), "screen": _screen_summary(cfg, res),
                "start_screen": rep["best"][0]["screen"] if rep["best"] else None,
                "others": [{"design": e["design"], "screen": _screen_summary(cfg, e)}
                           for e in others]}

    def _references(self, runs) -> dict:
        """The hand designs (``REFERENCES``) on the study's screen and objective."""
        out = {}
        for variant, design in REFERENCES.items():
            run = runs.get(variant)
            if run is None:
                continue
            spec = self.spec(variant, run["screen"])
            res, = self.ex.map(evaluate_task, [(design, spec)], fmus=False)
            out[variant] = {"design": design, "screen": run["screen"],
                            "pelvis": worst(res, "pelvis_efficiency_pct"),
                            "deck": worst(res, "efficiency_pct"), "feasible": _feasible(res)}
        return out

    def _recommend(self, candidates) -> dict:
        rec = {}
        for c in candidates:
            k = c["class"]
            if k not in rec or _rank(c) > _rank(rec[k]):
                rec[k] = c
        return rec

    def _passivity(self, rec) -> dict:
        """How often a damper could realise the skyhook force −c_sky·v_deck at all: only while
        the deck's absolute velocity and the mount's relative velocity have the same sign
        (a damper's force opposes l̇; it cannot push the deck the way l̇ goes). From one
        monolithic drive on gravel at the design's limiting patient, mount 1."""
        from .design_eval import drive
        mass = rec["detail_mass"]
        spec = replace(self.spec(rec["variant"], "monolithic"), masses=()).at_mass(mass)
        try:
            d = drive(spec, "gravel", rec["design"], duration=self.b.detail_duration)
        except Exception as exc:  # noqa: BLE001 - a figure for the report, never fatal
            return {"error": " ".join(str(exc).split())}
        v_deck, v_floor = d.get("Occupant.top1_vz"), d.get("Vehicle.mount1_vz")
        if v_deck is None or v_floor is None:
            return {"error": "the drive records no mount velocities"}
        same = v_deck * (v_deck - v_floor) > 0.0
        return {"share": float(same.mean()), "road": "gravel", "patient_mass": mass}

    def _semi_physics(self, rec) -> dict:
        """What holds the semi-active recommendation below its target (``semi_physics``), on
        the verification's duration and patients."""
        from .semi_physics import semi_physics
        return semi_physics(rec, self.b.verify_duration, self.masses)

    def _sensitivity(self, rec, screen) -> list[dict]:
        items, keys = [], []
        for name, value in rec["design"].items():
            if not isinstance(value, float) or value == 0.0:
                continue  # integer choices and zero values have no ±20 %
            for f in (0.8, 1.2):
                d = dict(rec["design"])
                d[name] = value * f
                items.append((d, replace(self.spec(rec["variant"], screen), skip_static_mm=None)))
                keys.append((name, f))
        base = (rec["design"], replace(self.spec(rec["variant"], screen), skip_static_mm=None))
        results = self.ex.map(evaluate_task, [base] + items, fmus=False)
        ref = eta(results[0])  # the patient's (pelvis) worst η
        rows = []
        for (name, f), res in zip(keys, results[1:]):
            rows.append({"parameter": name, "factor": f, "value": rec["design"][name] * f,
                         "worst_eta": eta(res), "delta_eta": eta(res) - ref,
                         "static_mm": res.get("static_mm"), "feasible": _feasible(res),
                         "violations": violations(res), "error": res.get("error")})
        return {"screen": screen, "worst_eta": ref, "rows": rows}


# variant -> the variant it contains (its design found earlier in CLASSES)


def _contained_starts(variant: str, runs: dict) -> tuple:
    """Starts of a variant's GA from the best design of the variant it contains
    (``CONTAINS``), so its search starts no worse than that design:

    - TwoStage with its gap at the bound's top is Damped until the second stage engages;
    - a semi-active damper with c_sky = 0 keeps its valve at c_min: the passive spring with a
      damper cz + c_min (SemiActive: Damped's; LevelledSemiActive: SelfLevelling's); beside it a
      skyhook start on the same spring: the valve's floor c_min at half the passive damping,
      cz a sixth of it, the skyhook gain equal to it and c_max five times it (a clipped
      skyhook damps the deck's absolute motion about as the passive damper did its relative
      motion, and has headroom above it);
    - ActiveSkyhook with c_sky = 0 is SelfLevelling; beside it the same spring with a skyhook
      gain of twice the passive damping;
    - LevellingQZS with the knob at the design load is the QZS mechanism.
    Values are clipped into the variant's bounds by the GA's decoding."""
    inner = CONTAINS.get(variant)
    rep = (runs.get(inner) or {}) if inner else {}
    best = best_screened(rep) if rep else None
    if best is None:
        return ()
    d = best["design"]
    get = lambda k, default: float(d.get(k, default))  # noqa: E731
    kz, c = get("Isolator.kz", 2737.0), get("Isolator.cz", 300.0)
    if variant == "TwoStage":
        return ((("Isolator.kz", kz), ("Isolator.cz", c), ("Isolator.gap", 0.1),
                 ("Isolator.k2", kz)),)
    if variant in ("SemiActive", "LevelledSemiActive"):
        cz = min(c, 300.0)  # the study's bounds: cz and c_min each 0..300
        passive = (("Isolator.kz", kz), ("Isolator.c_sky", 0.0),
                   ("Isolator.c_min", min(c - cz, 300.0)), ("Isolator.c_max", 1000.0),
                   ("Isolator.cz", cz))
        sky = (("Isolator.kz", kz), ("Isolator.c_sky", c), ("Isolator.c_min", c / 2.0),
               ("Isolator.c_max", 5.0 * c), ("Isolator.cz", c / 6.0))
        return (passive, sky)
    if variant == "ActiveSkyhook":
        return ((("Isolator.kz", kz), ("Isolator.cz", c), ("Isolator.c_sky", 0.0)),
                (("Isolator.kz", kz), ("Isolator.cz", c), ("Isolator.c_sky", 2.0 * c)))
    if variant == "LevellingQZS":
        return (tuple((k, v) for k, v in d.items() if k != "Isolator.qzs_design_load"),)
    return ()


def distinct(a: dict, b: dict, bounds: dict, share: float = DISTINCT) -> bool:
    """Two candidates {"variant", "design"} are distinct: other variants, or one design
    variable apart by ``share`` of its range (``bounds``: variant -> {parameter: (lo, hi)})."""
    if a["variant"] != b["variant"]:
        return True
    box = bounds.get(a["variant"], {})
    for k in set(a["design"]) | set(b["design"]):
        x, y = a["design"].get(k), b["design"].get(k)
        if x is None or y is None:
            return True
        lo, hi = box.get(k, (0.0, max(abs(x), abs(y), 1e-12)))
        if abs(float(x) - float(y)) >= share * (hi - lo):
            return True
    return False


def within_reach(c: dict, target, deck_target, first_eta: float | None = None) -> bool:
    """Whether a screened candidate could still meet its class's target on verification: its
    screened worst pelvis η (or deck η, where the class has a deck target) at most
    ``HOPELESS_POINTS`` below the target. A class without a target (the active bound) keeps a
    candidate screened at most ``HOPELESS_POINTS`` below its first choice's `first_eta` (every
    candidate when it is not given): an alternate far below it cannot stand for the bound."""
    if target is None:
        return first_eta is None or eta(c["screen"]) >= first_eta - HOPELESS_POINTS
    if eta(c["screen"]) >= target - HOPELESS_POINTS:
        return True
    return deck_target is not None and deck_eta(c["screen"]) >= deck_target - HOPELESS_POINTS


def alternates(runs: dict, cls: str, verified: list, n: int, bounds: dict,
               checked=(), keep=None) -> list[dict]:
    """The class's next-best screened designs after ``verified`` (candidate dicts): every
    feasible screened design of its variants (the GA's ranked best, Nelder–Mead's best and its
    other feasible designs), best worst-case pelvis η first, each distinct (``distinct``) from
    every design before it and kept by ``keep`` (``within_reach``); at most n. A design already
    FMU-checked (``checked``, the study's candidates) keeps its FMU result."""
    pool = []
    for variant, run in runs.items():
        if run["class"] != cls:
            continue
        rep = run.get("report") or {}
        for j, b in enumerate(rep.get("best") or []):
            pool.append({"variant": variant, "design": b["design"], "screen": b["screen"],
                         "found_by": f"GA (rank {j + 1})"})
        ref = run.get("refined")
        if ref and ref.get("feasible"):
            pool.append({"variant": variant, "design": ref["design"], "screen": ref["screen"],
                         "found_by": f"Nelder-Mead ({ref['nfev']} evaluations)"})
        for o in (ref or {}).get("others", []):
            pool.append({"variant": variant, "design": o["design"], "screen": o["screen"],
                         "found_by": "Nelder-Mead (a simplex point)"})
    pool.sort(key=lambda c: -eta(c["screen"]))
    out, seen = [], list(verified)
    for c in pool:
        if len(out) >= n:
            break
        if keep is not None and not keep(c):
            continue
        if all(distinct(c, v, bounds) for v in seen):
            alt = {"class": cls, "variant": c["variant"], "design": dict(c["design"]),
                   "screened": c["screen"], "found_by": c["found_by"]}
            for done in checked:
                if done["variant"] == c["variant"] and done["design"] == c["design"] \
                        and "fmu" in done:
                    alt["fmu"], alt["feasible"] = done["fmu"], done["feasible"]
            out.append(alt)
            seen.append(alt)
    return out


def _tried_summary(c: dict, j: int, target, deck_target) -> dict:
    """One verified candidate of a class as the report lists it (``DesignStudy._fallback``)."""
    from .verify import acceptable, margin, shortfalls, worst
    ver = c.get("verification")
    ok = bool(c.get("feasible")) and acceptable(ver, target, deck_target)
    why = [] if ok else (shortfalls(ver, target, deck_target) if ver is not None else [])
    if not c.get("feasible"):
        why = ["infeasible on the FMU check: " + "; ".join(violations(c["fmu"]))] + why
    return {"order": j, "variant": c["variant"], "design": c["design"],
            "found_by": c.get("found_by"), "screened_pelvis_eta_pct": eta(c.get("screened")),
            "feasible": bool(c.get("feasible")), "verified": ver is not None,
            "worst_pelvis_eta_pct": worst(ver, "pelvis_efficiency_pct") if ver else None,
            "worst_eta_pct": worst(ver, "efficiency_pct") if ver else None,
            "contacts": ver["contacts"] if ver else None,
            "failed": len(ver["failed"]) if ver else None,
            "margin_points": _finite(margin(ver, target, deck_target)) if ver else None,
            "passes": ok, "shortfalls": why}


def _finite(x):
    return x if x is not None and math.isfinite(x) else None


def _screen_summary(cfg, res) -> dict:
    """An evaluation summarised as optimize's report summarises its best (``screen`` key)."""
    from .optimize import feasible
    return {OBJECTIVE: worst(res, "pelvis_efficiency_pct"), "static_mm": res.get("static_mm"),
            "feasible": feasible(cfg, res), "worst_mass": res.get("worst_mass"),
            "roads": res.get("roads"), "bump": res.get("bump"), "ok": res.get("ok"),
            "error": res.get("error")}


def _loading(rec: dict, m_deck: float, m_max: float) -> dict | None:
    """The loading transient (empty deck -> heaviest patient) of a levelled support."""
    from stretcher_fmi.isolators import VARIANTS
    from stretcher_fmi.loading import loading_transient
    cls = VARIANTS[rec["variant"]]
    if "level_stroke" not in {p.name for p in cls.parameter_specs()}:
        return None
    values = {k.split(".", 1)[1]: v for k, v in rec["design"].items() if k.startswith("Isolator.")}
    try:
        return loading_transient(rec["variant"], values, m_deck, 0.0, m_max)
    except Exception as exc:  # noqa: BLE001 - a figure for the report, never fatal
        return {"error": " ".join(str(exc).split())}


def _defaults(variant: str, variables) -> tuple:
    """The variant's default design on the study's variables: the GA's first individual, so
    the recommendation is never worse than what the variant ships with."""
    from stretcher_fmi.isolators import VARIANTS
    cls = VARIANTS[variant]
    return tuple((k, float(cls.parameter_spec(k.split(".", 1)[1]).default))
                 for v in variables for k, _ in v.keys[:1])


def _feasible(res: dict) -> bool:
    return not violations(res)


def _rank(c) -> tuple:
    return (c["feasible"], eta(c["fmu"]))


def run_design_study(quick, executor, seed: int = 1, progress=None,
                     masses=DEFAULT_MASSES, quantile=None) -> dict:
    """`quick`: True (the quick budget), False (the full one) or a budget's name
    (``BUDGETS``)."""
    budget = BUDGETS[quick] if isinstance(quick, str) else (QUICK if quick else FULL)
    return DesignStudy(budget, executor, seed, progress, masses, quantile).run()


__all__ = ["run_design_study", "DesignStudy", "CLASSES", "TARGETS", "DECK_TARGETS", "FULL",
           "QUICK", "SMOKE", "BUDGETS", "REFERENCES"]
