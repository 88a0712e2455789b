"""The report of `study design` (orchestrator.studies.design_study): report.md, study.json and
the figures (``design_figures``), with the verdict per class against ``TARGETS``.

Where a class misses its target the report says by how much and names the physics:

- a linear passive mount must carry the heaviest patient within the static limit, so its
  stiffness is at least k = (m_deck + m_max)·g / (n·δ_max) per mount and the lightest
  patient rides at f_n = √(g·(m_deck + m_max) / (δ_max·(m_deck + m_min))) / 2π. Below √2·f_n
  a spring–damper mount transmits at least 1:1 whatever its damping (|T| ≥ 1 for
  f/f_n ≤ √2), so the share s of the Wk-weighted floor variance below √2·f_n passes at least
  unchanged and η ≤ (1 − √s)·100 % even if everything above it were removed
  (``passive_bound``; a heave argument: pitch and the patient's modes add to it);
- otherwise the constraint that binds the recommended design (static deflection at the
  heaviest patient, stroke on the bump or the roads against the limiter clearance) is named
  with its margin (``binding``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..files import atomic_write, write_json
from ..files import versioned
from .design_study import LIMIT_MM, ROADS, TARGETS, _eta

CLASS_ORDER = ("passive", "adjustable passive", "semi-active", "active")


def passive_bound(floor_f, floor_psd, m_deck: float, m_min: float, m_max: float,
                  limit_mm: float = LIMIT_MM, g: float = 9.81) -> dict:
    """The heave bound on a linear passive mount's η (module docstring) from a floor PSD:
    the lightest patient's f_n under the stiffness the heaviest needs within the static
    limit, and the share of the Wk-weighted floor variance below √2·f_n, which any
    spring–damper transmits at least 1:1 (|T|² = (1 + (2ζr)²) / ((1 − r²)² + (2ζr)²) ≥ 1
    for r ≤ √2, every ζ)."""
    from stretcher_fmi.comfort.weighting import magnitude
    f = np.asarray(floor_f, float)
    w = magnitude("Wk", f) ** 2 * np.asarray(floor_psd, float)
    fn = math.sqrt(g * (m_deck + m_max) / (limit_mm * 1e-3 * (m_deck + m_min))) / (2 * math.pi)
    total = np.trapezoid(w, f)
    below = f < math.sqrt(2.0) * fn
    share = float(np.trapezoid(w[below], f[below]) / total) if total > 0 else math.nan
    return {"fn_lightest_hz": fn, "isolation_from_hz": math.sqrt(2.0) * fn, "share_below": share,
            "eta_bound_pct": (1.0 - math.sqrt(share)) * 100.0 if math.isfinite(share) else math.nan}


def binding(res: dict, limit_mm: float = LIMIT_MM, extra=()) -> str:
    """Which constraint the design sits at, with its margin (``extra``: more (use, text))."""
    clr = res["clearance_mm"]
    road_stroke = max(r["stroke_mm"] for r in res["roads"].values())
    bump = (res.get("bump") or {}).get("stroke_mm", 0.0)
    parts = [(res["static_mm"] / limit_mm, f"static deflection {res['static_mm']:.1f} of "
                                           f"{limit_mm:g} mm at the heaviest patient"),
             (bump / clr, f"bump stroke {bump:.1f} of {clr:g} mm limiter clearance"),
             (road_stroke / clr, f"road stroke {road_stroke:.1f} of {clr:g} mm"), *extra]
    use, text = max(parts)
    return text + (" (binding)" if use > 0.9 else " (largest use of a limit)")


def levelling_use(variant: str, design: dict, m_deck: float, m_max: float,
                  g: float = 9.81) -> list:
    """[(use, text)] of a levelling actuator's stroke holding the heaviest patient: its static
    extension s0 = W/k per mount (W the heaviest patient's share, centred) against
    level_stroke; [] for a variant without one."""
    from stretcher_fmi.isolators import VARIANTS
    cls = VARIANTS.get(variant)
    names = {p.name for p in cls.parameter_specs()} if cls else set()
    if "level_stroke" not in names:
        return []
    get = lambda n: float(design.get(f"Isolator.{n}", cls.parameter_spec(n).default))  # noqa: E731
    s0 = (m_deck + m_max) * g / 4.0 / get("kz")
    stroke = get("level_stroke")
    return [(s0 / stroke, f"levelling actuator {1e3 * s0:.0f} of {1e3 * stroke:g} mm stroke "
                          f"to hold {m_max:g} kg")]


def verdicts(study: dict) -> dict:
    """Per class: the recommended design, its worst-case figures, target, met, gap, why."""
    out = {}
    from stretcher_fmi.occupant import Occupant
    m_deck = float(Occupant.parameter_spec("deck_mass").default)  # the study drives the default deck
    masses = study["masses"]
    for cls in CLASS_ORDER:
        rec = study["recommended"].get(cls)
        target = TARGETS[cls]
        if rec is None:
            out[cls] = {"variant": None, "target_pct": target, "met": False,
                        "why": "no design of this class met the constraints on the screen"}
            continue
        res = rec["fmu"]
        eta = {r: res["roads"][r]["efficiency_pct"] for r in ROADS} if res.get("ok") else {}
        worst = min(eta.values()) if eta else math.nan
        v = {"variant": rec["variant"], "design": rec["design"], "fmu_ok": bool(res.get("ok")),
             "error": res.get("error"), "eta_pct": eta, "worst_eta_pct": worst,
             "worst_mass": res.get("worst_mass"), "feasible": rec["feasible"],
             "pelvis_eta_pct": {r: res["roads"][r]["pelvis_efficiency_pct"] for r in eta},
             "head_aw": {r: res["roads"][r]["aw_head"] for r in eta},
             "static_mm": res.get("static_mm"), "clearance_mm": res.get("clearance_mm"),
             "road_stroke_mm": max((res["roads"][r]["stroke_mm"] for r in eta), default=None),
             "bump_stroke_mm": (res.get("bump") or {}).get("stroke_mm"),
             "power_w": max((res["roads"][r]["power_w"] for r in eta), default=None),
             "target_pct": target, "screened_eta_pct": _eta(rec["screened"])}
        v["met"] = bool(target is None or (rec["feasible"] and worst >= target))
        v["gap_points"] = None if target is None else worst - target
        if res.get("ok"):
            v["binding"] = binding(res, extra=levelling_use(rec["variant"], rec["design"],
                                                            m_deck, max(masses)))
        if cls == "passive" and target is not None and not v["met"]:
            d = rec.get("detail") or {}
            gravel = (d.get("roads") or {}).get("gravel") or {}
            if "psd_floor" in gravel:
                b = passive_bound(gravel["f"], gravel["psd_floor"], m_deck, min(masses),
                                  max(masses))
                v["physics"] = b
                v["why"] = (f"a linear mount carrying {max(masses):g} kg within {LIMIT_MM:g} mm "
                            f"puts the {min(masses):g} kg patient at f_n ≥ "
                            f"{b['fn_lightest_hz']:.2f} Hz; below √2·f_n = "
                            f"{b['isolation_from_hz']:.2f} Hz a spring-damper transmits at "
                            f"least 1:1 whatever its damping, and "
                            f"{100 * b['share_below']:.0f} % of the Wk-weighted gravel floor "
                            f"variance lies there: η ≤ {b['eta_bound_pct']:.0f} % in heave for "
                            f"any linear passive mount — the static limit holds it below the "
                            f"target, not the optimiser; a QZS mechanism has its low stiffness "
                            f"at its design load only, and the other patients sit off it, "
                            f"where it is stiffer")
        if cls == "semi-active" and target is not None and not v["met"]:
            act = study["recommended"].get("active")
            pas = rec.get("passivity") or {}
            if act is not None and act["fmu"].get("ok") and "share" in pas:
                a_eta = _eta(act["fmu"])
                a_pow = max(x["power_w"] for x in act["fmu"]["roads"].values())
                v["why"] = (f"A damper only dissipates: it gives the skyhook force "
                            f"−c_sky·v_deck only while the deck's velocity and the mount's "
                            f"relative velocity share a sign ({100 * pas['share']:.0f} % of the "
                            f"time on gravel, {pas['patient_mass']:g} kg) and only up to "
                            f"c_max·|l̇|, else it stays at c_min; the active skyhook, whose force "
                            f"can also push, reaches {a_eta:.1f} % with {a_pow:.1f} W mean on "
                            f"the same roads and patients. Limits: {v.get('binding', 'n/a')}")
        if cls == "semi-active" and not v["met"] and not rec["design"].get("Isolator.c_sky", 1.0):
            v["why"] = ("the best semi-active design found is the passive spring it contains "
                        "(c_sky = 0: the valve stays at c_min): on this budget the skyhook "
                        "improved no patient's worst case. " + v.get("why", ""))
        contained = _contained_passive(study) if cls == "semi-active" else None
        if contained and math.isfinite(worst) and worst < contained:
            v["not_converged"] = True
            v["why"] = (f"not converged: {worst:.1f} % is below SelfLevelling's {contained:.1f} %, "
                        f"which a levelled semi-active damper contains (c_sky = 0 keeps the "
                        f"valve at c_min: a damper cz + c_min); this budget did not find it (a larger one, or the passive "
                        f"design as a start, would). " + v.get("why", ""))
        if "why" not in v and not v["met"]:
            v["why"] = v.get("binding") or v.get("error") or "see the variants table"
        out[cls] = v
    return out


def _contained_passive(study: dict) -> float | None:
    """The FMU worst-case η of SelfLevelling, the passive support LevelledSemiActive contains."""
    for c in study.get("candidates", []):
        if c["variant"] == "SelfLevelling" and (c.get("fmu") or {}).get("ok") and c.get("feasible"):
            return _eta(c["fmu"])
    return None


def _f(x, fmt="{:.1f}"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _design(d: dict | None) -> str:
    return ", ".join(f"{k.split('.', 1)[1]} = {v:.4g}" for k, v in (d or {}).items())


def markdown(study: dict, ver: dict, figs: dict) -> str:
    b = study["budget"]
    how = (f"the {study['quantile']:g}-quantile of the unfavourable tail" if study["quantile"]
           else "the worst case")
    L = ["# Design study: a stretcher support for every patient", "",
         f"Budget {b['name']} ({b['duration']:g} s drives), seed {study['seed']}, "
         f"{study['executor']}. Every figure is {how} over patients "
         f"{', '.join(f'{m:g}' for m in study['masses'])} kg × gravel and asphalt, the bump "
         f"included; static deflection at the heaviest patient ≤ {LIMIT_MM:g} mm, stroke within "
         f"the limiter clearance, no limiter contact on the roads. Figures are the FMU chain's "
         f"unless marked screened.", "", "## The answer", "",
         "| class | design | worst η gravel / asphalt (%) | target | met | pelvis η worst (%) "
         "| head a_w Wj (m/s²) | static (mm) | stroke road / bump (mm) | power (W) |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for cls in CLASS_ORDER:
        v = ver[cls]
        if v["variant"] is None:
            L.append(f"| {cls} | none feasible | n/a | {_f(v['target_pct'], '≥ {:g} %')} | no "
                     f"| n/a | n/a | n/a | n/a | n/a |")
            continue
        e, p, h = v["eta_pct"], v["pelvis_eta_pct"], v["head_aw"]
        tgt = "reported (the bound)" if v["target_pct"] is None else f"≥ {v['target_pct']:g} %"
        met = "—" if v["target_pct"] is None else (
            "yes" if v["met"] else f"no ({v['gap_points']:+.1f} points)")
        L.append(f"| {cls} | **{v['variant']}**: {_design(v['design'])} | "
                 f"{_f(e.get('gravel'))} / {_f(e.get('asphalt'))} | {tgt} | {met} | "
                 f"{_f(min(p.values()) if p else None)} | "
                 f"{_f(max(h.values()) if h else None, '{:.3f}')} | {_f(v['static_mm'])} | "
                 f"{_f(v['road_stroke_mm'])} / {_f(v['bump_stroke_mm'])} of "
                 f"{_f(v['clearance_mm'], '{:g}')} | {_f(v['power_w'])} |")
    act = study["recommended"].get("active")
    if act is not None:
        from stretcher_fmi.isolators import VARIANTS
        cls_ = VARIANTS[act["variant"]]
        lim = {n: act["design"].get(f"Isolator.{n}", cls_.parameter_spec(n).default)
               for n in ("act_force_max", "act_power_max", "act_bandwidth")
               if any(p.name == n for p in cls_.parameter_specs())}
        if lim:
            L += ["", f"The active bound at its actuator's limits (per mount): force "
                      f"{lim['act_force_max']:g} N, power {lim['act_power_max']:g} W, bandwidth "
                      f"{lim['act_bandwidth']:g} Hz (an assumed voice-coil / linear-motor class, "
                      f"fmus/isolator_activeskyhook/README.md); power is the mean the drives supply, "
                      f"summed over the mounts."]
    L += ["", "Why a target is missed, or what holds each design:", ""]
    for cls in CLASS_ORDER:
        v = ver[cls]
        text = v.get("why") if not v["met"] else v.get("binding", "")
        worst = v.get("worst_mass") or {}
        who = (" Worst patient: " + ", ".join(f"{r} {m:g} kg" for r, m in worst.items()) + "."
               if worst else "")
        L.append(f"- **{cls}**: {text}.{who}")
    L += ["", "## Every variant", "",
          "| class | variant | screen | best screened design | worst η screened (%) | "
          "worst η FMU (%) | static (mm) | feasible (FMU) |", "|---|---|---|---|---|---|---|---|"]
    verified = {c["variant"]: c for c in study["candidates"]}
    for variant, run in study["runs"].items():
        rep = run["report"]
        best = rep["best"][0] if rep["best"] else None
        c = verified.get(variant)
        L.append(f"| {run['class']} | {variant} | {run['screen']} | "
                 f"{_design(best['design']) if best else 'none feasible'} | "
                 f"{_f(_eta(best['screen']) if best else None)} | "
                 f"{_f(_eta(c['fmu']) if c else None)} | "
                 f"{_f(c['fmu'].get('static_mm') if c else None)} | "
                 f"{('yes' if c['feasible'] else 'no') if c else 'not verified'} |")
    L += ["", "## Sensitivity of the recommended designs (±20 % in each parameter, screened)", ""]
    for cls in CLASS_ORDER:
        rec = study["recommended"].get(cls)
        if not rec:
            continue
        s = rec["sensitivity"]
        L += [f"**{cls}: {rec['variant']}** (worst η {_f(s['worst_eta'])} % on the {s['screen']} "
              f"screen; a cell is the change of the worst-case η in points, + = better)", "",
              "| parameter | −20 % | +20 % |", "|---|---|---|"]
        by = {}
        for r in s["rows"]:
            why = "; ".join(r.get("violations") or [])
            if r.get("error"):
                err = " ".join(str(r["error"]).split()).split("Error: ", 1)[-1]
                cell = "the design fails: " + (err if len(err) <= 160 else err[:157] + "...")
            else:
                cell = (f"{_f(r['delta_eta'], '{:+.1f}')} points"
                        + ("" if r["feasible"] else f" (infeasible: {why})"))
            by.setdefault(r["parameter"], {})[r["factor"]] = cell
        for name, cells in by.items():
            L.append(f"| {name} | {cells.get(0.8, 'n/a')} | {cells.get(1.2, 'n/a')} |")
        L.append("")
    L += ["## Figures", "",
          "Each recommended design is drawn at the patient that limits its η (in its legend); "
          "the tables above are the worst case over every patient, so a bump stroke in a "
          "figure can be below the table's. Power is the force actuators' (ActiveSkyhook); "
          "the slow levelling actuators' is not modelled (0 W).", ""]
    for key, path in figs.items():
        L.append(f"![{key}]({Path(path).name})")
    return "\n".join(L) + "\n"


def front_points(study: dict) -> list[dict]:
    """Every screened design of every variant, with the recommendations marked (FMU figures)."""
    pts = []
    rec = {r["variant"]: r for r in study["recommended"].values()}
    for variant, run in study["runs"].items():
        for e in run["report"]["evaluations"]:
            if not e["feasible"]:
                continue
            pts.append({"class": run["class"], "variant": variant, "label": variant,
                        "worst_eta": e.get("efficiency"), "static_mm": e["static_mm"],
                        "power_w": e.get("power_w", 0.0), "recommended": False})
    for variant, r in rec.items():
        res = r["fmu"]
        if res.get("ok"):
            pts.append({"class": r["class"], "variant": variant, "label": f"{variant} (FMU)",
                        "worst_eta": _eta(res), "static_mm": res["static_mm"],
                        "power_w": max(x["power_w"] for x in res["roads"].values()),
                        "recommended": True})
    return pts


def write_report(study: dict, out: Path) -> dict:
    from . import design_figures as df
    out = Path(out)
    ver = verdicts(study)
    recs = [study["recommended"][c] for c in CLASS_ORDER if c in study["recommended"]]
    details = [r["detail"] for r in recs]
    labels = [f"{r['class']}: {r['variant']} ({r['detail_mass']:g} kg)" for r in recs]
    figs = {"front": df.front_figure(front_points(study), out / "front.png",
                                     target_pct=TARGETS["passive"],
                                     semi_target_pct=TARGETS["semi-active"], limit_mm=LIMIT_MM)}
    if details:
        figs["transmissibility"] = df.transmissibility_figure(details, labels,
                                                              out / "transmissibility.png")
        figs["psd"] = df.psd_figure(details, labels, out / "psd.png")
        figs["bump"] = df.bump_figure(details, labels, out / "bump.png")
    md = markdown(study, ver, figs)
    atomic_write(out / "report.md", lambda p: p.write_text(md))  # a link there is not followed
    write_json(out / "study.json", versioned({**study, "verdicts": ver}))
    return {"report": out / "report.md", "figures": figs, "verdicts": ver}
