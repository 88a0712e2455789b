"""Frequency weightings of ISO 2631-1:1997 / ISO 8041: exact analog response, digital SOS, FFT.

Analog form (ISO 2631-1:1997 Annex A; ISO 8041 uses the same parameters), s = j·2πf:

    H(s) = K · Hh(s) · Hl(s) · Ht(s) · Hs(s)
    Hh = s² / (s² + ω1 s/Q1 + ω1²)                  high-pass band limit, Q1 = 1/√2
    Hl = ω2² / (s² + ω2 s/Q2 + ω2²)                 low-pass band limit,  Q2 = 1/√2
    Ht = (1 + s/ω3) / (1 + s/(Q4 ω4) + (s/ω4)²)     acceleration-velocity transition
    Hs = (s² + ω5 s/Q5 + ω5²) / (s² + ω6 s/Q6 + ω6²) upward step (= (ω5/ω6)²·(1+…)/(1+…))

A parameter of ∞ drops its factor (f3 = ∞ leaves Ht = 1/(…); f4 = ∞ drops Ht; f5 = ∞ drops Hs).
Parameters (docs/design.md §6; ISO 2631-1 Annex A for Wk, Wd, Wf, Wc, We, Wj; Wb as ISO 8041 gives
it, from ISO 2631-4:2001 Table A.1 / BS 6841, with the exact Q1 = Q2 = 1/√2). Where each is
applied (ISO 2631-1:1997 Tables 1 and 2):

    Wk  vertical: seat surface, standing, recumbent except the head; feet of a seated person
    Wd  horizontal: seat surface, standing, recumbent; seat-back y and z
    Wf  motion sickness, vertical (clause 9)
    Wc  seat-back x
    We  rotational, seat surface
    Wj  vertical under the head of a recumbent person
    Wb  vertical, rail passengers (ISO 2631-4 / BS 6841; not part of ISO 2631-1:1997)

The magnitudes agree with the tabulated factors of ISO 2631-1 Tables 3 and 4, which are computed
at the nominal 1/3-octave frequencies (tests/test_comfort_weighting.py holds the tables).

Digital form (`digital_sos`, any sample rate): cascaded second-order sections.
- Hh: bilinear transform prewarped at f1 (keeps the exact double zero at DC).
- the other factors: matched poles (z = exp(s·T)) with a numerator fitted by least squares to
  the analog magnitude; then every free coefficient is refined by Levenberg-Marquardt on the
  log-magnitude error of the whole cascade over f1/4 … min(0.9·fs/2, 4·f2), with zeros and poles
  reflected into the unit circle (minimum phase, always stable). The refinement runs only when
  the better of the closed forms (matched, or all-bilinear prewarped per factor, which wins at
  high rates) is off by more than 0.002 dB; designs are cached per (weighting, fs).
Measured maximum magnitude error against the analog response, every weighting (asserted by
tests/test_comfort_weighting.py; Wf over 0.02-4 Hz):
    fs = 100 Hz: ≤ 0.005 dB from 0.5 Hz to 45 Hz (0.9 × Nyquist; nothing exists above 50 Hz;
                 measured worst 0.0027 dB, Wj)
    fs = 10 kHz: ≤ 0.0001 dB from 0.1 Hz to 400 Hz (measured worst 2e-5 dB)
ISO 8041 allows ±1 dB from 0.63 Hz to 63 Hz. Phase: the analog phase plus a pure delay of
about one sample (residual ≤ 5° at fs = 100 Hz up to 40 Hz, < 0.1° at 1 kHz); a delay changes
no r.m.s., VDV, MTVV or crest factor.

`apply_weighting(..., method="fft")`, the default, multiplies the FFT of the record by the
exact analog H(j2πf): the analog filter's steady-state response to the record repeated
periodically — zero weighting error and no switch-on transient (a sine with a whole number of
cycles gives exactly A·|W|/√2 and crest factor √2). Where the record's end does not join its
start, the join acts like a short transient, about as large as the causal filter's start-up;
`detrend=True` removes a linear trend first (for drifting sensors; it costs a little on
periodic records). `method="sos"` filters causally, as an instrument does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InputError
from . import digital as _digital

INF = math.inf
_Q_BUTTER = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class Weighting:
    """Parameters of one ISO 2631-1 / ISO 8041 frequency weighting (frequencies in Hz).

    Parameters
    ----------
    name : str
        "Wk", "Wd", ...
    f1, f2 : float
        High- and low-pass band limits (Hz).
    f3, f4, q4 : float
        Acceleration-velocity transition Ht: zero f3 (Hz), pole f4 (Hz) and its Q; ∞ drops
        the factor (module docstring).
    f5, q5, f6, q6 : float
        Upward step Hs (Hz, Q); f5 = ∞ drops it.
    k : float, optional
        Gain (default 1).
    q1, q2 : float, optional
        Q of the band limits (default Butterworth 1/√2).
    use : str, optional
        What the weighting is for.
    """

    name: str
    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    k: float = 1.0
    q1: float = _Q_BUTTER
    q2: float = _Q_BUTTER
    use: str = ""

    def sections(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Analog factors as (kind, b, a): s-polynomials (rad/s), highest power first.

        Returns
        -------
        list of tuple
            (kind, b, a) per factor.
        """
        w = 2.0 * math.pi
        w1, w2 = w * self.f1, w * self.f2
        out = [("hh", np.array([1.0, 0.0, 0.0]), np.array([1.0, w1 / self.q1, w1 * w1])),
               ("hl", np.array([0.0, 0.0, w2 * w2]), np.array([1.0, w2 / self.q2, w2 * w2]))]
        if math.isfinite(self.f4):
            w4 = w * self.f4
            num1 = w4 * w4 / (w * self.f3) if math.isfinite(self.f3) else 0.0
            out.append(("ht", np.array([0.0, num1, w4 * w4]),
                        np.array([1.0, w4 / self.q4, w4 * w4])))
        if math.isfinite(self.f5):
            w5, w6 = w * self.f5, w * self.f6
            out.append(("hs", np.array([1.0, w5 / self.q5, w5 * w5]),
                        np.array([1.0, w6 / self.q6, w6 * w6])))
        return out


WEIGHTINGS: dict[str, Weighting] = {
    "Wk": Weighting("Wk", 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0,
                    use="vertical (seat, standing, recumbent except head; seated feet)"),
    "Wd": Weighting("Wd", 0.4, 100.0, 2.0, 2.0, 0.63, INF, 1.0, INF, 1.0, 1.0,
                    use="horizontal (seat, standing, recumbent); seat-back y, z"),
    "Wf": Weighting("Wf", 0.08, 0.63, INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, 1.0,
                    use="motion sickness, vertical"),
    "Wc": Weighting("Wc", 0.4, 100.0, 8.0, 8.0, 0.63, INF, 1.0, INF, 1.0, 1.0,
                    use="seat-back x"),
    "We": Weighting("We", 0.4, 100.0, 1.0, 1.0, 0.63, INF, 1.0, INF, 1.0, 1.0,
                    use="rotational, seat surface"),
    "Wj": Weighting("Wj", 0.4, 100.0, INF, INF, 1.0, 3.75, 0.91, 5.32, 0.91, 1.0,
                    use="vertical under the head, recumbent"),
    "Wb": Weighting("Wb", 0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, 1.024,
                    use="vertical, rail passengers (ISO 2631-4, BS 6841)"),
}


def get_weighting(weighting: str | Weighting) -> Weighting:
    """The `Weighting` for a name such as "Wk", "wk" or "k" (InputError if unknown).

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.

    Returns
    -------
    Weighting

    Raises
    ------
    InputError
        For an unknown name.
    """
    if isinstance(weighting, Weighting):
        return weighting
    key = str(weighting).strip()
    if len(key) == 1:
        key = "W" + key
    for name, w in WEIGHTINGS.items():
        if name.lower() == key.lower():
            return w
    raise InputError(f"unknown frequency weighting {weighting!r} "
                     f"(known: {', '.join(WEIGHTINGS)})")


def analog_response(weighting: str | Weighting, f) -> np.ndarray:
    """Complex H(j2πf) of the analog weighting at frequencies f (Hz); exact, H(0) = 0.

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    f : array_like
        Frequencies (Hz).

    Returns
    -------
    numpy.ndarray of complex
    """
    w = get_weighting(weighting)
    s = 2j * math.pi * np.asarray(f, dtype=float)
    h = np.full(s.shape, w.k, dtype=complex)
    for _, b, a in w.sections():
        h *= np.polyval(b, s) / np.polyval(a, s)
    return h


def magnitude(weighting: str | Weighting, f) -> np.ndarray:
    """|H(j2πf)| of the analog weighting (the factor tabulated in ISO 2631-1 Tables 3, 4).

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    f : array_like
        Frequencies (Hz).

    Returns
    -------
    numpy.ndarray
    """
    return np.abs(analog_response(weighting, f))


def fit_band(weighting: str | Weighting, fs: float) -> tuple[float, float]:
    """Frequency range (Hz) over which `digital_sos` is fitted and its error is stated.

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    fs : float
        Sample rate (Hz).

    Returns
    -------
    tuple of float
        (f_lo, f_hi) (Hz).
    """
    w = get_weighting(weighting)
    return w.f1 / 4.0, min(0.9 * fs / 2.0, 4.0 * w.f2)


@lru_cache(maxsize=64)
def _sos_cached(w: Weighting, fs: float) -> np.ndarray:
    lo, hi = fit_band(w, fs)
    grid = np.geomspace(lo, hi, 240)
    target = np.log(magnitude(w, grid))
    sos = _digital.design(w.sections(), w.k, fs, grid, target)
    sos.setflags(write=False)
    return sos


def digital_sos(weighting: str | Weighting, fs: float) -> np.ndarray:
    """Second-order sections (n × 6, scipy layout) of the weighting at sample rate fs (Hz).

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    fs : float
        Sample rate (Hz).

    Returns
    -------
    numpy.ndarray, shape (n, 6)
    """
    return np.array(_sos_cached(get_weighting(weighting), _check_fs(fs)))


def digital_response(weighting: str | Weighting, fs: float, f) -> np.ndarray:
    """Complex response of `digital_sos` at frequencies f (Hz).

    Parameters
    ----------
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    fs : float
        Sample rate (Hz).
    f : array_like
        Frequencies (Hz).

    Returns
    -------
    numpy.ndarray of complex
    """
    sos = digital_sos(weighting, fs)
    z = np.exp(-2j * math.pi * np.asarray(f, dtype=float) / fs)
    h = np.ones(z.shape, dtype=complex)
    for b0, b1, b2, a0, a1, a2 in sos:
        h *= (b0 + b1 * z + b2 * z * z) / (a0 + a1 * z + a2 * z * z)
    return h


def apply_weighting(x, fs: float, weighting: str | Weighting, method: str = "fft",
                    detrend: bool = False) -> np.ndarray:
    """Frequency-weighted copy of signal x sampled at fs (Hz).

    method="fft" (default): the exact analog response applied to the FFT of the record (after
    removing its linear trend if `detrend`) — no digital error and no start-up transient, the
    record being taken as one period of a steady signal.
    method="sos": causal IIR (`digital_sos`), as an instrument would filter; started in the
    steady state of a constant input equal to x[0] so that a sensor offset does not ring the
    0.4 Hz high-pass, but a signal that starts abruptly still rings it for a few seconds
    (a sine switched on at t = 0 shows a crest factor near 1.5 instead of √2).

    Parameters
    ----------
    x : array_like
        Signal.
    fs : float
        Sample rate (Hz).
    weighting : str or Weighting
        Weighting name ("Wk", "wk", "k", ...) or object.
    method : {"fft", "sos"}, optional
        As above (default "fft").
    detrend : bool, optional
        Remove the linear trend first (method "fft"; default False).

    Returns
    -------
    numpy.ndarray
        The weighted signal, same length.
    """
    x = np.asarray(x, dtype=float)
    fs = _check_fs(fs)
    if x.ndim != 1 or x.size < 2:
        raise InputError("a signal to weight needs at least 2 samples in one dimension")
    if method == "sos":
        from scipy.signal import sosfilt, sosfilt_zi
        sos = digital_sos(weighting, fs)
        y, _ = sosfilt(sos, x, zi=sosfilt_zi(sos) * x[0])
        return y
    if method == "fft":
        if detrend:
            from scipy.signal import detrend as _detrend
            x = _detrend(x, type="linear")
        n = x.size
        spec = np.fft.rfft(x) * analog_response(weighting, np.fft.rfftfreq(n, 1.0 / fs))
        return np.fft.irfft(spec, n)
    raise InputError(f"unknown weighting method {method!r} (use 'sos' or 'fft')")


def _check_fs(fs) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise InputError(f"sample rate must be a number, got {fs!r}") from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise InputError(f"sample rate must be positive and finite, got {fs!r}")
    return fs
