"""Ride comfort per ISO 2631-1:1997 (and the Chinese test standards that follow it).

The thesis evaluated its road tests per GB/T 4970-1996, QC/T 677-2001 and GB/T 18368-2001,
which (by its account) apply ISO 2631-1:1997 through the 1/3-octave band method with frequency
and axis weightings. We have no copy of those three standards: everything here follows
ISO 2631-1:1997, and each module says where a Chinese standard could not be confirmed.

Not an FMU module: it may use numpy and scipy. Pieces:
- `weighting`: Wk, Wd, Wf, Wc, We, Wj, Wb — exact analog H(s), digital SOS for any fs, FFT;
- `metrics`: a_w, running r.m.s., MTVV, VDV, MSDV, crest factor, adequacy flags, total value,
  Annex C comfort reaction, level in dB;
- `octave`: 1/3-octave band r.m.s. and the band method a_w = √Σ(W_i a_i)²;
- `evaluate`: recumbent and seated postures, isolation efficiency, shock figures;
- `spectra`: auto- and cross-spectral densities of a drive record (Parseval exact);
- `csvio`: validated CSV loading of measured signals.

For run summaries: ``weighted_rms(signal, fs, weighting)`` and
``summarize_channel(signal, fs, weighting)``.
"""
from .csvio import SignalTable, read_signal_csv
from .evaluate import (POSTURES, default_weighting, evaluate_posture, isolation_efficiency,
                       isolation_report, settling_time, shock_metrics, summarize_channel,
                       weighted_rms)
from .metrics import (adequacy, comfort_label, comfort_reactions, crest_factor, level_db,
                      msdv, mtvv, rms, running_rms, total_value, vdv)
from .octave import ThirdOctave, band_factors, third_octave, weighted_rms_bands
from .weighting import (WEIGHTINGS, Weighting, analog_response, apply_weighting,
                        digital_response, digital_sos, get_weighting, magnitude)

__all__ = [
    "SignalTable", "read_signal_csv", "POSTURES", "default_weighting", "evaluate_posture",
    "isolation_efficiency", "isolation_report", "settling_time", "shock_metrics",
    "summarize_channel", "weighted_rms", "adequacy", "comfort_label", "comfort_reactions",
    "crest_factor", "level_db", "msdv", "mtvv", "rms", "running_rms", "total_value", "vdv",
    "ThirdOctave", "band_factors", "third_octave", "weighted_rms_bands", "WEIGHTINGS",
    "Weighting", "analog_response", "apply_weighting", "digital_response", "digital_sos",
    "get_weighting", "magnitude",
]
