"""`study design`: which stretcher support holds for every patient.

An ambulance carries patients of 50 to 110 kg on gravel and on asphalt, over bumps. Per class
of support (passive, adjustable passive, semi-active, active) every variant of the class is
optimised for its WORST patient (``robust``: patient masses ``masses`` × both roads, the default
bump), under the constraints of ``optimize``: static deflection at the heaviest patient ≤ 30 mm,
stroke within the limiter clearance on the roads (no limiter contact) and on the bump. The
objective is the worst-case deck isolation efficiency η (Wk); the patient's pelvis (Wk) and head
(Wj) and the actuators' mean power are reported beside it.

Steps:
1. one robust GA per variant (``CLASSES``) on a screen: the linearised chain for the linear and
   levelled variants (with its linearity check, which re-drives a design on the monolithic
   screen where a mount leaves its linear range), the monolithic reference for the switching,
   saturating and QZS laws;
2. every variant's best screened design through the FMU chain, robustly (all masses, both
   roads, the bump): the class's recommendation is its best FMU-verified feasible design;
3. the recommendation's sensitivity: each design parameter ±20 % (screen, robust);
4. per recommendation the signals of the plots (``design_figures.design_detail``), at the
   patient mass that limits it;
5. the verdict against the targets (``TARGETS``): where a class misses, by how much, and the
   physics that sets it (``design_report.why``).

Every number in the report is the FMU chain's unless it says "screened".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from stretcher_fmi.occupant import PATIENT_MASS

from .design_eval import EvalSpec, evaluate_task
from .optimize import OptimizeConfig, optimize, parse_objectives, parse_var
from .robust import DEFAULT_MASSES

ROADS = ("gravel", "asphalt")
LIMIT_MM = 30.0
# class -> worst-case η target (%), None: reported whatever it is (the active upper bound)
TARGETS = {"passive": 30.0, "adjustable passive": 30.0, "semi-active": 45.0, "active": None}

# (class, variant, screen, design variables); bounds wide enough to hold the heaviest patient
CLASSES = (
    ("passive", "Damped", "linear", ("Isolator.kz=2000:40000", "Isolator.cz=20:4000")),
    ("passive", "TwoStage", "linear", ("Isolator.kz=2000:40000", "Isolator.k2=1000:80000",
                                       "Isolator.gap=0.002:0.1", "Isolator.cz=20:4000")),
    ("passive", "QuasiZeroStiffness", "monolithic",
     ("Isolator.kz=10000:60000", "Isolator.qzs_factor=0.02:0.5", "Isolator.qzs_L0=0.055:0.15",
      "Isolator.cz=20:2000", "Isolator.qzs_design_load=200:400")),
    ("adjustable passive", "SelfLevelling", "linear",
     ("Isolator.kz=2500:20000", "Isolator.cz=20:3000")),
    # the QZS geometry leaves its tangent within millimetres: every linear drive falls back
    ("adjustable passive", "LevellingQZS", "monolithic",
     ("Isolator.kz=10000:60000", "Isolator.qzs_factor=0.02:0.5", "Isolator.qzs_L0=0.055:0.15",
      "Isolator.cz=20:2000")),
    ("semi-active", "SemiActive", "monolithic",
     ("Isolator.kz=9000:40000", "Isolator.c_sky=0:5000", "Isolator.c_min=0:300",
      "Isolator.c_max=1000:30000", "Isolator.cz=0:300")),
    ("semi-active", "LevelledSemiActive", "monolithic",
     ("Isolator.kz=2500:20000", "Isolator.c_sky=0:5000", "Isolator.c_min=0:300",
      "Isolator.c_max=1000:10000", "Isolator.cz=0:300")),
    ("active", "ActiveSkyhook", "monolithic",
     ("Isolator.kz=2500:20000", "Isolator.cz=20:1000", "Isolator.c_sky=0:8000")),
)


@dataclass(frozen=True)
class Budget:
    name: str
    duration: float      # s per road drive
    pop: int             # linear-screen GA
    gens: int
    pop_nl: int          # monolithic-screen GA
    gens_nl: int
    verify_all: bool     # FMU-verify every variant's best (else each class's screened best)
    detail_duration: float


FULL = Budget("full", 20.0, 12, 6, 8, 5, True, 20.0)
QUICK = Budget("quick", 8.0, 6, 2, 4, 2, False, 10.0)


class DesignStudy:
    def __init__(self, budget: Budget, executor, seed: int = 1, progress=None,
                 masses=DEFAULT_MASSES, quantile=None, classes=CLASSES):
        self.b, self.ex, self.seed = budget, executor, seed
        self.masses, self.quantile, self.classes = tuple(masses), quantile, classes
        self.progress = progress or (lambda msg: None)

    def spec(self, variant: str, backend: str) -> EvalSpec:
        return EvalSpec(isolator=variant, roads=ROADS, duration=self.b.duration, backend=backend,
                        bump=True, masses=self.masses, quantile=self.quantile)

    def run(self) -> dict:
        runs = {}
        for cls, variant, screen, variables in self.classes:
            self.progress(f"optimise {variant} ({cls}) for {len(self.masses)} patients")
            nl = screen == "monolithic"
            parsed = [parse_var(v, variant) for v in variables]
            cfg = OptimizeConfig(
                isolator=variant, variables=parsed, start=_defaults(variant, parsed),
                starts=_contained_starts(variant, runs),
                objectives=parse_objectives("efficiency"), roads=ROADS,
                duration=self.b.duration, max_static_mm=LIMIT_MM, check_bump=True,
                pop=self.b.pop_nl if nl else self.b.pop, gens=self.b.gens_nl if nl else self.b.gens,
                seed=self.seed, screen=screen, masses=self.masses, quantile=self.quantile)
            rep = optimize(cfg, self.ex, rerun=False)
            runs[variant] = {"class": cls, "screen": screen, "report": rep}
        candidates = self._candidates(runs)
        self.progress(f"FMU runs of {len(candidates)} designs x {len(self.masses)} patients")
        specs = [replace(self.spec(c["variant"], "fmu"), duration=self.b.duration) for c in candidates]
        for c, res in zip(candidates, self.ex.map(evaluate_task, [(c["design"], s) for c, s in
                                                                   zip(candidates, specs)])):
            c["fmu"] = res
        recommended = self._recommend(candidates)
        study = {"budget": self.b.__dict__, "seed": self.seed, "masses": list(self.masses),
                 "quantile": self.quantile, "targets": TARGETS, "limit_mm": LIMIT_MM,
                 "executor": self.ex.describe(), "runs": runs, "candidates": candidates,
                 "recommended": recommended, "partial": None}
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
                mass = _limiting_mass(rec["fmu"])
                rec["detail_mass"] = mass
                rec["detail"] = design_detail(rec["variant"], rec["design"],
                                              {"Occupant.patient_mass": mass},
                                              duration=self.b.detail_duration,
                                              backend="monolithic")
            step = "the semi-active class's passivity check"
            semi = recommended.get("semi-active")
            if semi is not None:
                semi["passivity"] = self._passivity(semi)
        except KeyboardInterrupt:
            study["partial"] = f"interrupted during {step}"
        return study

    # ---- steps --------------------------------------------------------------------------
    def _candidates(self, runs) -> list[dict]:
        """Every variant's best feasible screened design (full), or only each class's best
        screened one (quick); a variant with no feasible design is listed without one."""
        out = []
        for variant, run in runs.items():
            rep = run["report"]
            best = rep["best"][0] if rep["best"] else None
            out.append({"class": run["class"], "variant": variant,
                        "design": best["design"] if best else None,
                        "screened": best["screen"] if best else None})
        if not self.b.verify_all:
            keep = {}
            for c in out:
                if c["design"] is None:
                    continue
                k = c["class"]
                if k not in keep or _eta(c["screened"]) > _eta(keep[k]["screened"]):
                    keep[k] = c
            out = list(keep.values())
        return [c for c in out if c["design"] is not None]

    def _recommend(self, candidates) -> dict:
        rec = {}
        for c in candidates:
            ok = c["fmu"].get("ok") and _feasible(c["fmu"])
            c["feasible"] = bool(ok)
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
        ref = _eta(results[0])
        rows = []
        for (name, f), res in zip(keys, results[1:]):
            rows.append({"parameter": name, "factor": f, "value": rec["design"][name] * f,
                         "worst_eta": _eta(res), "delta_eta": _eta(res) - ref,
                         "static_mm": res.get("static_mm"), "feasible": _feasible(res),
                         "violations": violations(res), "error": res.get("error")})
        return {"screen": screen, "worst_eta": ref, "rows": rows}


def _contained_starts(variant: str, runs: dict) -> tuple:
    """The passive design a combined variant contains, as a start of its GA: LevelledSemiActive
    with c_sky = 0 keeps its valve at c_min, i.e. SelfLevelling's spring with a damper
    cz + c_min; so its search starts no worse than the best SelfLevelling already found."""
    rep = (runs.get("SelfLevelling") or {}).get("report") or {}
    if variant != "LevelledSemiActive" or not rep.get("best"):
        return ()
    d = rep["best"][0]["design"]
    c = d.get("Isolator.cz", 300.0)
    cz = min(c, 300.0)  # the study's bounds: cz and c_min each 0..300
    return ((("Isolator.kz", d.get("Isolator.kz", 2737.0)), ("Isolator.c_sky", 0.0),
             ("Isolator.c_min", min(c - cz, 300.0)), ("Isolator.c_max", 1000.0),
             ("Isolator.cz", cz)),)


def _defaults(variant: str, variables) -> tuple:
    """The variant's default design on the study's variables: the GA's first individual, so
    the recommendation is never worse than what the variant ships with."""
    from stretcher_fmi.isolators import VARIANTS
    cls = VARIANTS[variant]
    return tuple((k, float(cls.parameter_spec(k.split(".", 1)[1]).default))
                 for v in variables for k, _ in v.keys[:1])


def _eta(res) -> float:
    """Worst-case deck η over the roads of an evaluation (or of an optimize summary)."""
    if not res:
        return -math.inf
    if "roads" in res and res.get("ok", True) and res["roads"]:
        vals = [r.get("efficiency_pct") for r in res["roads"].values()]
        return min(vals) if all(v is not None for v in vals) else -math.inf
    return res.get("efficiency", -math.inf) if isinstance(res, dict) else -math.inf


def violations(res: dict) -> list[str]:
    """The study's constraints an evaluation breaks (optimize's: static deflection at the
    heaviest patient, stroke and limiter contacts on the roads, stroke on the bump), each
    as a short phrase; a failed design gives its error."""
    if not res.get("ok"):
        return [f"fails: {res.get('error')}"]
    if res.get("skipped"):
        return [f"static {res['static_mm']:.0f} mm > {LIMIT_MM:g} mm (not driven)"]
    out, clr = [], res["clearance_mm"]
    if res["static_mm"] > LIMIT_MM + 1e-9:
        out.append(f"static {res['static_mm']:.1f} mm > {LIMIT_MM:g} mm")
    stroke = max((r["stroke_mm"] for r in res["roads"].values()), default=0.0)
    if stroke > clr:
        out.append(f"road stroke {stroke:.1f} mm > {clr:g} mm")
    contacts = sum(r.get("contacts") or 0 for r in res["roads"].values())
    if contacts:
        out.append(f"{contacts} limiter contacts on the roads")
    bump = (res.get("bump") or {}).get("stroke_mm", 0.0)
    if bump > clr:
        out.append(f"bump stroke {bump:.1f} mm > {clr:g} mm")
    return out


def _feasible(res: dict) -> bool:
    return not violations(res)


def _rank(c) -> tuple:
    return (c["feasible"], _eta(c["fmu"]))


def _limiting_mass(res: dict) -> float:
    """The patient mass of the worst road's worst case (the one the design is limited by)."""
    wm = res.get("worst_mass") or {}
    roads = res.get("roads") or {}
    if not wm or not roads:
        return PATIENT_MASS
    road = min(roads, key=lambda r: roads[r]["efficiency_pct"])
    return float(wm.get(road, PATIENT_MASS))


def run_design_study(quick: bool, executor, seed: int = 1, progress=None,
                     masses=DEFAULT_MASSES, quantile=None) -> dict:
    return DesignStudy(QUICK if quick else FULL, executor, seed, progress, masses,
                       quantile).run()


__all__ = ["run_design_study", "DesignStudy", "CLASSES", "TARGETS", "FULL", "QUICK"]
