"""Vibration magnitudes of a frequency-weighted acceleration, per ISO 2631-1:1997.

All functions take a weighted acceleration a_w(t) (m/s²) sampled at fs (Hz) as a numpy array;
`stretcher_fmi.comfort.weighting.apply_weighting` makes one. Clause references are to
ISO 2631-1:1997.

- `rms`: weighted r.m.s. a_w = [1/T ∫ a_w² dt]^½ (6.1, basic evaluation method).
- `crest_factor`: max|a_w| / a_w (6.2.1); the basic method is normally sufficient up to 9.
- `running_rms`: linear a_w(t0) = [1/τ ∫_{t0−τ}^{t0} a_w² dt]^½ or exponential
  a_w(t0) = [1/τ ∫_{−∞}^{t0} a_w² e^{(t−t0)/τ} dt]^½, τ = 1 s recommended (6.3.1); the signal
  is taken as zero before its start. `mtvv` = max over t0 (6.3.1).
- `vdv`: fourth-power vibration dose value [∫ a_w⁴ dt]^¼, m/s^1.75 (6.3.2).
- `msdv`: motion sickness dose value [∫ a_w² dt]^½, m/s^1.5, normally with Wf (clause 9,
  motion sickness).
- `adequacy`: the ratios of 6.3.3 beyond which the additional methods should be used,
  MTVV/a_w > 1.5 and VDV/(a_w·T^¼) > 1.75, with the crest factor > 9 of 6.2.1.
- `total_value`: a_v = [Σ k_j² a_wj²]^½ (6.5); the comfort axis factors k of each posture
  are in `stretcher_fmi.comfort.evaluate.POSTURES` (8.2).
- `comfort_reactions`: the overlapping ranges of Annex C (C.2.3, public transport), taken as
  half-open intervals [lower, upper): 0.5 m/s² is both "a little" and "fairly uncomfortable".
- `level_db`: L = 20·lg(a / a0) with a0 = 10⁻⁶ m/s² (reference value of ISO 1683).
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..errors import InputError

# ISO 2631-1:1997 Annex C (C.2.3): approximate reactions, m/s² (overlapping on purpose).
COMFORT_RANGES: tuple[tuple[float, float, str], ...] = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)
CREST_FACTOR_LIMIT = 9.0     # 6.2.1
MTVV_RATIO_LIMIT = 1.5       # 6.3.3
VDV_RATIO_LIMIT = 1.75       # 6.3.3
LEVEL_REFERENCE = 1e-6       # m/s², ISO 1683


def _signal(aw) -> np.ndarray:
    a = np.asarray(aw, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise InputError("a weighted acceleration must be a non-empty 1-D array")
    if not np.all(np.isfinite(a)):
        raise InputError("a weighted acceleration contains NaN or infinite values")
    return a


def rms(aw) -> float:
    """r.m.s. value [1/T ∫ a² dt]^½ (ISO 2631-1 6.1, eq. for a_w).

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).

    Returns
    -------
    float
        (m/s²).
    """
    a = _signal(aw)
    return float(math.sqrt(np.mean(a * a)))


def crest_factor(aw) -> float:
    """Peak / r.m.s. (6.2.1); 0 for an all-zero signal.

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).

    Returns
    -------
    float
        Dimensionless.
    """
    a = _signal(aw)
    r = rms(a)
    return float(np.max(np.abs(a)) / r) if r > 0.0 else 0.0


def running_rms(aw, fs: float, tau: float = 1.0, method: str = "linear") -> np.ndarray:
    """Running r.m.s. a_w(t0) at every sample (6.3.1), zero signal before t = 0.

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).
    tau : float, optional
        Integration time τ of the running r.m.s. (s, default 1).
    method : str, optional
        "linear" (default: rectangular window of length τ) or "exponential" (exponential
        running average, 6.3.1).

    Returns
    -------
    numpy.ndarray
        a_w(t0) per sample (m/s²).
    """
    a = _signal(aw)
    fs, tau = float(fs), float(tau)
    if not (fs > 0 and tau > 0):
        raise InputError(f"running r.m.s. needs fs > 0 and tau > 0, got fs={fs}, tau={tau}")
    sq = a * a
    if method == "linear":
        n = max(1, int(round(tau * fs)))
        c = np.concatenate([[0.0], np.cumsum(sq)])
        idx = np.arange(1, a.size + 1)
        window = c[idx] - c[np.maximum(idx - n, 0)]
        return np.sqrt(np.maximum(window, 0.0) / n)
    if method == "exponential":
        from scipy.signal import lfilter
        alpha = math.exp(-1.0 / (tau * fs))
        # exact for a constant a²; the integral of 6.3.1 with rectangle steps of 1/fs
        return np.sqrt(lfilter([1.0 - alpha], [1.0, -alpha], sq))
    raise InputError(f"unknown running r.m.s. method {method!r} (linear or exponential)")


def mtvv(aw, fs: float, tau: float = 1.0, method: str = "linear") -> float:
    """Maximum transient vibration value: max of the running r.m.s. (6.3.1).

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).
    tau : float, optional
        Integration time τ of the running r.m.s. (s, default 1).
    method : str, optional
        As in ``running_rms``.

    Returns
    -------
    float
        MTVV (m/s²).
    """
    return float(np.max(running_rms(aw, fs, tau, method)))


def vdv(aw, fs: float) -> float:
    """Vibration dose value [∫ a⁴ dt]^¼, m/s^1.75 (6.3.2).

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).

    Returns
    -------
    float
        VDV (m/s^1.75).
    """
    a = _signal(aw)
    return float((np.sum(a ** 4) / float(fs)) ** 0.25)


def msdv(aw, fs: float) -> float:
    """Motion sickness dose value [∫ a² dt]^½, m/s^1.5 (clause 9; use with Wf).

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).

    Returns
    -------
    float
        MSDV (m/s^1.5).
    """
    a = _signal(aw)
    return float(math.sqrt(np.sum(a * a) / float(fs)))


def adequacy(aw, fs: float, tau: float = 1.0) -> dict:
    """Whether the basic r.m.s. method suffices (6.2.1, 6.3.3): ratios and flags.

    Parameters
    ----------
    aw : array_like
        Weighted acceleration samples (m/s²).
    fs : float
        Sample rate (Hz).
    tau : float, optional
        Integration time τ of the running r.m.s. (s, default 1).

    Returns
    -------
    dict
        ``crest_factor``, ``mtvv_ratio`` (MTVV/a_w), ``vdv_ratio`` (VDV/(a_w·T^¼)), the flags
        ``crest_factor_above_9``, ``mtvv_ratio_above_1_5``, ``vdv_ratio_above_1_75`` and
        ``basic_method_adequate`` (none of them set).
    """
    a = _signal(aw)
    duration = a.size / float(fs)
    a_w = rms(a)
    cf = crest_factor(a)
    if a_w > 0.0:
        mtvv_ratio = mtvv(a, fs, tau) / a_w
        vdv_ratio = vdv(a, fs) / (a_w * duration ** 0.25)
    else:
        mtvv_ratio = vdv_ratio = 0.0
    flags = {
        "crest_factor_above_9": cf > CREST_FACTOR_LIMIT,
        "mtvv_ratio_above_1_5": mtvv_ratio > MTVV_RATIO_LIMIT,
        "vdv_ratio_above_1_75": vdv_ratio > VDV_RATIO_LIMIT,
    }
    return {"crest_factor": cf, "mtvv_ratio": mtvv_ratio, "vdv_ratio": vdv_ratio,
            **flags, "basic_method_adequate": not any(flags.values())}


def total_value(values: Mapping[str, float], factors: Mapping[str, float]) -> float:
    """a_v = [Σ (k_j a_wj)²]^½ over the keys of `values` (6.5); missing k → InputError.

    Parameters
    ----------
    values : mapping
        Key -> a_wj (m/s²).
    factors : mapping
        Key -> multiplying factor k_j.

    Returns
    -------
    float
        a_v (m/s²).

    Raises
    ------
    InputError
        For a key without a factor.
    """
    total = 0.0
    for key, a in values.items():
        if key not in factors:
            raise InputError(f"no axis factor k for {key!r} (known: {', '.join(factors)})")
        total += (float(factors[key]) * float(a)) ** 2
    return math.sqrt(total)


def comfort_reactions(a: float) -> tuple[str, ...]:
    """Annex C reaction(s) for a weighted r.m.s. or total value a (m/s²); may be two.

    Parameters
    ----------
    a : float
        Weighted r.m.s. or total value (m/s²).

    Returns
    -------
    tuple of str
    """
    a = float(a)
    if not math.isfinite(a) or a < 0.0:
        raise InputError(f"comfort reaction needs a finite value ≥ 0, got {a!r}")
    return tuple(label for lo, hi, label in COMFORT_RANGES if lo <= a < hi)


def comfort_label(a: float) -> str:
    """The Annex C reaction(s) joined by " / " (e.g. "a little uncomfortable / fairly …").

    Parameters
    ----------
    a : float
        Weighted r.m.s. or total value (m/s²).

    Returns
    -------
    str
    """
    return " / ".join(comfort_reactions(a))


def level_db(a: float, reference: float = LEVEL_REFERENCE) -> float:
    """Level 20·lg(a / 10⁻⁶ m/s²) in dB; −inf for a = 0.

    Parameters
    ----------
    a : float
        Acceleration (m/s²).
    reference : float, optional
        Reference (default 10⁻⁶ m/s²).

    Returns
    -------
    float
        Level (dB).
    """
    a = float(a)
    if a < 0.0 or not math.isfinite(a):
        raise InputError(f"level needs a finite value ≥ 0, got {a!r}")
    return 20.0 * math.log10(a / reference) if a > 0.0 else -math.inf
