"""Shock study against closed forms.

Closed form: the shock table (base "table": the bump profile drives all four mount bases, no
vehicle) with the linear Damped variant, rigid patient and limiter off is the base-excited
SDOF m ẍ = −k(x − y) − c(ẋ − ẏ) under the half-sine displacement pulse y = h sin(πt/τ),
0 ≤ t ≤ τ = length/speed: during the pulse x = h·Im(H e^{iΩt}) + e^{−σt}(A cos ω_d t +
B sin ω_d t) from rest, H = (k + icΩ)/(k − mΩ² + icΩ), Ω = π/τ; afterwards free vibration.
"""
import math

import numpy as np
import pytest

from orchestrator.studies.shock import BUMP_START, ShockSpec, run_shock, run_study
from stretcher_fmi.errors import InputError

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')

M = 115.0
K = 4 * 2737.0


def half_sine_peak_acceleration(h, tau, m, k, c, t_end, n=400001):
    """max |ẍ| of the base-excited SDOF under y = h sin(πt/τ) on [0, τ] (module doc)."""
    wn = math.sqrt(k / m)
    z = c / (2 * m * wn)
    sig, wd, W = z * wn, wn * math.sqrt(1 - z * z), math.pi / tau
    H = (k + 1j * c * W) / (k - m * W * W + 1j * c * W)
    A = -h * H.imag
    B = (sig * A - h * W * H.real) / wd

    def free(t, A, B):
        e = np.exp(-sig * t)
        return (e * (A * np.cos(wd * t) + B * np.sin(wd * t)),
                e * ((wd * B - sig * A) * np.cos(wd * t) - (sig * B + wd * A) * np.sin(wd * t)))

    t1 = np.linspace(0, tau, n)
    xh, vh = free(t1, A, B)
    x = h * (H.real * np.sin(W * t1) + H.imag * np.cos(W * t1)) + xh
    v = h * W * (H.real * np.cos(W * t1) - H.imag * np.sin(W * t1)) + vh
    a1 = (-k * (x - h * np.sin(W * t1)) - c * (v - h * W * np.cos(W * t1))) / m
    t2 = np.linspace(0, t_end - tau, n)
    x2, v2 = free(t2, x[-1], (v[-1] + sig * x[-1]) / wd)
    a2 = (-k * x2 - c * v2) / m
    return float(max(np.max(np.abs(a1)), np.max(np.abs(a2))))


@pytest.mark.parametrize("cz, length", [(0.0, 0.5), (10.0, 0.5), (0.0, 2.5)])
def test_shock_table_half_sine_matches_sdof(fmu_paths, cz, length):
    """τ = 60 ms (peak inside the pulse) and 300 ms (peak in the residual vibration)."""
    h, kmh, T = 0.05, 30.0, 2.0
    spec = ShockSpec(variants=["Damped"], base="table", height_mm=1e3 * h, length_m=length,
                     speed_kmh=kmh, duration=T,
                     overrides={"Isolator.cz": cz, "Isolator.limiter_enabled": 0,
                                "Occupant.patient_model": 0})
    f = run_shock(spec, "Damped")["figures"]
    v = kmh / 3.6
    exact = half_sine_peak_acceleration(h, length / v, M, K, 4 * cz, T - BUMP_START / v)
    assert f["peak_deck_acc"] == pytest.approx(exact, rel=0.02)
    assert f["peak_floor_acc"] == pytest.approx(h * (math.pi * v / length) ** 2, rel=1e-3)
    assert f["limiter_contacts"] == 0 and f["peak_limiter_force_N"] == 0.0


def test_limiter_cuts_stroke_and_raises_acceleration_on_a_high_bump(fmu_paths):
    """100 mm bump at 30 km/h through the vehicle, WireRope: a 5 mm stop vs no stop."""
    clr, k_imp, e_imp = 0.005, 1e7, 1.5
    spec = ShockSpec(variants=["WireRope"], height_mm=100.0, duration=2.0,
                     overrides={"Isolator.limiter_enabled": 0})
    free = run_shock(spec, "WireRope")["figures"]
    spec.overrides = {"Isolator.limiter_clearance": clr, "Isolator.limiter_k": k_imp,
                      "Isolator.limiter_e": e_imp}
    stop = run_shock(spec, "WireRope")["figures"]
    assert free["peak_relative_displacement_mm"] > 3 * clr * 1e3  # the free stroke is large
    assert stop["peak_relative_displacement_mm"] < 0.5 * free["peak_relative_displacement_mm"]
    assert stop["peak_deck_acc"] > 1.2 * free["peak_deck_acc"]
    assert free["limiter_contacts"] == 0 and free["peak_limiter_force_N"] == 0.0
    assert stop["limiter_contacts"] >= 2 and stop["peak_limiter_force_N"] > 0.0
    # at the deepest penetration the stop's damping term vanishes (ẋ = 0), so the
    # penetration cannot exceed that of the peak force: (F/k)^(1/e)
    pen = (stop["peak_limiter_force_N"] / k_imp) ** (1 / e_imp)
    assert clr * 1e3 < stop["peak_relative_displacement_mm"] <= (clr + pen) * 1e3 * 1.001


def test_pit_mirrors_the_bump_on_a_linear_table(fmu_paths):
    kw = dict(variants=["Damped"], base="table", duration=1.0,
              overrides={"Isolator.limiter_enabled": 0, "Occupant.patient_model": 0})
    b = run_shock(ShockSpec(profile="bump", **kw), "Damped")
    p = run_shock(ShockSpec(profile="pit", **kw), "Damped")
    assert np.allclose(p["series"]["deck_az"], -b["series"]["deck_az"], atol=1e-9)
    assert p["figures"]["max_extension_mm"] == pytest.approx(b["figures"]["max_compression_mm"])


@pytest.mark.parametrize("kw, msg", [({"profile": "ramp"}, "unknown profile"),
                                     ({"height_mm": 0.0}, "height_mm"),
                                     ({"height_mm": -5.0}, "height_mm"),
                                     ({"speed_kmh": 0.0}, "speed_kmh"),
                                     ({"length_m": 0.0}, "length_m"),
                                     ({"shape": "square"}, "unknown shape")])
def test_bad_shock_inputs(kw, msg):
    with pytest.raises(InputError, match=msg):
        run_study(ShockSpec(variants=["Damped"], **kw))
