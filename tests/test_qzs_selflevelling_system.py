"""At system level: the QuasiZeroStiffness and SelfLevelling variants through their
built FMUs and the co-simulation (the physics classes alone: tests/test_isolators_dynamics.py).

Closed forms the checks use:
- QZS geometry: two horizontal springs k_h of free length L0 anchored at (±a, 0) push the
  deck point (0, d) along their own axes with k_h·(L0 − L), L = √(a² + d²); the vertical
  spring k_v carries the design load P at d = 0:  F(d) = P − k_v·d + Σ k_h·(L0 − L)·d/L.
  The designed factor f fixes k_h by k(0) = k_v − 2k_h·(L0/a − 1) = f·k_v.
- Shaker rig, heave of the deck mass m on springs k and dampers c (sums over the mounts),
  base acceleration A·sin ωt:  m ẍ_r + c ẋ_r + k x_r = −m·a_base  gives the relative velocity
  amplitude |V| = m·A / √((k/ω − m·ω)² + c²), largest exactly at ω = √(k/m) whatever c.
  (The deck's acceleration transmissibility peaks below √(k/m) by a damping-dependent factor,
  11 % at the QZS default ζ = 0.42, so it is not the measure of the natural frequency.)
- Self-levelling: after a load step the height error decays with the slow root λ of
  m λ³ + c λ² + (k + c/τ) λ + k/τ = 0 (per mount), λ ≈ −1/(τ + c/k).
- Linear passive reference at 30 mm static deflection: Damped (linear rope, viscous damper)
  with kz = W / 0.030, W = (40 + 75) kg · g / 4 = 282 N per mount.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import run_cli
from fmu_host import Host
from orchestrator.cosim.master import Master
from orchestrator.cosim.scenario import Scenario, run
from orchestrator.cosim.system import default_system

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')

G = 9.81
W75 = (40.0 + 75.0) * G / 4  # static load per mount with the default patient
TOPS = [f"top{i}_z" for i in range(1, 5)]
FORCES = [f"force{i}_z" for i in range(1, 5)]


def qzs_geometry(d, kv, kh, a, L0, P):
    """Vertical force on the deck point at height d above the anchors (module doc)."""
    F = P - kv * d
    for ax in (-a, a):
        L = math.hypot(ax, d)
        F += kh * (L0 - L) * d / L
    return F


def fmu_forces(path, params, tops, h=1e-3):
    """force{i}_z of the Isolator FMU alone after each step with all four top ends held at
    each prescribed displacement (floor ends and velocities zero)."""
    host = Host(path, "qzs")
    host.initialize(dict(params, input_extrapolation=0))  # outputs at the step's own inputs
    rows = []
    for k, d in enumerate(tops):
        host.set_real(TOPS, [float(d)] * 4)
        host.do_step(k * h, h)
        rows.append(host.get_real(FORCES))
    host.free()
    return np.array(rows)


# ---- QuasiZeroStiffness ------------------------------------------------------------------

@pytest.mark.parametrize("params, span", [
    ({}, 0.018),  # defaults, inside the 20 mm limiter clearance
    ({"kz": 40000.0, "qzs_factor": 0.2, "qzs_a": 0.04, "qzs_L0": 0.06, "limiter_enabled": 0,
      **{f"static_load{i}": 330.0 for i in range(1, 5)}}, 0.035),  # off the design load
], ids=["defaults", "other-geometry-off-design-load"])
def test_qzs_fmu_force_deflection_is_the_closed_form_geometry(fmu_paths, params, span):
    kv, f = params.get("kz", 30000.0), params.get("qzs_factor", 0.15)
    a, L0 = params.get("qzs_a", 0.05), params.get("qzs_L0", 0.07)
    W = params.get("static_load1", W75)
    kh = kv * (1 - f) / (2 * (L0 / a - 1))
    Ds = brentq(lambda d: qzs_geometry(d, kv, kh, a, L0, W75) - W, -0.05, 0.05)  # P = W75
    l = np.linspace(-span, span, 71)
    got = fmu_forces(fmu_paths["QuasiZeroStiffness"], params, l)
    want = np.array([qzs_geometry(Ds + x, kv, kh, a, L0, W75) for x in l])
    for i in range(4):
        np.testing.assert_allclose(got[:, i], want, rtol=1e-9, atol=1e-9)
    assert np.ptp(np.diff(want)) > 0.5 * abs(np.diff(want)).mean()  # visibly nonlinear


def test_qzs_fmu_dynamic_stiffness_is_the_vertical_springs_times_the_factor(fmu_paths):
    h = 1e-6
    path = fmu_paths["QuasiZeroStiffness"]

    def stiffness(params):
        F = fmu_forces(path, params, [h, -h])
        return -(F[0] - F[1]) / (2 * h)

    kv = 30000.0
    spring_alone = stiffness({"qzs_factor": 1.0})  # k_h = 0: the vertical spring only
    np.testing.assert_allclose(spring_alone, kv, rtol=1e-6)
    for f in (0.1, 0.15, 0.3):
        np.testing.assert_allclose(stiffness({"qzs_factor": f}) / spring_alone, f, rtol=1e-5)
    # off the design load the equilibrium lies where the closed-form curve is stiffer
    W = (40.0 + 100.0) * G / 4
    kh = kv * 0.85 / (2 * (0.07 / 0.05 - 1))
    Ds = brentq(lambda d: qzs_geometry(d, kv, kh, 0.05, 0.07, W75) - W, -0.05, 0.05)
    k_s = -(qzs_geometry(Ds + h, kv, kh, 0.05, 0.07, W75)
            - qzs_geometry(Ds - h, kv, kh, 0.05, 0.07, W75)) / (2 * h)
    got = stiffness({f"static_load{i}": W for i in range(1, 5)})
    np.testing.assert_allclose(got, k_s, rtol=1e-5)
    assert k_s > 1.5 * 0.15 * kv


def test_qzs_rig_resonance_is_sqrt_kdyn_over_m(fmu_paths):
    """Sine dwells on the shaker rig (heave): the relative-velocity response peaks at
    √(k_dyn/m) within 5 % and follows the linear closed form at every frequency."""
    A, cz = 0.05, 300.0  # m/s², small enough to stay on the linear part of the curve
    k, m, c = 4 * 0.15 * 30000.0, 40.0 + 75.0, 4 * cz
    f_n = math.sqrt(k / m) / (2 * math.pi)  # 1.99 Hz
    freqs = np.array([1.7, 1.85, 2.0, 2.15, 2.3])
    system = default_system("QuasiZeroStiffness", vehicle="Rig")
    master = Master(system, fmu_paths)
    V = []
    try:
        for f in freqs:
            sc = Scenario(isolator="QuasiZeroStiffness", vehicle="Rig", duration=6.0, step=2e-3,
                          overrides={"Vehicle.signal": 0, "Vehicle.axis": 2,
                                     "Vehicle.amplitude": A, "Vehicle.frequency": float(f),
                                     "Isolator.cz": cz, "Occupant.patient_model": 0})
            r = run(sc, fmu_paths=fmu_paths, master=master)
            master.reset()
            t = r.data[:, 0]
            keep = t >= 2.5  # fade-in (2 cycles) and transient (e^(−ζω t)) are over
            w = 2 * math.pi * f
            X = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
            amp = []
            for i in range(1, 5):
                coef = np.linalg.lstsq(X, r.column(f"Isolator.defl{i}_z")[keep], rcond=None)[0]
                amp.append(math.hypot(coef[0], coef[1]))
            assert np.ptp(amp) < 1e-3 * np.mean(amp)  # pure heave
            V.append(w * np.mean(amp))
    finally:
        master.free()
    V = np.array(V)
    w = 2 * math.pi * freqs
    closed = m * A / np.sqrt((k / w - m * w) ** 2 + c ** 2)
    np.testing.assert_allclose(V, closed, rtol=0.01)
    assert 0 < int(np.argmax(V)) < len(V) - 1
    p = np.polyfit(np.log(freqs), np.log(V), 2)  # the response is even in log(f / f_n)
    f_peak = math.exp(-p[1] / (2 * p[0]))
    assert f_peak == pytest.approx(f_n, rel=0.05)


def test_qzs_stable_over_50_to_110_kg_and_warns_outside(fmu_paths, tmp_path):
    for mass in (50.0, 110.0):
        r = run(Scenario(isolator="QuasiZeroStiffness", road="gravel", duration=5.0,
                         overrides={"Occupant.patient_mass": mass}), fmu_paths=fmu_paths)
        s = r.summary
        assert s["warnings"] == []
        assert np.isfinite(s["deck"]["aw_z"]) and s["limiter_contacts"] == 0
        assert s["max_stroke_mm"] < 0.8 * 20.0  # bounded, clear of the stops
    # outside the range: the run goes on, with a one-line warning per mount on stderr
    res = run_cli("run", "--isolator", "QuasiZeroStiffness", "--set",
                  "Occupant.patient_mass=130", "--duration", "0.2", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    warned = [x for x in lines if x.startswith("warning:")]
    assert len(warned) == 4 and all("working range" in x for x in warned)
    assert {f"static_load{i}" for i in range(1, 5)} == {x.split("'")[1] for x in warned}
    assert not any("RuntimeWarning" in x for x in lines)  # no raw duplicate from the FMU


def test_params_plot_draws_the_force_and_stiffness_curves(tmp_path):
    from orchestrator.cli.cmd_params import isolator_curves
    sc = Scenario(isolator="QuasiZeroStiffness", overrides={"Occupant.patient_mass": 95.0})
    cur = isolator_curves(sc)
    kv, f, a, L0 = 30000.0, 0.15, 0.05, 0.07
    kh = kv * (1 - f) / (2 * (L0 / a - 1))
    W = (40.0 + 95.0) * G / 4
    Ds = brentq(lambda d: qzs_geometry(d, kv, kh, a, L0, W75) - W, -0.05, 0.05)
    l = cur["deflection_m"]
    inside = np.abs(l) < 0.02  # the limiter acts beyond its 20 mm clearance
    for m in cur["mounts"]:
        want = np.array([qzs_geometry(Ds + x, kv, kh, a, L0, W75) for x in l])
        np.testing.assert_allclose(m["force_N"][inside], want[inside], rtol=1e-9)
        slope = -np.gradient(want, l)
        np.testing.assert_allclose(m["stiffness_N_per_m"][inside][1:-1],
                                   slope[inside][1:-1], rtol=2e-3)
    off = 0.0125  # working range: equilibrium within ±12.5 mm of the horizontal position
    lo, hi = cur["qzs"]["load_range_N"]
    assert lo == pytest.approx(qzs_geometry(off, kv, kh, a, L0, W75), rel=1e-9)
    assert hi == pytest.approx(qzs_geometry(-off, kv, kh, a, L0, W75), rel=1e-9)
    assert cur["qzs"]["patient_mass_range_kg"][0] == pytest.approx(4 * lo / G - 40.0)
    # through the CLI: the table as before, plus the figure
    png = tmp_path / "curves.png"
    res = run_cli("params", "--isolator", "QuasiZeroStiffness", "--plot", str(png))
    assert res.returncode == 0, res.stderr
    assert "Isolator.qzs_factor" in res.stdout and png.read_bytes()[:4] == b"\x89PNG"
    res = run_cli("params", "--plot", str(tmp_path / "curves.txt"))
    assert res.returncode == 2 and "--plot" in res.stderr and len(res.stderr.splitlines()) == 1


# ---- SelfLevelling -------------------------------------------------------------------------

def test_self_levelling_deck_returns_to_its_set_height_within_five_time_constants(fmu_paths):
    """The isolator is set for a 75 kg patient; a 90 kg one lies on it (a 15 kg load step at
    t = 0) on a flat road: the deck sags by ΔW/k, then the actuators level it."""
    tau, k, c = 3.0, 2737.0, 300.0
    overrides = {"Occupant.patient_mass": 90.0, "Isolator.level_tau": tau,
                 **{f"Isolator.static_load{i}": W75 for i in range(1, 5)}}
    r = run(Scenario(isolator="SelfLevelling", road="flat", duration=5 * tau + 0.5,
                     overrides=overrides), fmu_paths=fmu_paths)
    t = r.data[:, 0]
    sag = 15.0 * G / 4 / k  # quasi-static sag of the step, 13.4 mm
    for i in range(1, 5):
        z = r.column(f"Isolator.defl{i}_z")  # set height: defl = 0
        assert z[0] == 0.0
        assert z.min() < -0.9 * sag  # it did sag
        assert r.summary["limiter_contacts"] == 0
        i5 = np.searchsorted(t, 5 * tau)
        assert np.abs(z[i5:]).max() < 0.02 * sag  # back at the set height within 5 τ
        m = (40.0 + 90.0) / 4
        lam = max(x.real for x in np.roots([m, c, k + c / tau, k / tau]) if abs(x.imag) < 1e-9)
        i2, i4 = np.searchsorted(t, 2 * tau), np.searchsorted(t, 4 * tau)
        assert z[i4] / z[i2] == pytest.approx(math.exp(lam * (t[i4] - t[i2])), rel=0.03)


def test_self_levelling_loop_adds_no_weighted_acceleration_on_gravel(fmu_paths):
    aw = {}
    for frozen in (0, 1):
        r = run(Scenario(isolator="SelfLevelling", road="gravel", duration=12.0,
                         overrides={"Isolator.level_frozen": frozen}), fmu_paths=fmu_paths)
        aw[frozen] = r.summary["deck"]["aw_z"]
        if not frozen:
            z = r.column("Isolator.defl1_z")
    assert aw[0] == pytest.approx(aw[1], rel=0.02)
    assert abs(z.mean()) < 1e-3  # and the deck stays at its set height on average


# ---- both variants against the best linear passive design -----------------------------------

# From a 20 s scan (the design note in fmus/isolator_quasizerostiffness/README.md):
# linear kz = W/0.030 over cz 100-2605 is best at cz = 1000
# (η 5.0 % gravel, 4.3 % asphalt; within 0.4 points from 800 to 1200).
LINEAR = {"kz": W75 / 0.030, "cz": 1000.0}
QZS = {"kz": 50000.0, "qzs_factor": 0.04, "cz": 400.0}  # sag 20 mm, working range 39-111 kg
SL = {"kz": 2000.0, "cz": 300.0}


@pytest.mark.parametrize("road", ["gravel", "asphalt"])
def test_variants_beat_the_best_linear_passive_design_at_30_mm(fmu_paths, road):
    def run_one(variant, params):
        s = run(Scenario(isolator=variant, road=road, duration=10.0,
                         overrides={f"Isolator.{k}": v for k, v in params.items()}),
                fmu_paths=fmu_paths).summary
        return s["isolation_efficiency_pct"], s["static_deflection_mm"], s["limiter_contacts"]

    e_lin, d_lin, _ = run_one("Damped", LINEAR)
    e_q, d_q, c_q = run_one("QuasiZeroStiffness", QZS)
    e_s, d_s, c_s = run_one("SelfLevelling", SL)
    assert d_lin == pytest.approx(30.0, rel=1e-3)
    assert d_q <= 30.0 and abs(d_s) < 0.01
    assert c_q == 0 and c_s == 0
    assert e_q > e_lin + 10.0
    assert e_s > e_lin + 10.0
