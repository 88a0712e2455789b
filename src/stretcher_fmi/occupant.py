"""Occupant: rigid stretcher deck carrying a recumbent patient (docs/design.md §4–5).

Deck: rigid body, 5 DOF (fore-aft x, lateral y, heave z, roll φ, pitch θ) at its reference
point O: the stretcher centre in the deck plane, taken as the deck's centre of mass (thin
deck). Mounts at (mount{i}_dx, mount{i}_dy, mount_dz) from O. Kinematics and the r × F
moment convention: `stretcher_fmi.layout` (dx = x + θ·rz, dy = y − φ·rz,
dz = z + φ·ry − θ·rx). Patient lies along x, head forward; its centre of mass at
(patient_dx, patient_dy, patient_dz) from O.

patient_model 0, rigid mass: the patient's mass and inertia (patient_Ixx, patient_Iyy about
its CG) join the deck, so pelvis a_z equals deck a_z (an option, e.g. for closed-form checks). Pelvis, head and feet outputs are
point kinematics of the deck body at (patient_dx + pelvis_dx | head_dx | feet_dx, patient_dy,
patient_dz), so their x and y accelerations include rotation × height.

patient_model 1 (default), three segments (head / torso-pelvis / legs, mass fractions head_frac,
1 − head_frac − legs_frac, legs_frac of patient_mass): point masses at patient_dz above the
deck at head_dx, torso_dx, legs_dx from the patient CG; torso_dx is derived so the segments'
CG stays at patient_dx. Each segment heaves on a vertical cushion-and-tissue spring-damper to
the deck point below it; the torso-pelvis also moves fore-aft on a shear spring-damper
(anchored at the deck at the same height, so stiff springs recover the rigid model); head and
legs follow the deck horizontally, and all segments follow it laterally. Springs and dampers
come from a natural frequency and damping ratio on a rigid base: k = m (2π f)², c = 2ζ m 2πf.
Segment rotational inertias about their own CGs are neglected. Outputs: pelvis = torso
segment, head_az = head segment, feet_az = legs segment. This is the default: the thesis's
9-DOF ADAMS model has the recumbent body as a mass with its own degree of freedom on the
stretcher, so the pelvis and head see what the cushion passes on, not the deck itself.

Tuning: with the defaults (head 5.0 Hz / 0.30, torso 3.8 Hz / 0.45, legs 4.5 Hz / 0.45) the
supine vertical apparent mass on a rigid base peaks at 3.5 Hz (1.5 × the static mass), within
the 3.7 → 2.4 Hz that Huang & Griffin (2008) report as magnitude rises from 0.125 to
1 m/s² r.m.s.; a linear model represents one magnitude only (here a low one, near 0.2 m/s²).
Fore-aft torso 1.5 Hz / 0.40 (assumed).

Equations: M q̈ + C q̇ + K q = Σ J_iᵀ F_i + Q_g, q = (x, y, z, φ, θ, z_head, z_torso, z_legs,
x_torso), M = Σ m Jᵀ J (+ rotational inertias), F_i = force{i}_x/y/z of isolator i on the
deck (it includes the isolator's static preload), Q_g = weights of deck and patient, applied
where they rest on the deck. Positions are from static equilibrium: with F_i equal to
`static_mount_loads()` nothing moves. Small angles; the pendulum term of the raised patient CG
(m g h θ) is second order and left out. The model is linear: every step is exact
(LinearStepper) for inputs linear over the step. In the rigid model the segment states stay 0.

Defaults (assumed): deck and support 40 kg, Ixx 1.0, Iyy 12 kg m² (1.9 × 0.55 m plate);
patient 75 kg, Ixx 1.3, Iyy 12 kg m², CG 0.12 m above the deck.
"""
from __future__ import annotations

import math

import numpy as np

from . import ports
from .component import Component, Param, Port, State
from .implicit_coupling import implicit_step_matrix
from .layout import DEFAULT_MOUNTS, LinearSteppingMixin, mount_layout_params, static_mount_loads

N = ports.N_MOUNTS
# The default masses (kg, assumed): every other place that needs them reads these.
DECK_MASS = 40.0      # deck and support
PATIENT_MASS = 75.0   # patient
_frombuffer = np.frombuffer
_FORCES = ports.mount_forces("force")
_TOP = ports.mount_motion("top")
_ACC = ["deck_ax", "deck_ay", "deck_az", "pelvis_ax", "pelvis_ay", "pelvis_az",
        "head_az", "feet_az"]
_POSE = [("deck_z", "m"), ("deck_roll", "rad"), ("deck_pitch", "rad")]
_Q = ["deck_x", "deck_y", "deck_z", "deck_roll", "deck_pitch", "head_z", "torso_z",
      "legs_z", "torso_x"]
_QU = ["m", "m", "m", "rad", "rad", "m", "m", "m", "m"]
NQ = len(_Q)


def _seg_params(name, fn, zeta, what):
    return (Param(f"{name}_fn", fn, "Hz", 0.1, 50.0,
                  f"{what} natural frequency on a rigid deck (segment model)"),
            Param(f"{name}_zeta", zeta, "", 0.0, 5.0, f"{what} damping ratio (segment model)"))


def jacobian(rx, ry, rz):
    """Rows dx, dy, dz of a deck-fixed point at (rx, ry, rz) w.r.t. q (9 columns): small
    rotations, dx = x + θ·rz, dy = y − φ·rz, dz = z + φ·ry − θ·rx.

    Parameters
    ----------
    rx, ry, rz : float
        The point from the deck's reference (m).

    Returns
    -------
    numpy.ndarray, shape (3, 9)
    """
    J = np.zeros((3, NQ))
    J[0, 0], J[0, 4] = 1.0, rz
    J[1, 1], J[1, 3] = 1.0, -rz
    J[2, 2], J[2, 3], J[2, 4] = 1.0, ry, -rx
    return J


class Occupant(LinearSteppingMixin, Component):
    """Rigid stretcher deck (x, y, z, roll, pitch) with a recumbent patient: rigid mass or
    head / torso-pelvis / legs segments (module docstring).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """
    NAME = "Occupant"
    DESCRIPTION = ("Rigid stretcher deck (x, y, z, roll, pitch) with a recumbent patient: "
                   "rigid mass or head / torso-pelvis / legs segments")
    PARAMETERS = (
        Param("deck_mass", DECK_MASS, "kg", 1.0, 500.0, "deck and support mass"),
        Param("deck_Ixx", 1.0, "kg.m2", 0.01, 1e3, "deck roll inertia about its CG"),
        Param("deck_Iyy", 12.0, "kg.m2", 0.01, 1e3, "deck pitch inertia about its CG"),
        Param("patient_mass", PATIENT_MASS, "kg", 0.0, 300.0, "patient mass (0: empty stretcher)"),
        Param("patient_Ixx", 1.3, "kg.m2", 0.0, 1e3,
              "patient roll inertia about its CG (rigid model)"),
        Param("patient_Iyy", 12.0, "kg.m2", 0.0, 1e3,
              "patient pitch inertia about its CG (rigid model)"),
        Param("patient_dx", 0.0, "m", -1.5, 1.5, "patient CG forward of the stretcher centre"),
        Param("patient_dy", 0.0, "m", -0.5, 0.5, "patient CG left of the stretcher centre"),
        Param("patient_dz", 0.12, "m", 0.0, 0.6, "patient CG height above the deck"),
        Param("patient_model", 1, "", 0, 1,
              "1: head / torso-pelvis / legs segments on cushion-tissue springs (default); "
              "0: rigid mass on the deck", "integer"),
        Param("head_frac", 0.08, "", 0.01, 0.3, "head mass fraction (segment model)"),
        Param("legs_frac", 0.34, "", 0.05, 0.6, "legs mass fraction (segment model)"),
        Param("head_dx", 0.67, "m", 0.0, 1.5, "head CG forward of the patient CG"),
        Param("legs_dx", -0.41, "m", -1.5, 0.0, "legs CG forward of the patient CG"),
        Param("pelvis_dx", 0.0, "m", -1.0, 1.0,
              "pelvis (measuring point) forward of the patient CG"),
        Param("feet_dx", -0.85, "m", -1.5, 0.0,
              "feet forward of the patient CG (rigid model feet_az)"),
        *_seg_params("head", 5.0, 0.30, "head"),
        *_seg_params("torso", 3.8, 0.45, "torso-pelvis vertical"),
        *_seg_params("legs", 4.5, 0.45, "legs"),
        *_seg_params("torso_x", 1.5, 0.40, "torso-pelvis fore-aft"),
        *mount_layout_params(),
        Param("mount_dz", 0.0, "m", -0.5, 0.5, "mount attachment height above the deck plane"),
        Param("g", 9.81, "m/s2", 0.0, 20.0, "gravity"),
        *(Param(f"coupling_c{i}", 0.0, "N.s/m", 0.0, 1e9,
                f"mount {i} vertical tangent damping taken implicitly within a step "
                f"(stretcher_fmi.implicit_coupling; the runner sets it from the isolator at "
                f"rest; 0: explicit coupling)") for i in range(1, N + 1)),
    )
    INPUTS = tuple(Port(n, "N", "force of isolator on the deck (incl. static preload)")
                   for n in _FORCES)
    OUTPUTS = tuple(Port(n, "m/s" if "_v" in n else "m", "deck motion at the mount")
                    for n in _TOP) + tuple(
        Port(n, "m/s2", "acceleration (deck under the pelvis, or body point)") for n in _ACC
    ) + tuple(Port(n, u, "deck pose at its centre") for n, u in _POSE)
    STATES = tuple(State(n, u) for n, u in zip(_Q, _QU)) + tuple(  # FMU: state.<name>
        State(f"{n}_rate", u + "/s") for n, u in zip(_Q, _QU))
    FEEDTHROUGH = {n: tuple(_FORCES) for n in _ACC}

    # ---- setup: M, C, K and the input/output matrices ----------------------------------
    def setup(self) -> None:
        # An empty stretcher (patient_mass 0) has no segments to model: both patient models
        # are then the deck alone, and pelvis, head, feet are deck points where they would lie.
        p = self.p
        g = p["g"]
        pdx, pdy, pdz = p["patient_dx"], p["patient_dy"], p["patient_dz"]
        mp, md = p["patient_mass"], p["deck_mass"]
        seg = p["patient_model"] == 1 and mp > 0.0
        M = np.zeros((NQ, NQ))
        K = np.zeros((NQ, NQ))
        C = np.zeros((NQ, NQ))
        Qg = np.zeros(NQ)
        J0 = jacobian(0.0, 0.0, 0.0)
        M += md * J0.T @ J0
        M[3, 3] += p["deck_Ixx"]
        M[4, 4] += p["deck_Iyy"]
        Qg += J0.T @ [0.0, 0.0, -md * g]
        fh, fl = p["head_frac"], p["legs_frac"]
        ft = 1.0 - fh - fl
        self.torso_dx = -(fh * p["head_dx"] + fl * p["legs_dx"]) / ft
        if not seg:
            Jp = jacobian(pdx, pdy, pdz)
            M += mp * Jp.T @ Jp
            M[3, 3] += p["patient_Ixx"]
            M[4, 4] += p["patient_Iyy"]
            Qg += Jp.T @ [0.0, 0.0, -mp * g]
            for j in range(5, NQ):  # inactive segment coordinates: unit mass, no forces
                M[j, j] = 1.0
        else:
            for name, frac, dx, jz, jx in (("head", fh, p["head_dx"], 5, None),
                                           ("torso", ft, self.torso_dx, 6, 8),
                                           ("legs", fl, p["legs_dx"], 7, None)):
                m = frac * mp
                Jd = jacobian(pdx + dx, pdy, pdz)  # deck point under / beside the segment
                Js = Jd.copy()
                Js[2] = 0.0
                Js[2, jz] = 1.0
                if jx is not None:
                    Js[0] = 0.0
                    Js[0, jx] = 1.0
                M += m * Js.T @ Js
                # weight, carried by the preloaded cushion: it lands on the deck point
                Qg += Jd.T @ [0.0, 0.0, -m * g]
                sx = "torso_x" if jx is not None else None
                for axis, key, jj in ((2, name, jz), (0, sx, jx)):
                    if key is None:
                        continue
                    wn = 2.0 * math.pi * p[f"{key}_fn"]
                    gvec = -Jd[axis].copy()
                    gvec[jj] += 1.0  # relative deflection segment − deck point
                    K += m * wn * wn * np.outer(gvec, gvec)
                    C += 2.0 * p[f"{key}_zeta"] * m * wn * np.outer(gvec, gvec)
        QF = np.zeros((NQ, 3 * N))
        self._mounts = [(p[f"mount{i}_dx"], p[f"mount{i}_dy"], p["mount_dz"])
                        for i in range(1, N + 1)]
        for i, r in enumerate(self._mounts):
            QF[:, 3 * i:3 * i + 3] = jacobian(*r).T
        self.M, self.C, self.K, self.QF, self.Qg = M, C, K, QF, Qg
        Minv = np.linalg.inv(M)
        A = np.zeros((2 * NQ, 2 * NQ))
        A[:NQ, NQ:] = np.eye(NQ)
        A[NQ:, :NQ] = -Minv @ K
        A[NQ:, NQ:] = -Minv @ C
        B = np.zeros((2 * NQ, 3 * N))
        B[NQ:] = Minv @ QF
        b = np.zeros(2 * NQ)
        b[NQ:] = Minv @ Qg
        self._abc = (A, B, b)
        # plain-Python rows of [A B b] (nonzeros only) for derivatives()
        Wf = np.hstack([A, B, b[:, None]])
        self._rows = [[(j, float(c)) for j, c in enumerate(row) if c != 0.0] for row in Wf]
        self._out = self._output_matrix(A, B, b, seg)
        self._setup_coupling()
        self._lin_invalidate()

    def _setup_coupling(self) -> None:
        """Rows q_i = c_i ż_i of the deck ends whose damping is taken implicitly, or None."""
        c = [self.p[f"coupling_c{i}"] for i in range(1, N + 1)]
        self._implicit = {}
        self._q_prev = None
        if not any(c):
            self._L = None
            return
        # output rows 6i+5 are top{i}_vz (states only)
        self._L = np.array([c[i] * self._out[6 * i + 5, :2 * NQ] for i in range(N)])
        self._z_cols = [3 * i + 2 for i in range(N)]

    def _output_matrix(self, A, B, b, seg):
        """[Cy Dy dy]: every output as an affine map of (x, u)."""
        p = self.p
        pdx, pdy, pdz = p["patient_dx"], p["patient_dy"], p["patient_dz"]
        n = 2 * NQ
        Wacc = np.hstack([A[NQ:], B[NQ:], b[NQ:, None]])  # q̈ = Wacc·[x; u; 1]
        rows = []

        def pos(J):  # rows over [x; u; 1] for position and velocity of a deck point
            r0 = np.zeros((3, n + 3 * N + 1))
            r1 = np.zeros_like(r0)
            r0[:, :NQ] = J
            r1[:, NQ:n] = J
            return r0, r1

        for r in self._mounts:
            r0, r1 = pos(jacobian(*r))
            rows += [r0, r1]
        px = pdx + p["pelvis_dx"]
        rows.append(jacobian(px, pdy, 0.0) @ Wacc)  # deck under the pelvis
        if seg:
            e = np.eye(NQ)
            rows.append(np.vstack([e[8], jacobian(px, pdy, pdz)[1], e[6]]) @ Wacc)
            rows.append(e[5:6] @ Wacc)
            rows.append(e[7:8] @ Wacc)
        else:
            rows.append(jacobian(px, pdy, pdz) @ Wacc)
            rows.append(jacobian(pdx + p["head_dx"], pdy, pdz)[2:3] @ Wacc)
            rows.append(jacobian(pdx + p["feet_dx"], pdy, pdz)[2:3] @ Wacc)
        pose = np.zeros((3, n + 3 * N + 1))
        pose[0, 2], pose[1, 3], pose[2, 4] = 1.0, 1.0, 1.0
        rows.append(pose)
        return np.vstack(rows)

    # ---- model ------------------------------------------------------------------------
    def linear_matrices(self):
        """(A, B, b) of dx/dt = A x + B u + b (the whole model: it is linear).

        Returns
        -------
        tuple of numpy.ndarray
        """
        return self._abc

    def second_order_matrices(self):
        """(M, C, K, QF, Qg): M q̈ + C q̇ + K q = QF·u + Qg.

        Returns
        -------
        tuple of numpy.ndarray
        """
        return self.M, self.C, self.K, self.QF, self.Qg

    def total_mass(self) -> float:
        """Returns
        -------
        float
            Deck plus patient mass (kg).
        """
        return self.p["deck_mass"] + self.p["patient_mass"]

    def static_mount_loads(self) -> list[float]:
        """Vertical isolator force on the deck at each mount that holds it at rest
        (``layout.static_mount_loads`` with the patient's centre of gravity).

        Returns
        -------
        list of float
            Per mount (N).
        """
        p = self.p
        m = self.total_mass()
        return static_mount_loads([r[0] for r in self._mounts], [r[1] for r in self._mounts],
                                  m, p["patient_mass"] * p["patient_dx"] / m,
                                  p["patient_mass"] * p["patient_dy"] / m, p["g"])

    def input_start_values(self) -> list[float]:
        """The static preload: the vertical loads that hold deck and patient at rest.

        Parameters and returns as ``Component.input_start_values``.
        """
        loads = self.static_mount_loads()
        start = {f"force{i}_z": w for i, w in enumerate(loads, start=1)}
        return [start.get(name, 0.0) for name in self.input_names()]

    def derivatives(self, t, x, u):
        v = [*x, *u, 1.0]
        return [sum(c * v[j] for j, c in row) for row in self._rows]

    # ---- stepping -----------------------------------------------------------------------
    def do_step(self, t, h, u):
        """Exact step of the linear model for inputs linear over the step.

        Parameters and returns as ``Component.do_step``.
        """
        self.step_outputs(t, h, u)

    def step_outputs(self, t, h, u):
        """do_step + outputs at t + h (Component.step_outputs) as one matrix product
        (LinearSteppingMixin._fast_step_outputs, or the implicit coupling's step).

        Parameters and returns as ``Component.step_outputs``.
        """
        if h <= 0.0:
            Component.do_step(self, t, h, u)
            return self.outputs(t + h, self.extrapolated_inputs(u))
        if self._L is None:
            return self._fast_step_outputs(h, u)
        return self._implicit_step_outputs(h, u)

    def _implicit_step_outputs(self, h, u):
        e = self._implicit.get(h)
        if e is None:
            if len(self._implicit) >= self._LIN_CACHE_SIZE:
                self._implicit.pop(next(iter(self._implicit)))
            A, B, b = self._abc
            e = self._implicit[h] = implicit_step_matrix(A, B, b, self._L, self._z_cols,
                                                         self._out, h)
        dot, n, ny, nq, pack = e
        hold = self._u_prev is None or not self.p["input_extrapolation"]
        up = u if hold else self._u_prev
        if hold or self._q_prev is None:  # no slope yet: q_prev = q_k
            qp = (self._L @ np.asarray(self.x)).tolist()
        else:
            qp = self._q_prev
        r = dot(_frombuffer(pack(*self.x, *u, *up, *qp, 1.0))).tolist()
        self._q_prev = r[ny:nq]
        self.x = r[:n]
        self._commit_lazy(u, h)
        return r[n:ny]

    def reset(self) -> None:
        super().reset()
        self._q_prev = None

    def extra_state(self):
        """Model memory beyond the states (FMU get/set state): q of the last step start."""
        q = getattr(self, "_q_prev", None)
        return {"q_prev": None if q is None else list(q)}

    def set_extra_state(self, extra) -> None:
        self._q_prev = None if extra is None else extra.get("q_prev")

    def _fused_out_matrix(self):
        return self._out

    def output_map(self, t, x, u):
        return self._out.dot(np.array([*x, *u, 1.0])).tolist()
