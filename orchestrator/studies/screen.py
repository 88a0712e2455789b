"""Fast evaluation paths for design studies (issue 6): screens, not the reference.

Two ways to get the recorded signals of one drive without the FMUs, both driven by the same
Road physics (same seed, same profile) as the co-simulation:

- ``monolithic_signals``: the monolithic reference (``stretcher_fmi.monolithic``), the whole
  chain as one ODE, with its screening solver (method "fast": exact steps of the linear
  Vehicle and Occupant, 1 ms): every nonlinearity (limiter, softening, two-stage kink,
  skyhook clipping, QZS geometry) is kept. Within 0.05 efficiency points of the reference
  DOP853 solution on the default roads, 2–5× faster.
- ``linear_signals``: the chain linearised about its static equilibrium and solved exactly in
  the frequency domain. x' = A x + B r, y = C x + D r with r the 8 road inputs (z, ż under
  each wheel); Vehicle and Occupant are linear already (their matrices come from
  ``monolithic.CoupledSystem``), the isolator's output map and state derivatives are
  linearised by central differences (step 1e-7 m, m/s). With A = V Λ V⁻¹,
  Y(ω) = C V diag(1/(jω − λ)) V⁻¹ B R(ω) + D R(ω), R the FFT of the sampled road, zero-padded
  to twice the record so the product is a linear (not circular) convolution from the resting
  start. About 0.1 s for a 20 s drive against 2–8 s for the other paths. EXACT for a linear
  chain (Damped, linear WireRope, TwoStage while the stroke stays on one stage, SelfLevelling
  below its rate limit, no limiter contact, no tyre lift-off); the tangent stiffness of a
  softening rope or QZS mechanism at equilibrium otherwise. The skyhook law has no tangent
  at rest (it switches with the sign of the velocities), so SemiActive is refused.

  A posteriori check (``linearity_error``): over the range of z deviations each mount
  actually went through in the screened drive, the isolator's true quasi-static force law
  (``force_deflection``) is compared with its tangent at rest. Where they part by more than
  LINEARITY_TOL of the tangent force (a two-stage kink inside the stroke, the limiter, strong
  softening) the screen is not trusted: ``design_eval`` re-drives that design on the
  monolithic screen. Found necessary: without it the optimiser favours two-stage designs
  whose static point sits just below the kink, where the tangent model shows a soft mount
  that the real one is not (screened 36 %, FMU −12 %).

Both return (t, signals) with signals keyed "Instance.output" like the master's recorder.
Imports scipy (monolithic); not part of any FMU.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from stretcher_fmi.errors import InputError

NOT_LINEARISABLE = ("SemiActive",)
LINEARITY_TOL = 0.05
# |λ|·h up to which the Gauss–Seidel coupling (inputs extrapolated linearly) stays stable on
# the chain's fastest mode: a scalar mode ẋ = λx with its force extrapolated is stable below
# |λ|h = 1; in the chain the Damped default's 783 1/s deck pitch mode (segment patient) runs
# at 1 ms (0.78) and a TwoStage design with cz = 4000 N s/m (1193 1/s, 1.19) diverges.
COUPLING_RATE_LIMIT = 0.8
_H = 1e-7  # central-difference step of the isolator linearisation (m, m/s)
LINEAR_OUTPUTS = ("Vehicle.floor_az", "Occupant.deck_az", "Occupant.pelvis_az",
                  "Occupant.head_az") + tuple(f"Isolator.defl{i}_z" for i in range(1, 5))


def monolithic_signals(params: dict, isolator: str, duration: float, output_dt: float = 1e-3):
    """The monolithic reference with screening tolerances (module docstring)."""
    from stretcher_fmi.monolithic import simulate_monolithic
    return simulate_monolithic(params, duration, output_dt, isolator, method="fast")


def _key(d: dict) -> tuple:
    return tuple(sorted((k, str(v)) for k, v in d.items()))


@lru_cache(maxsize=8)
def _road_samples(road_key: tuple, duration: float, dt: float) -> np.ndarray:
    """Road outputs (n, 8) at t = k·dt from the Road physics, offsets at t = 0 removed
    (the chain starts at rest on the road as Vehicle.initialize does)."""
    from stretcher_fmi.road import Road
    road = Road()
    road.set_parameters({k: _num(v) for k, v in road_key})
    road.check_parameters()
    road.setup()
    road.reset()
    n = int(round(duration / dt)) + 1
    rows = np.array([road.output_map(k * dt, [], []) for k in range(n)], float)
    rows[:, :4] -= rows[0, :4]
    return rows


def _num(v):
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f


def _jacobian(fun, z0: np.ndarray) -> np.ndarray:
    cols = []
    for j in range(len(z0)):
        zp, zm = z0.copy(), z0.copy()
        zp[j] += _H
        zm[j] -= _H
        cols.append((np.asarray(fun(zp.tolist()), float) - np.asarray(fun(zm.tolist()), float))
                    / (2.0 * _H))
    return np.array(cols).T


def isolator_tangent(iso, u0) -> tuple[np.ndarray, np.ndarray]:
    """(∂y/∂u, ∂y/∂x) of an isolator's outputs y at inputs u0 and states at rest, by central
    differences (step _H): the isolator's linearisation about its equilibrium."""
    nu = len(u0)
    z0 = np.concatenate([np.asarray(u0, float), np.zeros(len(iso.STATES))])
    Jy = _jacobian(lambda z: iso.output_map(0.0, z[nu:], z[:nu]), z0)
    return Jy[:, :nu], Jy[:, nu:]


def deck_heave(params: dict, isolator: str) -> dict:
    """Natural frequency and damping ratio of the deck heave on the isolator's vertical
    tangent at rest, the floor held: deck + patient as one mass m (below the cushion modes,
    3.8-5 Hz, the patient moves with the deck) on K = Σ_i −∂F_z,i/∂z_top,i and
    C = Σ_i −∂F_z,i/∂ż_top,i from ``isolator_tangent`` (a pure heave moves every deck end
    alike); f_n = √(K/m)/2π, ζ = C/(2√(K m)). For SemiActive the skyhook on a held floor is
    a damper c_sky (clipped to [c_min, c_max]), which the derivative in the deck velocity
    gives with the valve settled (its lag τ delays the coefficient, it does not change its
    steady value, so the tangent is taken with τ = 0); for SelfLevelling the actuator
    extension is held, its rate law ṡ = −l/τ acting through the damper adds cz/τ to the
    stiffness."""
    from stretcher_fmi import ports
    from stretcher_fmi.isolators import VARIANTS
    from stretcher_fmi.isolators.base import mass_spring_mode
    from stretcher_fmi.isolators.elements import SKYHOOK_V_RESOLUTION
    from stretcher_fmi.occupant import Occupant
    values = dict(params["Isolator"])
    names = VARIANTS[isolator].input_names()
    u0 = np.zeros(len(names))
    if "valve_tau" in {s.name for s in VARIANTS[isolator].parameter_specs()}:
        values["valve_tau"] = 0.0
        # the skyhook commands c_min below its velocity resolution: take the tangent with the
        # deck moving (floor held, v_rel = v_deck), where the command is clip(c_sky)
        for i in range(1, ports.N_MOUNTS + 1):
            u0[names.index(f"top{i}_vz")] = 100.0 * SKYHOOK_V_RESOLUTION
    iso = VARIANTS[isolator](**values)
    outs = iso.output_names()
    Yu, _ = isolator_tangent(iso, u0)
    k = c = 0.0
    for i in range(1, ports.N_MOUNTS + 1):
        row = outs.index(f"force{i}_z")
        k -= Yu[row, names.index(f"top{i}_z")]
        c -= Yu[row, names.index(f"top{i}_vz")]
    m = Occupant(**params.get("Occupant", {})).total_mass()
    fn, zeta = mass_spring_mode(k, c, m)
    return {"mass_kg": m, "stiffness_N_per_m": k, "damping_N_s_per_m": c,
            "natural_frequency_hz": fn, "damping_ratio": zeta}


def stable_step(params: dict, isolator: str, step: float) -> float:
    """`step`, or the largest step / n (n = 2, 3, ...) with |λ|_max·h ≤ COUPLING_RATE_LIMIT,
    λ_max the fastest eigenvalue of the chain linearised at rest: the deck alone (the
    segment patient rides on its cushion) on stiffly damped mounts has real modes of a few
    hundred to a thousand 1/s (pitch: c·Σdx²/I_yy), which an explicit coupling step must
    resolve. Dividing the step keeps the samples on the nominal grid. Variants the screen
    cannot linearise (SemiActive), and chains it refuses, keep `step`."""
    import math
    try:
        rate = float(np.abs(LinearChain(params, isolator).eigenvalues()).max())
    except InputError:
        return step
    n = max(1, math.ceil(rate * step / COUPLING_RATE_LIMIT - 1e-9))
    return step / n


class LinearChain:
    """State-space matrices of the chain linearised about its static equilibrium."""

    def __init__(self, params: dict, isolator: str):
        from stretcher_fmi.monolithic import CoupledSystem
        if isolator in NOT_LINEARISABLE:
            raise InputError(f"the linear screen cannot represent {isolator} (its law has no "
                             f"tangent at rest); use screen monolithic", names=("screen",))
        p = {k: dict(v) for k, v in params.items()}
        p["Road"] = {"road_type": 4, "duration": 1.0}  # the road enters as samples only
        cs = CoupledSystem(p, isolator)
        if not cs.fast:
            raise InputError("the linear screen needs symmetric vehicle dampers "
                             "(Vehicle.damper_rebound_ratio = 1)")
        iso = cs.isolator
        nv, no, ni = cs.nv, cs.no, cs.ni
        n = nv + no
        u0 = np.asarray(cs._p, float)
        nu = len(u0)
        z0 = np.concatenate([u0, np.zeros(ni)])
        Yu, Yx = isolator_tangent(iso, u0)
        m = len(cs._force_idx)
        W, P = cs._W, cs._P
        Wx, Wr, Wf = W[:, :n], W[:, n:n + 8], W[:, n + 8:n + 8 + m]
        Fu, Fx = Yu[cs._force_idx], Yx[cs._force_idx]
        N = n + ni
        A = np.zeros((N, N))
        B = np.zeros((N, 8))
        A[:n, :n] = Wx + Wf @ Fu @ P
        A[:n, n:] = Wf @ Fx
        B[:n] = Wr
        if ni:
            Jd = _jacobian(lambda z: iso.derivatives(0.0, z[nu:], z[:nu]), z0)
            A[n:, :n] = Jd[:, :nu] @ P
            A[n:, n:] = Jd[:, nu:]
        # the force-dependent part of an output row r·[..., f, ...] in terms of the states
        Fs = np.hstack([Fu @ P, Fx])  # f − f0 = Fs·x
        veh, occ = cs.vehicle.output_names(), cs.occupant.output_names()
        iso_out = iso.output_names()
        y0 = iso.output_map(0.0, [0.0] * ni, u0.tolist())
        C, D, self.offsets = [], [], {}
        for label in LINEAR_OUTPUTS:
            inst, _, name = label.partition(".")
            c, d = np.zeros(N), np.zeros(8)
            if inst == "Vehicle":
                r = cs._Wv[veh.index(name)]
                c[:nv], d[:] = r[:nv], r[nv:nv + 8]
                c -= r[nv + 8:nv + 8 + m] @ Fs  # the floor gets −f
            elif inst == "Occupant":
                r = cs._Wo[occ.index(name)]
                c[nv:n] = r[:no]
                c += r[no:no + m] @ Fs
            else:  # isolator deflection: its static (total) value is added back
                k = iso_out.index(name)
                c[:n], c[n:] = Yu[k] @ P, Yx[k]
                self.offsets[label] = float(y0[k])
            C.append(c)
            D.append(d)
        # states with no dynamics and no coupling (idle Bouc-Wen or segment states) carry
        # a zero eigenvalue and nothing else: drop them
        keep = np.array([A[k].any() or A[:, k].any() or B[k].any() for k in range(N)])
        self.A, self.B = A[np.ix_(keep, keep)], B[keep]
        self.C, self.D = np.array(C)[:, keep], np.array(D)
        self.labels = LINEAR_OUTPUTS

    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def response(self, R: np.ndarray, dt: float) -> np.ndarray:
        """Outputs (n_out, n) for road samples R (n, 8) from rest (module docstring)."""
        n = R.shape[0]
        nfft = 2 * n
        Rf = np.fft.rfft(R, nfft, axis=0).T
        s = 2j * np.pi * np.fft.rfftfreq(nfft, dt)
        lam, V = np.linalg.eig(self.A)
        if lam.real.max() >= 0.0 and np.abs(lam).min() > 1e-9:
            raise InputError(f"the linearised chain is unstable (eigenvalue "
                             f"{lam[np.argmax(lam.real)]:.3g} 1/s)")
        Q = np.linalg.solve(V, self.B) @ Rf
        den = s[None, :] - lam[:, None]
        den[np.abs(den) < 1e-12] = 1e-12  # a decoupled zero mode at ω = 0 carries nothing
        Y = (self.C @ V) @ (Q / den) + self.D @ Rf
        return np.fft.irfft(Y, nfft, axis=1)[:, :n]


def linear_signals(params: dict, isolator: str, duration: float, output_dt: float = 1e-3):
    """The linearised chain on the scenario's road (module docstring)."""
    chain = LinearChain(params, isolator)
    R = _road_samples(_key(params["Road"]), float(duration), float(output_dt))
    y = chain.response(R, output_dt)
    t = output_dt * np.arange(R.shape[0])
    out = {lab: y[k] for k, lab in enumerate(chain.labels)}
    for lab, off in chain.offsets.items():
        out[lab] = out[lab] + off
    return t, out


def linearity_error(params: dict, isolator: str, signals: dict) -> tuple[float, int]:
    """Largest relative departure of the true quasi-static vertical force law from its
    tangent at rest, over each mount's screened z deviation range; (error, mount)."""
    from stretcher_fmi.isolators import VARIANTS
    iso = VARIANTS[isolator](**params["Isolator"])
    worst, where = 0.0, 0
    for i in range(1, 5):
        d = signals.get(f"Isolator.defl{i}_z")
        if d is None or not iso._is_active[i - 1]:
            continue
        dev = d - d[0]
        lo, hi = float(dev.min()), float(dev.max())
        if hi - lo <= 0.0:
            continue
        grid = np.linspace(lo, hi, 41)
        f0, fp, fm = iso.force_deflection([0.0, _H, -_H], "z", i)
        k = (fp - fm) / (2.0 * _H)
        true = np.asarray(iso.force_deflection(grid, "z", i)) - f0
        scale = abs(k) * max(abs(lo), abs(hi))
        if scale <= 0.0:
            continue
        err = float(np.max(np.abs(true - k * grid))) / scale
        if err > worst:
            worst, where = err, i
    return worst, where

