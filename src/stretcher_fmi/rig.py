"""Rig: a virtual shaker table with the Vehicle's mount ports (DESIGN.md section 2).

The table is rigid and infinitely stiff: every mount moves with the same prescribed motion
along one `axis` (0 x, 1 y, 2 z), the isolator forces (inputs, as on the Vehicle) are ignored.
Signal time τ = t − t_start; nothing moves for τ < 0. Displacement, velocity and acceleration
are exact derivatives of one another (by construction, not by numerical integration), so an
isolator sees a consistent base motion, and the displacement never drifts.

signal 0, sine:   x = −(A/ω²)·w(τ)·sin ωτ, so a = A·sin ωτ exactly once the fade-in
                  w (quintic smoothstep, C², over ramp_cycles periods) has reached 1.
signal 1, log sweep from f1 to f2 over `duration`: phase ψ = (ω1/β)(e^{βτ} − 1),
                  β = ln(f2/f1)/duration, x = −(A/ω(τ)²)·w(τ)·sin ψ with ω = ω1 e^{βτ};
                  v and a are its analytic derivatives, so a = A sin ψ up to terms of
                  relative size β/ω (the sweep rate), fading in over ramp_cycles periods of
                  f1 and out over ramp_cycles periods of f2; x = 0 after the sweep.
signal 2, random: Gaussian-like band-limited acceleration with the one-sided PSD G(f)
                  ((m/s²)²/Hz): flat between f1 and f2 with r.m.s. `rms`, or linearly
                  interpolated from `psd_file` (CSV rows freq,psd; header allowed; zero
                  outside the table). Harmonics on the grid Δf = 1/duration with amplitude
                  √(2 G Δf) and seeded random phases, so the record's r.m.s. is √(Σ G Δf)
                  (the flat level is set so this equals `rms` exactly); x, v, a and jerk come from one spectrum (X_x = −X_a/ω²,
                  X_v = X_a/(jω), X_j = jω X_a), sampled at 32 points per period of the highest
                  frequency, periodic with period `duration`, read by cubic Hermite
                  interpolation (each quantity with its own exact derivative). The displacement
                  is faded in as for the sine (over ramp_cycles periods of the lowest frequency)
                  and v, a follow by the product rule.
The mount layout parameters are accepted for interface compatibility with the Vehicle and
have no effect (rigid table).
"""
from __future__ import annotations

import csv
import math
from array import array

import numpy as np

from . import ports
from .component import Component, Param, Port
from .errors import ParameterError
from .layout import DEFAULT_MOUNTS

N = ports.N_MOUNTS
_MOTION = ports.mount_motion("mount", accel=True)
_FORCES = ports.mount_forces(style="vehicle")
_TWO_PI = 2.0 * math.pi
_SAMPLES_PER_PERIOD = 32


def smoothstep(s):
    """Quintic smoothstep 10s³ − 15s⁴ + 6s⁵ and its first two derivatives (s clamped)."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    return (s2 * s * (10.0 - 15.0 * s + 6.0 * s2), 30.0 * s2 * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))


def fade_in(tau, T):
    """Window w(τ) rising 0 → 1 over [0, T] and its derivatives w', w''."""
    if T <= 0.0:
        return (1.0, 0.0, 0.0) if tau >= 0.0 else (0.0, 0.0, 0.0)
    w, d1, d2 = smoothstep(tau / T)
    return w, d1 / T, d2 / (T * T)


def read_psd_csv(path):
    """Rows (freq Hz, one-sided PSD (m/s²)²/Hz) from a CSV file; a header line is skipped."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ParameterError("Rig", "psd_file", f"cannot be read: {exc.strerror}: {path}") \
            from None
    f, g = [], []
    for k, row in enumerate(rows):
        if not row or not "".join(row).strip():
            continue
        try:
            fv, gv = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            if k == 0:
                continue  # header
            raise ParameterError("Rig", "psd_file",
                                 f"line {k + 1} is not 'freq,psd': {path}") from None
        f.append(fv)
        g.append(gv)
    if len(f) < 2 or any(b <= a for a, b in zip(f, f[1:])) or f[0] < 0 or min(g) < 0:
        raise ParameterError("Rig", "psd_file", "needs >= 2 rows with increasing frequency "
                             f">= 0 and PSD >= 0: {path}")
    return np.array(f), np.array(g)


class Rig(Component):
    NAME = "Rig"
    DESCRIPTION = "Virtual shaker table: prescribed sine, log sweep or random floor motion"
    PARAMETERS = (
        Param("axis", 2, "", 0, 2, "direction of motion: 0 x, 1 y, 2 z", "integer"),
        Param("signal", 0, "", 0, 2, "0 sine, 1 log sine sweep, 2 random", "integer"),
        Param("amplitude", 1.0, "m/s2", 0.0, 100.0, "peak acceleration (sine, sweep)"),
        Param("frequency", 2.0, "Hz", 0.01, 500.0, "sine frequency"),
        Param("ramp_cycles", 2.0, "", 0.0, 1000.0,
              "fade-in length in periods (of the lowest frequency)"),
        Param("f1", 0.5, "Hz", 0.01, 500.0, "sweep start / random band lower frequency"),
        Param("f2", 20.0, "Hz", 0.01, 500.0, "sweep end / random band upper frequency"),
        Param("duration", 60.0, "s", 0.1, 3600.0,
              "sweep duration / random record length (the record repeats)"),
        Param("rms", 1.0, "m/s2", 0.0, 100.0, "r.m.s. acceleration of the flat random band"),
        Param("psd_file", "", "", description="CSV freq,psd ((m/s2)2/Hz) for random; empty: "
              "flat band f1-f2", kind="string"),
        Param("seed", 1, "", 0, 2 ** 31 - 1, "random seed", "integer"),
        Param("t_start", 0.0, "s", -1e6, 1e6, "time at which the signal starts"),
        *(Param(f"mount{i}_{c}", v, "m", -3.0, 3.0, "mount layout (no effect on a rigid table)")
          for i, dxy in enumerate(DEFAULT_MOUNTS, start=1) for c, v in zip(("dx", "dy"), dxy)),
    )
    INPUTS = tuple(Port(n, "N", "force of isolator on the table (ignored)") for n in _FORCES)
    OUTPUTS = tuple(Port(n, {"v": "m/s", "a": "m/s2"}.get(n.split("_")[1][0], "m"),
                         "table motion at the mount") for n in _MOTION) + (
        Port("floor_az", "m/s2", "table vertical acceleration"),)
    STATES = ()
    FEEDTHROUGH = {}

    def check_consistency(self) -> None:
        p = self.p
        if p["signal"] == 2 and not p["psd_file"] and p["f2"] <= p["f1"]:
            raise ParameterError(self.NAME, "f2", f"= {p['f2']:g} must exceed f1 = "
                                 f"{p['f1']:g} for a random band")

    def setup(self) -> None:
        p = self.p
        self._axis = p["axis"]
        self._table = None
        sig = p["signal"]
        if sig == 0:
            self._ramp = p["ramp_cycles"] / p["frequency"]
        elif sig == 1:
            f1, f2, d = p["f1"], p["f2"], p["duration"]
            self._beta = math.log(f2 / f1) / d
            self._ramp = p["ramp_cycles"] / f1
            self._ramp_out = p["ramp_cycles"] / f2
        elif p["psd_file"] or p["f2"] > p["f1"]:  # else refused by check_consistency
            self._build_random()

    # ---- random table --------------------------------------------------------------------
    def psd(self, f):
        """One-sided acceleration PSD G(f) used by signal 2 ((m/s²)²/Hz)."""
        p = self.p
        f = np.asarray(f, float)
        if p["psd_file"]:
            ft, gt = read_psd_csv(p["psd_file"])
            return np.interp(f, ft, gt, left=0.0, right=0.0)
        band = (f >= p["f1"]) & (f <= p["f2"])
        df = 1.0 / p["duration"]
        # level set so the record (harmonics on the grid k/duration) has r.m.s. = rms exactly
        nbins = math.floor(p["f2"] / df + 1e-9) - math.ceil(p["f1"] / df - 1e-9) + 1
        g0 = p["rms"] ** 2 / (max(nbins, 1) * df)
        return np.where(band, g0, 0.0)

    def _build_random(self) -> None:
        p = self.p
        if p["psd_file"]:
            ft, gt = read_psd_csv(p["psd_file"])
            nz = ft[gt > 0]
            fmin, fmax = (float(nz[0]), float(nz[-1])) if nz.size else (1.0, 1.0)
        else:
            fmin, fmax = p["f1"], p["f2"]
        fs = _SAMPLES_PER_PERIOD * fmax
        n = max(64, 2 * int(math.ceil(0.5 * p["duration"] * fs)))
        T = p["duration"]
        df = 1.0 / T
        k = np.arange(n // 2 + 1)
        f = k * df
        G = self.psd(f)
        G[0] = 0.0
        G[-1] = 0.0  # no DC (no drift) and no Nyquist term
        amp = np.sqrt(2.0 * G * df)
        phase = np.random.default_rng(p["seed"]).uniform(0.0, _TWO_PI, k.size)
        Xa = 0.5 * n * amp * np.exp(1j * phase)
        w = _TWO_PI * f
        w[0] = 1.0
        spectra = (-Xa / w ** 2, Xa / (1j * w), Xa, 1j * w * Xa)
        x, v, a, j = (np.fft.irfft(s, n) for s in spectra)
        self._dt = T / n
        self._n = n
        self._table = tuple(array("d", s.tolist()) for s in (x, v, a, j))
        self._ramp = p["ramp_cycles"] / max(fmin, df)
        self.record_rms = float(np.sqrt(np.mean(a ** 2)))

    def _random(self, tau):
        fx, fv, fa, fj = self._table
        s = tau / self._dt
        i = int(s)
        s -= i
        i %= self._n
        i1 = i + 1 if i + 1 < self._n else 0
        dt = self._dt
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = (s3 - 2.0 * s2 + s) * dt
        h01 = 1.0 - h00
        h11 = (s3 - s2) * dt
        x = h00 * fx[i] + h10 * fv[i] + h01 * fx[i1] + h11 * fv[i1]
        v = h00 * fv[i] + h10 * fa[i] + h01 * fv[i1] + h11 * fa[i1]
        a = h00 * fa[i] + h10 * fj[i] + h01 * fa[i1] + h11 * fj[i1]
        w, w1, w2 = fade_in(tau, self._ramp)
        return w * x, w1 * x + w * v, w2 * x + 2.0 * w1 * v + w * a

    # ---- signals -------------------------------------------------------------------------
    def motion(self, t):
        """Table displacement, velocity and acceleration along the axis at time t."""
        p = self.p
        tau = t - p["t_start"]
        if tau < 0.0:
            return 0.0, 0.0, 0.0
        sig = p["signal"]
        if sig == 0:
            om = _TWO_PI * p["frequency"]
            c = -p["amplitude"] / (om * om)
            w, w1, w2 = fade_in(tau, self._ramp)
            sn, cs = math.sin(om * tau), math.cos(om * tau)
            return (c * w * sn, c * (w1 * sn + w * om * cs),
                    c * (w2 * sn + 2.0 * w1 * om * cs - w * om * om * sn))
        if sig == 1:
            d = p["duration"]
            if tau > d:
                return 0.0, 0.0, 0.0
            beta, om1 = self._beta, _TWO_PI * p["f1"]
            wi, wi1, wi2 = fade_in(tau, self._ramp)
            wo, wo1, wo2 = fade_in(d - tau, self._ramp_out)
            w, w1, w2 = wi * wo, wi1 * wo - wi * wo1, wi2 * wo - 2.0 * wi1 * wo1 + wi * wo2
            eb = math.exp(beta * tau)
            om = om1 * eb
            psi = om1 * (eb - 1.0) / beta if beta != 0.0 else om1 * tau
            E = 1.0 / (eb * eb)
            c = -p["amplitude"] / (om1 * om1) * E
            X, X1, X2 = c * w, c * (w1 - 2.0 * beta * w), \
                c * (w2 - 4.0 * beta * w1 + 4.0 * beta * beta * w)
            sn, cs = math.sin(psi), math.cos(psi)
            return (X * sn, X1 * sn + X * om * cs,
                    X2 * sn + (2.0 * X1 * om + X * beta * om) * cs - X * om * om * sn)
        return self._random(tau)

    # ---- component interface -------------------------------------------------------------
    def output_map(self, t, x, u):
        d, v, a = self.motion(t)
        ax = self._axis
        m = [0.0] * 9
        m[ax], m[3 + ax], m[6 + ax] = d, v, a
        return m * N + [a if ax == 2 else 0.0]

    def do_step(self, t, h, u):
        """No states: only the input bookkeeping of Component.do_step."""
        self._u_prev = list(u)
        self._u_last_rate = None
        self._h_last = h
