"""SelfLevelling isolator (Leyshon & Stammers 1986 style ride height).

Per mount, along local z: a soft linear spring kz and damper cz in parallel, standing on a
slow actuator whose extension s raises the spring's base point. With l the deck height
deviation from its set height (local z extension of the mount from the levelled state):

    force on deck   f_z = kz·(s − D) − cz·(l̇ − ṡ),  D = l (the set height is D = 0)
    actuator        ṡ = clip(−l/τ, ±level_rate), held when s is at 0 or level_stroke

At rest the actuator sits at s0 = W_z/kz (W_z the mount's static load along local z), so
the deck is at its set height and the reported static deflection ``defl{i}_z`` is 0 whatever
the load; setup() refuses loads needing s0 outside [0, level_stroke]. The state
``level{i}_s`` is s − s0 (0 at the start). For a quasi-static spring the height error decays
as e^(−t/τ) after a load step (the coupled mass-spring-actuator cubic
m·λ³ + cz·λ² + (kz + cz/τ)·λ + kz/τ = 0 has its slow root near −1/(τ + cz/kz)).
``level_frozen`` = 1 holds the actuator (passive soft spring, for comparison).
Local x and y: wire rope springs as in every variant.

Assumed defaults: kz = 2737 N/m (the thesis's soft optimum, 103 mm of pre-compression taken up
by the actuator), cz = 300 N s/m (ζ ≈ 0.5 under 28.75 kg), τ = 10 s, 5 mm/s, 150 mm stroke.
"""
from __future__ import annotations

from dataclasses import replace

from ..component import Param, State
from .base import N, IsolatorBase, common_params
from .elements import levelling_rate


def levelling_params(**defaults) -> tuple[Param, ...]:
    """The levelling actuator's parameters (SelfLevelling and the variants built on it).

    Parameters
    ----------
    **defaults
        New default values by parameter name (e.g. ``level_stroke=0.03``).

    Returns
    -------
    tuple of Param
        ``level_tau``, ``level_rate``, ``level_stroke``, ``level_frozen``.
    """
    ps = (
        Param("level_tau", 10.0, "s", 0.1, 1e4, "levelling time constant τ"),
        Param("level_rate", 0.005, "m/s", 1e-6, 1.0, "actuator rate limit"),
        Param("level_stroke", 0.15, "m", 1e-3, 1.0, "actuator stroke, s in [0, stroke]"),
        Param("level_frozen", 0, "", 0, 1, "1: actuator held at its static position",
              "boolean"),
    )
    for name in defaults:
        if name not in {p.name for p in ps}:
            raise KeyError(name)
    return tuple(replace(p, default=defaults[p.name]) if p.name in defaults else p for p in ps)


LEVEL_STATES = tuple(State(f"level{i}_s", "m",
                           f"levelling actuator extension of mount {i} minus its static value")
                     for i in range(1, N + 1))


class LevellingActuator:
    """The slow levelling actuator of each mount: its rate law, stepping with the stroke's end
    stops and the usage report. A mixin before an ``IsolatorBase`` subclass whose
    ``_z_setup`` sets ``self._lv = (k, c, τ, rate, stroke, frozen)`` and whose ``_z_static``
    fills ``self._s0`` (static extension per mount); the actuator states are x[0:N]."""

    def _active_states(self):
        return not self.p["level_frozen"]

    def _rate(self, j, lz, xj):
        kz, cz, tau, rate, stroke, frozen = self._lv
        if frozen:
            return 0.0
        return levelling_rate(lz, self._s0[j] + xj, tau, rate, stroke)

    @staticmethod
    def _local_z(m, u):
        """Local z extension of mount ``m`` (a ``Mount``) for inputs u."""
        bi, ti = m.bi, m.ti
        dz = u[ti + 2] - u[bi + 2]
        if m.ident:
            return dz
        return m.r02 * (u[ti] - u[bi]) + m.r12 * (u[ti + 1] - u[bi + 1]) + m.r22 * dz

    def derivatives(self, t, x, u):
        """ṡ per mount (``_rate``: levelling_rate of the local z height error; 0 when frozen).

        Parameters and returns as ``Component.derivatives`` (the N actuator rates).
        """
        dxdt = [0.0] * N
        for m in self._mounts:
            j = m.j
            dxdt[j] = self._rate(j, self._local_z(m, u), x[j])
        return dxdt

    # ---- stepping with stroke bookkeeping ------------------------------------------
    def reset(self):
        """Base reset and fresh stroke-usage bookkeeping.
        """
        super().reset()
        self._start_usage()

    def initialize(self, t0, u):
        """Base initialize and fresh stroke-usage bookkeeping.

        Parameters
        ----------
        t0 : float
            Start time (s).
        u : list of float
            Inputs in INPUTS order.
        """
        super().initialize(t0, u)
        self._start_usage()

    def _start_usage(self):
        self._usage = [[s, s, 0.0] for s in self._s0]  # s_min, s_max, time rate-limited
        self._time = 0.0

    def do_step(self, t, h, u):
        """Base step, then each actuator clamped to [0, level_stroke] (RK4 may overshoot an end
        stop by O(rate·h)) and its usage recorded (range of s, time at the rate limit).

        Parameters
        ----------
        t, h : float
            Step start and length (s).
        u : list of float
            Inputs at t, in INPUTS order.
        """
        x_old = self.x
        super().do_step(t, h, u)
        stroke, rate = self._lv[4], self._lv[3]
        x = self.x
        for j, use in enumerate(self._usage):  # use = [s_min, s_max, time rate-limited]
            s = self._s0[j] + x[j]
            if s > stroke:  # RK4 may overshoot an end stop by O(rate·h): clamp
                s = stroke
            elif s < 0.0:
                s = 0.0
            x[j] = s - self._s0[j]
            use[0], use[1] = min(use[0], s), max(use[1], s)
            if h > 0.0 and abs(x[j] - x_old[j]) >= rate * h * (1.0 - 1e-9):
                use[2] += h  # moved at the rate limit throughout the step
        self._time += h

    def extra_state(self):
        """Usage bookkeeping for the FMU state (fmu_glue), so rollback restores the report.

        Returns
        -------
        dict
            ``usage`` (per mount [s_min, s_max, time rate-limited]) and ``time`` (s).
        """
        return {"usage": [list(use) for use in self._usage], "time": self._time}

    def set_extra_state(self, state):
        """Restore what ``extra_state`` returned.

        Parameters
        ----------
        state : dict
            As returned by ``extra_state``.
        """
        self._usage = [list(use) for use in state["usage"]]
        self._time = state["time"]

    def stroke_total(self, x=None) -> list[float]:
        """Actuator extension s = s0 + state per mount.

        Parameters
        ----------
        x : list of float, optional
            States (default: the current ones).

        Returns
        -------
        list of float
            s per mount (m).
        """
        x = self.x if x is None else x
        return [s0 + xi for s0, xi in zip(self._s0, x)]

    def levelling_report(self) -> list[dict]:
        """Per mount: static extension s0, range of s seen in do_step, the stroke fraction used
        (max s / level_stroke) and the fraction of time spent at the rate limit.

        Returns
        -------
        list of dict
            Keys ``mount``, ``s0`` (m), ``s_min`` (m), ``s_max`` (m), ``stroke_used``,
            ``rate_limited``.
        """
        stroke = self._lv[4]
        rep = []
        for j, (lo, hi, t_lim) in enumerate(self._usage):
            rep.append({"mount": j + 1, "s0": self._s0[j], "s_min": lo, "s_max": hi,
                        "stroke_used": hi / stroke,
                        "rate_limited": t_lim / self._time if self._time > 0 else 0.0})
        return rep


class SelfLevelling(LevellingActuator, IsolatorBase):
    """Soft spring + damper on a slow height-restoring actuator (module doc).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """

    NAME = "SelfLevelling"
    DESCRIPTION = "soft spring and damper on a slow levelling actuator (ride height control)"
    PARAMETERS = common_params(kz=2737.0, cz=300.0) + levelling_params()
    STATES = LEVEL_STATES

    def _z_setup(self):
        p = self.p
        self._s0 = [0.0] * N
        self._lv = (p["kz"], p["cz"], p["level_tau"], p["level_rate"],
                    p["level_stroke"], bool(p["level_frozen"]))
        if p["kz"] <= 0.0:
            self._problem("kz", "must be > 0 for the self-levelling spring")

    def _z_static(self, j, tz):
        kz, stroke = self.p["kz"], self.p["level_stroke"]
        s0 = tz / kz if kz > 0.0 else 0.0
        if not 0.0 <= s0 <= stroke:
            self._problem("level_stroke", f"= {stroke:g} m cannot hold mount {j + 1}: its load "
                                          f"{tz:g} N needs an actuator extension {s0:g} m")
        self._s0[j] = s0
        return 0.0, 0.0, 0.0

    def _fz(self, m, lz, wz, x, u):
        kz, cz = self._lv[0], self._lv[1]
        xj = x[m.j]
        return -kz * (lz - xj) - cz * (wz - self._rate(m.j, lz, xj))
