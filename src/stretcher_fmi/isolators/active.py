"""ActiveSkyhook isolator: the ideal active-force isolator, the upper bound.

Per mount, along local z: SelfLevelling's levelled soft spring kz and damper cz, plus a force
actuator between floor and deck. With l the local z extension from the levelled state, l̇ its
rate (deck end minus floor end) and v the absolute deck-end velocity along local z:

    command     f_cmd = clip(−c_sky·v − c_rel·l̇, ±act_force_max)
    lag         ḟ = 2π·act_bandwidth·(f_cmd − f)            (state ``act{i}_f``)
    delivered   f_a = clip(f, ±act_force_max), then |f_a·l̇| ≤ act_power_max
    force       f_z = SelfLevelling's law + f_a
    power       P = f_a·l̇  (W; > 0: the actuator supplies energy)

``act_bandwidth`` = 0 is an ideal actuator (f = f_cmd at once, stateless). With no lag and no
limits, a deck mass m on one mount with the levelling frozen has the skyhook transmissibility
|X/Z| = |kz + jω·cz| / |kz − mω² + jω·(cz + c_sky)| (tests/test_active_variant.py).
The actuator carries no static load (the levelled spring does), so it starts at f = 0.

Assumed defaults (no measured actuator behind them): an electromagnetic linear actuator of
the class used in active seat suspensions (voice coil / tubular linear motor): peak force
400 N per mount (1.4 times the 282 N static load of 115 kg on 4 mounts), closed-loop force
bandwidth 20 Hz, drive rating 50 W per mount. Spring and gains from a 10 s screen on both
roads (75 kg, monolithic): kz = 4000 N/m (the levelling actuator takes up the 71 mm static
compression), cz = 300 N s/m and c_sky = 500 N s/m (ζ = 0.44 passive, 0.74 skyhook under
28.75 kg), c_rel = 0: η = 65 % on both roads with no limiter contact; the soft 2737 N/m
spring or a larger c_sky gains little η and hits the 20 mm limiter on gravel (skyhook
damping does not restrain the relative travel). On gravel (a_w,z floor ≈ 0.7 m/s²) the
actuator stays far below its limits (``run`` prints the mean and peak power).
"""
from __future__ import annotations

import math
from dataclasses import replace

from ..component import Param, Port, State
from .base import N, IsolatorBase
from .elements import active_force_command, actuator_delivered_force
from .selflevelling import SelfLevelling
from .variants import SemiActive

_DEFAULTS = {"kz": 4000.0, "cz": 300.0}  # spring and damper (module docstring)


def _extra_outputs():
    out = []
    for i in range(1, N + 1):
        out.append(Port(f"actuator{i}_power", "W",
                        f"mechanical power the actuator of mount {i} delivers (> 0: supplies)"))
    for i in range(1, N + 1):
        out.append(Port(f"actuator{i}_force", "N", f"actuator force of mount {i} on the deck"))
    return tuple(out)


def _extra_feedthrough():
    dep = dict(IsolatorBase.FEEDTHROUGH)
    for i in range(1, N + 1):
        mine = dep[f"force{i}_z"]
        dep[f"actuator{i}_power"] = mine
        dep[f"actuator{i}_force"] = mine
    return dep


class ActiveSkyhook(SelfLevelling):
    """SelfLevelling plus a lagging, force- and power-limited skyhook actuator (module doc).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """

    NAME = "ActiveSkyhook"
    DESCRIPTION = "levelled soft spring with a skyhook force actuator (lag, force and power limits)"
    PARAMETERS = tuple(replace(p, default=_DEFAULTS[p.name]) if p.name in _DEFAULTS else p
                       for p in SelfLevelling.PARAMETERS) + (
        Param("c_sky", 500.0, "N.s/m", 0.0, 1e6, "skyhook gain: f_cmd = -c_sky*v_deck ..."),
        Param("c_rel", 0.0, "N.s/m", -1e6, 1e6, "... - c_rel*(deck - floor velocity)"),
        Param("act_bandwidth", 20.0, "Hz", 0.0, 1e4,
              "actuator force bandwidth (first-order lag; 0: ideal, no lag)"),
        Param("act_force_max", 400.0, "N", 0.0, 1e9, "actuator force limit |f|, per mount"),
        Param("act_power_max", 50.0, "W", 0.0, 1e9,
              "actuator power limit |f * l-dot|, per mount"),
    )
    STATES = SelfLevelling.STATES + tuple(
        State(f"act{i}_f", "N", f"actuator force state of mount {i} (lags its command)")
        for i in range(1, N + 1))
    OUTPUTS = IsolatorBase.OUTPUTS + _extra_outputs()
    FEEDTHROUGH = _extra_feedthrough()

    _velocities = staticmethod(SemiActive._velocities)

    def _z_setup(self):
        super()._z_setup()
        p = self.p
        self._act = (p["c_sky"], p["c_rel"], p["act_force_max"], p["act_power_max"])
        self._bw = p["act_bandwidth"]
        self._fa = [0.0] * N  # delivered forces of the last output_map call
        self._lag_exact = False  # do_step: the lag advances exactly, not by RK4

    def _active_states(self):
        return super()._active_states() or self._bw > 0.0

    def _actuator(self, m, wz, x, u):
        """Delivered actuator force of mount m (lagging state, or the command if ideal)."""
        c_sky, c_rel, f_max, p_max = self._act
        if self._bw > 0.0:
            f = x[N + m.j]
        else:
            f = active_force_command(self._velocities(m, u)[1], wz, c_sky, c_rel, f_max)
        return actuator_delivered_force(f, wz, f_max, p_max)

    def _fz(self, m, lz, wz, x, u):
        fa = self._actuator(m, wz, x, u)
        self._fa[m.j] = fa
        return super()._fz(m, lz, wz, x, u) + fa

    def output_map(self, t, x, u):
        """``IsolatorBase.output_map`` then ``actuator{i}_power`` = f_a·l̇ (W) and
        ``actuator{i}_force`` = f_a (N); 0 for an absent mount.

        Parameters and returns as ``IsolatorBase.output_map``.
        """
        fa = self._fa = [0.0] * N
        y = super().output_map(t, x, u)
        power = [0.0] * N
        for m in self._mounts:
            power[m.j] = fa[m.j] * self._velocities(m, u)[0]
        return y + power + fa

    def _commands(self, u):
        c_sky, c_rel, f_max, _ = self._act
        cmd = [0.0] * N
        for m in self._mounts:
            wz, va = self._velocities(m, u)
            cmd[m.j] = active_force_command(va, wz, c_sky, c_rel, f_max)
        return cmd

    def derivatives(self, t, x, u):
        """SelfLevelling's ṡ, then ḟ = 2π·bw·(f_cmd − f) per mount (0 if ideal, or while
        do_step advances the lag exactly).

        Parameters and returns as ``Component.derivatives``.
        """
        dxdt = super().derivatives(t, x, u) + [0.0] * N
        if self._bw > 0.0 and not self._lag_exact:
            w = 2.0 * math.pi * self._bw
            for j, f_cmd in enumerate(self._commands(u)):
                dxdt[N + j] = w * (f_cmd - x[N + j])
        return dxdt

    def do_step(self, t, h, u):
        """SelfLevelling's step (levelling by RK4), with the lag advanced exactly by its
        response to the command at mid-step (inputs extrapolated there), as SemiActive's
        valve: f ← f_cmd + (f − f_cmd)·e^(−2π·bw·dt) per sub-step, a convex combination, so
        |f| ≤ act_force_max for any step.

        Parameters
        ----------
        t, h : float
            Step start and length (s).
        u : list of float
            Inputs at t, in INPUTS order.
        """
        if self._bw <= 0.0:
            super().do_step(t, h, u)
            return
        r = self.input_rates(h, u)  # before the step commits u
        f = self.x[N:]
        self._lag_exact = True
        try:
            super().do_step(t, h, u)
        finally:
            self._lag_exact = False
        n = self.p["substeps"]
        dt = h / n
        decay = math.exp(-2.0 * math.pi * self._bw * dt)
        for k in range(n):
            tm = (k + 0.5) * dt
            for j, target in enumerate(self._commands([a + b * tm for a, b in zip(u, r)])):
                f[j] = target + (f[j] - target) * decay
        self.x = self.x[:N] + f


__all__ = ["ActiveSkyhook"]
