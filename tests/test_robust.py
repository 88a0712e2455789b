"""Robust evaluation over patient masses: the fold, the evaluation over
masses against separate runs, the constraints, and `optimize --masses / --quantile`."""
import json
import math

import numpy as np
import pytest

from orchestrator.studies.design_eval import EvalSpec, evaluate, parse_objectives, parse_var
from orchestrator.studies.optimize import OptimizeConfig, encode, objectives_and_constraints
from orchestrator.studies.robust import aggregate, check_masses, check_quantile, fold
from stretcher_fmi.errors import InputError

from conftest import run_cli

G = 9.81


def test_fold_worst_case_and_quantile_by_hand():
    # worst: the lowest efficiency, the highest a_w; counts add up
    assert fold([31.0, 12.5, 44.0], +1, None) == 12.5
    assert fold([0.4, 0.9, 0.7], -1, None) == 0.9
    assert fold([0, 2, 1], 0, None) == 3 and isinstance(fold([0, 2, 1], 0, None), int)
    # linear interpolation between order statistics: position (n − 1)·q
    # 10, 20, 40 at q = 0.25 -> position 0.5 -> 15 (the unfavourable tail of a maximised one)
    assert fold([40.0, 10.0, 20.0], +1, 0.25) == pytest.approx(15.0)
    # a minimised quantity takes the 1 − q quantile: position 1.5 -> 30
    assert fold([40.0, 10.0, 20.0], -1, 0.25) == pytest.approx(30.0)
    assert fold([40.0, 10.0, 20.0], +1, 0.5) == pytest.approx(20.0)  # the median patient
    assert fold([None, math.nan], +1, None) is None  # nothing known: n/a, not 0


def test_aggregate_keeps_the_worst_patient_per_road():
    cond = [{"patient_mass": m, "static_mm": s, "bump": {"stroke_mm": b, "contacts": 0},
             "roads": {"gravel": {"efficiency_pct": e, "stroke_mm": st, "contacts": c}}}
            for m, s, b, e, st, c in ((50, 10.0, 4.0, 22.0, 3.0, 0), (110, 25.0, 9.0, 35.0, 7.0, 1))]
    agg = aggregate(cond, None)
    assert agg["roads"]["gravel"] == {"efficiency_pct": 22.0, "stroke_mm": 7.0, "contacts": 1}
    assert agg["worst_mass"] == {"gravel": 50} and agg["static_mm"] == 25.0
    assert agg["bump"]["stroke_mm"] == 9.0


@pytest.mark.parametrize("masses, needle", [((), "at least one"), ((50, 400), "400 kg"),
                                            ((50, 50), "twice"), ((math.nan,), "outside")])
def test_masses_refused(masses, needle):
    with pytest.raises(InputError, match=needle):
        check_masses(masses)


@pytest.mark.parametrize("q", [0.0, 0.7, -0.1])
def test_quantile_refused(q):
    with pytest.raises(InputError, match="quantile"):
        check_quantile(q)


def test_evaluation_over_masses_is_the_worst_of_separate_runs():
    """Each mass of a robust evaluation is the run with that patient set by hand; the static
    deflection of a linear mount is the heaviest patient's load over k; the lightest patient
    is the worst isolated on a linear spring (its natural frequency is the highest)."""
    design = {"Isolator.kz": 6000.0, "Isolator.cz": 300.0}
    spec = EvalSpec(isolator="Damped", roads=("gravel", "asphalt"), duration=6.0,
                    backend="linear", masses=(50.0, 75.0, 110.0))
    res = evaluate(design, spec)
    assert res["ok"], res["error"]
    alone = {m: evaluate(design, EvalSpec(isolator="Damped", roads=("gravel", "asphalt"),
                                          duration=6.0, backend="linear",
                                          overrides=(("Occupant.patient_mass", m),)))
             for m in (50.0, 75.0, 110.0)}
    for road in ("gravel", "asphalt"):
        effs = {m: alone[m]["roads"][road]["efficiency_pct"] for m in alone}
        assert res["roads"][road]["efficiency_pct"] == min(effs.values())
        assert res["worst_mass"][road] == 50.0 == min(effs, key=effs.get)
        assert res["roads"][road]["aw_pelvis"] == max(a["roads"][road]["aw_pelvis"]
                                                      for a in alone.values())
    assert res["static_mm"] == pytest.approx((40.0 + 110.0) * G / 4 / 6000.0 * 1e3, rel=1e-9)
    assert [c["patient_mass"] for c in res["conditions"]] == [50.0, 75.0, 110.0]


def test_patient_metrics_beside_the_deck():
    res = evaluate({}, EvalSpec(isolator="Damped", roads=("gravel",), duration=6.0,
                                backend="linear"))
    r = res["roads"]["gravel"]
    assert r["pelvis_efficiency_pct"] == pytest.approx((1 - r["aw_pelvis"] / r["aw_floor"]) * 100)
    assert r["aw_head"] > 0 and r["power_w"] == 0.0  # a passive support draws no power


def test_a_limiter_contact_on_a_road_is_infeasible_even_inside_the_stroke():
    cfg = OptimizeConfig(isolator="Damped", variables=[parse_var("kz=1000:40000", "Damped")],
                         objectives=parse_objectives("efficiency"), roads=("gravel",))
    res = {"ok": True, "skipped": False, "static_mm": 10.0, "clearance_mm": 20.0, "bump": None,
           "roads": {"gravel": {"efficiency_pct": 35.0, "stroke_mm": 12.0, "contacts": 0}}}
    _, g = objectives_and_constraints(cfg, res)
    assert g[1] == pytest.approx(12.0 / 20.0 - 1.0)
    res["roads"]["gravel"]["contacts"] = 2
    _, g = objectives_and_constraints(cfg, res)
    assert g[1] > 0


def test_started_sampling_puts_the_given_design_first():
    variables = [parse_var("kz=1000:40000", "Damped"), parse_var("cz=20:4000", "Damped")]
    cfg = OptimizeConfig(isolator="Damped", variables=variables,
                         objectives=parse_objectives("efficiency"), pop=4, gens=1,
                         start=(("Isolator.kz", 2737.0), ("Isolator.cz", 651.25)))
    from orchestrator.studies.optimize import _algorithm
    x = _algorithm(cfg).ask().get("X")
    assert np.allclose(x[0], [2737.0, 651.25]) and len(x) == 4
    from dataclasses import replace
    two = replace(cfg, starts=((("Isolator.kz", 5000.0), ("Isolator.cz", 100.0)),))
    x = _algorithm(two).ask().get("X")
    assert np.allclose(x[:2], [[2737.0, 651.25], [5000.0, 100.0]]) and len(x) == 4
    assert np.allclose(encode(cfg, {"Isolator.kz": 1e6}), [40000.0, 2010.0])  # clipped, middle


@pytest.mark.slow
def test_optimize_cli_over_masses(tmp_path):
    out = tmp_path / "o"
    p = run_cli("optimize", "--isolator", "Damped", "--var", "Isolator.kz=6000:20000",
                "--objective", "efficiency", "--roads", "gravel", "--masses", "50,110",
                "--screen", "linear", "--pop", "3", "--gens", "1", "--duration", "4",
                "--rerun", "1", "--max-static-mm", "inf", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "worst case over patients 50, 110 kg" in p.stdout
    rep = json.loads((out / "optimize.json").read_text())
    assert rep["config"]["masses"] == [50.0, 110.0]
    best = rep["best"][0]
    assert best["screen"]["worst_mass"] == {"gravel": 50.0}
    # the FMU re-run is robust as well: its conditions are the two patients
    assert best["fmu"]["roads"]["gravel"]["efficiency_pct"] == pytest.approx(
        best["screen"]["efficiency"], abs=1.5)


@pytest.mark.parametrize("extra, needle", [
    (["--masses", "50,abc"], "--masses"), (["--masses", "50,400"], "400 kg"),
    (["--masses", "50,75", "--quantile", "0.7"], "--quantile must lie in (0, 0.5]"),
    (["--masses", "75", "--quantile", "0.2"], "--quantile: needs two or more"),
    (["--masses", "50,75", "--set", "Occupant.patient_mass=60"], "also fixed in --set"),
])
def test_optimize_mass_input_errors(tmp_path, extra, needle):
    p = run_cli("optimize", "--var", "kz=1000:5000", "--out", str(tmp_path / "x"), *extra)
    err = p.stderr
    assert p.returncode == 2 and needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()
