"""Road component: wheel elevation and its rate under the four wheels (docs/design.md §4, §5).

No inputs, no states: the whole excitation is a pure function of time, precomputed in
setup() (profiles in `road_profiles`, CSV replay in `road_csv`).

Geometry. x is the travel of the front axle, x = v·t with v = speed_kmh/3.6 (so at t = 0 the
front wheels are at the start of the profile, x = 0). Left wheels run on the left track,
right wheels on the right track; the rear wheels run on the SAME tracks a wheelbase behind:
    wheel_fl_z(t) = z_L(v t),   wheel_rl_z(t) = z_L(v t − wheelbase),   (same for right)
so the rear outputs equal the front outputs delayed by exactly wheelbase/v. Rates are
vz = dz/dt = v·dz/dx. For measured axle signals (road_type 3) the four channels are replayed
as recorded (time = t − time[0]); they are not delayed.

Road types: 0 ISO 8608 random (class A..H, left/right coherency, see `road_profiles`),
1 bump, 2 pit (`bump_height` is the height of the bump or the depth of the pit; it starts
`bump_start` m of front-axle travel after t = 0, on both tracks or on one, `bump_side`),
3 CSV replay, 4 flat (all outputs exactly zero).

Start without a step: random profiles and CSV replays are faded in with a cosine ramp over
the first `fade_in` seconds (0 elevation and 0 rate at t = 0; the rear wheels start the ramp
wheelbase/v later, as they reach x = 0). Bumps and pits start on flat road.

Evaluation: nodal elevations and exact one-sided slopes on a uniform grid (in x, or in time
for CSV) are turned into per-cell cubic Hermite coefficients; `output_map` finds the cell by
index = int(c0 + t·rate) — O(1), no search — and evaluates the cubic and its derivative.
The elevation is exact at the nodes and C¹; vz is the exact time derivative of the output z.
Bump/pit grids put nodes exactly on the start, crest and end (>= 20 cells per half length),
so the peak and the length are exact and a triangle is represented exactly.
Before the table start the first node value is held, after its end (t > duration + margin)
the last value is held with vz = 0.

Assumed defaults (docs/design.md §5): gravel = class C at 40 km/h, asphalt = class B at 60 km/h
(the thesis gives no road class); wheelbase 3.3 m, track 1.7 m (the suggested ambulance).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .component import Component, Param, Port
from .errors import InputError, ParameterError
from .ports import road_outputs
from .road_csv import load_axle_csv
from .road_profiles import (CLASS_LETTERS, cell_table, fade_in, hermite_cells,
                            obstacle_nodes, synthesize_track_pair)

RANDOM, BUMP, PIT, CSV, FLAT = range(5)
MAX_CELLS = 500_000   # ~160 MB of table; longer runs need a coarser sample_dx
BACK_MARGIN = 1.0     # m of table behind the rear wheels at t = 0
FRONT_MARGIN = 10.0   # m of table beyond the front wheels at t = duration
OBSTACLE_CELLS = 20   # minimum table cells per half length of a bump / pit

_PARAMS = (
    Param("road_type", 0, "", 0, 4, "0 ISO 8608 random, 1 bump, 2 pit, 3 CSV replay, 4 flat",
          "integer"),
    Param("road_class", 3, "", 1, 8, "ISO 8608 class 1..8 = A..H (class geometric mean "
          "Gd(n0)); 3 = C, assumed for gravel", "integer"),
    Param("speed_kmh", 40.0, "km/h", 1.0, 250.0, "vehicle speed (constant)"),
    Param("duration", 60.0, "s", 0.1, 36000.0, "time span the profile table covers (CSV: "
          "the record's length is used instead)"),
    Param("seed", 1, "", 0, 2 ** 31 - 1, "random seed of the ISO 8608 phases", "integer"),
    Param("wheelbase", 3.3, "m", 0.5, 10.0, "front-to-rear axle distance (rear delay)"),
    Param("track", 1.7, "m", 0.5, 3.0, "left-to-right wheel distance (coherency)"),
    Param("coherence_param", 0.25, "", 0.0, 100.0, "κ: value of n·track at which the "
          "left/right coherency ρ = 1/(1 + (n·track/κ)^p) is 1/2; 0 = independent tracks"),
    Param("coherence_exponent", 2.0, "", 0.5, 10.0, "p of the coherency model"),
    Param("n_min", 0.011, "1/m", 1e-3, 1.0, "lowest spatial frequency synthesised (cycle/m)"),
    Param("n_max", 2.83, "1/m", 0.1, 50.0, "highest spatial frequency synthesised (cycle/m)"),
    Param("fade_in", 1.0, "s", 0.0, 60.0, "cosine fade-in of random / CSV profiles"),
    Param("bump_height", 0.05, "m", 0.0, 0.5, "bump height, or pit depth (positive)"),
    Param("bump_length", 0.5, "m", 0.01, 50.0, "bump / pit length along travel"),
    Param("bump_shape", 0, "", 0, 2, "0 half-sine, 1 triangular, 2 haversine (1 − cos)",
          "integer"),
    Param("bump_start", 5.0, "m", 0.0, 1e5, "front-axle travel before the front wheels "
          "reach the bump / pit"),
    Param("bump_side", 0, "", 0, 2, "0 both tracks, 1 left track only, 2 right only",
          "integer"),
    Param("csv_path", "", "", description="CSV of measured axle signals (time, fl, fr, rl, "
          "rr); relative paths: FMU resources folder first, then the working directory",
          kind="string"),
    Param("csv_kind", 0, "", 0, 1, "CSV channels: 0 acceleration (m/s², integrated), "
          "1 displacement (m)", "integer"),
    Param("csv_highpass", 0.3, "Hz", 0.01, 5.0, "high-pass of the acceleration integration"),
    Param("sample_dx", 0.05, "m", 1e-3, 1.0, "spatial grid of the profile table (cubic "
          "Hermite between nodes; must be <= 1/(4·n_max))"),
)

_OUT_DESC = {"z": ("m", "road elevation under wheel {w} (or prescribed axle displacement)"),
             "vz": ("m/s", "rate of the road elevation under wheel {w} (d/dt of _z)")}


def _port(name: str) -> Port:
    _, w, q = name.split("_")
    unit, desc = _OUT_DESC[q]
    return Port(name, unit, desc.format(w=w))


class Road(Component):
    """Road excitation under the four wheels (module docstring).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """

    NAME = "Road"
    DESCRIPTION = ("Road elevation and rate under four wheels: ISO 8608 random road, bump, "
                   "pit, measured axle signals or flat; rear wheels delayed by wheelbase/speed")
    PARAMETERS = _PARAMS
    INPUTS = ()
    OUTPUTS = tuple(_port(n) for n in road_outputs())
    STATES = ()
    FEEDTHROUGH = {}

    # ---- setup --------------------------------------------------------------------------
    def check_consistency(self) -> None:
        p = self.p
        if p["road_type"] == RANDOM:
            if p["n_min"] >= p["n_max"]:
                raise ParameterError(self.NAME, "n_min", f"= {p['n_min']:g} must be below "
                                     f"n_max = {p['n_max']:g}")
            if p["sample_dx"] > 0.25 / p["n_max"]:
                raise ParameterError(self.NAME, "sample_dx", f"= {p['sample_dx']:g} m is too "
                                     f"coarse for n_max = {p['n_max']:g}: must be <= "
                                     f"1/(4·n_max) = {0.25 / p['n_max']:g} m")
        if p["road_type"] == CSV and not str(p["csv_path"]).strip():
            raise ParameterError(self.NAME, "csv_path", "is empty but road_type = 3 (CSV)")

    def setup(self) -> None:
        self.check_consistency()
        p = self.p
        self._v = p["speed_kmh"] / 3.6
        kind = p["road_type"]
        if kind == CSV:
            self._setup_csv()
        else:
            self._setup_space(kind)

    def _setup_space(self, kind: int) -> None:
        p, v = self.p, self._v
        wb = p["wheelbase"]
        x_back = wb + BACK_MARGIN
        x_end = v * p["duration"] + FRONT_MARGIN
        dx = p["sample_dx"]
        if kind == FLAT:
            dx = x_end + x_back          # two nodes are enough for zero
            x0 = -x_back
        elif kind in (BUMP, PIT):
            # nodes exactly on the bump's start, crest and end (peak and length exact, kinks
            # at nodes) and >= 20 cells per half length (cubic error < 1e-5 of the height)
            half = 0.5 * p["bump_length"]
            m = max(math.ceil(half / dx - 1e-9), OBSTACLE_CELLS)
            dx = half / m
            kb = math.ceil((p["bump_start"] + x_back) / dx)
            x0 = p["bump_start"] - kb * dx
        else:
            x0 = -math.ceil(x_back / dx) * dx  # x = 0 (start of the fade-in) is a node
        n_nodes = int(math.ceil((x_end - x0) / dx)) + 1
        if n_nodes - 1 > MAX_CELLS:
            raise ParameterError(self.NAME, "duration", f"× speed needs {n_nodes - 1} table "
                                 f"cells of sample_dx (limit {MAX_CELLS}); shorten the run or "
                                 f"raise sample_dx")
        x = x0 + dx * np.arange(n_nodes)
        zero = np.zeros(n_nodes)
        if kind == FLAT:
            zl = zr = sl = sr = zero
            sl_l = sr_l = zero
        elif kind == RANDOM:
            _, zl, zr, sl, sr = synthesize_track_pair(
                x[-1] - x0, dx, p["road_class"], p["seed"], p["track"], p["coherence_param"],
                p["coherence_exponent"], p["n_min"], p["n_max"])
            zl, zr, sl, sr = (a[:n_nodes] for a in (zl, zr, sl, sr))
            w, dw = fade_in(x, p["fade_in"] * v)
            zl, sl = w * zl, dw * zl + w * sl
            zr, sr = w * zr, dw * zr + w * sr
            sl_l, sr_l = sl, sr
        else:
            sign = 1.0 if kind == BUMP else -1.0
            xi = half * ((np.arange(n_nodes) - kb) / m)  # travel from the bump start, exact
            z, s_right, s_left = obstacle_nodes(xi, sign * p["bump_height"], p["bump_length"],
                                                p["bump_shape"])
            side = p["bump_side"]
            zl, sl, sl_l = (z, s_right, s_left) if side in (0, 1) else (zero, zero, zero)
            zr, sr, sr_l = (z, s_right, s_left) if side in (0, 2) else (zero, zero, zero)
        table = cell_table(hermite_cells(zl, sl, sl_l, dx), hermite_cells(zr, sr, sr_l, dx))
        self._install(table, table, rate=v / dx, c0=-x0 / dx, rear_cells=wb / dx,
                      first=(zl[0], zr[0], zl[0], zr[0]),
                      last=(zl[-1], zr[-1], zl[-1], zr[-1]))
        self.grid = (x0, dx)  # m: table origin and spacing (for inspection)

    def _resolve_csv(self) -> Path:
        path = Path(str(self.p["csv_path"]).strip())
        res = getattr(self, "resources", None)
        if not path.is_absolute() and res and (Path(res) / path).is_file():
            return Path(res) / path
        return path

    def _setup_csv(self) -> None:
        p = self.p
        kind = ("acceleration", "displacement")[p["csv_kind"]]
        rec = load_axle_csv(self._resolve_csv(), kind, p["csv_highpass"])
        t = rec.dt * np.arange(rec.z.shape[1])
        w, dw = fade_in(t, p["fade_in"])
        z = w * rec.z
        vz = dw * rec.z + w * rec.vz
        cells = [hermite_cells(z[c], vz[c], vz[c], rec.dt) for c in range(4)]
        self._install(cell_table(cells[0], cells[1]), cell_table(cells[2], cells[3]),
                      rate=1.0 / rec.dt, c0=0.0, rear_cells=0.0,
                      first=tuple(z[:, 0]), last=tuple(z[:, -1]))
        self.record = rec
        self.grid = (0.0, rec.dt)  # s

    def _install(self, front, rear_table, *, rate, c0, rear_cells, first, last):
        self._tf, self._tr = front, rear_table
        self._rate, self._c0, self._rear = float(rate), float(c0), float(rear_cells)
        self._ncell = len(front)
        self._first = tuple(float(v) for v in first)
        self._last = tuple(float(v) for v in last)
        # one attribute fetch per output_map call (attribute lookups dominate its cost)
        self._eval = (self._c0, self._rate, self._rear, float(self._ncell), front, rear_table)

    # ---- evaluation -----------------------------------------------------------------------
    def do_step(self, t, h, u):
        """No states: nothing to integrate (outputs are a function of time only).

        Parameters and returns as ``Component.do_step``.
        """
        self._u_prev = list(u)
        self._u_last_rate = [0.0] * len(u)
        self._h_last = h

    def step_outputs(self, t, h, u):
        """No states and no inputs: a step is the outputs at t + h.

        Parameters and returns as ``Component.step_outputs``.
        """
        self._h_last = h
        return self.output_map(t + h, self.x, u)

    def output_map(self, t, x, u):
        """[z_fl, z_fr, z_rl, z_rr, vz_fl, vz_fr, vz_rl, vz_rr] at time t (O(1)).

        Parameters
        ----------
        t : float
            Time (s).
        x, u : list
            Empty (no states, no inputs).

        Returns
        -------
        list of float
            Wheel displacements (m), then their rates (m/s).
        """
        c0, w, rear, ncell, tf, tr = self._eval
        uf = c0 + t * w
        ur = uf - rear
        if ur < 0.0 or uf >= ncell:
            return self._outside(uf, ur)
        i = int(uf)
        k = int(ur)
        f = uf - i
        g = ur - k
        a, b, c, d, e, p, q, r = tf[i]
        A, B, C, D, E, P, Q, R = tr[k]
        f2 = f + f
        f3 = 3.0 * f * f
        g2 = g + g
        g3 = 3.0 * g * g
        return [a + f * (b + f * (c + f * d)), e + f * (p + f * (q + f * r)),
                A + g * (B + g * (C + g * D)), E + g * (P + g * (Q + g * R)),
                (b + f2 * c + f3 * d) * w, (p + f2 * q + f3 * r) * w,
                (B + g2 * C + g3 * D) * w, (P + g2 * Q + g3 * R) * w]

    def _outside(self, uf, ur):
        """Slow path off the table: hold the first / last node value with zero rate."""
        out = [0.0] * 8
        for pair, (table, pos) in enumerate(((self._tf, uf), (self._tr, ur))):
            j = 2 * pair
            if pos < 0.0:
                out[j], out[j + 1] = self._first[j], self._first[j + 1]
            elif pos >= self._ncell:
                out[j], out[j + 1] = self._last[j], self._last[j + 1]
            else:
                i = int(pos)
                f = pos - i
                a, b, c, d, e, p, q, r = table[i]
                out[j] = a + f * (b + f * (c + f * d))
                out[j + 1] = e + f * (p + f * (q + f * r))
                out[4 + j] = (b + 2.0 * f * c + 3.0 * f * f * d) * self._rate
                out[5 + j] = (p + 2.0 * f * q + 3.0 * f * f * r) * self._rate
        return out



_PRESETS = {
    # assumed (docs/design.md §5): the thesis names the roads but gives no ISO class
    "gravel": {"road_type": RANDOM, "road_class": 3, "speed_kmh": 40.0},
    "asphalt": {"road_type": RANDOM, "road_class": 2, "speed_kmh": 60.0},
    "bump": {"road_type": BUMP, "bump_height": 0.05, "bump_length": 0.5, "bump_shape": 0},
    "pit": {"road_type": PIT, "bump_height": 0.05, "bump_length": 0.5, "bump_shape": 0},
    "flat": {"road_type": FLAT},
}
_PRESETS.update({c.lower(): {"road_type": RANDOM, "road_class": k + 1}
                 for k, c in enumerate(CLASS_LETTERS)})


def road_preset(name: str) -> dict:
    """Road parameters of a named case: 'gravel' (class C, 40 km/h), 'asphalt' (class B,
    60 km/h), 'bump', 'pit', 'flat', or an ISO 8608 class letter 'A'..'H' (random road of
    that class). Parameters not in the dict keep their defaults. Case-insensitive.

    Parameters
    ----------
    name : str
        The case.

    Returns
    -------
    dict
        Road parameter -> value.

    Raises
    ------
    InputError
        For an unknown name.
    """
    key = str(name).strip().lower()
    if key not in _PRESETS:
        raise InputError(f"unknown road preset {name!r}; known: gravel, asphalt, bump, pit, "
                         f"flat, A..H")
    return dict(_PRESETS[key])


def road_label(params: dict) -> str:
    """The name of the road a parameter set describes, as `--road` spells it: the first
    preset whose settings (other than the speed) it has ('gravel', 'asphalt', 'bump', ...,
    a class letter), else 'csv' for a replayed record, else 'ISO 8608 class X' / the kind.

    Parameters
    ----------
    params : dict
        Road parameters (missing ones at their defaults).

    Returns
    -------
    str
    """
    p = {s.name: s.default for s in Road.parameter_specs()}
    p.update(params)
    if p["road_type"] == CSV:
        return "csv"
    for name, preset in _PRESETS.items():
        if all(p.get(k) == v for k, v in preset.items() if k != "speed_kmh"):
            return name if len(name) > 1 else f"ISO 8608 class {name.upper()}"
    if p["road_type"] == RANDOM:
        return f"ISO 8608 class {CLASS_LETTERS[int(p['road_class']) - 1]}"
    return {BUMP: "bump", PIT: "pit", FLAT: "flat"}.get(p["road_type"], "road")


def full_profile_time(params: dict) -> float:
    """Seconds from the start until every wheel runs on the full profile: a random road
    fades in over `fade_in` under the front wheels and the rear wheels start the same ramp
    wheelbase/v later; a CSV replay fades in all four channels together; bumps, pits and the
    flat road have no fade-in (0).

    Parameters
    ----------
    params : dict
        Road parameters (missing ones at their defaults).

    Returns
    -------
    float
        Time (s).
    """
    p = {s.name: s.default for s in _PARAMS}
    p.update(params)
    if p["road_type"] == RANDOM:
        return p["fade_in"] + p["wheelbase"] / (p["speed_kmh"] / 3.6)
    return p["fade_in"] if p["road_type"] == CSV else 0.0
