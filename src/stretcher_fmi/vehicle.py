"""Vehicle: 7-DOF ride model of a light-van ambulance (docs/design.md §5).

Degrees of freedom: body heave z, roll φ, pitch θ (about the sprung-mass CG) and the heave
of the four unsprung masses fl, fr, rl, rr. Corner j sits at (x_j, y_j) = (a, +t/2),
(a, −t/2), (−b, +t/2), (−b, −t/2). Kinematics and force conventions: `stretcher_fmi.layout`
(dz = z + φ·ry − θ·rx, dx = θ·rz, dy = −φ·rz; moments r × F).

Equations (positions from static equilibrium, so gravity and static preloads cancel):
    body corner   z_sj = z + φ·y_j − θ·x_j
    suspension    F_j = −k_j (z_sj − z_uj) − c_j (ż_sj − ż_uj)      (force on the body)
                  c_j = bump value when ż_sj − ż_uj < 0 (compression), rebound value else;
                  bump/rebound = 2c/(1+ρ), 2cρ/(1+ρ), ρ = damper_rebound_ratio, so the mean
                  of the two stays the nominal c_j
    tyre          T_j = k_t (z_rj − z_uj) + c_t (ż_rj − ż_uj)         (force on the wheel)
                  lift-off: T0_j + T_j ≥ 0 is enforced (T0_j static tyre load), so a tyre
                  never pulls
    unsprung      m_uj z̈_uj = T_j − F_j
    body          m_s z̈ = ΣF_j + ΣΔFz_i
                  Ixx φ̈ = Σ y_j F_j + Σ (ry_i ΔFz_i − rz ΔFy_i)
                  Iyy θ̈ = −Σ x_j F_j + Σ (rz ΔFx_i − rx_i ΔFz_i)
with ΔF_i the force on the floor at mount i minus its value at initialisation: the reaction
−deck_force{i} of the isolator's force on the deck, which is the Vehicle's input (the same
signal the Occupant takes, so the connection is an identity in any SSP master). The
reference configuration is the equilibrium under the forces present at initialisation (the
stretcher's weight is already carried). Mount points are at (stretcher_x + mount{i}_dx,
stretcher_y + mount{i}_dy, floor_z) from the CG. Horizontal mount forces act on the body
through roll and pitch (lever floor_z) only: there is no surge or sway degree of freedom.

excitation_mode 0: the wheel inputs are road elevation under each tyre. excitation_mode 1
(axle, as the thesis drove its ADAMS model with measured axle-head signals): the wheel inputs
are the prescribed unsprung motions, the tyres are bypassed and the unsprung states stay 0.

Defaults (assumed, ~3.5 t light-van ambulance, docs/design.md §5): sprung 2700 kg,
Iyy 5500 kg m², Ixx 1500 kg m², a = 1.6 m, b = 1.7 m, track 1.7 m, springs 70 / 100 kN/m and
dampers 4.5 / 5.5 kN s/m per front / rear corner, unsprung 110 / 180 kg per corner, tyres
300 kN/m. Undamped natural frequencies (eigenvalues of the linear model, road mode):
body bounce 1.50 Hz, roll 1.78 Hz, pitch 1.86 Hz; wheel hop rear 7.55 / 7.58 Hz and front
9.25 / 9.26 Hz (anti-phase tramp / in-phase hop). Uncoupled closed-form estimates: bounce
1.57, roll 1.79, pitch 1.83, hop rear 7.50 and front 9.23 Hz (tests/test_vehicle.py). With
the default dampers the body modes have about 24-25 % and the wheel-hop modes 36-39 % of
critical damping. The rear hop lies a little below the 8-12 Hz a light van usually shows (heavy
rear axle).

Stepping: when the step is linear (symmetric dampers and no tyre tensile at either end of the
step) the states advance by the exact discretisation (LinearStepper); otherwise by RK4 over
the full nonlinear ``derivatives`` (Component.do_step). ``derivatives`` is always the full
model. A lift-off that starts and ends inside one step is not detected (use steps well below
the wheel-hop period, e.g. ≤ 2 ms).
"""
from __future__ import annotations

from operator import mul

import numpy as np

from . import ports
from .component import Component, Param, Port, State
from .isolators.base import STATIC_LOAD
from .layout import DEFAULT_MOUNTS, LinearSteppingMixin, mount_layout_params, probe_affine

N = ports.N_MOUNTS
_ROAD = ports.road_outputs()
_FORCES = ports.mount_forces("deck_force")
_MOTION = ports.mount_motion("mount", accel=True)
_BODY = ["body_z", "body_roll", "body_pitch", "body_vz", "body_az"]


def _unit(name: str) -> str:
    if name.startswith("wheel"):
        return "m/s" if name.endswith("_vz") else "m"
    if name.startswith("body"):
        return {"body_z": "m", "body_roll": "rad", "body_pitch": "rad", "body_vz": "m/s",
                "body_az": "m/s2"}[name]
    tail = name.split("_", 1)[1]  # x | vx | ax
    return {"v": "m/s", "a": "m/s2"}.get(tail[0], "m")


class Vehicle(LinearSteppingMixin, Component):
    """7-DOF ride model of a light-van ambulance (module docstring for the equations).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """
    NAME = "Vehicle"
    DESCRIPTION = ("7-DOF ride model (heave, roll, pitch, four unsprung masses) with floor "
                   "motion at the stretcher mounts and two-way mount forces")
    PARAMETERS = tuple([
        Param("sprung_mass", 2700.0, "kg", 100.0, 50000.0, "sprung (body) mass"),
        Param("Ixx", 1500.0, "kg.m2", 1.0, 1e6, "body roll inertia about the CG"),
        Param("Iyy", 5500.0, "kg.m2", 1.0, 1e6, "body pitch inertia about the CG"),
        Param("a", 1.6, "m", 0.1, 10.0, "CG to front axle"),
        Param("b", 1.7, "m", 0.1, 10.0, "CG to rear axle"),
        Param("track", 1.7, "m", 0.3, 5.0, "track width (same front and rear)"),
        Param("k_front", 70e3, "N/m", 0.0, 1e8, "suspension rate per front corner"),
        Param("k_rear", 100e3, "N/m", 0.0, 1e8, "suspension rate per rear corner"),
        Param("c_front", 4.5e3, "N.s/m", 0.0, 1e6,
              "damping per front corner (mean of bump and rebound)"),
        Param("c_rear", 5.5e3, "N.s/m", 0.0, 1e6,
              "damping per rear corner (mean of bump and rebound)"),
        Param("damper_rebound_ratio", 1.0, "", 0.1, 10.0,
              "rebound / bump damping ratio (1 = symmetric linear damper)"),
        Param("unsprung_front", 110.0, "kg", 1.0, 5000.0, "unsprung mass per front corner"),
        Param("unsprung_rear", 180.0, "kg", 1.0, 5000.0, "unsprung mass per rear corner"),
        Param("tyre_k", 300e3, "N/m", 1e3, 1e9, "tyre vertical stiffness"),
        Param("tyre_c", 0.0, "N.s/m", 0.0, 1e5, "tyre vertical damping"),
        Param("tyre_liftoff", 1, "", 0, 1,
              "1: a tyre carries no tension (wheel may leave the road); 0: linear tyre",
              "boolean"),
        Param("excitation_mode", 0, "", 0, 1,
              "0: wheel inputs are road elevation under the tyres; 1: they are prescribed "
              "axle (unsprung) motion and the tyres are bypassed", "integer"),
        Param("stretcher_x", -1.2, "m", -10.0, 10.0,
              "stretcher centre forward of the body CG"),
        Param("stretcher_y", 0.0, "m", -3.0, 3.0, "stretcher centre left of the body CG"),
        Param("floor_z", -0.3, "m", -3.0, 3.0,
              "floor (mount plane) height above the body CG"),
        *mount_layout_params(),
        Param("g", 9.81, "m/s2", 0.0, 20.0, "gravity (static tyre loads for lift-off)"),
    ])
    INPUTS = tuple(Port(n, _unit(n), "road elevation (rate) under the wheel, or prescribed "
                        "axle motion in excitation_mode 1") for n in _ROAD) + tuple(
        Port(n, "N", "force of isolator i on the deck (the floor takes its reaction)") for n in _FORCES)
    OUTPUTS = tuple(Port(n, _unit(n), "floor motion at the mount") for n in _MOTION) + (
        Port("floor_az", "m/s2", "floor vertical acceleration under the stretcher centre"),
    ) + tuple(Port(n, _unit(n), "body CG state") for n in _BODY)
    STATES = tuple(State(n, u) for n, u in (  # the FMU registers them as state.<name>
        ("body_z", "m"), ("body_roll", "rad"), ("body_pitch", "rad"),
        ("unsprung_fl_z", "m"), ("unsprung_fr_z", "m"), ("unsprung_rl_z", "m"),
        ("unsprung_rr_z", "m"),
        ("body_vz", "m/s"), ("body_roll_rate", "rad/s"), ("body_pitch_rate", "rad/s"),
        ("unsprung_fl_vz", "m/s"), ("unsprung_fr_vz", "m/s"), ("unsprung_rl_vz", "m/s"),
        ("unsprung_rr_vz", "m/s")))
    # Accelerations see the mount forces directly, and in axle mode the prescribed wheel
    # motion too (declared for both modes: the mode is a parameter, the declaration static).
    FEEDTHROUGH = {
        **{n: tuple(_ROAD + _FORCES) for n in _MOTION if n.split("_")[1][0] == "a"},
        "floor_az": tuple(_ROAD + _FORCES),
        "body_az": tuple(_ROAD + [f for f in _FORCES if f.endswith("_z")]),
    }

    # ---- setup ----------------------------------------------------------------------
    def setup(self) -> None:
        p = self.p
        a, b, t2 = p["a"], p["b"], 0.5 * p["track"]
        self._cx = (a, a, -b, -b)
        self._cy = (t2, -t2, t2, -t2)
        self._k = (p["k_front"],) * 2 + (p["k_rear"],) * 2
        rho = p["damper_rebound_ratio"]
        cs = (p["c_front"],) * 2 + (p["c_rear"],) * 2
        self._cmean = cs
        self._cbump = tuple(2.0 * c / (1.0 + rho) for c in cs)
        self._creb = tuple(2.0 * c * rho / (1.0 + rho) for c in cs)
        self._asym = rho != 1.0
        self._mu_inv = (1.0 / p["unsprung_front"],) * 2 + (1.0 / p["unsprung_rear"],) * 2
        self._ms_inv, self._ixx_inv, self._iyy_inv = (
            1.0 / p["sprung_mass"], 1.0 / p["Ixx"], 1.0 / p["Iyy"])
        self._axle = p["excitation_mode"] == 1
        self._lift = bool(p["tyre_liftoff"]) and not self._axle
        self._rx = tuple(p["stretcher_x"] + p[f"mount{i}_dx"] for i in range(1, N + 1))
        self._ry = tuple(p["stretcher_y"] + p[f"mount{i}_dy"] for i in range(1, N + 1))
        self._rz = p["floor_z"]
        self._rxy = tuple(zip(self._rx, self._ry))
        self._stretcher = (p["stretcher_x"], p["stretcher_y"])
        # generalised-force coefficients of the 12 deck force components: the floor takes
        # their reaction −F, so r × (−F)
        rz = self._rz
        self._qcoef = (
            tuple(c for i in range(N) for c in (0.0, 0.0, -1.0)),
            tuple(c for i in range(N) for c in (0.0, rz, -self._ry[i])),
            tuple(c for i in range(N) for c in (-rz, 0.0, self._rx[i])))
        self._set_reference(getattr(self, "_u_ref", [0.0] * len(_FORCES)))

    # ---- model ----------------------------------------------------------------------
    # The equations work on the reduced input w = [z_r1..4, ż_r1..4, Qz, Qroll, Qpitch]: the
    # 12 mount forces only ever enter through three generalised-force deviations (r × ΔF).
    def _reduce(self, u):
        f = u[8:8 + 3 * N]
        cz, cr, cp = self._qcoef
        return [u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7],
                sum(map(mul, cz, f)) - self._qref[0],
                sum(map(mul, cr, f)) - self._qref[1],
                sum(map(mul, cp, f)) - self._qref[2]]

    def _corner_forces(self, x, w, linear=False):
        """Suspension force on the body per corner (positive up)."""
        z, ph, th, vz, wp, wt = x[0], x[1], x[2], x[7], x[8], x[9]
        if self._axle:
            zu, vu = w[0:4], w[4:8]
        else:
            zu, vu = x[3:7], x[10:14]
        asym = self._asym and not linear
        F = []
        for j in range(4):
            xj, yj = self._cx[j], self._cy[j]
            dv = vz + wp * yj - wt * xj - vu[j]
            if asym:
                c = self._cbump[j] if dv < 0.0 else self._creb[j]
            else:
                c = self._cmean[j]
            F.append(-self._k[j] * (z + ph * yj - th * xj - zu[j]) - c * dv)
        return F

    def _body_acc(self, F, w):
        """Body heave, roll and pitch accelerations from corner forces and mount loads."""
        cx, cy = self._cx, self._cy
        F0, F1, F2, F3 = F
        return ((F0 + F1 + F2 + F3 + w[8]) * self._ms_inv,
                (cy[0] * F0 + cy[1] * F1 + cy[2] * F2 + cy[3] * F3 + w[9]) * self._ixx_inv,
                (w[10] - cx[0] * F0 - cx[1] * F1 - cx[2] * F2 - cx[3] * F3) * self._iyy_inv)

    def _tyre_forces(self, x, w, clip=True):
        """Dynamic tyre force on each wheel (static load excluded), lift-off applied."""
        kt, ct = self.p["tyre_k"], self.p["tyre_c"]
        T = []
        for j in range(4):
            f = kt * (w[j] - x[3 + j]) + ct * (w[4 + j] - x[10 + j])
            if clip and self._lift and self._tyre0[j] + f < 0.0:
                f = -self._tyre0[j]  # airborne: the tyre carries nothing
            T.append(f)
        return T

    def _fw(self, x, w, linear=False):
        F = self._corner_forces(x, w, linear)
        zdd, pdd, tdd = self._body_acc(F, w)
        if self._axle:
            return [x[7], x[8], x[9], 0.0, 0.0, 0.0, 0.0, zdd, pdd, tdd, 0.0, 0.0, 0.0, 0.0]
        T = self._tyre_forces(x, w, clip=not linear)
        mi = self._mu_inv
        return [x[7], x[8], x[9], x[10], x[11], x[12], x[13], zdd, pdd, tdd,
                (T[0] - F[0]) * mi[0], (T[1] - F[1]) * mi[1],
                (T[2] - F[2]) * mi[2], (T[3] - F[3]) * mi[3]]

    def derivatives(self, t, x, u):
        """Full nonlinear model (asymmetric dampers, tyre lift-off).

        Parameters and returns as ``Component.derivatives``.
        """
        return self._fw(x, self._reduce(u))

    def linear_matrices(self):
        """(A, B, b) of dx/dt = A x + B u + b in the full inputs u (mean damping, no lift-off).

        b = −B_F·u_ref carries the static reference forces taken at initialisation.

        Returns
        -------
        tuple of numpy.ndarray
            (A (14, 14), B (14, n_inputs), b (14,)).
        """
        return probe_affine(lambda x, u: self._fw(x, self._reduce(u), linear=True),
                            len(self.STATES), len(self.INPUTS))

    def _static_tyre_loads(self):
        """Static tyre compression per corner under gravity plus the reference mount forces."""
        if self._axle:
            return (0.0,) * 4
        A, B, b = self.linear_matrices()
        g = self.p["g"]
        grav = np.array([-g, 0.0, 0.0, -g, -g, -g, -g])  # accelerations (velocity rows)
        # A_vq q + grav + B_F u_ref = 0 with B_F u_ref = −b
        # lstsq: no exception for a degenerate parameter set (e.g. all springs zero)
        q = np.linalg.lstsq(A[7:, :7], b[7:] - grav, rcond=None)[0]
        return tuple(float(-self.p["tyre_k"] * q[3 + j]) for j in range(4))

    def static_tyre_loads(self):
        """Static tyre loads used for lift-off.

        Returns
        -------
        tuple of float
            fl, fr, rl, rr (N, compression positive).
        """
        return list(self._tyre0)

    def _set_reference(self, forces):
        self._u_ref = [float(v) for v in forces]
        self._qref = tuple(sum(map(mul, c, self._u_ref)) for c in self._qcoef)
        self._lin_invalidate()
        self._tyre0 = self._static_tyre_loads()

    def extra_state(self):
        """The static force reference taken at initialisation (FMU state)."""
        return {"u_ref": list(self._u_ref)}

    def set_extra_state(self, state):
        self._set_reference(state["u_ref"])

    def input_start_values(self) -> list[float]:
        """Flat road, and the default stretcher's weight carried at each mount (the
        isolator's force on the deck, +static_load): a master that sets the mount forces
        only from the first step then gives no step load with the default stretcher.

        Parameters and returns as ``Component.input_start_values``.
        """
        return [STATIC_LOAD if name.startswith("deck_force") and name.endswith("_z") else 0.0
                for name in self.input_names()]

    def initialize(self, t0, u):
        """Take the mount forces at t0 as the static reference; start in equilibrium.

        If the wheel inputs are not zero at t0 the states start at the static equilibrium on
        that road (or axle) position, so constant inputs give no motion at all.

        Parameters and returns as ``Component.initialize``.
        """
        super().initialize(t0, u)
        self._set_reference(u[8:8 + 3 * N])
        zr = [float(v) for v in u[0:4]]
        if any(zr):
            A, B, b = self.linear_matrices()
            q = np.linalg.lstsq(A[7:, :7], -(B[7:, 0:4] @ np.array(zr)), rcond=None)[0]
            self.x = [float(v) for v in q] + [0.0] * 7

    # ---- stepping -------------------------------------------------------------------
    def do_step(self, t, h, u):
        """Exact linear step (LinearSteppingMixin) when possible, else RK4 on the nonlinear
        model (asymmetric dampers, or a tyre leaving the road during the step).

        Parameters and returns as ``Component.do_step``.
        """
        if self._asym or h <= 0.0 or self._fast_step_outputs(h, u) is None:
            Component.do_step(self, t, h, u)

    def step_outputs(self, t, h, u):
        """do_step + outputs at t + h (Component.step_outputs) as one matrix product when
        the step is linear; otherwise the nonlinear step and the output map.

        Parameters and returns as ``Component.step_outputs``.
        """
        if not (self._asym or h <= 0.0):
            y = self._fast_step_outputs(h, u)
            if y is not None:
                return y
        Component.do_step(self, t, h, u)  # a tyre-load row < 0: a tyre lifts off
        return self.outputs(t + h, self.extrapolated_inputs(u))

    def _check_rows(self, W):
        """With lift-off on: the 8 tyre loads t0 + kt·(z_road − z_wheel) + ct·(ż_road − ż_wheel)
        at the start of the step and at its end (road extrapolated to 2u − u_prev), as rows
        over [x; u; u_prev; 1]; one < 0 means a tyre leaves the road during the step."""
        if not self._lift:
            return None
        n, m = len(self.STATES), len(self.INPUTS)
        kt, ct = self.p["tyre_k"], self.p["tyre_c"]
        S = np.zeros((4, W.shape[1]))
        E = np.zeros((4, W.shape[1]))
        for j in range(4):
            S[j, 3 + j], S[j, 10 + j] = -kt, -ct
            S[j, n + j], S[j, n + 4 + j] = kt, ct
            S[j, -1] = E[j, -1] = self._tyre0[j]
            E[j, n + j], E[j, n + 4 + j] = 2.0 * kt, 2.0 * ct
            E[j, n + m + j], E[j, n + m + 4 + j] = -kt, -ct
            E[j] -= kt * W[3 + j] + ct * W[10 + j]
        return np.vstack([S, E])

    def output_map(self, t, x, u):
        if self._asym:
            return self._outputs_py(x, u)
        return self._linear_outputs(x, u)

    def _outputs_py(self, x, u):
        """Output map in plain Python (the reference for the matrix shortcut)."""
        w = self._reduce(u)
        zdd, pdd, tdd = self._body_acc(self._corner_forces(x, w), w)
        z, ph, th, vz, wp, wt = x[0], x[1], x[2], x[7], x[8], x[9]
        rz = self._rz
        mx, mvx, max_ = th * rz, wt * rz, tdd * rz
        my, mvy, may = -ph * rz, -wp * rz, -pdd * rz
        out = []
        for rx, ry in self._rxy:
            out += (mx, my, z + ph * ry - th * rx,
                    mvx, mvy, vz + wp * ry - wt * rx,
                    max_, may, zdd + pdd * ry - tdd * rx)
        sx, sy = self._stretcher
        out += (zdd + pdd * sy - tdd * sx, z, ph, th, vz, zdd)
        return out
