"""Road elevation profiles: ISO 8608 random tracks, shock obstacles, fade-in and tables.

numpy + standard library only (runs inside the Road FMU).

ISO 8608 (docs/design.md §5). The displacement PSD is ONE-SIDED in spatial frequency
n (cycle/m): the variance of the profile is σ² = ∫₀^∞ Gd(n) dn, with

    Gd(n) = Gd(n0)·(n/n0)^(−w),  n0 = 0.1 cycle/m,  waviness w = 2,

and the class geometric means Gd(n0) = 16·4^(k−1)·10⁻⁶ m³ for class k = 1..8 = A..H
(16, 64, 256, ... 262144·10⁻⁶). These are the class MEANS; the class limits are half and
twice them.

Synthesis: harmonic superposition evaluated by inverse FFT. On a periodic grid of N points
(length L = N·dx, line spacing Δn = 1/L) every line n_k = k/L inside [n_min, n_max] gets the
deterministic amplitude A_k = √(2·Gd(n_k)·Δn) (so A_k²/2 = Gd·Δn, the one-sided convention
above) and a uniform random phase; z(x) = Σ A_k cos(2π n_k x + φ_k). The slope dz/dx is the
analytic derivative of the same sum (also by inverse FFT), so it is exact at the samples.

Left/right tracks: the right track is, line by line,
    Z_R = ρ(n)·Z_L + √(1 − ρ(n)²)·Z_I,
with Z_I an independent track of the same PSD, so both tracks have PSD Gd(n) and their
cross-spectrum is ρ(n)·Gd(n) (coherency ρ, magnitude-squared coherence ρ²). Assumed model
(a parametrised low-pass coherency; no standard value exists):
    ρ(n) = 1 / (1 + (n·B / κ)^p),
B = track width, κ = `coherence_param` (the value of n·B at which ρ = 1/2, default 0.25,
i.e. wavelength 4·B), p = `coherence_exponent` (default 2). κ = 0 gives independent tracks.

Shock obstacles (bump up, pit down), over travel ξ = x − start in [0, L]:
    half-sine  z = h·sin(π ξ / L)            (peak h at ξ = L/2, slope jumps at the edges)
    triangular z = h·(1 − |2ξ/L − 1|)         (peak h at ξ = L/2)
    haversine  z = h·(1 − cos(2π ξ / L))/2    (smooth edges)

Fade-in: a random (or replayed) profile is multiplied by the cosine ramp
w(s) = (1 − cos(π s / S))/2 on 0 ≤ s ≤ S (0 before, 1 after), so it starts at zero
elevation AND zero slope: no step at the start.

Tables: `hermite_cells` turns nodal values and one-sided nodal slopes into per-cell cubic
Hermite coefficients; the Road component evaluates them in O(1) per call. The interpolated
profile is C¹ and its derivative is the exact derivative of the interpolated elevation.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InputError

N0 = 0.1  # cycle/m, ISO 8608 reference spatial frequency
CLASS_LETTERS = "ABCDEFGH"
#: ISO 8608 class geometric means Gd(n0) in m³ (A..H), one-sided PSD in n (cycle/m)
ISO8608_GD0 = {c: 16e-6 * 4.0 ** k for k, c in enumerate(CLASS_LETTERS)}
SHAPES = ("half-sine", "triangular", "haversine")


def _class_letter(road_class) -> str:
    if isinstance(road_class, str):
        letter = road_class.strip().upper()
        if letter in ISO8608_GD0:
            return letter
    elif isinstance(road_class, numbers.Real) and road_class in range(1, 9):
        return CLASS_LETTERS[int(road_class) - 1]
    raise InputError(f"ISO 8608 road class must be 1..8 or 'A'..'H', got {road_class!r}")


def iso8608_gd0(road_class) -> float:
    """Class geometric mean Gd(n0) (ISO 8608 table, n0 = 0.1 cycle/m).

    Parameters
    ----------
    road_class : int or str
        ISO 8608 class, 1..8 or 'A'..'H'.

    Returns
    -------
    float
        Gd(n0) (m³).
    """
    return ISO8608_GD0[_class_letter(road_class)]


def iso8608_gd(n, road_class, waviness: float = 2.0):
    """One-sided displacement PSD Gd(n) = Gd(n0)·(n/n0)^(−w).

    Parameters
    ----------
    n : float or array_like
        Spatial frequency (cycle/m).
    road_class : int or str
        ISO 8608 class, 1..8 or 'A'..'H'.
    waviness : float, optional
        Exponent w (default 2).

    Returns
    -------
    float or numpy.ndarray
        Gd(n) (m³).
    """
    n = np.asarray(n, float)
    return iso8608_gd0(road_class) * (n / N0) ** (-waviness)


def coherency(n, track: float, kappa: float, exponent: float = 2.0):
    """Left/right coherency ρ(n) = 1/(1 + (n·track/κ)^p) (the assumed model above).

    Parameters
    ----------
    n : float or array_like
        Spatial frequency (cycle/m).
    track : float
        Left-to-right wheel distance (m).
    kappa : float
        κ, the value of n·track at which ρ = 1/2.
    exponent : float, optional
        p (default 2).

    Returns
    -------
    float or numpy.ndarray
        ρ in [0, 1].
    """
    n = np.asarray(n, float)
    if kappa <= 0.0:
        return np.where(n == 0.0, 1.0, 0.0)
    return 1.0 / (1.0 + (n * track / kappa) ** exponent)


def fast_length(n: int) -> int:
    """Smallest m ≥ n whose only prime factors are 2, 3, 5 (fast FFT sizes).

    Parameters
    ----------
    n : int

    Returns
    -------
    int
    """
    m = max(int(n), 1)
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def _spectrum(length_m, dx, road_class, n_min, n_max):
    """FFT size, line frequencies and deterministic half-spectrum amplitudes."""
    if not (dx > 0 and length_m > 0 and 0 < n_min < n_max):
        raise InputError(f"bad synthesis arguments: length {length_m}, dx {dx}, "
                         f"band [{n_min}, {n_max}]")
    if n_max >= 0.5 / dx:
        raise InputError(f"n_max = {n_max} cycle/m is not below the Nyquist wavenumber "
                         f"1/(2·dx) = {0.5 / dx:g}")
    # period long enough for the requested length and for >= 20 lines per n_min
    n_pts = fast_length(int(math.ceil(max(length_m, 20.0 / n_min) / dx)) + 1)
    period = n_pts * dx
    k = np.arange(n_pts // 2 + 1)
    n = k / period
    band = (n >= n_min) & (n <= n_max)
    amp = np.zeros(k.size)
    amp[band] = np.sqrt(2.0 * iso8608_gd(n[band], road_class) / period)
    return n_pts, n, amp, band


def _to_track(n_pts, n, spec, n_keep):
    """irfft of the complex line amplitudes (A·e^{iφ}): elevation and slope at the grid."""
    scale = 0.5 * n_pts  # irfft divides by N and keeps one of each ± pair
    z = np.fft.irfft(spec * scale, n_pts)[:n_keep]
    s = np.fft.irfft(spec * (2j * np.pi * n) * scale, n_pts)[:n_keep]
    return z, s


def synthesize_track(length_m, dx, road_class, seed, n_min=0.011, n_max=2.83):
    """One ISO 8608 track by harmonic superposition (inverse FFT, random phase). The same seed
    gives the left track of `synthesize_track_pair`.

    Parameters
    ----------
    length_m : float
        Length to cover (m).
    dx : float
        Grid spacing (m).
    road_class : int or str
        ISO 8608 class, 1..8 or 'A'..'H'.
    seed : int
        Seed of the random phases.
    n_min, n_max : float, optional
        Band synthesised (cycle/m, default 0.011 to 2.83).

    Returns
    -------
    tuple of numpy.ndarray
        (x, z, dzdx): x = 0, dx, ... covering [0, length_m] (m); z (m); dzdx exact.
    """
    n_pts, n, amp, band = _spectrum(length_m, dx, road_class, n_min, n_max)
    rng = np.random.default_rng(int(seed))
    phase = rng.uniform(0.0, 2.0 * np.pi, n.size)
    n_keep = int(math.ceil(length_m / dx)) + 1
    z, s = _to_track(n_pts, n, amp * np.exp(1j * phase), n_keep)
    return np.arange(n_keep) * dx, z, s


def synthesize_track_pair(length_m, dx, road_class, seed, track=1.7, kappa=0.25,
                          exponent=2.0, n_min=0.011, n_max=2.83):
    """Left and right ISO 8608 tracks with coherency ρ(n) (module docstring).

    Parameters
    ----------
    length_m, dx, road_class, seed, n_min, n_max
        As in ``synthesize_track``.
    track, kappa, exponent : float, optional
        Of ``coherency`` (default 1.7 m, 0.25, 2).

    Returns
    -------
    tuple of numpy.ndarray
        (x, z_left, z_right, slope_left, slope_right).
    """
    n_pts, n, amp, band = _spectrum(length_m, dx, road_class, n_min, n_max)
    rng = np.random.default_rng(int(seed))
    phase_l = rng.uniform(0.0, 2.0 * np.pi, n.size)  # drawn first: same as synthesize_track
    phase_i = rng.uniform(0.0, 2.0 * np.pi, n.size)
    rho = coherency(n, track, kappa, exponent)
    spec_l = amp * np.exp(1j * phase_l)
    spec_r = rho * spec_l + np.sqrt(1.0 - rho * rho) * amp * np.exp(1j * phase_i)
    n_keep = int(math.ceil(length_m / dx)) + 1
    zl, sl = _to_track(n_pts, n, spec_l, n_keep)
    zr, sr = _to_track(n_pts, n, spec_r, n_keep)
    return np.arange(n_keep) * dx, zl, zr, sl, sr


# ---- shock obstacles ----------------------------------------------------------------------
def _shape_index(shape) -> int:
    if isinstance(shape, str):
        key = shape.strip().lower().replace("_", "-")
        if key in SHAPES:
            return SHAPES.index(key)
    elif shape in (0, 1, 2):
        return int(shape)
    raise InputError(f"bump shape must be one of {SHAPES} or 0..2, got {shape!r}")


def _shape(xi, piece, height, length, shape):
    """Elevation at travel xi and slope at xi taken on the piece that contains `piece`.

    `piece` selects the analytic piece (so slopes at a kink node can be one-sided).
    """
    k = _shape_index(shape)
    xi = np.asarray(xi, float)
    piece = np.asarray(piece, float)
    inside = (xi > 0.0) & (xi < length)  # exact zeros at both ends
    on = (piece > 0.0) & (piece < length)
    q = np.clip(xi, 0.0, length) / length
    if k == 0:
        z = height * np.sin(np.pi * q)
        s = height * np.pi / length * np.cos(np.pi * q)
    elif k == 1:
        z = height * (1.0 - np.abs(2.0 * q - 1.0))
        s = np.where(piece < 0.5 * length, 2.0, -2.0) * height / length
    else:
        z = 0.5 * height * (1.0 - np.cos(2.0 * np.pi * q))
        s = height * np.pi / length * np.sin(2.0 * np.pi * q)
    return np.where(inside, z, 0.0), np.where(on, s, 0.0)


def bump_profile(x, height, length, start=0.0, shape=0):
    """A bump of `height` and `length` starting at `start`.

    Parameters
    ----------
    x : array_like
        Travel (m).
    height, length : float
        Bump height and length along travel (m).
    start : float, optional
        Where it starts (m, default 0).
    shape : int, optional
        0 half-sine, 1 triangular, 2 haversine (1 − cos) (default 0).

    Returns
    -------
    tuple of numpy.ndarray
        (z in m, dz/dx) at x.
    """
    xi = np.asarray(x, float) - start
    return _shape(xi, xi, height, length, shape)


def pit_profile(x, depth, length, start=0.0, shape=0):
    """A pit of `depth` (positive): the bump mirrored downwards.

    Parameters
    ----------
    x, length, start, shape
        As in ``bump_profile``.
    depth : float
        Pit depth (m, positive).

    Returns
    -------
    tuple of numpy.ndarray
        (z in m, dz/dx) at x.
    """
    z, s = bump_profile(x, depth, length, start, shape)
    return -z, -s


def obstacle_nodes(xi, height, length, shape):
    """Nodal elevation and right/left one-sided slopes of a bump at travel xi (grid).

    Parameters
    ----------
    xi : array_like
        Grid nodes (m), increasing.
    height, length : float
        Bump height and length (m).
    shape : int
        As in ``bump_profile``.

    Returns
    -------
    tuple of numpy.ndarray
        (z, slope to the right, slope to the left) per node.
    """
    xi = np.asarray(xi, float)
    mid = np.empty_like(xi)
    mid[:-1] = 0.5 * (xi[:-1] + xi[1:])
    mid[-1] = xi[-1] + 1.0
    z, s_right = _shape(xi, mid, height, length, shape)
    before = np.empty_like(xi)
    before[1:] = mid[:-1]
    before[0] = xi[0] - 1.0
    _, s_left = _shape(xi, before, height, length, shape)
    return z, s_right, s_left


# ---- fade-in and tables ---------------------------------------------------------------------
def fade_in(s, ramp):
    """Cosine ramp w(s) = (1 − cos(π·s/ramp))/2 and its derivative dw/ds over [0, ramp] (0
    before, 1 after).

    Parameters
    ----------
    s : array_like
        Coordinate (m or s).
    ramp : float
        Ramp length; ≤ 0 gives a step at s = 0.

    Returns
    -------
    tuple of numpy.ndarray
        (w, dw/ds).
    """
    s = np.asarray(s, float)
    if ramp <= 0.0:
        return np.where(s >= 0.0, 1.0, 0.0), np.zeros_like(s)
    q = np.clip(s / ramp, 0.0, 1.0)
    w = 0.5 * (1.0 - np.cos(np.pi * q))
    dw = np.where((s > 0.0) & (s < ramp), 0.5 * np.pi / ramp * np.sin(np.pi * q), 0.0)
    return w, dw


def hermite_cells(z, m_right, m_left, h):
    """Per-cell cubic Hermite coefficients (a, b, c, d) in the cell coordinate f ∈ [0, 1].

    z(f) = a + f·(b + f·(c + f·d)); nodal values z, slope m_right at each cell's left node
    and m_left at its right node (per unit of the grid coordinate, spacing h).

    Parameters
    ----------
    z : numpy.ndarray
        Nodal values.
    m_right, m_left : numpy.ndarray
        One-sided nodal slopes.
    h : float
        Grid spacing.

    Returns
    -------
    tuple of numpy.ndarray
        (a, b, c, d), one entry per cell.
    """
    z0, z1 = z[:-1], z[1:]
    m0, m1 = m_right[:-1] * h, m_left[1:] * h
    c = 3.0 * (z1 - z0) - 2.0 * m0 - m1
    d = 2.0 * (z0 - z1) + m0 + m1
    return z0, m0, c, d


def cell_table(left, right):
    """Cells as a list of 8-tuples (a, b, c, d of the left channel, then of the right).

    A list of tuples is the fastest plain-Python layout to index once per wheel pair.

    Parameters
    ----------
    left, right : tuple of numpy.ndarray
        ``hermite_cells`` of each channel.

    Returns
    -------
    list of tuple of float
    """
    cols = np.column_stack(list(left) + list(right))
    return [tuple(row) for row in cols.tolist()]
