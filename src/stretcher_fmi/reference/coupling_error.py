"""What the fixed-step coupling costs: the master's step as a discrete-time linear system.

The co-simulation of the chain linearised at rest (``linear_chain.ChainParts``) is, step for
step, what the master does:

- the bodies (Vehicle, Occupant) step exactly with every input extrapolated linearly over
  the step from its last two samples, u(t_k + τ) = u_k + (u_k − u_{k−1})·τ/h, so
  x_{k+1} = Φ x_k + Γ0 u_k + Γ1 (u_k − u_{k−1}) (first-order-hold discretisation);
- Gauss–Seidel: the isolator gives its forces from the motion at the step ends,
  f_k = Fu·P·x_k + Fx·xi_k, and the observed outputs are refreshed with them (the
  accelerations at t_k from the force at t_k);
- Jacobi: every component reads the values of t_k, so the isolator's force at t_{k+1} is its
  output map at inputs extrapolated to 2v_k − v_{k−1}, and the bodies' accelerations are
  formed with inputs extrapolated to 2u_k − u_{k−1}.

In the z-domain (z = e^{jωh}) that is one linear system per frequency; against the
continuous chain H(jω) it gives the relative error of each output's weighted r.m.s. for the
run's own road (the cross-spectral matrix of the 8 road samples it drove), and the spectral
radius of the step matrix says whether the step is stable at all. Both are exact for a
linear chain; for a nonlinear isolator they hold on its tangent at rest (checked against
runs at a 0.1 ms step: tests/test_coupling_error.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .linear_chain import ChainParts, LinearChain

ALGORITHMS = ("gauss-seidel", "jacobi")
# a mode of the step matrix growing faster than this per step is unstable (continuous
# zero modes map to exactly 1, up to round-off)
_GROWTH_TOL = 1e-7


def foh_matrices(A: np.ndarray, B: np.ndarray, h: float, store=None):
    """(Φ, Γ0, Γ1) of ẋ = A x + B u over one step h with u(τ) = u_k + w·τ/h:
    x_{k+1} = Φ x_k + Γ0 u_k + Γ1 w.

    Parameters
    ----------
    A, B : ndarray
        Continuous state and input matrices (n×n, n×m).
    h : float
        Step (s).
    store : object, optional
        Keeps results between processes: ``get(key)`` gives the array [Φ | Γ0 | Γ1] stored
        under `key` (or None) and ``put(key, array)`` stores it; the key is a hash of A, B,
        h and scipy's version, so a stored result is the one this install computes (a
        process that finds it does not import scipy.linalg).

    Returns
    -------
    tuple of ndarray
        Φ = e^{Ah}, Γ0 = ∫₀ʰ e^{A(h−τ)} B dτ, Γ1 = ∫₀ʰ e^{A(h−τ)} B τ/h dτ, from one matrix
        exponential of the augmented system (Van Loan).
    """
    n, m = B.shape
    key = None
    if store is not None:
        key = _foh_key(A, B, h)
        E = store.get(key)
        if E is not None and E.shape == (n, n + 2 * m):
            return E[:, :n], E[:, n:n + m], E[:, n + m:]
    from scipy.linalg import expm
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n:n + m] = A * h, B * h
    M[n:n + m, n + m:] = np.eye(m)
    E = expm(M)
    if store is not None:
        store.put(key, np.ascontiguousarray(E[:n]))
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def _foh_key(A: np.ndarray, B: np.ndarray, h: float) -> str:
    import hashlib

    import scipy
    A, B = np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float)
    d = hashlib.sha256(f"foh {A.shape} {B.shape} {float(h)!r} scipy {scipy.__version__} "
                       f"{A.dtype.str}".encode())
    d.update(A.tobytes())
    d.update(B.tobytes())
    return d.hexdigest()[:32]


class CoupledStep:
    """The master's step of the linearised chain at step h (module docstring).

    Parameters
    ----------
    parts : ChainParts
        The partitioned linearisation.
    h : float
        Communication step (s).
    algorithm : str
        "gauss-seidel" or "jacobi".
    store : object, optional
        Where the step's matrix exponentials are kept between processes (`foh_matrices`).
    """

    def __init__(self, parts: ChainParts, h: float, algorithm: str = "gauss-seidel",
                 store=None):
        if algorithm not in ALGORITHMS:
            raise InputError(f"unknown algorithm '{algorithm}'")
        self.parts, self.h, self.algorithm = parts, float(h), algorithm
        p = parts
        self.nb, self.ni, self.m = p.Wx.shape[0], p.Jx.shape[0], p.Fu.shape[0]
        self.nq = p.Lq.shape[0]
        m8 = 8 + self.m
        self.Pb, G0, G1 = foh_matrices(p.Wx - p.Bq @ p.Lq, np.hstack([p.Wr, p.Wf, p.Bq]), h,
                                       store)
        self.G0r, self.G0f, self.G0q = G0[:, :8], G0[:, 8:m8], G0[:, m8:]
        self.G1r, self.G1f, self.G1q = G1[:, :8], G1[:, 8:m8], G1[:, m8:]
        if self.ni:
            self.Pi, self.G0i, self.G1i = foh_matrices(p.Jx, p.Ju, h, store)
        self.FP = p.Fu @ p.P

    # ---- stability ----------------------------------------------------------------------
    def step_matrix(self) -> np.ndarray:
        """The step s_{k+1} = Ad s_k with the road at rest.

        Returns
        -------
        ndarray
            Ad over s = [xb, xi, f_{k−1}, v_{k−1}] (Gauss–Seidel) or
            [xb, xi, f_k, f_{k−1}, v_{k−1}] (Jacobi; f the force the bodies read).
        """
        p, nb, ni, m = self.parts, self.nb, self.ni, self.m
        nu = p.P.shape[0]
        Gf, G1f = self.G0f + self.G1f, self.G1f
        Pi = self.Pi if ni else np.zeros((0, 0))
        Gi = (self.G0i + self.G1i) if ni else np.zeros((0, nu))
        G1i = self.G1i if ni else np.zeros((0, nu))
        jac = self.algorithm == "jacobi"
        sizes = [nb, ni, m] + ([m] if jac else []) + [nu, self.nq]
        off = np.cumsum([0] + sizes)
        Ad = np.zeros((off[-1], off[-1]))
        XB, XI, F0 = slice(off[0], off[1]), slice(off[1], off[2]), slice(off[2], off[3])
        F1 = slice(off[3], off[4]) if jac else F0
        V1, Q1 = slice(off[-3], off[-2]), slice(off[-2], off[-1])
        Ad[XI, XB], Ad[XI, XI], Ad[XI, V1] = Gi @ p.P, Pi, -G1i
        Ad[V1, XB] = p.P
        # the Occupant's implicit damping: q_k = Lq xb_k in the step, kept as q_{k−1}
        Ad[XB, XB] += (self.G0q + self.G1q) @ p.Lq
        Ad[XB, Q1] = -self.G1q
        Ad[Q1, XB] = p.Lq
        if not jac:  # f_k = FP xb_k + Fx xi_k, used in the step and kept as f_{k−1}
            Ad[XB, XB] += self.Pb + Gf @ self.FP
            Ad[XB, XI] = Gf @ p.Fx
            Ad[XB, F0] = -G1f
            Ad[F0, XB], Ad[F0, XI] = self.FP, p.Fx
        else:  # the force of t_k was formed at the previous step
            Ad[XB, XB] += self.Pb
            Ad[XB, F0], Ad[XB, F1] = Gf, -G1f
            # f_{k+1} = Fu (2 v_k − v_{k−1}) + Fx xi_{k+1}
            Ad[F0, XB] = 2.0 * self.FP + p.Fx @ Ad[XI, XB]
            Ad[F0, XI] = p.Fx @ Ad[XI, XI]
            Ad[F0, V1] = -p.Fu + p.Fx @ Ad[XI, V1]
            Ad[F1, F0] = np.eye(m)
        return Ad

    def growth(self) -> float:
        """Spectral radius of the step matrix: > 1 means the coupled step diverges."""
        return float(np.abs(np.linalg.eigvals(self.step_matrix())).max())

    # ---- response -----------------------------------------------------------------------
    def transfer(self, f: np.ndarray, labels: list[str]) -> np.ndarray:
        """Road → output transfer of the sampled chain at frequencies f (Hz, < 1/2h).

        Returns
        -------
        ndarray
            (len(f), len(labels), 8) complex: output samples per road sample.
        """
        p, nb, ni = self.parts, self.nb, self.ni
        z = np.exp(2j * np.pi * np.asarray(f, float) * self.h)[:, None, None]
        zi = 1.0 / z
        n = nb + ni
        Gr = self.G0r + self.G1r * (1.0 - zi)
        Gf = self.G0f + self.G1f * (1.0 - zi)
        jac = self.algorithm == "jacobi"
        Mb = self.FP * (zi * (2.0 - zi) if jac else 1.0)   # force per body state
        Gq = self.G0q + self.G1q * (1.0 - zi)
        K = np.zeros((len(f), n, n), complex)
        K[:, :nb, :nb] = z * np.eye(nb) - self.Pb - Gf @ Mb - Gq @ p.Lq
        rhs = np.zeros((len(f), n, 8), complex)
        rhs[:, :nb] = Gr
        if ni:
            Gi = self.G0i + self.G1i * (1.0 - zi)
            K[:, :nb, nb:] = -Gf @ p.Fx
            K[:, nb:, :nb] = -Gi @ p.P
            K[:, nb:, nb:] = z * np.eye(ni) - self.Pi
        X = np.linalg.solve(K, rhs)
        Xb, Xi = X[:, :nb], X[:, nb:]
        F = Mb @ Xb + (p.Fx @ Xi if ni else 0.0)
        # Jacobi: outputs formed with the inputs extrapolated from the two samples before
        held = (2.0 * zi - zi * zi)[:, :, 0] if jac else np.ones((len(f), 1))
        # Jacobi: the Occupant's outputs also carry the implicit damping as its step saw it
        # at its end, −(q(h) − q̃(h)) = −Lq (1 − z⁻¹)² xb on the vertical forces
        dq = (p.Lq @ Xb) * ((1.0 - zi) ** 2 if jac else 0.0)
        rows = []
        for lab in labels:
            cb, dr, df = p.outputs[lab]
            y = cb @ Xb + held * (dr[None, :] + df @ F)
            if jac and self.nq and lab.startswith("Occupant."):
                y = y - df[list(p.z_cols)] @ dq
            rows.append(y)
        return np.stack(rows, axis=1)


def continuous_transfer(chain: LinearChain, f: np.ndarray, labels: list[str]) -> np.ndarray:
    """Road → output transfer of the continuous linearised chain, (len(f), len(labels), 8)."""
    s = 2j * np.pi * np.asarray(f, float)
    n = chain.A.shape[0]
    K = s[:, None, None] * np.eye(n) - chain.A
    X = np.linalg.solve(K, np.broadcast_to(chain.B, (len(f),) + chain.B.shape))
    idx = [chain.labels.index(lab) for lab in labels]
    return chain.C[idx] @ X + chain.D[idx]


def _grid(nyquist: float) -> np.ndarray:
    """Frequencies (Hz) at which the transfers are evaluated and between which they are
    interpolated: 0.1 Hz apart up to 30 Hz (the narrowest resonance of the chain, the deck
    heave at ζ ≈ 0.08 near 5 Hz, is 0.8 Hz wide), 100 geometric points above."""
    top = min(30.0, nyquist)
    lo = np.linspace(1e-3, top, int(round(top / 0.1)) + 1)
    hi = np.geomspace(top, nyquist, 100)[1:] if nyquist > top else np.zeros(0)
    return np.concatenate([lo, hi])


def _interpolate(fg: np.ndarray, H: np.ndarray, f: np.ndarray) -> np.ndarray:
    flat = H.reshape(len(fg), -1)
    out = np.empty((len(f), flat.shape[1]), complex)
    for k in range(flat.shape[1]):
        out[:, k] = np.interp(f, fg, flat[:, k].real) + 1j * np.interp(f, fg, flat[:, k].imag)
    return out.reshape((len(f),) + H.shape[1:])


def coupling_errors(chain: LinearChain, R: np.ndarray, h: float, algorithm: str,
                    labels: dict[str, str], step: "CoupledStep | None" = None) -> dict[str, float]:
    """Relative error of each output's weighted r.m.s. caused by the coupling at step h.

    Both chains are driven by the run's own road samples (the sampled chain as the FMUs saw
    them, the continuous one by their band-limited interpolation: the same to 1e-4 of the
    error at 10 ms as samples 100 times denser) from rest, through the FFT of the record
    zero-padded to twice its length (a linear convolution), cut to the record and weighted as
    the summary is (``weighted_rms``; a sum over the padded spectrum instead, which counts
    the response after the record, misses the 10 ms error by 0.4 points).

    Parameters
    ----------
    chain : LinearChain
        The chain linearised at rest.
    R : ndarray
        The road samples the run drove, (n, 8) at step h.
    h : float
        Communication step (s).
    algorithm : str
        "gauss-seidel" or "jacobi".
    labels : dict
        Output label ("Occupant.deck_az") → frequency weighting ("Wk").
    step : CoupledStep, optional
        The discrete model at (h, algorithm), if already built.

    Returns
    -------
    dict
        label → (a_w of the sampled chain / a_w of the continuous chain − 1); NaN where
        the road excites nothing.
    """
    from ..comfort.evaluate import weighted_rms
    from ..comfort.spectra import fast_length
    n = R.shape[0]
    nfft = fast_length(2 * n)  # at least twice the record: a linear convolution
    Rf = np.fft.rfft(R - R[0], nfft, axis=0)
    f = np.fft.rfftfreq(nfft, h)
    names = list(labels)
    fg = _grid(0.5 / h)
    step = step or CoupledStep(chain.parts, h, algorithm)
    Hd = _interpolate(fg, step.transfer(fg, names), f)
    Hc = _interpolate(fg, continuous_transfer(chain, fg, names), f)
    yd = np.fft.irfft(np.einsum("fki,fi->kf", Hd, Rf), nfft, axis=1)[:, :n]
    yc = np.fft.irfft(np.einsum("fki,fi->kf", Hc, Rf), nfft, axis=1)[:, :n]
    out = {}
    for k, lab in enumerate(names):
        ad = weighted_rms(yd[k], 1.0 / h, labels[lab])
        ac = weighted_rms(yc[k], 1.0 / h, labels[lab])
        out[lab] = float(ad / ac - 1.0) if ac > 0.0 else float("nan")
    return out


def largest_stable_step(parts: ChainParts, algorithm: str, h_max: float,
                        h_min: float = 1e-5) -> float:
    """The largest step ≤ h_max whose coupled step does not grow (bisection on the growth,
    relative resolution 1 %); h_min if none above it is stable."""
    def stable(h):
        return CoupledStep(parts, h, algorithm).growth() <= 1.0 + _GROWTH_TOL
    if stable(h_max):
        return h_max
    lo, hi = h_min, h_max
    if not stable(lo):
        return h_min
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo
