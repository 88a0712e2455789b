"""Digital second-order-section realisation of an analog cascade of biquads, for any fs.

Used by `weighting.digital_sos`. Why not just the bilinear transform: it squeezes the whole
analog frequency axis into 0 … fs/2, so factors that keep falling above their corner (the
a-v transition Ht, the 100 Hz band limit Hl) come out several dB low near Nyquist at the
100-200 Hz rates common for ride measurements. Steps:

1. the high-pass band limit (first factor) by the bilinear transform prewarped at its own
   corner: its double zero stays exactly at z = 1, so no DC leaks through;
2. every other factor with matched poles z = exp(p·T) and the squared numerator magnitude
   |B(e^{jω})|² = B0·φ0 + B1·φ1 + B2·φ2 (φ1 = sin²(ω/2), φ0 = 1 − φ1, φ2 = 4φ0φ1) fitted to
   the analog factor: B0 from the DC gain, B1 and B2 by linear least squares on relative error;
3. Levenberg-Marquardt on the log-magnitude error of the whole cascade (analytic Jacobian),
   the high-pass section held fixed; zeros and poles outside the unit circle are reflected
   inside (|H| unchanged up to a gain, which is refitted): minimum phase and stable.
The plain prewarped bilinear cascade is also built; whichever of the candidates has the smaller
maximum error on the fit grid is returned.
"""
from __future__ import annotations

import math

import numpy as np

_BILINEAR = np.array([[1.0, -2.0, 1.0], [1.0, 0.0, -1.0], [1.0, 2.0, 1.0]])


def bilinear_section(b, a, fs: float, f_warp: float) -> np.ndarray:
    """Bilinear transform of b(s)/a(s) (degree ≤ 2), prewarped to be exact at f_warp (Hz).

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator s-polynomials (rad/s), highest power first, degree ≤ 2.
    fs : float
        Sample rate (Hz).
    f_warp : float
        Frequency of exact match (Hz).

    Returns
    -------
    numpy.ndarray, shape (6,)
        One second-order section [b0, b1, b2, 1, a1, a2].
    """
    w = 2.0 * math.pi * f_warp
    half = w / (2.0 * fs)
    c = w / math.tan(half) if 0.0 < half < 0.49 * math.pi else 2.0 * fs
    num = b[0] * c * c * _BILINEAR[0] + b[1] * c * _BILINEAR[1] + b[2] * _BILINEAR[2]
    den = a[0] * c * c * _BILINEAR[0] + a[1] * c * _BILINEAR[1] + a[2] * _BILINEAR[2]
    return np.concatenate([num / den[0], den / den[0]])


def _analog_mag2(b, a, w) -> np.ndarray:
    s = 1j * np.asarray(w, dtype=float)
    return np.abs(np.polyval(b, s) / np.polyval(a, s)) ** 2


def matched_section(b, a, fs: float, grid: np.ndarray) -> np.ndarray:
    """Matched poles and a least-squares magnitude-fitted numerator for one analog biquad.

    Parameters
    ----------
    b, a : array_like
        Analog numerator and denominator (as ``bilinear_section``).
    fs : float
        Sample rate (Hz).
    grid : numpy.ndarray
        Frequencies of the magnitude fit (Hz).

    Returns
    -------
    numpy.ndarray, shape (6,)
        One second-order section.
    """
    poles = np.exp(np.roots(a) / fs)
    den = np.real(np.poly(poles))
    if den.size < 3:
        den = np.concatenate([den, np.zeros(3 - den.size)])
    a1, a2 = den[1], den[2]
    big_a0, big_a1, big_a2 = (1 + a1 + a2) ** 2, (1 - a1 + a2) ** 2, -4.0 * a2
    om = 2.0 * math.pi * grid / fs
    p1 = np.sin(om / 2.0) ** 2
    p0 = 1.0 - p1
    p2 = 4.0 * p0 * p1
    target = _analog_mag2(b, a, 2.0 * math.pi * grid) * (big_a0 * p0 + big_a1 * p1 + big_a2 * p2)
    b0sq = big_a0 * float(_analog_mag2(b, a, 0.0))
    # relative error e = (B0 p0 + B1 p1 + B2 p2)/target − 1, linear in (B1, B2)
    m = np.column_stack([p1 / target, p2 / target])
    (b1sq, b2c), *_ = np.linalg.lstsq(m, 1.0 - b0sq * p0 / target, rcond=None)
    b1sq = max(b1sq, 0.0)
    s0, s1 = math.sqrt(b0sq), math.sqrt(b1sq)
    w = 0.5 * (s0 + s1)          # b0 + b2
    disc = max(w * w + b2c, 0.0)  # b0·b2 = −B2/4
    n0 = 0.5 * (w + math.sqrt(disc))
    return np.array([n0, 0.5 * (s0 - s1), w - n0, 1.0, a1, a2])


def _reflect(coef: np.ndarray) -> tuple[np.ndarray, float]:
    """Reflect roots of a quadratic in z⁻¹ into the unit circle; returns (monic poly, |gain|).

    |c0 + c1 e^{-jω} + c2 e^{-2jω}| is unchanged up to the returned gain factor.
    """
    c0, c1, c2 = coef
    if abs(c0) < 1e-300:
        return np.array([1.0, 0.0, 0.0]), 0.0
    roots = np.roots([c0, c1, c2]) if abs(c2) > 0 or abs(c1) > 0 else np.array([])
    gain = abs(c0)
    new = []
    for r in roots:
        if abs(r) > 1.0:
            gain *= abs(r)
            r = 1.0 / np.conj(r)
        new.append(r)
    poly = np.real(np.poly(new)) if new else np.array([1.0])
    poly = np.concatenate([poly, np.zeros(3 - poly.size)])
    return poly, gain


def _stabilise(sos: np.ndarray) -> np.ndarray:
    out = sos.copy()
    for i, row in enumerate(sos):
        num, gn = _reflect(row[:3])
        den, gd = _reflect(row[3:])
        out[i, :3] = num * (gn / gd)
        out[i, 3:] = den
    return out


def _log_mag(sos: np.ndarray, zpow: np.ndarray) -> np.ndarray:
    num = sos[:, :3] @ zpow
    den = sos[:, 3:] @ zpow
    return np.sum(np.log(np.abs(num)), axis=0) - np.sum(np.log(np.abs(den)), axis=0)


def _refine(sos: np.ndarray, zpow: np.ndarray, target: np.ndarray) -> np.ndarray:
    from scipy.optimize import least_squares

    fixed = _log_mag(sos[:1], zpow)
    n = len(sos) - 1
    z1, z2 = zpow[1], zpow[2]

    def split(p):
        p = p.reshape(n, 5)
        return p[:, :3], np.column_stack([np.ones(n), p[:, 3:]])

    def fun(p):
        num, den = split(p)
        return fixed + _log_mag(np.hstack([num, den]), zpow) - target

    def jac(p):
        num, den = split(p)
        bz, az = num @ zpow, den @ zpow
        cols = []
        for i in range(n):
            cols += [np.real(1.0 / bz[i]), np.real(z1 / bz[i]), np.real(z2 / bz[i]),
                     -np.real(z1 / az[i]), -np.real(z2 / az[i])]
        return np.column_stack(cols)

    p0 = np.column_stack([sos[1:, :3], sos[1:, 4:]]).ravel()
    res = least_squares(fun, p0, jac=jac, method="lm", x_scale="jac",
                        xtol=1e-12, ftol=1e-14, max_nfev=1500)
    num, den = split(res.x)
    out = np.vstack([sos[:1], np.hstack([num, den])])
    out = _stabilise(out)
    # one overall gain correction after the reflection (least squares in log magnitude)
    out[-1, :3] *= math.exp(float(np.mean(target - _log_mag(out, zpow))))
    return out


def max_error_db(sos: np.ndarray, fs: float, grid: np.ndarray, target: np.ndarray) -> float:
    """Largest |20·lg(|H_digital| / |H_analog|)| on the grid; target = ln|H_analog(grid)|.

    Parameters
    ----------
    sos : numpy.ndarray, shape (n, 6)
        Second-order sections.
    fs : float
        Sample rate (Hz).
    grid : numpy.ndarray
        Frequencies (Hz).
    target : numpy.ndarray
        ln|H_analog| on the grid.

    Returns
    -------
    float
        Error (dB).
    """
    zpow = _zpowers(grid, fs)
    return float(np.max(np.abs(_log_mag(sos, zpow) - target)) * 20.0 / math.log(10.0))


def _zpowers(grid, fs) -> np.ndarray:
    z = np.exp(-2j * math.pi * np.asarray(grid, dtype=float) / fs)
    return np.vstack([np.ones_like(z), z, z * z])


def design(sections, gain: float, fs: float, grid: np.ndarray, target: np.ndarray,
           refine_above_db: float = 0.002) -> np.ndarray:
    """SOS (n × 6) for an analog cascade K·Π b_i(s)/a_i(s) whose first factor is the high-pass.

    grid: frequencies (Hz, below fs/2) of the fit; target: ln|H_analog| there.

    Parameters
    ----------
    sections : list of tuple
        (kind, b, a) analog factors, as ``Weighting.sections``.
    gain : float
        K.
    fs : float
        Sample rate (Hz).
    grid, target : numpy.ndarray
        Fit frequencies and ln|H_analog| there.
    refine_above_db : float, optional
        Sections are refined while the error exceeds this (dB, default 0.002).

    Returns
    -------
    numpy.ndarray, shape (n, 6)
    """
    hp = bilinear_section(sections[0][1], sections[0][2], fs, math.sqrt(sections[0][2][2]) /
                          (2.0 * math.pi))
    bil = [hp] + [bilinear_section(b, a, fs, math.sqrt(a[2]) / (2.0 * math.pi))
                  for _, b, a in sections[1:]]
    mat = [hp] + [matched_section(b, a, fs, grid) for _, b, a in sections[1:]]
    candidates = [np.array(bil), np.array(mat)]
    for c in candidates:
        c[0, :3] *= gain
    zpow = _zpowers(grid, fs)
    errors = [max_error_db(c, fs, grid, target) for c in candidates]
    best = candidates[int(np.argmin(errors))]
    best_err = min(errors)
    if best_err > refine_above_db and len(best) > 1:
        try:
            refined = _refine(best, zpow, target)
        except (ValueError, np.linalg.LinAlgError):  # fall back to the closed form
            refined = None
        if refined is not None and np.all(np.isfinite(refined)):
            err = max_error_db(refined, fs, grid, target)
            if err < best_err:
                best = refined
    return np.ascontiguousarray(best, dtype=float)
