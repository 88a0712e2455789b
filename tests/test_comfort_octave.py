"""1/3-octave band method: band definitions, band r.m.s. of sines, Parseval, and agreement of
a_w = √Σ(W_i a_i)² with the time-domain weighting on broadband random signals (within 2 %)."""
import math

import numpy as np
import pytest

from stretcher_fmi import comfort as c
from stretcher_fmi.comfort import octave as o
from stretcher_fmi.errors import InputError

PREFERRED = [0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25,
             31.5, 40, 50, 63, 80]


def test_band_definitions_iec61260_base10():
    x = o.band_numbers(0.5, 80.0)
    assert list(x) == list(range(-3, 20))
    assert list(o.nominal_centres(x)) == PREFERRED
    fc = o.exact_centres(x)
    assert fc[x.tolist().index(0)] == 1.0
    assert np.allclose(fc[1:] / fc[:-1], 10 ** 0.1)
    lo, hi = o.band_edges(x)
    assert np.allclose(hi / lo, 10 ** 0.1) and np.allclose(np.sqrt(lo * hi), fc)
    assert np.allclose(hi[:-1], lo[1:])  # contiguous bands
    # FFT resolution must fit in the 0.5 Hz band: T ≥ 1 / (f_c (10^0.05 − 10^−0.05))
    assert o.min_duration(0.5) == pytest.approx(
        1 / (10 ** -0.3 * (10 ** 0.05 - 10 ** -0.05)))


def random_band_limited(fs, duration, f_lo, f_hi, seed, slope=0.0):
    """Gaussian noise with |X(f)| ∝ f^slope between f_lo and f_hi (random phases)."""
    n = int(duration * fs)
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1 / fs)
    amp = np.where((f >= f_lo) & (f <= f_hi), np.maximum(f, 1e-9) ** slope, 0.0)
    spec = amp * np.exp(2j * math.pi * rng.random(f.size)) * rng.rayleigh(1.0, f.size)
    return np.fft.irfft(spec, n)


@pytest.mark.parametrize("method, window, whole, rel", [
    ("fft", None, True, 1e-6),      # a whole number of cycles, no detrend: exact
    ("fft", "hann", False, 2e-3),   # any frequency, Hann window
    ("filter", None, True, 0.01),   # Butterworth bank: gain 1 at the band centre
])
@pytest.mark.parametrize("fc_nominal", [0.8, 4.0, 16.0, 63.0])
def test_sine_at_band_centre(method, window, whole, rel, fc_nominal):
    fs, duration, a = 1000.0, 60.0, 0.7
    x_band = PREFERRED.index(fc_nominal) - 3
    f = 10 ** (x_band / 10)
    if whole:
        f = round(f * duration) / duration
    t = np.arange(int(duration * fs)) / fs
    res = o.third_octave(a * np.sin(2 * math.pi * f * t), fs, method=method, window=window,
                         detrend=not whole)
    i = list(res.band).index(x_band)
    assert res.rms[i] == pytest.approx(a / math.sqrt(2), rel=rel)
    others = np.delete(res.rms, i)
    assert np.sqrt(np.sum(others ** 2)) < (0.2 if method == "filter" else 0.01) * a


def test_fft_bands_obey_parseval():
    fs = 500.0
    x = random_band_limited(fs, 120.0, 0.46, 88.0, seed=1)
    res = o.third_octave(x, fs, detrend=False)
    assert np.sum(res.rms ** 2) == pytest.approx(np.mean(x ** 2), rel=1e-3)


@pytest.mark.parametrize("slope", [0.0, -1.0])
@pytest.mark.parametrize("fs, tmethod", [(1000.0, "sos"), (1000.0, "fft"), (200.0, "sos")])
@pytest.mark.parametrize("name", ["Wk", "Wd", "Wj", "Wc"])
def test_band_method_agrees_with_time_domain(name, fs, tmethod, slope):
    x = random_band_limited(fs, 120.0, 0.5, min(80.0, 0.4 * fs), seed=7, slope=slope)
    band = o.weighted_rms_bands(x, fs, name)
    if tmethod == "sos":  # the signal is periodic: filter it twice, keep the steady state
        time_domain = c.rms(c.apply_weighting(np.tile(x, 2), fs, name, "sos")[x.size:])
    else:
        time_domain = c.weighted_rms(x, fs, name, method="fft")
    assert band == pytest.approx(time_domain, rel=0.02)


def test_filter_bank_band_method_agrees_with_time_domain():
    fs = 500.0
    x = random_band_limited(fs, 120.0, 0.5, 80.0, seed=11)
    band = o.weighted_rms_bands(x, fs, "Wk", method="filter")
    assert band == pytest.approx(c.weighted_rms(x, fs, "Wk"), rel=0.03)


def test_band_factors_at_nominal_centres_are_the_table_values():
    # ISO 2631-1 Table 3, Wk at 1, 4, 8 Hz: 0.482, 0.967, 1.036; Wd at 1, 4 Hz: 1.011, 0.512
    x = np.array([0, 6, 9])
    assert np.allclose(o.band_factors("Wk", x, nominal=True), [0.482, 0.967, 1.036], atol=6e-4)
    assert np.allclose(o.band_factors("Wd", x[:2], nominal=True), [1.011, 0.512], atol=6e-4)


def test_bands_above_nyquist_are_dropped_and_bad_input():
    res = o.third_octave(np.random.default_rng(0).standard_normal(4000), 100.0)
    assert res.centre_hz[-1] == 40.0  # the 50 Hz band reaches 56 Hz > 50 Hz
    with pytest.raises(InputError, match="too low"):
        o.third_octave(np.ones(100), 0.8)
    with pytest.raises(InputError, match="method"):
        o.third_octave(np.ones(100), 100.0, method="wavelet")
    with pytest.raises(InputError, match="NaN"):
        o.third_octave(np.array([0.0, np.nan, 1.0, 2.0]), 100.0)
