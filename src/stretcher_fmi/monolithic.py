"""Monolithic reference: the default chain Road -> Vehicle <-> Isolator <-> Occupant as ONE
ODE system, solved by scipy (issue 3, item 4). Tests use it to measure the coupling error of
the fixed-step co-simulation.

Same physics, no FMI: every component is the physics class the FMU wraps, built with the
same parameters, and the coupling is that of ``orchestrator.system.default_connections``:

    Road.wheel_*            -> Vehicle.wheel_*
    Vehicle.mount{i}_{q}{a} -> Isolator.base{i}_{q}{a}      (q = "" | "v", a = x, y, z)
    Occupant.top{i}_{q}{a}  -> Isolator.top{i}_{q}{a}
    Isolator.force{i}_{a}   -> Occupant.force{i}_{a}
    Isolator.force{i}_{a}   -> Vehicle.mount{i}_f{a}        (factor −1: the floor's reaction)

The coupled state is [Vehicle x, Occupant x, Isolator x]. At time t the right-hand side
evaluates, in this order (the only algebraic path runs through the isolator):
1. road outputs (a function of t);
2. vehicle and occupant mount motion (positions and velocities depend on states only);
3. isolator forces from that motion (``output_map``, direct feedthrough);
4. each component's ``derivatives`` with its inputs (the vehicle gets −force).
The co-simulation approximates exactly this with inputs held or extrapolated over a step;
here the forces are exact at every stage of the integrator.

Initialisation repeats what the FMU glue and the master do: check_parameters, setup, reset,
then initialize(t0, u) with the inputs at t0 computed from the zero (static) states, so the
Vehicle takes the isolator's static forces as its reference and a flat road gives no motion.

Recorded signals are every output of every component, keyed "Instance.output" like the
master's recorder (orchestrator.scenario.RECORDED is a subset), at t = k·output_dt.

Not part of any FMU (imports scipy; excluded in orchestrator.fmu_build).
"""
from __future__ import annotations

import math

import numpy as np

from . import ports
from .isolators import VARIANTS
from .occupant import Occupant
from .road import Road
from .vehicle import Vehicle

N = ports.N_MOUNTS
_MOTION = [f"{i}_{q}{a}" for i in range(1, N + 1) for q in ("", "v") for a in ports.AXES]


def _build(cls, params: dict):
    """A component as the FMU glue initialises it (parameters checked, setup, reset)."""
    comp = cls()
    comp.set_parameters(dict(params or {}))
    comp.check_parameters()
    comp.setup()
    comp.reset()
    return comp


class CoupledSystem:
    """The four components and their wiring, with the RHS of the coupled ODE."""

    def __init__(self, params: dict[str, dict], isolator: str = "WireRope", t0: float = 0.0):
        if isolator not in VARIANTS:
            raise KeyError(f"unknown isolator variant '{isolator}' (known: {', '.join(VARIANTS)})")
        self.road = _build(Road, params.get("Road"))
        self.vehicle = _build(Vehicle, params.get("Vehicle"))
        self.isolator = _build(VARIANTS[isolator], params.get("Isolator"))
        self.occupant = _build(Occupant, params.get("Occupant"))
        self.names = {"Road": self.road, "Vehicle": self.vehicle,
                      "Isolator": self.isolator, "Occupant": self.occupant}
        veh_out = Vehicle.output_names()
        occ_out = Occupant.output_names()
        iso_in = self.isolator.input_names()
        # isolator input j <- (source, output index)
        self._iso_from_veh = [(iso_in.index(f"base{m}"), veh_out.index(f"mount{m}")) for m in _MOTION]
        self._iso_from_occ = [(iso_in.index(f"top{m}"), occ_out.index(f"top{m}")) for m in _MOTION]
        iso_out = self.isolator.output_names()
        forces = ports.mount_forces("force")
        self._force_idx = [iso_out.index(f) for f in forces]
        occ_in = Occupant.input_names()
        veh_in = Vehicle.input_names()
        assert [occ_in.index(f) for f in forces] == list(range(len(forces)))
        self._veh_road = [veh_in.index(n) for n in ports.road_outputs()]
        self._veh_force = [veh_in.index(n) for n in ports.mount_forces(style="vehicle")]
        assert self._veh_road == list(range(8)) and self._veh_force == list(range(8, 8 + 3 * N))
        self.n_in_iso = len(iso_in)
        self.nv = len(Vehicle.STATES)
        self.no = len(Occupant.STATES)
        self.ni = len(self.isolator.STATES)
        self._initialize(t0)

    # ---- coupling ----------------------------------------------------------------------
    def _isolator_inputs(self, yv, yo):
        u = [0.0] * self.n_in_iso
        for j, k in self._iso_from_veh:
            u[j] = yv[k]
        for j, k in self._iso_from_occ:
            u[j] = yo[k]
        return u

    def _motion_outputs(self, t, xv, xo, road):
        """Vehicle and occupant outputs with zero force inputs: their positions and
        velocities are exact (states only), their accelerations are not used."""
        yv = self.vehicle.output_map(t, xv, road + [0.0] * (3 * N))
        yo = self.occupant.output_map(t, xo, [0.0] * (3 * N))
        return yv, yo

    def _initialize(self, t0: float) -> None:
        """As Master.initialize + fmu_glue.exit_initialization_mode: inputs at t0 from the
        zero states, then initialize(t0, u) of every component."""
        road = self.road.output_map(t0, [], [])
        self.road.initialize(t0, [])
        xv, xo, xi = self.vehicle.x, self.occupant.x, self.isolator.x
        yv, yo = self._motion_outputs(t0, xv, xo, road)
        ui = self._isolator_inputs(yv, yo)
        f = [self.isolator.output_map(t0, xi, ui)[k] for k in self._force_idx]
        self.isolator.initialize(t0, ui)
        self.occupant.initialize(t0, list(f))
        self.vehicle.initialize(t0, road + [-v for v in f])
        self.x0 = np.array([*self.vehicle.x, *self.occupant.x, *self.isolator.x], float)

    def split(self, x):
        nv, no = self.nv, self.no
        x = list(map(float, x))
        return x[:nv], x[nv:nv + no], x[nv + no:]

    def rhs(self, t, x):
        """d/dt [Vehicle x, Occupant x, Isolator x] with the exact coupling forces."""
        xv, xo, xi = self.split(x)
        road = self.road.output_map(t, [], [])
        yv, yo = self._motion_outputs(t, xv, xo, road)
        ui = self._isolator_inputs(yv, yo)
        yi = self.isolator.output_map(t, xi, ui)
        f = [yi[k] for k in self._force_idx]
        dv = self.vehicle.derivatives(t, xv, road + [-v for v in f])
        do = self.occupant.derivatives(t, xo, f)
        di = self.isolator.derivatives(t, xi, ui) if self.ni else []
        return [*dv, *do, *di]

    def outputs(self, t, x) -> dict[str, list[float]]:
        """Every output of every component at (t, x), keyed by instance."""
        xv, xo, xi = self.split(x)
        road = self.road.output_map(t, [], [])
        yv, yo = self._motion_outputs(t, xv, xo, road)
        ui = self._isolator_inputs(yv, yo)
        yi = self.isolator.output_map(t, xi, ui)
        f = [yi[k] for k in self._force_idx]
        return {"Road": road,
                "Vehicle": self.vehicle.output_map(t, xv, road + [-v for v in f]),
                "Occupant": self.occupant.output_map(t, xo, f),
                "Isolator": yi}

    def labels(self) -> list[str]:
        return [f"{name}.{n}" for name, comp in self.names.items() for n in comp.output_names()]

    def max_step_hint(self) -> float:
        """Time a road table cell lasts (the excitation is a cubic per cell)."""
        rate = getattr(self.road, "_rate", 0.0)
        return 1.0 / rate if rate > 0 else math.inf


def _rk4(f, x0, t_out, h):
    """Classic RK4 at a fixed step h (an integer number of steps per output interval)."""
    x = np.array(x0, float)
    xs = [x.copy()]
    for t_a, t_b in zip(t_out[:-1], t_out[1:]):
        n = max(1, int(round((t_b - t_a) / h)))
        dt = (t_b - t_a) / n
        for k in range(n):
            t = t_a + k * dt
            k1 = np.asarray(f(t, x))
            k2 = np.asarray(f(t + 0.5 * dt, x + 0.5 * dt * k1))
            k3 = np.asarray(f(t + 0.5 * dt, x + 0.5 * dt * k2))
            k4 = np.asarray(f(t + dt, x + dt * k3))
            x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        xs.append(x.copy())
    return np.array(xs)


def simulate_monolithic(params: dict[str, dict], duration: float, output_dt: float,
                        isolator: str = "WireRope", rtol: float = 1e-8, atol: float = 1e-10,
                        max_step: float | None = None, method: str = "DOP853",
                        fixed_step: float = 1e-4, t0: float = 0.0):
    """Solve the coupled chain; return (t, signals) with signals keyed "Instance.output".

    params: instance name -> {parameter: value}, as orchestrator.scenario.parameters_for
    returns it. t = t0 + k·output_dt, k = 0..round(duration/output_dt). method: a solve_ivp
    method ("DOP853", "RK45", "Radau", ...) with rtol/atol and max_step (default: one road
    table cell), or "fixed" for classic RK4 at `fixed_step`.
    """
    from scipy.integrate import solve_ivp

    sys_ = CoupledSystem(params, isolator, t0)
    n_out = int(round(duration / output_dt))
    t_out = t0 + output_dt * np.arange(n_out + 1)
    if method == "fixed":
        X = _rk4(sys_.rhs, sys_.x0, t_out, fixed_step)
    else:
        if max_step is None:
            max_step = sys_.max_step_hint()
        sol = solve_ivp(sys_.rhs, (t_out[0], t_out[-1]), sys_.x0, method=method, t_eval=t_out,
                        rtol=rtol, atol=atol, max_step=max_step)
        if not sol.success:
            raise RuntimeError(f"monolithic reference failed: {sol.message}")
        X = sol.y.T
    labels = sys_.labels()
    rows = np.empty((len(t_out), len(labels)))
    for k, (t, x) in enumerate(zip(t_out, X)):
        out = sys_.outputs(float(t), x)
        rows[k] = [v for name in sys_.names for v in out[name]]
    return t_out, {lab: rows[:, j] for j, lab in enumerate(labels)}
