"""The design study's search, verification rules, passive bound and loading transient:
Nelder–Mead on a known quadratic, the seeded GA's first population, the contained passive
design as an invariant of the isolator laws, the verdict rules (a contact is no pass, the worst
seed decides), the fallback when a first choice fails its verification (which candidate is
recommended, how the report and JSON label it), the expected road and floor PSDs against closed
forms and a record, the levelling transient against its quasi-static closed form, a
recommendation's run line re-run as a user would, the semi-active search against the hand
design, and the clipped skyhook's lock figures in closed form."""
import json
import math

import numpy as np
import pytest

from orchestrator.studies.refine import nelder_mead, penalised
from orchestrator.studies.verify import passes, run_line, summarize, worst

from conftest import run_cli

G = 9.81


# ---- refinement ------------------------------------------------------------------------------
def test_nelder_mead_reaches_the_minimum_of_a_quadratic():
    c = np.array([0.3, 0.7, 0.55])
    A = np.diag([1.0, 4.0, 9.0])
    r = nelder_mead(lambda x: float((x - c) @ A @ (x - c)) + 2.0, [0.9, 0.1, 0.1], maxfev=400)
    assert np.allclose(r["x"], c, atol=2e-3) and r["f"] == pytest.approx(2.0, abs=1e-5)
    assert r["nfev"] <= 400


def test_nelder_mead_stays_in_the_box_and_within_its_budget():
    """A minimum outside [0, 1]²: the search ends on the boundary, never outside it."""
    r = nelder_mead(lambda x: (x[0] - 1.4) ** 2 + (x[1] - 0.2) ** 2, [0.5, 0.5], maxfev=200)
    assert r["x"][0] == pytest.approx(1.0, abs=1e-3) and r["x"][1] == pytest.approx(0.2, abs=1e-3)
    assert all(np.all((x >= 0.0) & (x <= 1.0)) for x, _ in r["history"])
    assert len(nelder_mead(lambda x: float(x @ x), [0.5, 0.5], maxfev=7)["history"]) == 7


def test_penalty_ranks_an_infeasible_design_below_the_feasible_ones():
    # F = −η; 2 % over a constraint costs 20 points: worse than a feasible design 10 points lower
    assert penalised([-40.0], [0.02, -0.2]) > penalised([-30.0], [-0.1, -0.5])
    assert penalised([-30.0], [-0.1, -0.5]) == -30.0


# ---- seeding ---------------------------------------------------------------------------------
def test_levelled_semi_active_without_skyhook_is_self_levelling_with_cz_plus_c_min():
    """The containment the seeding relies on, from the isolator laws themselves: c_sky = 0
    holds the valve at c_min, so the vertical tangent is SelfLevelling's with cz + c_min."""
    from stretcher_fmi.reference.linear_chain import vertical_tangents
    k1, c1 = vertical_tangents("LevelledSemiActive", {"kz": 3100.0, "cz": 40.0, "c_min": 210.0,
                                                      "c_max": 2000.0, "c_sky": 0.0}, moving=True)
    k2, c2 = vertical_tangents("SelfLevelling", {"kz": 3100.0, "cz": 250.0})
    assert k1 == pytest.approx(k2, rel=1e-6) and c1 == pytest.approx(c2, rel=1e-6)
    assert c1[0] == pytest.approx(250.0, rel=1e-6)


def test_the_seeded_ga_first_generation_holds_the_contained_passive_design():
    from orchestrator.studies.design_space import CLASSES
    from orchestrator.studies.design_study import _contained_starts, _defaults
    from orchestrator.studies.optimize import (OptimizeConfig, _algorithm, decode,
                                               parse_objectives, parse_var)
    sl = {"Isolator.kz": 3000.0, "Isolator.cz": 240.0}
    runs = {"SelfLevelling": {"report": {"best": [{"design": sl, "screen": {"ok": True}}]}}}
    variables = next(c[3] for c in CLASSES if c[1] == "LevelledSemiActive")
    parsed = [parse_var(v, "LevelledSemiActive") for v in variables]
    starts = _contained_starts("LevelledSemiActive", runs)
    cfg = OptimizeConfig(isolator="LevelledSemiActive", variables=parsed,
                         start=_defaults("LevelledSemiActive", parsed), starts=starts,
                         objectives=parse_objectives("pelvis-efficiency"),
                         roads=("gravel", "asphalt"), pop=4, gens=1, screen="monolithic")
    first = [decode(cfg, x) for x in _algorithm(cfg).ask().get("X")]
    passive = {"Isolator.kz": 3000.0, "Isolator.c_sky": 0.0, "Isolator.cz": 240.0,
               "Isolator.c_min": 0.0}
    assert any(all(d[k] == pytest.approx(v) for k, v in passive.items()) for d in first)
    # the skyhook start: the same spring, a skyhook gain equal to the passive damping
    assert any(d["Isolator.c_sky"] == pytest.approx(240.0) and d["Isolator.kz"] == 3000.0
               and d["Isolator.c_min"] + d["Isolator.cz"] < 240.0 for d in first)
    # and the shipped defaults
    assert any(d["Isolator.c_sky"] == 2000.0 and d["Isolator.c_max"] == 3000.0 for d in first)


# ---- verdict rules ---------------------------------------------------------------------------
def _drives(pelvis, deck=None, contacts=None):
    """One road, patient 50 kg, one drive per seed."""
    deck = deck or [p + 5.0 for p in pelvis]
    contacts = contacts or [0] * len(pelvis)
    return summarize({"roads": ["gravel"], "duration_s": 60.0, "seeds": list(range(len(pelvis))),
                      "drives": [{"road": "gravel", "patient_mass": 50.0, "seed": s, "ok": True,
                                  "efficiency_pct": d, "pelvis_efficiency_pct": p,
                                  "aw_head": 0.3, "stroke_mm": 10.0, "contacts": c}
                                 for s, (p, d, c) in enumerate(zip(pelvis, deck, contacts))]})


def test_the_worst_seed_decides_not_the_mean():
    v = _drives([36.0, 33.0, 26.0])
    assert v["per_road"]["gravel"]["pelvis_efficiency_pct"] == {"mean": pytest.approx(31.666666),
                                                                "worst": 26.0}
    assert worst(v, "pelvis_efficiency_pct") == 26.0
    assert not passes(v, 30.0)          # the mean 31.7 % would meet it
    assert passes(_drives([36.0, 33.0, 31.0]), 30.0)
    assert v["worst_drive"]["seed"] == 2


def test_a_limiter_contact_is_no_pass_whatever_the_efficiency():
    assert not passes(_drives([60.0, 61.0, 62.0], contacts=[0, 1, 0]), 30.0)
    assert passes(_drives([60.0, 61.0, 62.0]), 30.0)


def test_the_deck_alternative_and_the_reported_class():
    v = _drives([38.0, 39.0, 38.5], deck=[46.0, 45.5, 47.0])
    assert not passes(v, 40.0) and passes(v, 40.0, deck_target=45.0)
    assert not passes(v, None)  # a class without a target is reported, never "met"


def test_verdicts_judge_the_verified_pelvis_and_name_the_contacts():
    from orchestrator.studies.design_report import verdicts
    road = {"efficiency_pct": 50.0, "pelvis_efficiency_pct": 45.0, "aw_head": 0.3,
            "stroke_mm": 6.0, "contacts": 0, "power_w": 0.0}
    fmu = {"ok": True, "static_mm": 0.0, "clearance_mm": 20.0,
           "roads": {"gravel": dict(road), "asphalt": dict(road)}, "bump": {"stroke_mm": 8.0},
           "worst_mass": {"gravel": 50.0}}
    ver = _drives([44.0, 46.0, 45.0], contacts=[0, 2, 0])
    for d in ver["drives"]:
        d["step_s"], d["aw_floor"], d["aw_deck"], d["aw_pelvis"] = 1e-3, 0.8, 0.4, 0.44
    rec = {"class": "adjustable passive", "variant": "SelfLevelling", "feasible": True,
           "design": {"Isolator.kz": 2737.0, "Isolator.cz": 300.0}, "fmu": fmu,
           "screened": None, "verification": ver}
    v = verdicts({"masses": [50.0, 110.0], "recommended": {"adjustable passive": rec}})
    a = v["adjustable passive"]
    assert a["worst_pelvis_eta_pct"] == 44.0 and a["met"] is False and a["contacts"] == 2
    assert "2 limiter contacts" in a["why"]
    assert a["parameters"]["Isolator.level_stroke"] == 0.15  # the full set, defaults included
    assert "--set Road.seed=0 --road gravel" in a["run_line"]


# ---- the passive bound's inputs --------------------------------------------------------------
def test_road_psd_integrates_to_the_iso_8608_closed_form():
    """∫ G(f) df over the band = ∫ Gd(n) dn = Gd(n0)·n0²·(1/n_min − 1/n_max) (waviness 2), at
    any speed: the temporal PSD is the spatial one mapped, not rescaled."""
    from stretcher_fmi.reference.floor_psd import road_psd
    from stretcher_fmi.road_profiles import iso8608_gd0
    for speed, cls in ((40.0, 3), (60.0, 2)):
        v = speed / 3.6
        f = np.geomspace(0.011 * v * 0.999, 2.83 * v * 1.001, 400001)
        Gf, rho = road_psd({"speed_kmh": speed, "road_class": cls}, f)
        closed = iso8608_gd0(cls) * 0.1 ** 2 * (1 / 0.011 - 1 / 2.83)
        assert np.trapezoid(Gf, f) == pytest.approx(closed, rel=1e-3)
        assert np.all((rho > 0) & (rho <= 1)) and rho[0] > 0.99  # long waves: one profile


def test_track_pair_psd_limits():
    from stretcher_fmi.reference.floor_psd import track_pair_psd
    h = np.array([1.0 + 2.0j, 0.5 - 1.0j])
    assert np.allclose(track_pair_psd(h, h, 1.0, 1.0), 4 * np.abs(h) ** 2)   # one profile
    assert np.allclose(track_pair_psd(h, h, 1.0, 0.0), 2 * np.abs(h) ** 2)   # independent
    assert np.allclose(track_pair_psd(h, -h, 1.0, 1.0), 0.0)                 # pure roll


@pytest.fixture(scope="module")
def gravel_params():
    from orchestrator.cosim.scenario import Scenario, prepare
    _, params = prepare(Scenario(isolator="Damped", road="gravel", duration=300.0,
                                 overrides={"Occupant.patient_mass": 50.0}), check_step=False)
    return params


def test_expected_floor_psd_agrees_with_a_long_record(gravel_params):
    """The expectation against Welch's estimate (scipy) of a 300 s linear-screen record of the
    same chain on a synthesised road: band variances within the record's scatter."""
    from scipy.signal import welch

    from orchestrator.studies import screen
    from stretcher_fmi.reference.floor_psd import expected_psd
    f = np.linspace(0.05, 80.0, 16000)
    S = expected_psd(gravel_params, "Damped", f)
    _, sig = screen.linear_signals(gravel_params, "Damped", 300.0, 1e-3)
    fw, P = welch(sig["Vehicle.floor_az"][5000:], fs=1000.0, nperseg=2 ** 14)
    for lo, hi in ((0.5, 3.0), (3.0, 8.0), (8.0, 30.0)):
        e = np.trapezoid(S[(f >= lo) & (f < hi)], f[(f >= lo) & (f < hi)])
        m = (fw >= lo) & (fw < hi)
        assert np.trapezoid(P[m], fw[m]) == pytest.approx(e, rel=0.15), (lo, hi)
    # a chain symmetric left/right, the floor at its centre line: one profile under both
    # tracks gives exactly twice the independent tracks' PSD
    Sc = expected_psd(gravel_params, "Damped", f, coherence="coherent")
    Si = expected_psd(gravel_params, "Damped", f, coherence="incoherent")
    assert np.allclose(Sc, 2 * Si, rtol=1e-6, atol=1e-12)


# ---- loading transient -----------------------------------------------------------------------
def test_loading_transient_against_its_quasi_static_closed_form():
    """Empty → 110 kg on SelfLevelling: the actuator ends at s0 = (m_deck + m)·g/(4 k); while
    the deck sits on its stop (height error ≈ the clearance c) the actuator climbs at c/τ
    (below its 5 mm/s limit), so the time on the stops is ≈ (ΔW/k − c)·τ/c."""
    from stretcher_fmi.loading import loading_transient
    k, tau, c = 2737.0, 10.0, 0.020
    t = loading_transient("SelfLevelling", {"kz": k, "cz": 300.0}, 40.0, 0.0, 110.0,
                          duration=120.0)
    assert t["extension_final_mm"] == pytest.approx((40.0 + 110.0) * G / 4 / k * 1e3, rel=1e-3)
    sag = 110.0 * G / 4 / k
    assert t["time_on_stops_s"] == pytest.approx((sag - c) * tau / c, rel=0.1)
    assert t["sag_max_mm"] > c * 1e3 and abs(t["final_error_mm"]) < 1.0
    assert t["time_to_level_s"] > t["time_on_stops_s"]


# ---- a recommendation re-run as a user would ---------------------------------------------------
@pytest.mark.slow
def test_the_run_line_reproduces_the_verified_figure(fmu_paths, tmp_path):
    """The study's worst verification drive, re-run through `stretcher-fmi run` from the line
    the report prints: the same deck η and pelvis a_w to the digits the report prints."""
    from orchestrator.studies.scaleout import make_executor
    from orchestrator.studies.verify import verify
    design = {"Isolator.kz": 2900.0, "Isolator.cz": 60.0, "Isolator.c_min": 140.0,
              "Isolator.c_max": 1600.0, "Isolator.c_sky": 320.0}
    with make_executor(1, fmu_paths=fmu_paths) as ex:
        ver = verify("LevelledSemiActive", design, ex, (50.0, 110.0), ("asphalt",), seeds=(2, 5),
                     duration=3.0)
    w = ver["worst_drive"]
    line = run_line("LevelledSemiActive", design, w, 3.0)
    args = line.split()[1:]
    p = run_cli(*args, "--json", "--out", str(tmp_path / "r"))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert f"{out['isolation_efficiency_pct']:.1f}" == f"{w['efficiency_pct']:.1f}"
    assert f"{out['pelvis']['aw_z']:.4g}" == f"{w['aw_pelvis']:.4g}"
    assert out["limiter_contacts"] == w["contacts"]
    assert math.isfinite(w["pelvis_efficiency_pct"])


# ---- falling back when the first choice fails its verification --------------------------------
def _ver(pelvis, deck=None, contacts=None, road="gravel"):
    """A verification over two patients and three seeds on one road: `pelvis` per drive."""
    deck = deck or [p + 2.0 for p in pelvis]
    contacts = contacts or [0] * len(pelvis)
    cells = [(m, s) for m in (50.0, 110.0) for s in (1, 2, 3)][:len(pelvis)]
    return summarize({"roads": [road], "duration_s": 60.0, "seeds": [1, 2, 3],
                      "drives": [{"road": road, "patient_mass": m, "seed": s, "ok": True,
                                  "efficiency_pct": d, "pelvis_efficiency_pct": p,
                                  "aw_head": 0.3, "stroke_mm": 21.0 if c else 12.0,
                                  "contacts": c, "aw_floor": 0.8, "aw_deck": 0.45,
                                  "aw_pelvis": 0.47, "step_s": 1e-3}
                                 for (m, s), p, d, c in zip(cells, pelvis, deck, contacts)]})


def test_a_first_choice_with_a_contact_gives_way_to_a_second_that_passes():
    from orchestrator.studies.verify import choose, shortfalls
    first = {"feasible": True, "verification": _ver([45, 44, 46, 43, 42, 44],
                                                    contacts=[0, 0, 0, 0, 1, 0])}
    second = {"feasible": True, "verification": _ver([41, 42, 41.5, 40.5, 43, 42])}
    assert choose([first, second], 40.0, 45.0) == (1, True)
    why = shortfalls(first["verification"], 40.0, 45.0)
    assert why == ["1 limiter contact on gravel 110 kg seed 2 (1×, stroke 21.0 mm)"]
    assert shortfalls(second["verification"], 40.0, 45.0) == []
    # of two that pass, the one with the larger margin
    third = {"feasible": True, "verification": _ver([44, 45, 44, 46, 45, 44])}
    assert choose([first, second, third], 40.0, 45.0) == (2, True)
    # a design that fails the FMU check (static, bump) never passes, whatever its drives
    assert choose([dict(second, feasible=False), first], 40.0, 45.0)[1] is False


def test_none_passing_recommends_the_best_verified_labelled_not_met():
    from orchestrator.studies.verify import choose, shortfalls
    touching = {"feasible": True, "verification": _ver([39, 39, 39, 39, 39, 39],
                                                       contacts=[0, 2, 0, 0, 0, 0])}
    low = {"feasible": True, "verification": _ver([36, 38, 35.5, 37, 36, 38])}
    lower = {"feasible": True, "verification": _ver([33, 34, 35, 34, 33, 34])}
    k, met = choose([touching, lower, low], 40.0, 45.0)
    assert (k, met) == (2, False)  # contact-free first, then the smaller shortfall
    assert shortfalls(low["verification"], 40.0, 45.0) == [
        "worst seed gravel 50 kg seed 3: pelvis η 35.5 % against the 40 % target, deck η "
        "37.5 % (gravel 50 kg seed 3) against 45 %"]
    # a class reported without a target falls back on contacts only
    assert choose([touching, lower], None) == (1, True)


def _tried_study(first_ver, second_ver):
    """A study whose semi-active first choice (a contact) was followed by one alternate."""
    from orchestrator.studies.design_study import _tried_summary
    road = {"efficiency_pct": 47.0, "pelvis_efficiency_pct": 42.0, "aw_head": 0.3,
            "stroke_mm": 12.0, "contacts": 0, "power_w": 0.0}
    fmu = {"ok": True, "static_mm": 0.0, "clearance_mm": 20.0,
           "roads": {"gravel": dict(road), "asphalt": dict(road)}, "bump": {"stroke_mm": 9.0},
           "worst_mass": {"gravel": 50.0}}
    a = {"class": "semi-active", "variant": "LevelledSemiActive", "feasible": True, "fmu": fmu,
         "design": {"Isolator.kz": 2737.0, "Isolator.c_sky": 300.0}, "screened": None,
         "found_by": "GA", "verification": first_ver}
    b = dict(a, design={"Isolator.kz": 3100.0, "Isolator.c_sky": 420.0},
             found_by="GA (rank 2)", verification=second_ver)
    from orchestrator.studies.verify import choose
    k, met = choose([a, b], 40.0, 45.0)
    pick = [a, b][k]
    pick["selection"] = {"chosen": k, "met": met, "max_alternates": 2,
                         "tried": [_tried_summary(c, j, 40.0, 45.0) for j, c in enumerate([a, b])]}
    return {"masses": [50.0, 110.0], "recommended": {"semi-active": pick},
            "budget": {"name": "t", "duration": 8.0, "refine": 0, "verify_duration": 60.0,
                       "verify_seeds": [1, 2, 3], "alternates": 2},
            "seed": 1, "executor": "1 process", "quantile": None, "runs": {}, "candidates": []}


def test_the_report_and_json_follow_the_alternate_that_passes():
    from orchestrator.studies.design_report import _fallback_lines, verdicts
    study = _tried_study(_ver([45, 44, 46, 43, 42, 44], contacts=[0, 0, 0, 0, 1, 0]),
                         _ver([41, 42, 41.5, 40.5, 43, 42]))
    v = verdicts(study)["semi-active"]
    assert v["met"] is True and v["design"]["Isolator.kz"] == 3100.0
    assert "--set Isolator.kz=3100.0 " in v["run_line"]
    assert v["selection"]["chosen"] == 1 and v["label"].startswith("meets the target (alternate 1")
    assert v["selection"]["tried"][0]["shortfalls"][0].startswith(
        "1 limiter contact on gravel 110 kg seed 2")
    lines = "\n".join(_fallback_lines({"semi-active": v}, study))
    assert "| semi-active | 2 | LevelledSemiActive | kz = 3100, c_sky = 420 |" in lines
    assert "passes **recommended**" in lines and "limiter contact on gravel 110 kg" in lines
    json.dumps(v)  # the verdict as `--json` prints it


def test_the_report_labels_the_best_verified_as_not_meeting_the_target():
    from orchestrator.studies.design_report import verdicts
    study = _tried_study(_ver([39, 39, 39, 39, 39, 39], contacts=[0, 2, 0, 0, 0, 0]),
                         _ver([36, 38, 35.5, 37, 36, 38]))
    v = verdicts(study)["semi-active"]
    assert v["met"] is False and v["design"]["Isolator.kz"] == 3100.0
    assert v["label"].startswith("does NOT meet the target: none of the 2 verified candidates "
                                 "passes, the best verified is recommended")
    assert "worst seed gravel 50 kg seed 3: pelvis η 35.5 % against the 40 % target" in v["label"]
    assert "--set Road.seed=3 --road gravel" in v["run_line"]


# ---- the search reaches the design found by hand ----------------------------------------------
@pytest.mark.slow
def test_the_semi_active_search_reaches_at_least_the_hand_design():
    """The study's own search (the SelfLevelling GA, then the LevelledSemiActive GA seeded from
    its best, then Nelder–Mead), at a small budget on the monolithic screen, ends no worse than
    the hand design (``REFERENCES``) on the same screen and objective. Meaningful only if the
    search did not start there: the hand design is not in the seeded first generation."""
    from orchestrator.studies.design_space import CLASSES, REFERENCES, best_screened, eta
    from orchestrator.studies.design_study import Budget, DesignStudy
    from orchestrator.studies.optimize import _algorithm, decode
    from orchestrator.studies.scaleout import make_executor
    tiny = Budget("tiny", 2.0, 6, 2, 4, 1, False, 2.0, refine=6)
    classes = tuple(c for c in CLASSES if c[1] in ("SelfLevelling", "LevelledSemiActive"))
    with make_executor(1) as ex:
        study = DesignStudy(tiny, ex, masses=(50.0, 110.0), classes=classes)
        runs = study.search()
        hand = study._references(runs)["LevelledSemiActive"]
        cfg = study.config("LevelledSemiActive", "monolithic", classes[1][3],
                           {"SelfLevelling": runs["SelfLevelling"]})
    first = [decode(cfg, x) for x in _algorithm(cfg).ask().get("X")]
    ref = REFERENCES["LevelledSemiActive"]
    assert not any(all(d[k] == pytest.approx(v, rel=1e-3) for k, v in ref.items())
                   for d in first), "the search started at the hand design"
    best = best_screened(runs["LevelledSemiActive"])
    assert best is not None and hand["feasible"]
    assert eta(best["screen"]) >= hand["pelvis"] - 0.1, (best, hand)


def test_lock_figures_closed_form():
    """A deck velocity v and a damper rate l̇ = v/2: the clipped command c_sky·v/l̇ = 2·c_sky
    throughout, at c_max when 2·c_sky ≥ c_max; a 20 Hz deck acceleration of amplitude A has a
    Wk-weighted 10–80 Hz variance |Wk(20 Hz)|²·A²/2, a 2 Hz floor none in that band."""
    from orchestrator.studies.design_eval import _Drive
    from orchestrator.studies.semi_physics import lock_figures
    from stretcher_fmi.comfort.weighting import magnitude
    t = np.arange(0.0, 20.0, 1e-3)
    v = np.sin(2 * np.pi * 1.3 * t)
    sig = {"Occupant.top1_vz": v, "Vehicle.mount1_vz": v / 2,
           "Occupant.deck_az": 0.5 * np.sin(2 * np.pi * 20.0 * t),
           "Vehicle.floor_az": np.sin(2 * np.pi * 2.0 * t)}
    d = _Drive(t, sig.get)
    f = lock_figures(d, 300.0, 150.0, 500.0)
    assert f["share_at_c_max"] == pytest.approx(1.0, abs=1e-3) and f["share_at_c_min"] == 0.0
    assert lock_figures(d, 200.0, 150.0, 500.0)["share_at_c_max"] == pytest.approx(0.0, abs=1e-3)
    wk = float(magnitude("Wk", np.array([20.0]))[0])
    assert f["deck_var_10_80_hz"] == pytest.approx(wk ** 2 * 0.5 ** 2 / 2, rel=0.03)
    assert f["floor_var_10_80_hz"] < 1e-3 * f["deck_var_10_80_hz"]


def _screen(pelvis, deck):
    return {"ok": True, "roads": {"gravel": {"pelvis_efficiency_pct": pelvis,
                                             "efficiency_pct": deck}}}


def test_alternates_screened_out_of_reach_of_the_target_are_not_verified():
    """Screen and FMU chain agree within about 2 points on a worst case, so an alternate screened
    more than HOPELESS_POINTS below the target (at the pelvis, and at the deck where the class
    has a deck target) is not verified; a class without a target keeps them all."""
    from orchestrator.studies.design_space import HOPELESS_POINTS
    from orchestrator.studies.design_study import alternates, within_reach
    assert HOPELESS_POINTS == 5.0
    best = [{"design": {"Isolator.kz": kz}, "screen": _screen(p, d)}
            for kz, p, d in ((3000.0, 39.0, 41.0), (6000.0, 36.0, 38.0), (9000.0, 33.0, 41.0),
                             (12000.0, 30.0, 38.0), (15000.0, 20.0, 22.0))]
    runs = {"LevelledSemiActive": {"class": "semi-active", "report": {"best": best}}}
    bounds = {"LevelledSemiActive": {"Isolator.kz": (2500.0, 20000.0)}}
    first = {"variant": "LevelledSemiActive", "design": {"Isolator.kz": 3000.0}}

    def kzs(keep):
        return [a["design"]["Isolator.kz"]
                for a in alternates(runs, "semi-active", [first], 5, bounds, keep=keep)]
    # pelvis target 40: 36 is within 5 points, 33 and 30 are not
    assert kzs(lambda c: within_reach(c, 40.0, None)) == [6000.0]
    # with a deck target of 45: 33 % at the pelvis but 41 % at the deck is within reach
    assert kzs(lambda c: within_reach(c, 40.0, 45.0)) == [6000.0, 9000.0]
    # no target (active): every distinct design, best first
    assert kzs(lambda c: within_reach(c, None, None)) == [6000.0, 9000.0, 12000.0, 15000.0]
    assert kzs(None) == [6000.0, 9000.0, 12000.0, 15000.0]
    # ... but an alternate that is to stand for a bound stays within 5 points of the first
    # choice's screened 39 %: 36 does, 33 does not
    assert kzs(lambda c: within_reach(c, None, None, first_eta=39.0)) == [6000.0]


# ---- the other command laws of the semi-active recommendation -------------------------------
SEMI = {"Isolator.kz": 2505.0, "Isolator.c_sky": 300.0, "Isolator.c_min": 150.0,
        "Isolator.c_max": 1989.0, "Isolator.cz": 50.0}


def test_a_no_jerk_skyhook_without_gain_is_the_passive_spring_it_contains():
    """c = G·|v_deck| with G = 0 and the clipped skyhook with c_sky = 0 both hold the valve at
    c_min: the same drive to round-off, whichever law computes it."""
    from orchestrator.studies.semi_physics import best_of_law
    args = ("asphalt", 50.0, 1, 4.0)
    nojerk = best_of_law("LevelledSemiActive", SEMI, 1, "no-jerk",
                         [{"Isolator.nojerk_gain": 0.0}], *args)
    passive = best_of_law("LevelledSemiActive", {**SEMI, "Isolator.c_sky": 0.0}, 0,
                          "clipped", [{}], *args)
    a, b = nojerk["best"], passive["best"]
    assert a["pelvis_efficiency_pct"] == pytest.approx(b["pelvis_efficiency_pct"], abs=1e-9)
    assert a["efficiency_pct"] == pytest.approx(b["efficiency_pct"], abs=1e-9)
    # and the skyhook's gain is worth something: the designed law beats its passive spring
    sky = best_of_law("LevelledSemiActive", SEMI, 0, "clipped", [{}], *args)["best"]
    assert sky["pelvis_efficiency_pct"] > b["pelvis_efficiency_pct"] + 3.0


def test_the_semi_active_report_measures_every_other_law_on_the_same_spring():
    """Each law other than the design's, scanned on its worst drive: the best of its scan is
    the scan's best drive (contact-free first), and the report's table and sentence show it."""
    from orchestrator.studies.design_report import _laws_text, _semi_lines
    from orchestrator.studies.design_study import SMOKE, DesignStudy
    rec = {"variant": "LevelledSemiActive", "design": SEMI,
           "verification": {"worst_drive": {"road": "asphalt", "patient_mass": 50.0, "seed": 1,
                                            "pelvis_efficiency_pct": 30.0,
                                            "efficiency_pct": 30.0}}}
    ph = DesignStudy(SMOKE, executor=None)._semi_physics(rec)
    assert [law["law"] for law in ph["laws"]] == [1, 2, 3]
    for law in ph["laws"]:
        ran = [t for t in law["tried"] if "error" not in t]
        assert ran, law
        top = max(ran, key=lambda t: (t["contacts"] == 0, t["pelvis_efficiency_pct"]))
        assert law["best"] == top
    nojerk = ph["laws"][0]
    assert [t["setting"]["Isolator.nojerk_gain"] for t in nojerk["tried"]] == \
        [1500.0, 3000.0, 6000.0, 12000.0, 25000.0]
    band = ph["laws"][1]  # around the design's own gain, at the 3 Hz corner
    assert [t["setting"]["Isolator.c_sky"] for t in band["tried"]] == [150.0, 300.0, 600.0]
    ver = {"semi-active": {"variant": "LevelledSemiActive", "target_pct": 40.0,
                           "deck_target_pct": 45.0, "met": False, "worst_pelvis_eta_pct": 30.0,
                           "worst_eta_pct": 30.0, "physics": ph}}
    text = "\n".join(_semi_lines(ver))
    head = text.split("The spring against the stroke")[0]
    rows = [ln for ln in head.splitlines() if ln.startswith("| ")]
    assert len(rows) == 9 and all(ln.count("|") == 8 for ln in rows)  # 7 columns, no stray bar
    for law in ph["laws"]:
        b = law["best"]
        assert f"| {law['label']}, the best of {len(law['tried'])} (" in text
        assert f"| {b['pelvis_efficiency_pct']:.1f} | {b['efficiency_pct']:.1f} |" in text
    best = max(ph["laws"], key=lambda law: (law["best"]["contacts"] == 0,
                                            law["best"]["pelvis_efficiency_pct"]))
    (sentence,) = _laws_text(ph)
    assert f"the {best['label']} (" in sentence
    gain = best["best"]["pelvis_efficiency_pct"] - ph["design"]["pelvis_efficiency_pct"]
    assert f"({gain:+.1f} points against the design's law)" in sentence


def _spring_scan(design, stroke_drive, masses=None):
    from orchestrator.studies.design_report import _semi_lines, _springs_text
    from orchestrator.studies.design_study import SMOKE, DesignStudy
    rec = {"variant": "LevelledSemiActive", "design": design,
           "verification": {"worst_drive": {"road": "asphalt", "patient_mass": 50.0, "seed": 1,
                                            "pelvis_efficiency_pct": 30.0,
                                            "efficiency_pct": 30.0},
                            "stroke_drive": stroke_drive}}
    if masses:
        rec["verification"]["masses"] = masses
    ph = DesignStudy(SMOKE, executor=None)._semi_physics(rec)
    ver = {"semi-active": {"variant": "LevelledSemiActive", "target_pct": 40.0,
                           "deck_target_pct": 45.0, "met": False, "worst_pelvis_eta_pct": 30.0,
                           "worst_eta_pct": 30.0, "physics": ph}}
    return ph, "\n".join(_semi_lines(ver)), _springs_text(ph)


def test_a_softer_semi_active_spring_needs_more_stroke_and_the_report_says_whether_it_fits():
    """The spring scan of the semi-active physics: η on the worst drive, stroke on the drive
    that needed the most (here the heaviest patient on gravel); a softer spring carries the
    same road with more relative motion (stroke rises as kz falls), and the design's own
    row is the design's drive. The report's table has a row per spring and its sentence says
    whether the softest fits the stroke, with the figures of the table."""
    from orchestrator.studies.semi_physics import SPRING_FACTORS
    design = {**SEMI, "Isolator.kz": 4000.0}  # ×0.7 still levels 110 kg on 150 mm
    ph, text, sentences = _spring_scan(design, {"road": "gravel", "patient_mass": 110.0,
                                                "seed": 2})
    rows = ph["springs"]
    assert [r["factor"] for r in rows] == list(SPRING_FACTORS)
    assert [r["kz"] for r in rows] == pytest.approx([f * 4000.0 for f in SPRING_FACTORS])
    strokes = [r["stroke_mm"] for r in sorted(rows, key=lambda r: r["kz"])]
    assert strokes == sorted(strokes, reverse=True) and strokes[0] > strokes[-1] * 1.05
    base = next(r for r in rows if r["factor"] == 1.0)
    assert base["pelvis_efficiency_pct"] == pytest.approx(
        ph["design"]["pelvis_efficiency_pct"], abs=1e-9)
    table = text.split("The spring against the stroke")[1]
    assert "gravel, 110 kg, road seed 2" in table
    cells = [ln for ln in table.splitlines() if ln.startswith("| ") and "(×" in ln]
    assert len(cells) == len(SPRING_FACTORS) and all(ln.count("|") == 6 for ln in cells)
    soft = min(rows, key=lambda r: r["factor"])
    (sentence,) = sentences
    assert f"needs {soft['stroke_mm']:.1f} of {soft['clearance_mm']:g} mm stroke" in sentence
    gain = soft["pelvis_efficiency_pct"] - base["pelvis_efficiency_pct"]
    assert f"by {gain:+.1f} points" in sentence and sentence in text
    fits = soft["contacts"] == 0 and soft["stroke_mm"] < 0.9 * soft["clearance_mm"]
    assert ("not what limits" in sentence) == fits


def test_a_levelled_spring_softer_than_its_actuator_can_level_is_named_not_driven():
    """LevelledSemiActive levels the patient with a 150 mm actuator: mount load / kz must
    fit in it, so with the heaviest patient (110 kg, 367.9 N a mount) kz below 2453 N/m
    cannot be levelled. The design's 2505 N/m is just above; ×0.85 and ×0.7 are refused with
    that reason — also when the drive that needed the most stroke carried a lighter patient —
    and the report says that the support's own limits hold the spring there."""
    ph, text, sentences = _spring_scan(SEMI, {"road": "gravel", "patient_mass": 75.0,
                                              "seed": 2}, masses=[50.0, 75.0, 110.0])
    soft = [r for r in ph["springs"] if r["factor"] < 1.0]
    assert soft and all("level_stroke" in r["error"] and "with the 110 kg patient" in r["error"]
                        for r in soft)
    from stretcher_fmi.occupant import DECK_MASS
    load = (110.0 + DECK_MASS) * 9.81 / 4  # N a mount: deck and patient on four
    for r in soft:  # the extension the load needs is load / kz, the closed form
        need = float(r["error"].rsplit("extension ", 1)[1].split()[0])
        assert need == pytest.approx(load / r["kz"], rel=1e-5) and need > 0.15
    assert load / SEMI["Isolator.kz"] <= 0.15
    # beside each: the same drives with the actuator it needs, load / kz rounded up to 10 mm;
    # the softer spring rides with more stroke on the same road
    base = next(r for r in ph["springs"] if r["factor"] == 1.0)
    for r in soft:
        lo = r["longer_actuator"]
        assert lo["level_stroke_m"] == pytest.approx(math.ceil(load / r["kz"] * 100) / 100)
        assert lo["stroke_mm"] > base["stroke_mm"]
    refused, longer, held = sentences
    assert "cannot be driven" in refused and "level_stroke" in refused
    lo = min(soft, key=lambda r: r["factor"])["longer_actuator"]
    assert f"with a {1e3 * lo['level_stroke_m']:.0f} mm levelling actuator" in longer
    assert f"reaches {lo['pelvis_efficiency_pct']:.1f} % at the pelvis" in longer
    assert f"| {min(r['kz'] for r in soft):.0f} with a {1e3 * lo['level_stroke_m']:.0f} mm" in text
    assert "the support's own limits" in held and held in text


def test_a_design_that_diverges_on_the_screen_is_one_error_not_raw_warnings():
    """A mixed skyhook/ADD design the monolithic screen cannot hold (the FMU chain drives it):
    the evaluation reports it as failed, naming the signal, and numpy's overflow and NaN
    warnings on the way stay inside."""
    import warnings

    from orchestrator.studies.design_eval import EvalSpec, evaluate
    d = {"Isolator.kz": 6129.75, "Isolator.c_max": 4283.49, "Isolator.shadd_alpha": 5.99374,
         "Isolator.c_sky": 1871.74, "Isolator.c_min": 41.2143, "Isolator.control_law": 3}
    spec = EvalSpec(isolator="LevelledSemiActive", roads=("gravel",), duration=20.0,
                    backend="monolithic").at_mass(50.0)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        r = evaluate(d, spec)
    assert not [w for w in seen if issubclass(w.category, RuntimeWarning)]
    assert r["ok"] or ("DivergenceError" in r["error"] and "non-finite" in r["error"])


# ---- the semi-active target with a longer actuator and more clearance ----------------------------
HARDWARE = {"Isolator.kz": 1753.5, "Isolator.c_sky": 300.0, "Isolator.c_min": 100.0,
            "Isolator.c_max": 1989.0, "Isolator.cz": 50.0, "Isolator.level_stroke": 0.21,
            "Isolator.limiter_clearance": 0.025}


def _hardware_run(tmp_path, name, design, mass, seed, road):
    sets = [a for k, v in design.items() for a in ("--set", f"{k}={v!r}")]
    return run_cli("run", "--isolator", "LevelledSemiActive", *sets, "--set",
                   f"Occupant.patient_mass={mass}", "--set", f"Road.seed={seed}", "--road", road,
                   "--duration", "60", "--step", "0.001", "--no-plots", "--json",
                   "--out", str(tmp_path / name))


@pytest.mark.slow
def test_the_semi_active_target_needs_a_longer_actuator_and_more_clearance(fmu_paths, tmp_path):
    """The README's semi-active design with a 210 mm levelling actuator and a 25 mm limiter
    clearance, on its verification's worst drive (asphalt, 50 kg, seed 1) and the drive that
    needed the most stroke (gravel, 110 kg, seed 3), 60 s through the FMUs: the pelvis target
    (≥ 40 %) met without a limiter contact. Each hardware change is needed: on the shipped
    150 mm actuator the spring cannot level the 110 kg patient (load / kz = 0.21 m), and on the
    shipped 20 mm clearance the gravel drive rides on the stops."""
    p = _hardware_run(tmp_path, "worst", HARDWARE, 50.0, 1, "asphalt")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    pelvis_eta = 100.0 * (1.0 - s["pelvis"]["aw_z"] / s["floor"]["aw_z"])
    assert pelvis_eta >= 40.0 and s["limiter_contacts"] == 0, (pelvis_eta, s["limiter_contacts"])
    p = _hardware_run(tmp_path, "stroke", HARDWARE, 110.0, 3, "gravel")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["limiter_contacts"] == 0 and s["max_stroke_mm"] < 25.0
    assert s["max_stroke_mm"] > 20.0  # more than the shipped clearance: ...
    p = _hardware_run(tmp_path, "clear20", {**HARDWARE, "Isolator.limiter_clearance": 0.02},
                      110.0, 3, "gravel")
    assert p.returncode == 0 and json.loads(p.stdout)["limiter_contacts"] > 0  # ... which binds
    p = _hardware_run(tmp_path, "act150", {**HARDWARE, "Isolator.level_stroke": 0.15},
                      110.0, 3, "gravel")
    assert p.returncode == 2 and "level_stroke" in p.stderr and len(p.stderr.splitlines()) == 1
    load = (110.0 + 40.0) * 9.81 / 4
    assert f"{load / HARDWARE['Isolator.kz']:.6g}" in p.stderr
