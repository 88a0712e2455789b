"""Auto- and cross-spectral densities of a short drive record, for transmissibility and PSD
figures (not an FMU module: numpy and scipy).

``cross_spectra``: Welch with periodic Hann segments at 75 % overlap, the record (its mean
removed) zero-padded by segment − hop at both ends and to a whole number of hops. At that
overlap the squared Hann windows of the segments sum to a constant, so with the padding
every sample of the record weighs alike, and scaled by K·hop/N (K segments, N samples) the
PSD integrates to the record's variance exactly (Parseval). Plain Welch weighs the first and
last half-segment less: on a 10 s road drive whose first second is the road's fade-in it
read the floor's mean square 12 % high (20 s: 7 %).

From these, the H1 transmissibility of an output y to an input x is |G_xy| / G_xx and the
coherence γ² = |G_xy|² / (G_xx·G_yy) (γ² = 1: y is linear in x alone; the deck, driven by
four floor points and the vehicle's pitch and roll, has γ² < 1 against the floor under its
centre where those differ).
"""
from __future__ import annotations

import numpy as np

OVERLAP = 0.75  # the Hann² windows at this overlap sum to a constant


def fast_length(n: int) -> int:
    """The smallest length ≥ n with no prime factor above 5: an FFT of it is fast (pocketfft
    takes a length with a large prime factor by Bluestein's algorithm, ten times slower)."""
    best, p5 = 2 * n, 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            p = p35
            while p < n:
                p *= 2
            best = min(best, p)
            p35 *= 3
        p5 *= 5
    return best


def cross_spectra(records, fs: float, segment_s: float):
    """(f, S) with S[i][j] the one-sided cross-spectral density of records i and j
    (scipy's convention: conj(X_i)·X_j; S[i][i] real, the PSD), segments of `segment_s`
    (frequency resolution 1/segment_s; the whole record when it is shorter)."""
    from scipy.signal import csd
    x = [np.asarray(r, float) - np.mean(r) for r in records]
    n = len(x[0])
    nper = max(4, min(n, int(round(segment_s * fs))))
    hop = max(1, int(round(nper * (1.0 - OVERLAP))))
    pad = nper - hop
    total = n + 2 * pad
    total += (-(total - nper)) % hop          # a whole number of hops
    padded = [np.concatenate([np.zeros(pad), r, np.zeros(total - n - pad)]) for r in x]
    k = (total - nper) // hop + 1
    scale = k * hop / n
    kw = {"fs": fs, "window": "hann", "nperseg": nper, "noverlap": nper - hop,
          "detrend": False}
    S = [[None] * len(x) for _ in x]
    for i, a in enumerate(padded):
        for j in range(i, len(x)):
            f, s = csd(a, padded[j], **kw)
            S[i][j] = s * scale
            S[j][i] = np.conj(S[i][j])
        S[i][i] = S[i][i].real
    return f, S
