"""Signal analysis of shaker-rig runs: stepped-sine projection, Welch H1,
resonance, isolation onset, SEAT value, and the analytic floor spectrum of a road.

Stepped sine (ISO 10326-1 style steady-state amplitude ratio): over a window of an integer
number n of periods the fundamental of a record y is Y = (2/N)·Σ y_j·e^{−iωt_j}, sampled
with a whole number of samples per period (rectangle rule: exact for every harmonic, so
higher harmonics of a nonlinear response do not leak into the fundamental). T = Y_deck/Y_floor.

Random input: H1 = P_xy/P_xx (floor x, deck y; Welch, Hann; scipy's csd is
conj(X)·Y), coherence γ² = |P_xy|²/(P_xx·P_yy); segments of 4 periods of F1, at least
8 s, 75 % overlap.

SEAT (seat effective amplitude transmissibility, the ISO 10326-1 figure of merit, here for the
deck): ratio of weighted r.m.s. deck / floor. Random input: a_w(deck)/a_w(floor) from the
time series. Sine input, for a floor spectrum G: SEAT = [∫|T|²W²G df / ∫W²G df]^½ over
the measured band (W: Wk vertical, Wd horizontal); |T| is interpolated between the
measured frequencies by a monotone cubic (PCHIP) in (log f, log |T|): on 8 points over
0.5-20 Hz it gives the SEAT of a ζ = 0.36 mount within 0.6 % (linear: 5 %). A resonance
narrower than the grid spacing is resolved by the refined points (`peak_refinement`): with
them the SEAT of a ζ = 0.01-0.36 mount is within 1 % on grids of 3 to 20 points.

Resonance and isolation are stated against a margin of MARGIN = 2 % (the accuracy asked of
a measured peak): a curve with |T| ≤ 1.02 everywhere has no resonance (an over-damped mount
peaks at 1 + O(1/(8ζ²)), e.g. 1.01 for ζ = 4.6, which is no amplification one could
measure), and isolation starts where |T| falls below 0.98.

Floor spectrum of a road, `floor_psd` (a documented analytic approximation, used for
`--psd floor-of:ROAD`): the linear 7-DOF Vehicle with the shipped parameters, the floor point
under the stretcher centre (z: floor_az, x/y: mount 1 a_x/a_y), driven by the ISO 8608
profile of the road preset exactly as the Road FMU builds it: temporal elevation PSD
G_z(f) = G_d(f/v)/v inside [n_min, n_max]·v; rear wheels are the front tracks delayed by
τ = wheelbase/v; left/right coherency ρ(n). With h_w the floor acceleration per unit
elevation of wheel w (rate input vz = iω·z included):
    a = h_fl + h_rl e^{−iωτ},  b = h_fr + h_rr e^{−iωτ},
    G_floor = G_z·(|a|² + |b|² + 2ρ·Re(a·b̄)).
It leaves out the stretcher's own reaction on the floor (115 kg on a 2.7 t body) and the
tyre lift-off.
"""
from __future__ import annotations

import math

import numpy as np

from stretcher_fmi.errors import InputError

AXES = "xyz"


# ---- stepped sine ------------------------------------------------------------------------
def fundamental(y, t, f) -> complex:
    """Complex amplitude Y of the component at f: y ≈ Re(Y·e^{iωt}) = |Y| cos(ωt + ∠Y).

    The samples must span a whole number of periods with a whole number of samples each
    (no end point)."""
    y = np.asarray(y, float)
    w = 2.0 * math.pi * f
    return complex(2.0 / y.size * np.sum(y * np.exp(-1j * w * np.asarray(t, float))))


def sine_ratio(floor, outputs: dict, t, f, halves: bool = True) -> dict:
    """Amplitude ratios and phases of outputs vs floor at f; with `halves`, also the
    relative change of |T| between the two halves of the window (steady-state check).
    A floor amplitude below the excitation floor (comfort.ratios) gives T = None."""
    from stretcher_fmi.comfort.ratios import has_excitation
    n = len(floor)
    X = fundamental(floor, t, f)
    res = {"floor_amplitude": abs(X), "drift": None}
    if not has_excitation(X):
        return {**res, **{name: None for name in outputs}}
    drift = 0.0
    for name, y in outputs.items():
        T = fundamental(y, t, f) / X
        res[name] = T
        if halves and n % 2 == 0:
            h = n // 2
            T1 = fundamental(y[:h], t[:h], f) / fundamental(floor[:h], t[:h], f)
            T2 = fundamental(y[h:], t[h:], f) / fundamental(floor[h:], t[h:], f)
            drift = max(drift, abs(T2 - T1) / max(abs(T), 1e-12))
    res["drift"] = drift
    return res


# ---- random input ------------------------------------------------------------------------
def h1_estimate(x, y, fs: float, nperseg: int):
    """(f, H1, γ²) of output y vs input x (Welch, Hann, 75 % overlap: on a noise-free
    record the error of H1 is leakage noise, which the extra overlap averages down)."""
    from scipy.signal import csd, welch
    kw = {"fs": fs, "nperseg": nperseg, "noverlap": (3 * nperseg) // 4}
    f, pxx = welch(x, **kw)
    _, pyy = welch(y, **kw)
    _, pxy = csd(x, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.where((pxx > 0) & (pyy > 0), np.abs(pxy) ** 2 / (pxx * pyy), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(pxx > 0, pxy / pxx, np.nan)
    return f, H, coh


# ---- curve figures ------------------------------------------------------------------------
MARGIN = 0.02      # |T| within 1 ± 2 % is "1": no resonance, no isolation (the ±2 % of a peak)
PEAK_DROP = 0.02   # a peak is resolved when both neighbours of the maximum are within 2 % of it
CROSS_WIDTH = 0.01  # an isolation crossing is resolved when bracketed within 1 % in frequency
_SAME = 1e-3       # relative distance at which a proposed frequency duplicates a point


def _finite_sorted(f, mag):
    f = np.asarray(f, float)
    mag = np.asarray(mag, float)
    ok = np.isfinite(f) & np.isfinite(mag)
    order = np.argsort(f[ok])
    return f[ok][order], mag[ok][order]


def peak_model(f3, m3):
    """Vertex of y = 1/|T|² as a parabola in u = f² through three points: (f*, |T|*, hw_lo,
    hw_hi) with the half-power half-widths on either side (hw_lo None where y never doubles
    below f*), or None when the parabola has no minimum. For a base-excited 1-DOF mount the
    numerator of 1/|T|² is exactly quadratic in f² (its denominator 1 + (2ζr)² varies slowly),
    so the vertex is right from three coarse points; for any smooth peak it is right locally."""
    u = np.asarray(f3, float) ** 2
    y = 1.0 / np.asarray(m3, float) ** 2
    c2, c1, c0 = np.polyfit(u, y, 2)
    if not c2 > 0:
        return None
    us = -c1 / (2.0 * c2)
    ys = c0 - c1 * c1 / (4.0 * c2)
    if not (us > 0 and ys > 0):
        return None
    fs = math.sqrt(us)
    du = math.sqrt(ys / c2)  # y(u* ± du) = 2 y*
    lo = fs - math.sqrt(us - du) if us > du else None
    return fs, 1.0 / math.sqrt(ys), lo, math.sqrt(us + du) - fs


def resonance(f, mag) -> dict:
    """Resonance of |T|: none (`frequency_hz` None) when |T| ≤ 1 + MARGIN everywhere; else
    the vertex of `peak_model` through the maximum and its neighbours (the maximum itself
    when the vertex falls outside them). `at_edge`: the maximum is a band end; `resolved`:
    both neighbours lie within PEAK_DROP of the maximum (then the parabola's peak is within
    PEAK_DROP/8 of the curve's); `max_T`: the largest measured |T|."""
    f, mag = _finite_sorted(f, mag)
    if f.size == 0:
        return {"frequency_hz": None, "peak": None, "at_edge": False, "resolved": False,
                "max_T": None}
    k = int(np.argmax(mag))
    out = {"frequency_hz": None, "peak": None, "at_edge": False, "resolved": True,
           "max_T": float(mag[k])}
    if mag[k] <= 1.0 + MARGIN:
        return out
    out.update(frequency_hz=float(f[k]), peak=float(mag[k]))
    if k in (0, f.size - 1):
        out.update(at_edge=True, resolved=False)
        return out
    out["resolved"] = bool(min(mag[k - 1], mag[k + 1]) >= (1.0 - PEAK_DROP) * mag[k])
    model = peak_model(f[k - 1:k + 2], mag[k - 1:k + 2])
    if model and f[k - 1] < model[0] < f[k + 1] and model[1] >= mag[k]:
        out.update(frequency_hz=model[0], peak=model[1])
    return out


def distinct(cands, f, lo, hi, tol: float = _SAME) -> list:
    """Candidates inside [lo, hi] that are not within `tol` (relative) of a point or of one
    another."""
    out = []
    for c in cands:
        if c is None or not lo <= c <= hi:
            continue
        near = np.abs(np.concatenate([np.asarray(f, float), out]) / c - 1.0) < tol
        if near.any():
            continue
        out.append(float(c))
    return out


def peak_refinement(f, mag, lo, hi) -> list:
    """Sine frequencies to add so that the resonance is resolved: the vertex of `peak_model`
    and two points either side at a predicted drop of PEAK_DROP/2, until both neighbours of the
    maximum are within PEAK_DROP of it (bisection where the model fails; a point already
    within half that spacing serves); and points at 1, 2, 4 and 8 half-power half-widths
    either side, where the curve has no point within half that distance, so the SEAT integral
    sees the peak's shape and tails. [] when resolved or no resonance; at a band end, the
    vertex only if it lies inside the band."""
    f, mag = _finite_sorted(f, mag)
    if f.size < 3:
        return []
    k = int(np.argmax(mag))
    if mag[k] <= 1.0 + MARGIN:
        return []
    j = min(max(k, 1), f.size - 2)
    model = peak_model(f[j - 1:j + 2], mag[j - 1:j + 2])
    if k in (0, f.size - 1):
        inner = (f[0], f[1]) if k == 0 else (f[-2], f[-1])
        if model and inner[0] < model[0] < inner[1]:
            return distinct([model[0]], f, lo, hi)
        return []
    fl, fr = f[k - 1], f[k + 1]
    peak = []
    if min(mag[k - 1], mag[k + 1]) < (1.0 - PEAK_DROP) * mag[k]:
        if model and fl < model[0] < fr:
            fs, pk, hwl, hwr = model
            # y = y*(1 + ((u − u*)/du)²): |T| drops by PEAK_DROP/2 where that square is
            # PEAK_DROP, i.e. √PEAK_DROP half-power half-widths from the vertex
            d = math.sqrt(PEAK_DROP) * (hwr if hwl is None else min(hwl, hwr))
            peak = distinct([fs, max(fs - d, 0.5 * (fs + fl)), min(fs + d, 0.5 * (fs + fr))],
                            f, lo, hi, max(_SAME, 0.5 * d / fs))
        else:
            peak = distinct([math.sqrt(fl * f[k]), math.sqrt(f[k] * fr)], f, lo, hi)
    cands = []
    if model and fl < model[0] < fr:
        fs, _, hwl, hwr = model
        for hw, sign in ((hwl, -1.0), (hwr, 1.0)):
            if hw is None:
                continue
            for n in (1.0, 2.0, 4.0, 8.0):
                t = fs + sign * n * hw
                if t > 0 and not np.any(np.abs(f - t) < 0.5 * n * hw):
                    cands.append(t)
    return peak + distinct(cands, np.concatenate([f, peak]), lo, hi)


def isolation_onset(f, mag):
    """Lowest frequency above the resonance (above the maximum of |T|) where |T| falls below
    1 − MARGIN (log-log interpolation between the bracketing points); None if it never does in
    the band, and the first frequency if |T| < 1 − MARGIN there already (`below_band`)."""
    f, mag = _finite_sorted(f, mag)
    if f.size == 0:
        return None, False
    k = _crossing(f, mag)
    if k is None:
        return None, False
    if k < 0:
        return float(f[0]), True
    l0, l1 = math.log(f[k]), math.log(f[k + 1])
    y0, y1 = math.log(mag[k]), math.log(mag[k + 1])
    s = (y0 - math.log(1.0 - MARGIN)) / (y0 - y1)
    return float(math.exp(l0 + s * (l1 - l0))), False


def _crossing(f, mag):
    """Index k with mag[k] ≥ 1 − MARGIN > mag[k+1] from the maximum on; −1 when |T| is below
    1 − MARGIN everywhere from the band start; None when it never crosses."""
    thr = 1.0 - MARGIN
    if mag.max() < thr:
        return -1
    for k in range(int(np.argmax(mag)), f.size - 1):
        if mag[k] >= thr > mag[k + 1]:
            return k
    return None


def onset_refinement(f, mag, lo, hi) -> list:
    """One sine frequency to add at the log-log interpolated isolation crossing while the
    bracketing points are more than CROSS_WIDTH apart; [] when resolved or no crossing."""
    f, mag = _finite_sorted(f, mag)
    k = _crossing(f, mag) if f.size else None
    if k is None or k < 0 or f[k + 1] / f[k] - 1.0 <= CROSS_WIDTH:
        return []
    onset, _ = isolation_onset(f, mag)
    return distinct([onset], f, lo, hi)


def weighting_for(axis: str) -> str:
    """Wk vertical, Wd horizontal (ISO 2631-1 Table 1, recumbent)."""
    return "Wk" if axis == "z" else "Wd"


def seat_from_curve(f_meas, mag, psd_f, psd_g, axis: str = "z", n_grid: int = 4000) -> dict:
    """SEAT = [∫|T|²W²G / ∫W²G]^½ over the measured band; also the fraction of the
    weighted floor energy ∫W²G that lies inside that band."""
    from stretcher_fmi.comfort.weighting import magnitude
    f_meas = np.asarray(f_meas, float)
    mag = np.asarray(mag, float)
    ok = np.isfinite(mag) & (mag > 0)
    if ok.sum() < 2:
        return {"seat": None, "band_fraction": None}
    from scipy.interpolate import PchipInterpolator
    fm, lm = np.log(f_meas[ok]), np.log(mag[ok])
    fg = np.geomspace(f_meas[ok][0], f_meas[ok][-1], n_grid)
    T2 = np.exp(2.0 * PchipInterpolator(fm, lm)(np.log(fg)))
    W = weighting_for(axis)
    g = np.interp(fg, psd_f, psd_g, left=0.0, right=0.0)
    w2g = magnitude(W, fg) ** 2 * g
    den = np.trapezoid(w2g, fg)
    pos = psd_g > 0
    if not den > 0 or not pos.any():
        return {"seat": None, "band_fraction": None}
    fa = np.geomspace(max(psd_f[pos][0], 1e-3), psd_f[pos][-1], n_grid)
    total = np.trapezoid(magnitude(W, fa) ** 2 * np.interp(fa, psd_f, psd_g), fa)
    return {"seat": float(math.sqrt(np.trapezoid(T2 * w2g, fg) / den)),
            "band_fraction": float(den / total) if total > 0 else None}


# ---- analytic floor spectrum ---------------------------------------------------------------
def floor_psd(f, road: str = "gravel", axis: str = "z", speed_kmh: float | None = None):
    """One-sided floor acceleration PSD ((m/s²)²/Hz) at f under the stretcher, analytic
    (module docstring). `road`: a random preset (gravel, asphalt, A..H)."""
    from stretcher_fmi.layout import probe_affine
    from stretcher_fmi.road import Road, road_preset
    from stretcher_fmi.road_profiles import CLASS_LETTERS, ISO8608_GD0, N0, coherency
    from stretcher_fmi.vehicle import Vehicle

    from ..cosim.system import shipped_parameter_sets
    try:
        preset = road_preset(road)
    except InputError:
        raise InputError(f"floor-of:{road}: unknown road (use gravel, asphalt or A..H)") from None
    if preset.get("road_type", 0) != 0:
        raise InputError(f"floor-of:{road}: needs a random road (gravel, asphalt or A..H)")
    rp = {s.name: s.default for s in Road.parameter_specs()}
    rp.update(shipped_parameter_sets()["Road"])
    rp.update(preset)
    if speed_kmh is not None:
        rp["speed_kmh"] = float(speed_kmh)
    v = rp["speed_kmh"] / 3.6
    gd0 = ISO8608_GD0[CLASS_LETTERS[int(rp["road_class"]) - 1]]
    veh = Vehicle(**shipped_parameter_sets()["Vehicle"])
    A, B, _ = veh.linear_matrices()
    n_x, n_u = A.shape[0], B.shape[1]
    W = probe_affine(lambda x, u: veh.output_map(0.0, x, u), n_x, n_u, stack=True)
    row = Vehicle.output_names().index("floor_az" if axis == "z" else f"mount1_a{axis}")
    C, D = W[row, :n_x], W[row, n_x:n_x + n_u]
    f = np.atleast_1d(np.asarray(f, float))
    out = np.zeros(f.shape)
    tau = rp["wheelbase"] / v
    I = np.eye(n_x)
    for k, fk in enumerate(f):
        n = fk / v
        if not (rp["n_min"] <= n <= rp["n_max"]) or fk <= 0:
            continue
        s = 2j * math.pi * fk
        # wheel w: elevation z_w and rate s·z_w enter together
        Bw = B[:, 0:4] + s * B[:, 4:8]
        Dw = D[0:4] + s * D[4:8]
        h = C @ np.linalg.solve(s * I - A, Bw) + Dw
        e = np.exp(-s * tau)
        a, b = h[0] + h[2] * e, h[1] + h[3] * e
        rho = float(coherency(n, rp["track"], rp["coherence_param"], rp["coherence_exponent"]))
        gz = gd0 * (n / N0) ** -2 / v
        out[k] = gz * (abs(a) ** 2 + abs(b) ** 2 + 2.0 * rho * (a * b.conjugate()).real)
    return out


def parse_psd_spec(spec: str):
    """'floor-of:ROAD' -> ('floor', ROAD); a file path -> ('file', path)."""
    spec = str(spec).strip()
    if spec.startswith("floor-of:"):
        road = spec.split(":", 1)[1].strip()
        if not road:
            raise InputError("psd floor-of: needs a road, e.g. floor-of:gravel", names=("psd",))
        return "floor", road
    return "file", spec
