"""The report of `study design` (orchestrator.studies.design_study): report.md, study.json and
the figures (``design_figures``), with the verdict per class against ``TARGETS``.

A verdict is the patient's: the worst verification drive's pelvis η (60 s, every patient ×
road × road seed, ``verify``) against the class's target, the deck's η and the head's a_w (Wj)
shown beside it; a limiter contact on any verification drive makes it no pass. Where a class
misses its target the report says by how much and names the physics:

- a linear passive mount must carry the heaviest patient within the static limit, so its
  stiffness is at least k = (m_deck + m_max)·g / (n·δ_max) per mount and the lightest
  patient rides at f_n = √(g·(m_deck + m_max) / (δ_max·(m_deck + m_min))) / 2π. Below √2·f_n
  a spring–damper mount transmits at least 1:1 whatever its damping (|T| ≥ 1 for
  f/f_n ≤ √2), so the share s of the Wk-weighted floor variance below √2·f_n passes at least
  unchanged and η ≤ (1 − √s)·100 % even if everything above it were removed
  (``passive_bound``). The share comes from the model's expected floor PSD on each road
  (``expected_bound``: the linearised chain on the ISO 8608 road PSD, ``stretcher_fmi.reference.floor_psd``),
  under the Road's left/right coherence and its two limits. It is a heave argument for a
  spring and a damper: an inerter in parallel (a force ∝ relative acceleration) moves the
  1:1 frequency down and escapes it, and the patient's own modes, which act on the deck as an
  absorber, and pitch are outside it;
- otherwise the constraint that binds the recommended design (static deflection at the
  heaviest patient, stroke on the bump or the roads against the limiter clearance) is named
  with its margin (``binding``).
"""
from __future__ import annotations

import math
from pathlib import Path

from ..files import atomic_write, write_json
from ..files import versioned
from .design_bounds import binding, levelling_use
from .design_space import (DECK_TARGETS, HOPELESS_POINTS, LIMIT_MM, TARGETS, best_screened,
                           deck_eta, drive_rank, eta, violations)

CLASS_ORDER = ("passive", "adjustable passive", "semi-active", "active")


def verdicts(study: dict) -> dict:
    """Per class: the recommended design, its verified figures (pelvis, deck, head; mean and
    worst seed), target, met, gap, why."""
    out = {}
    from stretcher_fmi.occupant import Occupant
    m_deck = float(Occupant.parameter_spec("deck_mass").default)  # the study drives the default deck
    masses = study["masses"]
    screen_only = bool((study.get("budget") or {}).get("screen_only"))
    for cls in CLASS_ORDER:
        rec = study["recommended"].get(cls)
        target, deck_target = TARGETS[cls], DECK_TARGETS.get(cls)
        if rec is None:
            out[cls] = {"variant": None, "target_pct": target, "deck_target_pct": deck_target,
                        "met": False,
                        "why": "no design of this class met the constraints on the screen"}
            continue
        res = rec["fmu"]
        ver = rec.get("verification")
        v = {"variant": rec["variant"], "design": rec["design"],
             "parameters": full_parameters(rec["variant"], rec["design"]),
             "fmu_ok": bool(res.get("ok")), "error": res.get("error"),
             "feasible": rec["feasible"], "found_by": rec.get("found_by"),
             "worst_mass": res.get("worst_mass"),
             "static_mm": res.get("static_mm"), "clearance_mm": res.get("clearance_mm"),
             "bump_stroke_mm": (res.get("bump") or {}).get("stroke_mm"),
             "target_pct": target, "deck_target_pct": deck_target,
             "screened_pelvis_eta_pct": eta(rec["screened"]),
             "fmu_pelvis_eta_pct": eta(res),  # the screen's drives, through the FMUs
             "screen_only": screen_only}
        roads = res.get("roads") or {}
        v["power_w"] = max((r["power_w"] for r in roads.values()), default=None)
        if ver is not None:
            from .verify import passes, run_line, worst
            pr = ver.get("per_road", {})
            v["verification"] = {
                "duration_s": ver["duration_s"], "seeds": ver["seeds"],
                "drives": len(ver["drives"]), "failed": len(ver["failed"]),
                "contacts": ver["contacts"],
                "per_road": pr}
            v["pelvis_eta_pct"] = {r: pr[r]["pelvis_efficiency_pct"] for r in pr}
            v["eta_pct"] = {r: pr[r]["efficiency_pct"] for r in pr}
            v["head_aw"] = {r: pr[r]["aw_head"] for r in pr if "aw_head" in pr[r]}
            v["worst_pelvis_eta_pct"] = worst(ver, "pelvis_efficiency_pct")
            v["worst_eta_pct"] = worst(ver, "efficiency_pct")
            v["worst_head_aw"] = worst(ver, "aw_head")
            v["road_stroke_mm"] = max((r["stroke_mm"] for r in pr.values()), default=None)
            v["contacts"] = ver["contacts"]
            wd = ver.get("worst_drive")
            if wd is not None:
                v["worst_drive"] = {k: wd[k] for k in ("road", "patient_mass", "seed",
                                                       "efficiency_pct", "pelvis_efficiency_pct",
                                                       "aw_floor", "aw_deck", "aw_pelvis",
                                                       "aw_head", "contacts", "step_s")}
                v["run_line"] = run_line(rec["variant"], rec["design"], wd, ver["duration_s"])
            v["met"] = passes(ver, target, deck_target) and rec["feasible"]
        else:
            v["worst_pelvis_eta_pct"] = eta(res)
            v["worst_eta_pct"] = deck_eta(res)
            v["contacts"] = sum(int(r.get("contacts") or 0) for r in roads.values())
            v["road_stroke_mm"] = max((r["stroke_mm"] for r in roads.values()), default=None)
            v["met"] = bool(target is not None and rec["feasible"] and not v["contacts"]
                            and v["worst_pelvis_eta_pct"] >= target)
        worst_p = v["worst_pelvis_eta_pct"]
        v["gap_points"] = None if target is None else worst_p - target
        if target is None:
            v["met"] = None  # the active class is reported, not judged
        if res.get("ok"):
            v["binding"] = binding(res, extra=levelling_use(rec["variant"], rec["design"],
                                                            m_deck, max(masses)))
        v["loading"] = rec.get("loading")
        sel = rec.get("selection")
        if sel is not None:
            v["selection"] = sel
        reasons = []
        if v.get("contacts"):
            reasons.append(f"{v['contacts']} limiter contacts on the verification drives: "
                           f"no pass whatever its η")
        if ver is not None and ver.get("failed"):
            reasons.append(f"{len(ver['failed'])} verification drives failed")
        if ver is not None:
            from .verify import shortfalls
            v["shortfalls"] = ([] if v["met"] or (target is None and not reasons)
                               else shortfalls(ver, target, deck_target))
            if not rec["feasible"] and res.get("ok"):
                v["shortfalls"] = (["infeasible on the FMU check: " + "; ".join(violations(res))]
                                   + [x for x in v["shortfalls"] if x != "no drive"])
            v["label"] = _label(v, sel)
        bound = study.get("passive_bound")
        if cls == "passive" and target is not None and not v["met"] and bound:
            v["physics"] = bound
            v["why"] = _passive_why(bound, masses, worst_p)
        if cls == "semi-active" and target is not None and not v["met"]:
            v["why"] = _semi_why(study, rec, v)
            if rec.get("physics"):
                v["physics"] = rec["physics"]
        if "why" not in v and target is not None and not v["met"]:
            v["why"] = v.get("binding") or v.get("error") or "see the variants table"
        if v.get("shortfalls"):  # the drives that fail it, named, instead of the counts
            reasons = [f"{x}: no pass whatever its η" if "limiter contact" in x else x
                       for x in v["shortfalls"]]
        if reasons:
            v["why"] = "; ".join(reasons) + ("; " + v["why"] if v.get("why") else "")
        out[cls] = v
    return out


def _head(v: dict) -> str:
    """The verdict in words without its causes: met, reported, or not met (and whether
    alternates were verified)."""
    sel = v.get("selection")
    n = len(sel["tried"]) if sel else 1
    alt = (f" (alternate {sel['chosen']} of the {n - 1} verified after the first choice "
           f"failed)" if sel and sel["chosen"] else "")
    if v["target_pct"] is None:
        return "reported (no target)" + alt
    if v["met"]:
        return "meets the target" + alt
    if n > 1:
        return (f"does NOT meet the target: none of the {n} verified candidates passes, the "
                f"best verified is recommended{alt}")
    return "does NOT meet the target"


def _label(v: dict, sel: dict | None) -> str:
    """``_head`` with the causes (the drives that fail it)."""
    head = _head({**v, "selection": sel})
    return head + (": " + "; ".join(v["shortfalls"]) if v.get("shortfalls") else "")


def _passive_why(bound: dict, masses, worst_p: float) -> str:
    g, a = bound["gravel"]["model"], bound["asphalt"]["model"]
    lim = lambda r: (f"{bound[r]['coherent']['eta_bound_pct']:.0f} % with one profile under "  # noqa: E731
                     f"both tracks or independent tracks")
    return (f"a linear mount carrying {max(masses):g} kg within {LIMIT_MM:g} mm puts the "
            f"{min(masses):g} kg patient at f_n ≥ {g['fn_lightest_hz']:.2f} Hz; below √2·f_n = "
            f"{g['isolation_from_hz']:.2f} Hz a spring-damper transmits at least 1:1 whatever "
            f"its damping, and the model's expected floor PSD puts "
            f"{100 * g['share_below']:.0f} % (gravel) and {100 * a['share_below']:.0f} % "
            f"(asphalt) of the Wk-weighted floor variance there, with the Road's left/right "
            f"coherence: the deck's η ≤ {g['eta_bound_pct']:.0f} % on gravel and "
            f"{a['eta_bound_pct']:.0f} % on asphalt in heave ({lim('gravel')}) for any spring "
            f"and damper, and the patient's pelvis sits {worst_p:.1f} % — the static limit "
            f"holds it below the target, not the optimiser. The bound's limits: an inerter in "
            f"parallel (force ∝ relative acceleration) lowers the 1:1 frequency and escapes "
            f"it; the patient's own modes act on the deck as an absorber; a QZS mechanism "
            f"has its low stiffness at its design load only, and the other patients sit off "
            f"it, where it is stiffer")


def _semi_why(study: dict, rec: dict, v: dict) -> str:
    act = study["recommended"].get("active")
    pas = rec.get("passivity") or {}
    parts = []
    if not rec["design"].get("Isolator.c_sky", 1.0):
        parts.append("the best semi-active design found is the passive spring it contains "
                     "(c_sky = 0: the valve stays at c_min)")
    ph = rec.get("physics") or {}
    cases = ("design", "ideal_valve", "ideal_skyhook")
    if all("pelvis_efficiency_pct" in (ph.get(c) or {}) for c in cases):
        d, iv, sk = (ph[c]["pelvis_efficiency_pct"] for c in cases)
        lock = ph["design"].get("share_at_c_max")
        parts.append(f"on its worst drive the {1e3 * ph['valve_tau_s']:g} ms valve costs "
                     f"{iv - d:.1f} points, "
                     + (f"the command sits at c_max {100 * lock:.0f} % of the time, "
                        if lock is not None else "")
                     + f"and the ideal skyhook on the same spring reaches {sk:.1f} % (the "
                       f"semi-active section below)")
    elif ph.get("error"):
        parts.append(f"the semi-active physics could not be measured ({ph['error']})")
    if "share" in pas:
        parts.append(f"a damper only dissipates: it gives the skyhook force −c_sky·v_deck only "
                     f"while the deck's velocity and the mount's relative velocity share a "
                     f"sign ({100 * pas['share']:.0f} % of the time on gravel, "
                     f"{pas['patient_mass']:g} kg) and only up to c_max·|l̇|")
    if act is not None and act.get("verification"):
        from .verify import worst
        a = act["verification"]
        touch = (f" (with {_contacts(a['contacts'])}: not a pass)" if a.get("contacts") else "")
        parts.append(f"the active skyhook, whose force can also push, reaches "
                     f"{worst(a, 'pelvis_efficiency_pct'):.1f} % at the pelvis on the same "
                     f"drives{touch}")
    parts.append(f"limits: {v.get('binding', 'n/a')}")
    return "; ".join(parts)


def _setting(setting: dict) -> str:
    return ", ".join(f"{k.split('.', 1)[1]} = {v:g}" for k, v in setting.items()) or "as designed"


def _laws_text(ph: dict) -> list[str]:
    """The other command laws on the same spring (``semi_physics.best_of_law``) in words."""
    laws = [law for law in ph.get("laws") or [] if law.get("best")]
    d = (ph.get("design") or {}).get("pelvis_efficiency_pct")
    if not laws or d is None:
        return []
    top = max(laws, key=lambda law: drive_rank(law["best"]))
    b = top["best"]
    gain = b["pelvis_efficiency_pct"] - d
    return [f"of the other command laws on the same spring, valve and [c_min, c_max], each at "
            f"the best of a short scan of its gain, the {top['label']} "
            f"({_setting(b['setting'])}) does best at the pelvis: {b['pelvis_efficiency_pct']:.1f} % "
            f"({gain:+.1f} points against the design's law), deck {b['efficiency_pct']:.1f} %"
            + (f", {b['contacts']} limiter contacts" if b["contacts"] else "")]


def _semi_physics_text(ph: dict) -> list[str]:
    """The semi-active physics (``semi_physics``) in words, its numbers only."""
    cases = ("design", "ideal_valve", "passive", "ideal_skyhook")
    if not ph or any("pelvis_efficiency_pct" not in (ph.get(c) or {}) for c in cases):
        return [f"the semi-active physics could not be measured ({ph.get('error')})"] \
            if ph.get("error") else []
    d, iv, pa, sk = (ph[c]["pelvis_efficiency_pct"] for c in cases)
    where = (f"on its worst verification drive ({ph['road']}, {ph['patient_mass']:g} kg, seed "
             f"{ph['seed']}, {ph['duration_s']:g} s, the {ph['screen']} screen: pelvis η "
             f"{d:.1f} % where the FMUs gave {ph['fmu_pelvis_eta_pct']:.1f} %)")
    out = [f"{where} the {1e3 * ph['valve_tau_s']:g} ms valve costs {iv - d:.1f} points (an "
           f"ideal valve {iv:.1f} %); the skyhook earns {d - pa:.1f} points over the passive "
           f"spring it contains (c_sky = 0: {pa:.1f} %); the ideal skyhook on the same spring "
           f"and gains, a force that may also push, reaches {sk:.1f} % "
           f"({_f(ph['ideal_skyhook']['stroke_mm'])} of "
           f"{_f(ph['ideal_skyhook']['clearance_mm'], '{:g}')} mm stroke, "
           f"{ph['ideal_skyhook']['contacts']} limiter contacts): {sk - iv:.1f} points a damper "
           f"clipped to [c_min, c_max] cannot give"]
    dd, pp = ph["design"], ph["passive"]
    key = next((k for k in dd if k.startswith("deck_var_")), None)
    if "share_at_c_max" in dd and key:
        band = key[len("deck_var_"):-len("_hz")].replace("_", "–")
        out.append(f"the clipped command sits at c_max = {ph['c_max']:g} N s/m "
                   f"{100 * dd['share_at_c_max']:.0f} % of the time and at c_min "
                   f"{100 * dd['share_at_c_min']:.0f} %: at each zero crossing of l̇ the "
                   f"command c_sky·v/l̇ runs to c_max and the valve ties the deck to the "
                   f"floor, so the deck's Wk-weighted {band} Hz variance is "
                   f"{dd[key]:.3g} (m/s²)² against {pp[key]:.3g} on the passive spring and "
                   f"{dd['floor' + key[4:]]:.3g} on the floor")
    return out


def full_parameters(variant: str, design: dict) -> dict:
    """Every parameter of the recommended isolator as it runs: the design's values over the
    variant's defaults (static loads excluded: the runner sets them from the patient)."""
    from stretcher_fmi.isolators import VARIANTS
    cls = VARIANTS[variant]
    out = {}
    for p in cls.parameter_specs():
        if p.name.startswith("static_load"):
            continue
        out[f"Isolator.{p.name}"] = design.get(f"Isolator.{p.name}", p.default)
    return out


def _f(x, fmt="{:.1f}"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _design(d: dict | None) -> str:
    return ", ".join(f"{k.split('.', 1)[1]} = {v:.4g}" for k, v in (d or {}).items())


def _mw(x, fmt="{:.1f}"):
    """'worst (mean)' of a verification figure."""
    return "n/a" if not x else f"{_f(x['worst'], fmt)} ({_f(x['mean'], fmt)})"


def markdown(study: dict, ver: dict, figs: dict) -> str:
    b = study["budget"]
    how = (f"the {study['quantile']:g}-quantile of the unfavourable tail" if study["quantile"]
           else "the worst case")
    seeds = b.get("verify_seeds", [])
    L = ["# Design study: a stretcher support for every patient", ""]
    if b.get("screen_only"):
        flag = "--quick" if b["name"] == "quick" else f"--budget {b['name']}"
        L += [f"**A screen, not a verdict**: the {b['name']} budget verifies on "
              f"{b['verify_duration']:g} s drives; a verdict needs 60 s drives (run without "
              f"{flag}).", ""]
    L += [f"Budget {b['name']}: search on {b['duration']:g} s drives (GA, then Nelder–Mead "
          f"from its best, {b.get('refine', 0)} evaluations), seed {study['seed']}, "
          f"{study['executor']}. Every design is judged at the patient's pelvis ({how} over "
          f"patients {', '.join(f'{m:g}' for m in study['masses'])} kg × gravel and asphalt, "
          f"the bump included); static deflection at the heaviest patient ≤ {LIMIT_MM:g} mm, "
          f"stroke within the limiter clearance, no limiter contact. Each recommendation is "
          f"verified on {b.get('verify_duration', b['duration']):g} s FMU drives, road seeds "
          f"{', '.join(str(x) for x in seeds)}, for every patient and road: a cell gives the "
          f"worst drive and, in brackets, the mean over the seeds of the patient worst on "
          f"average; a target is met only if the worst drive meets it with no limiter contact "
          f"on any drive. Figures are the FMU chain's unless marked screened.", "",
          "## The answer", "",
          "| class | design | pelvis η gravel / asphalt (%) | deck η gravel / asphalt (%) "
          "| head a_w Wj worst (m/s²) | target (pelvis) | met | limiter contacts "
          "| static (mm) | stroke road / bump (mm) | power (W) |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for cls in CLASS_ORDER:
        v = ver[cls]
        if v["variant"] is None:
            L.append(f"| {cls} | none feasible | n/a | n/a | n/a | "
                     f"{_f(v['target_pct'], '≥ {:g} %')} | no | n/a | n/a | n/a | n/a |")
            continue
        p, e = v.get("pelvis_eta_pct") or {}, v.get("eta_pct") or {}
        if v["target_pct"] is None:
            tgt, met = "reported (the bound)", "—"
        else:
            tgt = f"≥ {v['target_pct']:g} %" + (f" (or deck ≥ {v['deck_target_pct']:g} %)"
                                                 if v.get("deck_target_pct") else "")
            met = "yes" if v["met"] else f"no ({v['gap_points']:+.1f} points)"
            if v.get("screen_only"):
                met += ", screen"
        sel = v.get("selection") or {}
        if sel.get("chosen"):
            met += f"; alternate {sel['chosen']}"
        if len(sel.get("tried", ())) > 1 and v["met"] is False:
            met += f"; none of {len(sel['tried'])} verified passes"
        L.append(f"| {cls} | **{v['variant']}**: {_design(v['design'])} | "
                 f"{_mw(p.get('gravel'))} / {_mw(p.get('asphalt'))} | "
                 f"{_mw(e.get('gravel'))} / {_mw(e.get('asphalt'))} | "
                 f"{_f(v.get('worst_head_aw'), '{:.3f}')} | {tgt} | {met} | "
                 f"{v.get('contacts', 'n/a')} | {_f(v['static_mm'])} | "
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
        text = v.get("why") if v["met"] is False else v.get("binding", "")
        if v["met"] is None and v.get("contacts"):  # reported, not judged: the contacts named
            text = f"{v['why']}; {text}"
        if v.get("label"):
            text = f"{_head(v)} — {text}"
        if v.get("loading") and "error" not in v["loading"]:
            t = v["loading"]
            text = (f"{text}; laid on empty, the {t['m_to']:g} kg patient rides "
                    f"{_f(t['time_on_stops_s'], '{:.0f}')} s on the stops and is level after "
                    f"{_f(t['time_to_level_s'], '{:.0f}')} s (actuator "
                    f"{_f(t['extension_max_mm'], '{:.0f}')} of {t['stroke_mm']:g} mm)")
        worst = v.get("worst_mass") or {}
        who = (" Worst patient: " + ", ".join(f"{r} {m:g} kg" for r, m in worst.items()) + "."
               if worst else "")
        L.append(f"- **{cls}**: {text}.{who}")
    L += _fallback_lines(ver, study) + _semi_lines(ver)
    L += _loading_lines(ver) + _bound_lines(study) + _rerun_lines(ver)
    L += _reference_lines(study)
    L += ["", "## Every variant", "",
          "| class | variant | screen | GA best, worst pelvis η screened (%) | best screened "
          "design | found by | worst pelvis / deck η screened (%) | worst pelvis / deck η FMU "
          f"{study['budget']['duration']:g} s (%) | static (mm) | feasible (FMU) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    verified = {c["variant"]: c for c in study["candidates"]}
    for variant, run in study["runs"].items():
        rep = run["report"]
        ga = rep["best"][0] if rep["best"] else None
        best = best_screened(run)
        c = verified.get(variant)
        L.append(f"| {run['class']} | {variant} | {run['screen']} | "
                 f"{_f(eta(ga['screen']) if ga else None)} | "
                 f"{_design(best['design']) if best else 'none feasible'} | "
                 f"{best['found_by'] if best else 'n/a'} | "
                 f"{_f(eta(best['screen']) if best else None)} / "
                 f"{_f(deck_eta(best['screen']) if best else None)} | "
                 f"{_f(eta(c['fmu']) if c else None)} / {_f(deck_eta(c['fmu']) if c else None)} | "
                 f"{_f(c['fmu'].get('static_mm') if c else None)} | "
                 f"{('yes' if c['feasible'] else 'no') if c else 'not FMU-checked'} |")
    L += ["", "## Sensitivity of the recommended designs (±20 % in each parameter, screened)", ""]
    for cls in CLASS_ORDER:
        rec = study["recommended"].get(cls)
        if not rec:
            continue
        s = rec["sensitivity"]
        L += [f"**{cls}: {rec['variant']}** (worst pelvis η {_f(s['worst_eta'])} % on the "
              f"{s['screen']} screen; a cell is the change of the worst-case pelvis η in "
              f"points, + = better)", "",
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


def _fallback_lines(ver: dict, study: dict) -> list[str]:
    """Per class whose first choice failed its verification: every candidate verified, in
    screened order, with its outcome and the one recommended."""
    rows = [(cls, v) for cls, v in ver.items()
            if len((v.get("selection") or {}).get("tried", ())) > 1]
    if not rows:
        return []
    n = (study.get("budget") or {}).get("alternates")
    hp = next((v["selection"].get("hopeless_points", HOPELESS_POINTS) for _, v in rows),
              HOPELESS_POINTS)
    L = ["", "## When the first choice fails its verification", "",
         f"A recommendation that fails its verification (its worst drive below the target, or "
         f"any limiter contact) is followed by the next-best screened designs of its class, "
         f"each distinct from those before it (another variant, or one design variable moved "
         f"by at least a tenth of its search range) and screened within {hp:g} points of the "
         f"target (screen and FMU chain agree within about 2 points, so a design screened "
         f"further below could not pass), FMU-checked and verified on the same "
         f"drives in screened order until one passes (at most {n} more per class). The class "
         f"recommends the best that passes; if none does, the best verified (contact-free "
         f"first, then the smaller shortfall), labelled as not meeting the target.", "",
         "| class | # | variant | design | found by | worst pelvis η screened (%) "
         "| worst pelvis / deck η verified (%) | limiter contacts | outcome |",
         "|---|---|---|---|---|---|---|---|---|"]
    for cls, v in rows:
        sel = v["selection"]
        for t in sel["tried"]:
            chosen = " **recommended**" if t["order"] == sel["chosen"] else ""
            outcome = ("passes" if t["passes"] else "; ".join(t["shortfalls"]) or "no pass")
            L.append(f"| {cls} | {t['order'] + 1} | {t['variant']} | {_design(t['design'])} | "
                     f"{t['found_by']} | {_f(t['screened_pelvis_eta_pct'])} | "
                     f"{_f(t['worst_pelvis_eta_pct'])} / {_f(t['worst_eta_pct'])} | "
                     f"{_f(t['contacts'], '{}')} | {outcome}{chosen} |")
    return L


def _semi_lines(ver: dict) -> list[str]:
    """The semi-active class against its target: met or not, and where not, the physics the
    study measured on its worst drive (``semi_physics``)."""
    v = ver.get("semi-active") or {}
    if not v.get("variant") or v.get("target_pct") is None:
        return []
    tgt = (f"worst seed ≥ {v['target_pct']:g} % at the pelvis or ≥ "
           f"{v['deck_target_pct']:g} % at the deck, no limiter contact")
    L = ["", "## The semi-active class against its target", ""]
    if v["met"]:
        return L + [f"Met ({tgt}): {v['variant']}, worst pelvis / deck η "
                    f"{_f(v['worst_pelvis_eta_pct'])} / {_f(v['worst_eta_pct'])} %."]
    L.append(f"Not met ({tgt}): {v['variant']}, worst pelvis / deck η "
             f"{_f(v['worst_pelvis_eta_pct'])} / {_f(v['worst_eta_pct'])} %"
             + (f"; {'; '.join(v['shortfalls'])}" if v.get("shortfalls") else "") + ".")
    ph = v.get("physics") or {}
    cases = (("design", "the design as verified"),
             ("ideal_valve", f"ideal valve (valve_tau 0 instead of "
                             f"{1e3 * ph.get('valve_tau_s', math.nan):g} ms)"),
             ("passive", "its passive spring (c_sky = 0, the valve at c_min)"),
             ("ideal_skyhook", "ideal skyhook on the same spring, damper and gain (a force "
                               "that may push: ActiveSkyhook without lag or limits)"))
    if not all("pelvis_efficiency_pct" in (ph.get(c) or {}) for c, _ in cases):
        return L
    key = next((k for k in ph["design"] if k.startswith("deck_var_")), None)
    band = key[len("deck_var_"):-len("_hz")].replace("_", "–") if key else "?"
    L += ["", f"Why, measured one change at a time on its worst verification drive "
              f"({ph['road']}, {ph['patient_mass']:g} kg, road seed {ph['seed']}, "
              f"{ph['duration_s']:g} s) on the {ph['screen']} screen (the FMUs gave "
              f"{ph['fmu_pelvis_eta_pct']:.1f} % pelvis, {ph['fmu_eta_pct']:.1f} % deck on "
              f"it):", "",
          f"| case | pelvis η (%) | deck η (%) | stroke (mm) | limiter contacts | command at "
          f"c_max / c_min (% of time) | deck Wk variance {band} Hz ((m/s²)²) |",
          "|---|---|---|---|---|---|---|"]
    for c, name in cases:
        r = ph[c]
        share = (f"{100 * r['share_at_c_max']:.0f} / {100 * r['share_at_c_min']:.0f}"
                 if "share_at_c_max" in r else "—")
        L.append(f"| {name} | {_f(r['pelvis_efficiency_pct'])} | {_f(r['efficiency_pct'])} | "
                 f"{_f(r['stroke_mm'])} of {_f(r['clearance_mm'], '{:g}')} | {r['contacts']} | "
                 f"{share} | {_f(r.get(key) if key else None, '{:.3g}')} |")
    for law in ph.get("laws") or []:
        b = law.get("best")
        if b is None:
            L.append(f"| {law['label']}: no drive of its scan ran | | | | | | |")
            continue
        L.append(f"| {law['label']}, the best of {len(law['tried'])} ({_setting(b['setting'])}) | "
                 f"{_f(b['pelvis_efficiency_pct'])} | {_f(b['efficiency_pct'])} | "
                 f"{_f(b['stroke_mm'])} of {_f(b['clearance_mm'], '{:g}')} | {b['contacts']} | "
                 f"— | n/a |")
    if key:
        L.append(f"| the floor | | | | | | {_f(ph['design'].get('floor' + key[4:]), '{:.3g}')} |")
    L += ["", "; ".join(_semi_physics_text(ph) + _laws_text(ph) + _springs_text(ph)) + "."]
    return L + _spring_lines(ph)


def _contacts(n: int) -> str:
    return f"{n} limiter contact" + ("" if n == 1 else "s")


def _spring_drive(ph: dict) -> str:
    sd = ph["stroke_drive"]
    return f"{sd['road']}, {sd['patient_mass']:g} kg, road seed {sd['seed']}"


def _spring_lines(ph: dict) -> list[str]:
    """The spring scan (``semi_physics.spring_row``) as a table."""
    rows = ph.get("springs") or []
    if not rows:
        return []
    L = ["", f"The spring against the stroke (the same law, valve and gains; η on the worst "
             f"drive, stroke and limiter contacts on the verification drive that needed the "
             f"most stroke, {_spring_drive(ph)}; monolithic screen):", "",
         "| spring kz (N/m) | pelvis η (%) | deck η (%) | stroke (mm) | limiter contacts |",
         "|---|---|---|---|---|"]
    for r in rows:
        name = f"{r['kz']:.0f} (×{r['factor']:g}{', the design' if r['factor'] == 1.0 else ''})"
        if "error" in r:
            L.append(f"| {name} | not driven: {r['error']} | | | |")
            lo = r.get("longer_actuator")
            if lo and "error" not in lo:
                L.append(f"| {r['kz']:.0f} with a {1e3 * lo['level_stroke_m']:.0f} mm levelling "
                         f"actuator | {_f(lo['pelvis_efficiency_pct'])} | "
                         f"{_f(lo['efficiency_pct'])} | {_f(lo['stroke_mm'])} of "
                         f"{_f(lo['clearance_mm'], '{:g}')} | {lo['contacts']} |")
            continue
        L.append(f"| {name} | {_f(r['pelvis_efficiency_pct'])} | {_f(r['efficiency_pct'])} | "
                 f"{_f(r['stroke_mm'])} of {_f(r['clearance_mm'], '{:g}')} | {r['contacts']} |")
    return L


def _springs_text(ph: dict) -> list[str]:
    """What the spring scan says, in words: whether the softest spring that can be driven
    gains at the pelvis and fits the stroke, and why a softer one cannot be driven."""
    scan = ph.get("springs") or []
    rows = [r for r in scan if "error" not in r]
    base = next((r for r in rows if r["factor"] == 1.0), None)
    if base is None:
        return []
    refused = [r for r in scan if "error" in r and r["factor"] < 1.0]
    out = []
    if refused:
        r = min(refused, key=lambda r: r["factor"])
        out.append(f"a spring {100 * (1 - r['factor']):.0f} % softer (kz {r['kz']:.0f} N/m) "
                   f"cannot be driven: {r['error']}")
        lo = r.get("longer_actuator")
        if lo and "error" not in lo:
            out.append(f"with a {1e3 * lo['level_stroke_m']:.0f} mm levelling actuator that "
                       f"spring reaches {lo['pelvis_efficiency_pct']:.1f} % at the pelvis on the "
                       f"worst drive ({lo['pelvis_efficiency_pct'] - base['pelvis_efficiency_pct']:+.1f} "
                       f"points) and needs {lo['stroke_mm']:.1f} of {lo['clearance_mm']:g} mm "
                       f"stroke on {_spring_drive(ph)} ({_contacts(lo['contacts'])})")
    soft = min(rows, key=lambda r: r["factor"])
    if soft is base:
        return out + ["on its own actuator no softer spring than the design's can be driven: "
                      "the support's own limits, not the search, hold the spring where it "
                      "is"] if refused else out
    gain = soft["pelvis_efficiency_pct"] - base["pelvis_efficiency_pct"]
    room = soft["stroke_mm"] / soft["clearance_mm"] if soft["clearance_mm"] else math.nan
    fits = soft["contacts"] == 0 and room < 0.9
    verdict = ("within the stroke: the spring is not what limits this design" if fits else
               "the stroke binds: a softer spring isolates more but would ride on the limiters")
    return out + [
        f"a spring {100 * (1 - soft['factor']):.0f} % softer (kz {soft['kz']:.0f} N/m) "
        f"moves the worst drive's pelvis η by {gain:+.1f} points and needs "
        f"{soft['stroke_mm']:.1f} of {soft['clearance_mm']:g} mm stroke on "
        f"{_spring_drive(ph)} ({_contacts(soft['contacts'])}) against "
        f"{base['stroke_mm']:.1f} mm at the design's spring: {verdict}"]


def _loading_lines(ver: dict) -> list[str]:
    rows = [(cls, v) for cls, v in ver.items() if v.get("loading") and "error" not in v["loading"]]
    if not rows:
        return []
    L = ["", "## Laying the patient on a levelled support", "",
         "The deck levelled empty, then the heaviest patient laid on it at standstill (the "
         "floor held, deck and patient in heave on the four mounts, the isolator's own laws): "
         "a levelled support's 0 mm static deflection is reached only once its actuators have "
         "climbed; until then the deck sits on its limiter. This is a standstill transient, "
         "not a drive: it is reported, and it does not enter the drive verdicts.", "",
         "| class | variant | patient (kg) | time to level ±1 mm (s) | time on the stops (s) "
         "| deepest sag (mm) | actuator extension (mm of stroke) |", "|---|---|---|---|---|---|---|"]
    for cls, v in rows:
        t = v["loading"]
        L.append(f"| {cls} | {v['variant']} | {t['m_from']:g} → {t['m_to']:g} | "
                 f"{_f(t['time_to_level_s'])} | {_f(t['time_on_stops_s'])} | "
                 f"{_f(t['sag_max_mm'])} | {_f(t['extension_max_mm'], '{:.0f}')} of "
                 f"{_f(t['stroke_mm'], '{:g}')} |")
    return L


def _bound_lines(study: dict) -> list[str]:
    b = study.get("passive_bound")
    if not b:
        return []
    g = b["gravel"]["model"]
    L = ["", "## The passive heave bound", "",
         f"From the model's expected floor PSD (the linearised chain's floor response at the "
         f"stretcher centre to the ISO 8608 road PSD of each road, front and rear wheel a "
         f"wheelbase apart), not from a record: the lightest patient's f_n on the stiffness "
         f"that holds the heaviest within {LIMIT_MM:g} mm is {g['fn_lightest_hz']:.2f} Hz; "
         f"below √2·f_n = {g['isolation_from_hz']:.2f} Hz a spring and a damper transmit at "
         f"least 1:1.", "",
         "| road | left/right tracks | Wk floor variance below √2·f_n | deck η bound (%) |",
         "|---|---|---|---|"]
    names = {"model": "the Road's coherence ρ(n) (the drives')", "coherent": "one profile (ρ = 1)",
             "incoherent": "independent (ρ = 0)"}
    for road, per in b.items():
        for c, x in per.items():
            L.append(f"| {road} | {names[c]} | {100 * x['share_below']:.0f} % | "
                     f"{x['eta_bound_pct']:.1f} |")
    L += ["", "The bound holds for springs and dampers in heave. An inerter in parallel (a "
              "force ∝ the relative acceleration; no variant models one) lowers the frequency "
              "below which |T| ≥ 1 and is the bound's limit; the patient's own modes act on "
              "the deck as an absorber and pitch adds to the floor's motion; neither is in "
              "the argument."]
    return L


def _rerun_lines(ver: dict) -> list[str]:
    L = ["", "## Re-running the recommendations", "",
         "Each recommendation's worst verification drive (lowest pelvis η) as a `stretcher-fmi "
         "run` command (its deck η is the run's printed isolation efficiency, its pelvis a_w the "
         "run's z column), and the isolator's every parameter as it runs (static loads come "
         "from the patient):", ""]
    any_ = False
    for cls, v in ver.items():
        if not v.get("run_line"):
            continue
        any_ = True
        w = v["worst_drive"]
        L += [f"**{cls}: {v['variant']}** — {w['road']}, {w['patient_mass']:g} kg, seed "
              f"{w['seed']}: deck η {w['efficiency_pct']:.1f} %, pelvis a_w "
              f"{w['aw_pelvis']:.4g} m/s² (pelvis η {w['pelvis_efficiency_pct']:.1f} %), floor "
              f"{w['aw_floor']:.4g} m/s²", "", "```", v["run_line"], "```", "",
              "Parameters: " + ", ".join(f"{k.split('.', 1)[1]} = {x:g}"
                                         for k, x in v["parameters"].items()), ""]
    return L if any_ else []


def _reference_lines(study: dict) -> list[str]:
    refs = study.get("references") or {}
    if not refs:
        return []
    L = ["", "## Designs found by hand, on the same screen", ""]
    best = {}
    for variant, run in study["runs"].items():
        b = best_screened(run)
        if b:
            best[variant] = b
    for variant, r in refs.items():
        b = best.get(variant)
        L.append(f"- {variant} {_design(r['design'])}: worst pelvis / deck η {_f(r['pelvis'])} / "
                 f"{_f(r['deck'])} % screened ({r['screen']}); the search's best "
                 + (f"{_f(eta(b['screen']))} / {_f(deck_eta(b['screen']))} % ({b['found_by']})"
                    if b else "none feasible") + ".")
    return L


def front_points(study: dict) -> list[dict]:
    """Every screened design of every variant, with the recommendations marked (FMU figures)."""
    pts = []
    rec = {r["variant"]: r for r in study["recommended"].values()}
    for variant, run in study["runs"].items():
        for e in run["report"]["evaluations"]:
            if not e["feasible"]:
                continue
            pts.append({"class": run["class"], "variant": variant, "label": variant,
                        "worst_eta": e.get("pelvis-efficiency"), "static_mm": e["static_mm"],
                        "power_w": e.get("power_w", 0.0), "recommended": False})
    for variant, r in rec.items():
        res = r["fmu"]
        if res.get("ok"):
            pts.append({"class": r["class"], "variant": variant, "label": f"{variant} (FMU)",
                        "worst_eta": eta(res), "static_mm": res["static_mm"],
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
