"""Design optimisation: variables, objectives, constraints, the linear
screen, failure handling, checkpoint/resume and the CLI."""
import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from orchestrator.studies.design_eval import EvalSpec, evaluate, parse_objectives, parse_var, static_state
from orchestrator.studies.optimize import (PENALTY, OptimizeConfig, objectives_and_constraints, optimize)
from orchestrator.studies.scaleout import SerialExecutor
from stretcher_fmi.errors import InputError

from conftest import run_cli

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')

G = 9.81
LOAD = (40.0 + 75.0) * G / 4.0  # N per mount, default deck + patient on 4 mounts


def test_design_variables_parse_link_mirror_and_round():
    v = parse_var("kz=2000:40000", "Damped")
    assert v.keys == (("Isolator.kz", 1),) and v.bounds == (2000.0, 40000.0)
    assert v.decode(50000.0) == {"Isolator.kz": 40000.0}  # clipped to the bounds
    v = parse_var("Isolator.mount1_dy,-mount2_dy=0.1:0.4", "Damped")
    assert v.decode(0.3) == {"Isolator.mount1_dy": 0.3, "Isolator.mount2_dy": -0.3}
    v = parse_var("Isolator.-mount3_dx,-mount4_dx=0.4:0.9", "WireRope")
    assert v.decode(0.5) == {"Isolator.mount3_dx": -0.5, "Isolator.mount4_dx": -0.5}
    v = parse_var("mount4_active=0:1", "WireRope")
    assert v.integer and v.bounds == (-0.499, 1.499)
    assert v.decode(0.49) == {"Isolator.mount4_active": 0}
    assert v.decode(1.4) == {"Isolator.mount4_active": 1}
    v = parse_var("arrangement=1:4", "TwoStage")
    assert v.decode(2.6) == {"Isolator.arrangement": 3}


@pytest.mark.parametrize("text, needle", [
    ("kz=5:1", "LO < HI"), ("kz=1-2", "LO:HI"), ("nope=1:2", "no parameter 'nope'"),
    ("Nowhere.kz=1:2", "unknown instance"), ("kz=-5:10", "outside its range"),
    ("mount4_active=0:0.5", "must be an integer"), ("kz,mount4_active=0:1", "mixes integer"),
])
def test_design_variable_errors_are_one_line(text, needle):
    with pytest.raises(InputError) as exc:
        parse_var(text, "Damped")
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_objectives_parse_and_worst_over_roads():
    objs = parse_objectives("efficiency-gravel,pelvis-aw,static,shock")
    assert [(o.metric, o.road) for o in objs] == [("efficiency", "gravel"), ("pelvis-aw", None),
                                                  ("static", None), ("shock", None)]
    res = {"ok": True, "skipped": False, "static_mm": 12.0, "bump": {"shock_efficiency_pct": 40.0},
           "roads": {"gravel": {"efficiency_pct": 20.0, "aw_pelvis": 0.5},
                     "asphalt": {"efficiency_pct": 25.0, "aw_pelvis": 0.3}}}
    roads = ("gravel", "asphalt")
    assert [o.value(res, roads) for o in objs] == [20.0, 0.5, 12.0, 40.0]
    assert parse_objectives("efficiency")[0].value(res, roads) == 20.0  # the worse road
    for bad in ("comfort", "static-gravel", "efficiency-moon", "static,static", ""):
        with pytest.raises(InputError):
            parse_objectives(bad)


def test_static_deflection_is_load_over_stiffness():
    """Linear Damped spring: sag = (deck + patient)·g / 4 / kz (closed form), no run."""
    spec = EvalSpec(isolator="Damped", roads=("gravel",))
    for kz in (2737.0, 10000.0):
        static, clearance = static_state(spec, {"Isolator.kz": kz})
        assert static == pytest.approx(LOAD / kz * 1e3, rel=2e-3)  # patient CG offset: ≤ 0.2 %
        assert clearance == pytest.approx(20.0)


def test_constraints_skip_and_failure_penalty():
    cfg = OptimizeConfig(isolator="Damped", variables=[parse_var("kz=1000:40000", "Damped")],
                         objectives=parse_objectives("efficiency-gravel"), duration=3.0,
                         screen="linear", max_static_mm=30.0)
    spec = cfg.spec()
    soft = evaluate({"Isolator.kz": 2000.0}, spec)  # 141 mm: infeasible, never driven
    assert soft["ok"] and soft["skipped"] and soft["roads"] == {}
    F, G_ = objectives_and_constraints(cfg, soft)
    assert F[0] == PENALTY and G_[0] == pytest.approx(soft["static_mm"] / 30.0 - 1.0) and G_[0] > 0
    # two mounts cannot carry the deck: the design fails, is recorded, and is penalised
    bad = evaluate({"Isolator.kz": 20000.0, "Isolator.mount3_active": 0,
                    "Isolator.mount4_active": 0}, spec)
    assert not bad["ok"] and "3 active mounts" in bad["error"]
    F, G_ = objectives_and_constraints(cfg, bad)
    assert (F == PENALTY).all() and (G_ == PENALTY).all()
    stiff = evaluate({"Isolator.kz": 20000.0}, spec)
    F, G_ = objectives_and_constraints(cfg, stiff)
    assert stiff["ok"] and not stiff["skipped"] and (G_ <= 0).all()
    assert F[0] == pytest.approx(-stiff["roads"]["gravel"]["efficiency_pct"])


def test_check_bump_adds_a_limiter_constraint():
    """--check-bump: the bump drive's stroke must stay inside the limiter clearance; shock
    efficiency is (1 − peak deck / peak floor)·100 % of that drive."""
    cfg = OptimizeConfig(isolator="Damped", variables=[parse_var("kz=1000:40000", "Damped")],
                         objectives=parse_objectives("efficiency-gravel,shock"), duration=2.0,
                         screen="linear", max_static_mm=300.0, check_bump=True,
                         overrides=(("Isolator.limiter_clearance", 0.005),))
    spec = cfg.spec()
    assert spec.bump and cfg.n_constraints() == 3
    res = evaluate({"Isolator.kz": 1500.0, "Isolator.cz": 60.0}, spec)
    b = res["bump"]
    assert b["shock_efficiency_pct"] == pytest.approx((1 - b["peak_deck"] / b["peak_floor"]) * 100)
    F, G_ = objectives_and_constraints(cfg, res)
    assert res["clearance_mm"] == pytest.approx(5.0)
    assert G_[2] == pytest.approx(b["stroke_mm"] / 5.0 - 1.0) and G_[2] > 0  # hits the stop
    assert F[1] == pytest.approx(-b["shock_efficiency_pct"])


def test_linear_screen_matches_monolithic_for_a_linear_chain():
    """Damped is linear: the frequency-domain solution of the linearised chain and the
    monolithic time-domain reference solve the same ODE (independent methods)."""
    design = {"Isolator.kz": 3000.0, "Isolator.cz": 300.0}
    lin = evaluate(design, EvalSpec(isolator="Damped", roads=("gravel",), duration=6.0,
                                    backend="linear"))
    mono = evaluate(design, EvalSpec(isolator="Damped", roads=("gravel",), duration=6.0,
                                     backend="monolithic"))
    a, b = lin["roads"]["gravel"], mono["roads"]["gravel"]
    assert a["aw_floor"] == pytest.approx(b["aw_floor"], rel=2e-3)
    assert a["aw_deck"] == pytest.approx(b["aw_deck"], rel=3e-3)
    assert a["efficiency_pct"] == pytest.approx(b["efficiency_pct"], abs=0.3)
    assert a["stroke_mm"] == pytest.approx(b["stroke_mm"], rel=0.02)


def test_linearity_check_finds_a_two_stage_kink_inside_the_stroke():
    """Parallel two-stage spring whose kink lies δ below the static point, stroke ±a with
    a > δ: beyond the kink the law gains k2·(|d| − δ), so the largest departure from the
    tangent k1 is k2·(a − δ) against the tangent force k1·a (closed form)."""
    from orchestrator.cosim.scenario import Scenario, prepare
    from orchestrator.studies.screen import LINEARITY_TOL, linearity_error
    k1, k2, gap, a = 10000.0, 30000.0, 0.032, 0.006
    _, params = prepare(Scenario(isolator="TwoStage", road="gravel", duration=1.0, overrides={
        "Isolator.kz": k1, "Isolator.k2": k2, "Isolator.gap": gap, "Isolator.cz": 100.0,
        "Isolator.limiter_clearance": 0.05}))
    from stretcher_fmi.isolators import TwoStage
    sag = TwoStage(**params["Isolator"]).static_sag()
    swing = a * np.sin(np.linspace(0.0, 2.0 * np.pi, 401))  # starts at rest, spans ±a
    sig = {f"Isolator.defl{i}_z": -sag[i - 1] + swing for i in range(1, 5)}
    err, mount = linearity_error(params, "TwoStage", sig)
    delta = gap - max(sag)  # the most loaded mount is nearest to its kink
    assert 0 < delta < a and err > LINEARITY_TOL
    assert err == pytest.approx(k2 * (a - delta) / (k1 * a), rel=0.02)
    _, params = prepare(Scenario(isolator="Damped", road="gravel", duration=1.0,
                                 overrides={"Isolator.limiter_clearance": 0.05}))
    sig = {f"Isolator.defl{i}_z": -0.1 + swing for i in range(1, 5)}
    assert linearity_error(params, "Damped", sig)[0] < 1e-6  # a linear spring


def test_linear_screen_falls_back_near_a_kink():
    design = {"Isolator.kz": 3220.0, "Isolator.k2": 22420.0, "Isolator.gap": 0.0891,
              "Isolator.cz": 263.0}  # static 87.6 mm, kink at 89.1 mm: inside the stroke
    lin = evaluate(design, EvalSpec(isolator="TwoStage", roads=("gravel",), duration=4.0,
                                    backend="linear"))
    mono = evaluate(design, EvalSpec(isolator="TwoStage", roads=("gravel",), duration=4.0,
                                     backend="monolithic"))
    assert lin["notes"] and "monolithic used" in lin["notes"][0]
    assert lin["roads"] == mono["roads"]


def test_deck_heave_closed_forms():
    """Deck + patient (115 kg) on the mounts' vertical tangent at rest, floor held:
    f_n = √(K/m)/2π, ζ = C/(2√(K m)) with K, C summed over the four mounts."""
    from orchestrator.cosim.scenario import Scenario, prepare
    from orchestrator.studies.screen import deck_heave
    m = 115.0

    def expect(k, c):
        return math.sqrt(k / m) / (2 * math.pi), c / (2 * math.sqrt(k * m))

    def heave(variant, **ov):
        _, params = prepare(Scenario(isolator=variant, duration=1.0, overrides=ov))
        h = deck_heave(params, variant)
        assert h["mass_kg"] == m
        return h["natural_frequency_hz"], h["damping_ratio"]

    # the thesis's damped optimum, K per mount and C for the support: 1.55 Hz, ζ = 1.16
    assert heave("Damped") == pytest.approx(expect(4 * 2737.0, 2605.0), rel=1e-6)
    assert heave("Damped")[1] == pytest.approx(1.16, abs=0.01)
    # softening rope: tangent k·[r + (1 − r)(1 + (D/d_s)²)^(−3/2)] at the static sag D
    kz, r, ds, W = 30000.0, 0.5, 0.03, m * G / 4
    D = brentq(lambda d: kz * (r * d + (1 - r) * d / math.sqrt(1 + (d / ds) ** 2)) - W, 0, 1)
    kt = kz * (r + (1 - r) * (1 + (D / ds) ** 2) ** -1.5)
    assert heave("WireRope") == pytest.approx(expect(4 * kt, 4 * 150.0), rel=1e-6)
    # levelling: the actuator rate −l/τ acts through the damper, K = 4(kz + cz/τ)
    assert heave("SelfLevelling") == pytest.approx(expect(4 * (2737 + 300 / 10), 4 * 300.0),
                                                   rel=1e-6)
    # skyhook on a held floor: c_sky in parallel with the passive cz
    assert heave("SemiActive") == pytest.approx(expect(4 * 11545.6, 4 * (50 + 2000)), rel=1e-6)
    # a heavier patient lowers f_n as 1/√m
    _, params = prepare(Scenario(isolator="Damped", duration=1.0,
                                 overrides={"Occupant.patient_mass": 100.0}))
    assert deck_heave(params, "Damped")["natural_frequency_hz"] == pytest.approx(
        math.sqrt(4 * 2737.0 / 140.0) / (2 * math.pi), rel=1e-6)


def test_fmu_step_resolves_the_fastest_coupled_mode(fmu_paths, monkeypatch):
    """Segment patient: the deck pitches alone on stiff dampers, a real pole near
    c·Σdx²/I_yy (cz 4000 N s/m per mount at ±0.95 m, I_yy 12 kg m²: 1203 1/s). Coupled
    explicitly (Occupant.coupling_c{i} = 0) the Gauss–Seidel step diverges at 1 ms: the
    run refuses that step before it starts, the FMUs do diverge without the refusal, and
    the studies' FMU step halves it. With the damping taken implicitly (the runner's
    default) 1 ms holds."""
    from orchestrator.cosim import coupling_check
    from orchestrator.cosim.scenario import Scenario, prepare, run
    from orchestrator.studies.design_eval import fmu_step
    from orchestrator.studies.screen import LinearChain, stable_step
    from stretcher_fmi.errors import DivergenceError, InputError
    explicit = {"Isolator.cz": 4000.0, **{f"Occupant.coupling_c{i}": 0.0 for i in range(1, 5)}}
    sc = Scenario(isolator="TwoStage", duration=1.5, step=1e-3, overrides=explicit)
    _, params = prepare(sc, check_step=False)
    rate = float(np.abs(LinearChain(params, "TwoStage").eigenvalues()).max())
    assert rate == pytest.approx(4 * 4000.0 * 0.95 ** 2 / 12.0, rel=0.02)
    assert stable_step(params, "TwoStage", 1e-3) == pytest.approx(5e-4)
    notes = []
    assert fmu_step(sc, notes) == pytest.approx(5e-4) and "0.5 ms" in notes[0]
    with pytest.raises(InputError, match="cannot be stable"):
        prepare(sc)
    monkeypatch.setattr(coupling_check, "check_step", lambda *a, **k: None)
    with pytest.raises(DivergenceError):
        run(sc, fmu_paths=fmu_paths)
    sc.step = 5e-4
    assert np.isfinite(run(sc, fmu_paths=fmu_paths).summary["deck"]["aw_z"])
    monkeypatch.undo()
    implicit = Scenario(isolator="TwoStage", duration=1.5, step=1e-3,
                        overrides={"Isolator.cz": 4000.0})
    _, params = prepare(implicit)
    assert stable_step(params, "TwoStage", 1e-3) == 1e-3
    assert np.isfinite(run(implicit, fmu_paths=fmu_paths).summary["deck"]["aw_z"])


def test_linear_screen_refuses_skyhook():
    r = evaluate({}, EvalSpec(isolator="SemiActive", roads=("gravel",), duration=2.0,
                              backend="linear"))
    assert not r["ok"] and "monolithic" in r["error"]


def _config(**kw):
    base = dict(isolator="Damped", variables=[parse_var("kz=2000:30000", "Damped"),
                                              parse_var("cz=100:3000", "Damped")],
                objectives=parse_objectives("efficiency-gravel"), duration=2.0, pop=4, gens=3,
                seed=4, screen="linear", max_static_mm=60.0, rerun=1)
    base.update(kw)
    return OptimizeConfig(**base)


def test_resume_gives_the_uninterrupted_result(tmp_path):
    ex = SerialExecutor(fmu_paths={})
    full = optimize(_config(), ex, checkpoint=tmp_path / "a.ckpt", rerun=False)
    part = optimize(_config(), ex, checkpoint=tmp_path / "b.ckpt", stop_after=1, rerun=False)
    assert not part["complete"] and part["generations_done"] == 1
    resumed = optimize(_config(), ex, checkpoint=tmp_path / "b.ckpt", resume=True, rerun=False)
    assert resumed["complete"] and resumed["generations_done"] == 3
    key = lambda rep: [(e["design"], e["efficiency-gravel"]) for e in rep["evaluations"]]  # noqa
    assert key(resumed) == key(full)
    assert resumed["best"][0]["design"] == full["best"][0]["design"]
    with pytest.raises(InputError, match="another study"):
        optimize(_config(seed=5), ex, checkpoint=tmp_path / "b.ckpt", resume=True)


def test_failed_candidates_are_recorded_and_the_run_goes_on():
    cfg = _config(variables=[parse_var("kz=8000:30000", "Damped"),
                             parse_var("mount3_active,mount4_active=0:1", "Damped")],
                  gens=2, pop=8)
    rep = optimize(cfg, SerialExecutor(fmu_paths={}), rerun=False)
    assert rep["n_failed"] > 0 and all("active mounts" in f["error"] for f in rep["failures"])
    assert rep["best"] and all(b["design"]["Isolator.mount3_active"] == 1 for b in rep["best"])


def test_optimize_cli_nsga2_pareto_rerun_and_resume(tmp_path, fmu_paths, monkeypatch):
    out = tmp_path / "opt"

    def args(gens):
        return ["optimize", "--isolator", "Damped", "--var", "kz=2500:20000", "--var",
                "cz=100:2000", "--objective", "efficiency-gravel,efficiency-asphalt",
                "--max-static-mm", "150", "--pop", "4", "--gens", str(gens), "--duration", "2",
                "--screen", "linear", "--rerun", "1", "--out", str(out)]
    p = run_cli(*args(1), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["config"]["algorithm"] == "NSGA-II" and (out / "pareto.png").stat().st_size > 0
    (fig,) = _figures_of(monkeypatch, rep, tmp_path / "again")
    (ax,) = fig.axes
    assert ax.get_xlabel().startswith("efficiency-gravel") and ax.get_ylabel().startswith("efficiency-asphalt")
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "feasible designs", "front (linear)", "re-run through FMUs"]
    (front_line,) = ax.get_lines()  # the front drawn is the report's front
    assert list(front_line.get_xdata()) == [b["screen"]["efficiency-gravel"] for b in rep["best"]]
    assert list(front_line.get_ydata()) == [b["screen"]["efficiency-asphalt"] for b in rep["best"]]
    assert (out / "optimize.json").exists() and (out / "optimize.ckpt").exists()
    rerun = [b for b in rep["best"] if b["fmu"]]
    assert len(rerun) == 1 and rerun[0]["fmu"]["ok"]
    # the screen and the FMU chain agree for this linear chain (coupling error ~0.5 point)
    for road in ("gravel", "asphalt"):
        k = f"efficiency-{road}"
        assert rerun[0]["fmu"][k] == pytest.approx(rerun[0]["screen"][k], abs=1.0)
    p = run_cli(*args(2), "--resume")
    assert p.returncode == 0, p.stderr
    assert "2 generations" in p.stdout and "Pareto front" in p.stdout
    resumed = json.loads((out / "optimize.json").read_text())
    assert resumed["evaluations"][:len(rep["evaluations"])] == rep["evaluations"]


def test_optimize_cli_ga_through_fmus_with_pool(tmp_path, fmu_paths, monkeypatch):
    p = run_cli("optimize", "--isolator", "Damped", "--var", "cz=200:2500", "--set",
                "Isolator.kz=12000", "--objective", "efficiency-gravel", "--pop", "3",
                "--gens", "1", "--duration", "2", "--jobs", "2", "--masses", "75",
                "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    rep = json.loads((tmp_path / "optimize.json").read_text())
    assert rep["config"]["algorithm"] == "GA" and rep["n_evaluations"] == 3
    assert "process pool, 2 workers" in rep["executor"]
    assert all(e["ok"] for e in rep["evaluations"]) and "fmu" in rep["best"][0]
    assert math.isfinite(rep["best"][0]["fmu"]["efficiency-gravel"])
    (fig,) = _figures_of(monkeypatch, rep, tmp_path / "again")
    (line,) = fig.axes[0].get_lines()  # the convergence curve is the report's history
    assert list(line.get_ydata()) == [h if h is not None else math.nan for h in rep["history"]]
    assert fig.axes[0].get_xlabel() == "generation"


def _figures_of(monkeypatch, rep, out):
    """The figures `optimize` draws for a report, captured before they are written."""
    from orchestrator.cli import cmd_optimize
    drawn = []
    monkeypatch.setattr(cmd_optimize, "write_figure", lambda path, fig: drawn.append(fig) or path)
    cmd_optimize.write_plots(rep, out)
    return drawn


@pytest.mark.parametrize("extra, needle", [
    ([], "design variable"), (["--var", "kz=1:2:3"], "bounds"),
    (["--var", "qzs_factor=0.1:0.2"], "no parameter 'qzs_factor'"),
    (["--var", "c_sky=0:100", "--screen", "linear", "--isolator", "SemiActive"], "cannot represent"),
    (["--var", "kz=1000:5000", "--objective", "fun"], "unknown metric"),
    (["--var", "kz=1000:5000", "--set", "Isolator.kz=-1"], "outside its range"),
    (["--var", "kz=1000:5000", "--pop", "1"], "--pop"),
    # gravel fades in over 1 s, the rear axle (3.3 m behind, 40 km/h) is on it at 1.30 s
    (["--var", "kz=1000:5000", "--duration", "1"], "ends inside the fade-in of road gravel"),
    (["--var", "kz=1000:5000", "--duration", "1.29", "--roads", "gravel"], "at 1.30 s"),
])
def test_optimize_input_errors(tmp_path, capsys, extra, needle):
    from orchestrator.cli.main import main
    assert main(["optimize", "--out", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()  # nothing written before the inputs are checked


def test_optimize_cli_resume_without_checkpoint(tmp_path):
    p = run_cli("optimize", "--var", "kz=1000:5000", "--resume", "--out", str(tmp_path / "y"))
    assert p.returncode == 2 and "no checkpoint" in p.stderr and p.stderr.count("\n") == 1


def test_pareto_front_is_non_dominated():
    from orchestrator.studies.optimize import State, _algorithm, ranked
    cfg = _config(objectives=parse_objectives("efficiency-gravel,static"), max_static_mm=100.0)
    ev = []
    for eta, static in ((10, 20), (20, 30), (15, 40), (5, 10), (25, 90)):
        ev.append({"design": {"Isolator.kz": float(static)}, "ok": True, "skipped": False,
                   "static_mm": float(static), "clearance_mm": 20.0, "bump": None,
                   "roads": {"gravel": {"efficiency_pct": float(eta), "stroke_mm": 1.0}}})
    st = State(cfg, _algorithm(cfg), evaluations=ev)
    front = [ev[k]["static_mm"] for k in ranked(st)]
    assert sorted(front) == [10.0, 20.0, 30.0, 90.0]  # (15 %, 40 mm) is dominated by (20, 30)
    assert np.all(np.diff([ev[k]["roads"]["gravel"]["efficiency_pct"] for k in ranked(st)]) < 0)
