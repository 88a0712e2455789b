"""Shaker-rig study against closed forms.

Linear Damped variant, rigid patient, limiter off, pure z excitation of the symmetric layout
(only heave is excited): a base-excited SDOF with k, c summed over the 4 mounts and
m = deck + patient = 115 kg, T(ω) = (k + iωc)/(k − mω² + iωc).
"""
import functools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from orchestrator.studies import rig_analysis as ra
from orchestrator.studies.rig import RigSpec, parse_freqs, run_study, sine_plan
from stretcher_fmi.errors import InputError

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')

M = 40.0 + 75.0
KZ = 2737.0  # Damped default, per mount


def T_closed(f, k, c, m=M):
    w = 2 * math.pi * np.asarray(f, float)
    return (k + 1j * w * c) / (k - m * w * w + 1j * w * c)


@functools.lru_cache(maxsize=1)
def gravel_floor():
    fg = np.geomspace(0.05, 100, 3000)
    return fg, ra.floor_psd(fg, "gravel", "z")


def linear_overrides(cz):
    return {"Isolator.cz": cz, "Isolator.limiter_enabled": 0, "Occupant.patient_model": 0}


@pytest.mark.parametrize("cz, n", [(200.0, 8), (2605.0, 4)])  # ζ = 0.36 and the thesis's 4.6
def test_stepped_sine_matches_base_excitation_sdof(fmu_paths, cz, n):
    spec = RigSpec(variants=["Damped"], f1=0.5, f2=20.0, n=n, overrides=linear_overrides(cz))
    rep = run_study(spec, jobs=2)
    assert not rep["failed"]
    pts = rep["curves"][0]["points"]
    f = np.array([p["frequency_hz"] for p in pts])
    grid = f[[not p["refined"] for p in pts]]
    assert grid[0] == pytest.approx(0.5) and grid[-1] == pytest.approx(20.0) and len(grid) == n
    T = T_closed(f, 4 * KZ, 4 * cz)
    mag = np.array([p["T_deck"] for p in pts])
    assert np.max(np.abs(mag / np.abs(T) - 1)) < 0.02
    phase = np.array([p["phase_deck_deg"] for p in pts])
    assert np.max(np.abs(phase - np.degrees(np.angle(T)))) < 2.0
    # rigid patient: the pelvis moves with the deck in pure heave
    assert np.allclose([p["T_pelvis"] for p in pts], mag, rtol=1e-6)
    # SEAT from the measured curve vs the closed-form curve, same floor spectrum and band
    fg, g = gravel_floor()
    fd = np.geomspace(0.5, 20.0, 400)
    exact = ra.seat_from_curve(fd, np.abs(T_closed(fd, 4 * KZ, 4 * cz)), fg, g)["seat"]
    assert rep["curves"][0]["seat"] == pytest.approx(exact, rel=0.03)


def test_random_h1_matches_sdof_where_coherent(fmu_paths, tmp_path):
    cz = 200.0
    spec = RigSpec(variants=["Damped"], input="random", f1=0.5, f2=20.0, record=64.0,
                   amplitudes=[None], psd_dir=str(tmp_path), overrides=linear_overrides(cz))
    rep = run_study(spec)
    assert not rep["failed"]
    c = rep["curves"][0]
    f = np.array([p["frequency_hz"] for p in c["points"]])
    H = np.array([p["T_deck"] for p in c["points"]])
    coh = np.array([p["coherence_deck"] for p in c["points"]])
    good = coh > 0.9
    assert good.mean() > 0.9  # the comparison covers (nearly) the whole band
    assert f.min() <= 0.5 + 0.125 and f.max() >= 20.0 - 0.125
    err = H[good] / np.abs(T_closed(f[good], 4 * KZ, 4 * cz)) - 1
    assert np.max(np.abs(err)) < 0.05
    # SEAT of the time series = [Σ|T|²W²G / ΣW²G]^½ of the Rig's own (deterministic) spectrum
    psd = np.loadtxt(tmp_path / "rig_input_psd_1.csv", delimiter=",", skiprows=1)
    fd = np.linspace(0.3, 21.0, 20000)
    exact = ra.seat_from_curve(fd, np.abs(T_closed(fd, 4 * KZ, 4 * cz)), psd[:, 0], psd[:, 1])
    assert c["seat"] == pytest.approx(exact["seat"], rel=0.02)


def sdof(k, c, m=M):
    """Natural frequency, damping ratio, peak frequency and peak |T| of the base-excited
    1-DOF: |T| = √((1 + (2ζr)²)/((1 − r²)² + (2ζr)²)), peak at r = √(√(1 + 8ζ²) − 1)/(2ζ)."""
    fn = math.sqrt(k / m) / (2 * math.pi)
    zeta = c / (2 * math.sqrt(k * m))
    r = math.sqrt(math.sqrt(1 + 8 * zeta ** 2) - 1) / (2 * zeta)
    peak = math.sqrt((1 + (2 * zeta * r) ** 2) / ((1 - r * r) ** 2 + (2 * zeta * r) ** 2))
    return fn, zeta, fn * r, peak


def crossing(k, c, level, f_from, f_to=100.0, m=M):
    return brentq(lambda f: abs(T_closed(f, k, c, m)) - level, f_from, f_to)


def test_resonance_and_isolation_onset_of_the_closed_form():
    k, c = 4 * KZ, 4 * 200.0
    fn, zeta, fpk, peak = sdof(k, c)
    f = np.geomspace(0.5, 20, 40)
    mag = np.abs(T_closed(f, k, c))
    onset, below = ra.isolation_onset(f, mag)
    # |T| = 1 at r = √2 for any damping; the onset is where |T| < 1 − margin, a little above
    assert crossing(k, c, 1.0, fpk) == pytest.approx(math.sqrt(2) * fn, rel=1e-9)
    assert not below and onset == pytest.approx(crossing(k, c, 1 - ra.MARGIN, fpk), rel=0.01)
    r = ra.resonance(f, mag)
    assert not r["at_edge"] and r["frequency_hz"] == pytest.approx(fpk, rel=0.02)
    assert r["peak"] == pytest.approx(peak, rel=0.01)


# a sharp resonance between grid points: unrefined, the grid 1:12:11 read 4.23
# for a peak of 10.06 at 3.99 Hz
SHARP = (4 * 18160.0, 4 * 72.3)


@pytest.mark.parametrize("k, c", [SHARP, (4 * 18160.0, 4 * 15.0), (4 * KZ, 4 * 200.0),
                                  (4 * 30000.0, 4 * 150.0)])
@pytest.mark.parametrize("grid", [(1, 12, 11), (1.1, 12.5, 7), (0.5, 20, 8), (2, 30, 4),
                                  (3.9, 12, 5), (0.7, 6, 3)])
def test_refinement_resolves_any_peak_on_any_grid(k, c, grid):
    """The refinement rounds with the closed form as the 'measurement': the reported peak
    within 2 %, its frequency within 0.5 %, the SEAT from the points within 1.5 % of the
    SEAT of the exact curve (ζ = 0.01 to 0.36, grids of 3 to 11 points, offset)."""
    lo, hi, n = grid
    f = list(np.geomspace(lo, hi, n))
    for _ in range(6):  # MAX_ROUNDS
        mag = np.abs(T_closed(f, k, c))
        new = ra.peak_refinement(f, mag, lo, hi) + ra.onset_refinement(f, mag, lo, hi)
        if not new:
            break
        f += new
    f = np.sort(f)
    mag = np.abs(T_closed(f, k, c))
    fn, zeta, fpk, peak = sdof(k, c)
    r = ra.resonance(f, mag)
    if lo < fpk < hi:
        assert r["resolved"] and not r["at_edge"]
        assert r["peak"] == pytest.approx(peak, rel=0.02)
        assert r["frequency_hz"] == pytest.approx(fpk, rel=0.005)
    else:
        assert r["at_edge"] or r["frequency_hz"] is None
    fg, g = gravel_floor()
    fd = np.geomspace(lo, hi, 4000)
    exact = ra.seat_from_curve(fd, np.abs(T_closed(fd, k, c)), fg, g)["seat"]
    assert ra.seat_from_curve(f, mag, fg, g)["seat"] == pytest.approx(exact, rel=0.015)


def test_over_damped_mount_has_no_resonance_and_isolates_below_the_margin():
    k, c = 4 * KZ, 4 * 2605.0  # the thesis optimum, ζ = 4.6: peak 1.010 at 0.58 Hz
    _, zeta, fpk, peak = sdof(k, c)
    assert zeta > 4 and 1 < peak < 1 + ra.MARGIN
    f = np.geomspace(0.5, 20, 8)
    mag = np.abs(T_closed(f, k, c))
    assert ra.resonance(f, mag)["frequency_hz"] is None
    assert ra.peak_refinement(f, mag, 0.5, 20) == []
    f = list(f)
    for _ in range(6):
        new = ra.onset_refinement(f, np.abs(T_closed(f, k, c)), 0.5, 20)
        if not new:
            break
        f += new
    onset, below = ra.isolation_onset(f, np.abs(T_closed(f, k, c)))
    assert not below and onset == pytest.approx(crossing(k, c, 1 - ra.MARGIN, fpk), rel=0.002)


def test_sharp_resonance_on_an_offset_coarse_grid(fmu_paths):
    """Through the co-simulation: 4 points over 2.5-9 Hz see at most 3.4 of the 10.06 peak."""
    k, c = SHARP
    spec = RigSpec(variants=["Damped"], f1=2.5, f2=9.0, n=4,
                   overrides={"Isolator.kz": k / 4, "Isolator.cz": c / 4,
                              "Occupant.patient_model": 0})
    rep = run_study(spec, jobs=2)
    assert not rep["failed"]
    cv = rep["curves"][0]
    _, _, fpk, peak = sdof(k, c)
    assert cv["resonance"]["peak"] == pytest.approx(peak, rel=0.02)
    assert cv["resonance"]["frequency_hz"] == pytest.approx(fpk, rel=0.005)
    pts = cv["points"]
    assert cv["refined_points"] == sum(p["refined"] for p in pts) > 0
    f = np.array([p["frequency_hz"] for p in pts])
    mag = np.array([p["T_deck"] for p in pts])
    assert np.max(np.abs(mag / np.abs(T_closed(f, k, c)) - 1)) < 0.01
    fg, g = gravel_floor()
    fd = np.geomspace(2.5, 9.0, 4000)
    exact = ra.seat_from_curve(fd, np.abs(T_closed(fd, k, c)), fg, g)["seat"]
    assert cv["seat"] == pytest.approx(exact, rel=0.02)


def test_sine_projection_rejects_harmonics_and_gives_phase():
    f, spp, n = 3.0, 100, 6
    t = np.arange(n * spp) / (f * spp)
    x = np.sin(2 * math.pi * f * t)
    y = 0.7 * np.sin(2 * math.pi * f * t - 0.4) + 0.3 * np.sin(6 * math.pi * f * t) + 0.2
    r = ra.sine_ratio(x, {"deck": y}, t, f)
    assert abs(r["deck"]) == pytest.approx(0.7, rel=1e-12)
    assert np.angle(r["deck"]) == pytest.approx(-0.4, abs=1e-12)
    assert r["drift"] < 1e-12


def test_floor_psd_low_frequency_limit_follows_the_road():
    """Far below body bounce the body follows the road statically: the floor point at
    stretcher_x = −1.2 m interpolates front (a = 1.6) and rear (b = 1.7) axle, left and right
    tracks averaged, so G_floor = ω⁴·G_z·|w_f + w_r e^{−iωτ}|²·(1 + ρ)/2."""
    v = 40 / 3.6
    tau = 3.3 / v
    wf = (-1.2 + 1.7) / 3.3
    for f in (0.13, 0.15):
        n = f / v
        gz = 256e-6 * (n / 0.1) ** -2 / v   # ISO 8608 class C geometric mean
        rho = 1 / (1 + (n * 1.7 / 0.25) ** 2)
        w = 2 * math.pi * f
        exact = w ** 4 * gz * abs(wf + (1 - wf) * np.exp(-1j * w * tau)) ** 2 * (1 + rho) / 2
        assert ra.floor_psd([f], "gravel", "z")[0] == pytest.approx(exact, rel=0.03)
    assert ra.floor_psd([0.1], "gravel", "z")[0] == 0.0  # below n_min·v = 0.122 Hz


def test_sine_plan_whole_periods_and_short_runs():
    total = 0.0
    for f in np.geomspace(0.5, 20, 20):
        p = sine_plan(float(f), 1e-3)
        assert p["step"] <= 1e-3 and p["steps_per_period"] >= 100
        assert p["steps_per_period"] * p["step"] * f == pytest.approx(1.0)
        assert p["measure_cycles"] % 2 == 0 and 4 <= p["measure_cycles"] <= 10
        total += p["duration"]
    assert total < 140.0  # simulated seconds of a 20-point sweep


@pytest.mark.parametrize("text, msg", [("-1:20:10", "outside"), ("5:2:10", "F1 < F2"),
                                       ("2:2:10", "F1 < F2"), ("1:20:1", "N must"),
                                       ("a:b", "expected F1:F2:N")])
def test_parse_freqs_rejects_bad_ranges(text, msg):
    with pytest.raises(InputError, match=msg):
        parse_freqs(text)


def test_spec_rejects_zero_amplitude():
    with pytest.raises(InputError, match="amplitude"):
        RigSpec(variants=["Damped"], amplitudes=[0.0]).check()


def test_transmissibility_is_undefined_without_floor_motion():
    """A floor amplitude below 1e-6 m/s² (stretcher_fmi.comfort.ratios) gives no |T|: the
    ratio of two round-off signals is not a transmissibility."""
    t = np.arange(400) / 400.0
    quiet = 1e-15 * np.sin(2 * math.pi * 2.0 * t)
    r = ra.sine_ratio(quiet, {"deck": 3e-15 * np.cos(2 * math.pi * 2.0 * t)}, t, 2.0)
    assert r["deck"] is None and r["drift"] is None
    r = ra.sine_ratio(1.5e9 * quiet, {"deck": 3e-6 * np.sin(2 * math.pi * 2.0 * t)}, t, 2.0)
    assert abs(r["deck"]) == pytest.approx(2.0, rel=1e-9)  # above the floor: defined
