"""1/3-octave band method: band r.m.s. and a_w = [Σ (W_i·a_i)²]^½.

ISO 2631-1:1997 allows the weighted r.m.s. to be formed from 1/3-octave band r.m.s. values a_i
and the band weighting factors W_i (6.4, with the factors of Tables 3 and 4); GB/T 4970-1996,
QC/T 677-2001 and GB/T 18368-2001 evaluate ride comfort this way, "with two weightings" (the
frequency weighting W_i and then the axis factor k), as the thesis reports. We have no copy of
the three Chinese standards: their band range (0.5 or 1 Hz to 80 Hz) and any departure from
ISO 2631-1 could not be confirmed, so both lower limits are offered (`f_low`).

Bands (IEC 61260-1, base 10): centre f_c = 10^(x/10) Hz for band number x (x = 0 at 1 Hz,
x = −3 … 19 for 0.5 … 80 Hz), edges f_c·10^(±1/20). Reported centres are the nominal
preferred values (0.5, 0.63, 0.8, 1, 1.25 …); computations use the exact ones.

Band r.m.s., method="fft" (default): the one-sided periodogram of the linearly detrended record
is integrated exactly over each band, a bin counting in proportion to its overlap with the band
(Parseval: the bands of a signal inside 0.45-89 Hz add up to its mean square, for any signal,
shocks included). The rectangular window leaks a pure tone that does not fit the record a whole
number of times into the neighbouring bands (−1.5 % in the 0.8 Hz band for 60 s);
window="hann" (normalised by the window's mean square) avoids that for tonal stationary
signals, but weights the middle of the record more than its ends. method="filter": a bank of
3rd-order Butterworth band-pass SOS filters (IEC 61260 class-1 shape) run twice over the record
(its periodic extension, the same view as the FFT) so that the seconds-long start-up of the
lowest bands does not bias them; r.m.s. of the second pass. Bands whose upper edge lies above
fs/2 are left out.

Band factor W_i: the exact analog |W(f_c)| at the exact centre (`band_factors`); the
tabulated ISO factors are the same function at the nominal centre (differences ≤ 0.12 dB in
0.5-80 Hz; `nominal=True` uses the nominal centre).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .weighting import magnitude

_MANTISSAS = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
HALF_BAND = 10.0 ** (1.0 / 20.0)


def band_numbers(f_low: float = 0.5, f_high: float = 80.0) -> np.ndarray:
    """Band numbers x (f_c = 10^(x/10) Hz) whose nominal centres lie in [f_low, f_high].

    Parameters
    ----------
    f_low, f_high : float, optional
        Range (Hz, default 0.5 to 80).

    Returns
    -------
    numpy.ndarray
    """
    lo = int(round(10.0 * math.log10(f_low)))
    hi = int(round(10.0 * math.log10(f_high)))
    if hi < lo:
        raise InputError(f"1/3-octave range {f_low:g}-{f_high:g} Hz is empty")
    return np.arange(lo, hi + 1)


def exact_centres(x) -> np.ndarray:
    """Exact base-10 centre frequencies 10^(x/10) Hz.

    Parameters
    ----------
    x : array_like
        Band numbers (f_c = 10^(x/10) Hz).

    Returns
    -------
    numpy.ndarray
        (Hz).
    """
    return 10.0 ** (np.asarray(x, dtype=float) / 10.0)


def nominal_centres(x) -> np.ndarray:
    """Nominal (preferred-number) centre frequencies for band numbers x.

    Parameters
    ----------
    x : array_like
        Band numbers (f_c = 10^(x/10) Hz).

    Returns
    -------
    numpy.ndarray
        (Hz).
    """
    x = np.asarray(x, dtype=int)
    decade, idx = np.divmod(x, 10)
    return np.array([round(_MANTISSAS[i] * 10.0 ** d, 10) for d, i in zip(decade, idx)])


def band_edges(x) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper band edges f_c·10^(∓1/20).

    Parameters
    ----------
    x : array_like
        Band numbers (f_c = 10^(x/10) Hz).

    Returns
    -------
    tuple of numpy.ndarray
        (lower, upper) (Hz).
    """
    fc = exact_centres(x)
    return fc / HALF_BAND, fc * HALF_BAND


def min_duration(f_low: float = 0.5) -> float:
    """Shortest record (s) whose FFT resolution 1/T still fits inside the band at f_low.

    Parameters
    ----------
    f_low : float, optional
        Lowest band centre (Hz, default 0.5).

    Returns
    -------
    float
        (s).
    """
    lo, hi = band_edges(band_numbers(f_low, f_low))
    return float(1.0 / (hi[0] - lo[0]))


def resolved(x, duration: float) -> np.ndarray:
    """Bands x that a record of `duration` s resolves: their width holds one FFT bin 1/T
    (a narrower band gets a share of one bin's power, not its own content).

    Parameters
    ----------
    x : array_like
        Band numbers (f_c = 10^(x/10) Hz).
    duration : float
        Record length (s).

    Returns
    -------
    numpy.ndarray of bool
    """
    lo, hi = band_edges(x)
    return (hi - lo) * duration >= 1.0 - 1e-9


@dataclass(frozen=True)
class ThirdOctave:
    """1/3-octave band r.m.s. values (m/s²) of one signal.

    Attributes
    ----------
    band : numpy.ndarray
        Band numbers x.
    centre_hz, exact_hz : numpy.ndarray
        Nominal and exact centres (Hz).
    rms : numpy.ndarray
        Band r.m.s. (m/s²).
    """

    band: np.ndarray      # band numbers x
    centre_hz: np.ndarray  # nominal centres
    exact_hz: np.ndarray   # exact centres
    rms: np.ndarray        # band r.m.s.

    def weighted(self, weighting, nominal: bool = False) -> np.ndarray:
        """W_i·a_i for a weighting name.

        Parameters
        ----------
        weighting : str or Weighting
            Weighting name ("Wk", "wk", "k", ...) or object.
        nominal : bool, optional
            Factors at the nominal instead of the exact centres (default False).

        Returns
        -------
        numpy.ndarray
            (m/s²) per band.
        """
        return band_factors(weighting, self.band, nominal) * self.rms

    def aw(self, weighting, nominal: bool = False) -> float:
        """a_w = [Σ (W_i a_i)²]^½ (ISO 2631-1 6.4, band method).

        Parameters
        ----------
        weighting : str or Weighting
            Weighting name ("Wk", "wk", "k", ...) or object.
        nominal : bool, optional
            As in ``weighted``.

        Returns
        -------
        float
            a_w (m/s²).
        """
        return float(math.sqrt(np.sum(self.weighted(weighting, nominal) ** 2)))


def band_factors(weighting, x, nominal: bool = False) -> np.ndarray:
    """W_i = |W(f_c)| of the analog weighting at the exact (or nominal) centres of bands x.

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    x : array_like
        Band numbers (f_c = 10^(x/10) Hz).
    nominal : bool, optional
        At the nominal centres (default False: exact).

    Returns
    -------
    numpy.ndarray
    """
    f = nominal_centres(x) if nominal else exact_centres(x)
    return magnitude(weighting, f)


def third_octave(signal, fs: float, f_low: float = 0.5, f_high: float = 80.0,
                 method: str = "fft", detrend: bool = True,
                 window: str | None = None) -> ThirdOctave:
    """Band r.m.s. of `signal` (sampled at fs Hz) in the 1/3-octave bands f_low…f_high.

    method "fft" (window None or "hann") or "filter"; detrend removes the linear trend first.

    Parameters
    ----------
    signal : array_like
        Acceleration (m/s²).
    fs : float
        Sample rate (Hz).
    f_low, f_high : float, optional
        Range (Hz, default 0.5 to 80).
    method : {"fft", "filter"}, optional
        Default "fft".
    detrend : bool, optional
        Default True.
    window : {None, "hann"}, optional
        Of the FFT method (default None).

    Returns
    -------
    ThirdOctave
    """
    x = np.asarray(signal, dtype=float)
    fs = float(fs)
    if x.ndim != 1 or x.size < 4:
        raise InputError("1/3-octave analysis needs a 1-D signal of at least 4 samples")
    if not np.all(np.isfinite(x)):
        raise InputError("1/3-octave analysis: signal contains NaN or infinite values")
    bands = band_numbers(f_low, f_high)
    lo, hi = band_edges(bands)
    keep = hi < fs / 2.0
    bands, lo, hi = bands[keep], lo[keep], hi[keep]
    if bands.size == 0:
        raise InputError(f"sample rate {fs:g} Hz is too low for the 1/3-octave band at "
                         f"{f_low:g} Hz")
    if detrend:
        from scipy.signal import detrend as _detrend
        x = _detrend(x, type="linear")
    if method == "fft":
        if window not in (None, "hann"):
            raise InputError(f"unknown window {window!r} (use None or 'hann')")
        if window == "hann":
            w = np.hanning(x.size)
            x = x * w / math.sqrt(np.mean(w * w))
        ms = _fft_band_power(x, fs, lo, hi)
    elif method == "filter":
        ms = _filter_band_power(x, fs, lo, hi)
    else:
        raise InputError(f"unknown 1/3-octave method {method!r} (use 'fft' or 'filter')")
    return ThirdOctave(bands, nominal_centres(bands), exact_centres(bands), np.sqrt(ms))


def _fft_band_power(x: np.ndarray, fs: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    n = x.size
    spec = np.fft.rfft(x)
    p = np.abs(spec) ** 2 / (n * n)
    p[1:(n + 1) // 2] *= 2.0  # one-sided; DC (and Nyquist for even n) counted once
    df = fs / n
    # bin k covers [(k - 1/2) df, (k + 1/2) df]; cumulative power is linear inside a bin
    edges = (np.arange(p.size + 1) - 0.5) * df
    cum = np.concatenate([[0.0], np.cumsum(p)])
    return np.interp(hi, edges, cum) - np.interp(lo, edges, cum)


def _filter_band_power(x: np.ndarray, fs: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    from scipy.signal import butter, sosfilt

    out = np.empty(lo.size)
    twice = np.concatenate([x, x])
    for i, (f1, f2) in enumerate(zip(lo, hi)):
        sos = butter(3, [f1, f2], btype="bandpass", fs=fs, output="sos")
        y = sosfilt(sos, twice)[x.size:]
        out[i] = np.mean(y * y)
    return out


def weighted_rms_bands(signal, fs: float, weighting, f_low: float = 0.5,
                       f_high: float = 80.0, method: str = "fft") -> float:
    """a_w by the 1/3-octave band method for one signal.

    Parameters
    ----------
    signal : array_like
        Acceleration (m/s²).
    fs : float
        Sample rate (Hz).
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    f_low, f_high : float, optional
        Range (Hz, default 0.5 to 80).
    method : {"fft", "filter"}, optional
        As in ``third_octave``.

    Returns
    -------
    float
        a_w (m/s²).
    """
    return third_octave(signal, fs, f_low, f_high, method).aw(weighting)
