"""Shared frame of every isolator variant: ports, common parameters, mount frames, statics.

Ports (identical for every variant, from ``ports``): inputs ``base{i}_x/y/z``,
``base{i}_vx/vy/vz`` (floor end) then ``top{i}_…`` (deck end), positions as displacements
from static equilibrium, velocities absolute. Outputs ``force{i}_x/y/z`` = total force ON THE
DECK at mount i (static + dynamic, N; the floor gets the opposite), ``defl{i}_x/y/z`` = total
extension of the mount incl. the static part (m, deck end minus floor end, global axes;
positive = extension, so a sagging mount has a negative static ``defl{i}_z``; ``static_sag``
gives it as a positive number), ``limiter{i}_contact`` (1 while the stop is touched).

Mount frame: each mount's element acts along local axes rotated by R = Rz(yaw)·Ry(pitch)·
Rx(roll) (local → global, right-hand rule); with ``splay`` the right-hand mounts
(``mount{i}_dy`` < 0) use −roll. Local extension l = Rᵀ·(top − base), local force f, global
force R·f. All element laws are diagonal in the local frame (each local axis's force depends on
that axis only), so the 3-D static problem decouples exactly into one monotonic equation per
local axis: f_j(D_j) = [Rᵀ·(0, 0, W)]_j, solved by bisection in setup() (numpy-free).

Static equilibrium: mount i carries the vertical load W = ``static_load{i}`` at zero inputs.
Outputs are computed as F = (0, 0, W) + R·[f(D_s + l, …) − f(D_s)], so zero inputs return
exactly (0, 0, W). The static pose of the deck itself is not modelled: each mount solves its own
static deflection (a rotated mount may deflect sideways under its vertical load).

Limiter (ADAMS IMPACT, elements.limiter_force): a rigid stop between floor and deck on the
GLOBAL z deviation from the static position, at ±``limiter_clearance`` (compression and
rebound).
"""
from __future__ import annotations

import math
from math import sqrt
from dataclasses import replace
from typing import NamedTuple

from .. import ports
from ..component import Component, Param, Port
from ..errors import ParameterError
from ..layout import mount_layout_params
from ..occupant import DECK_MASS, PATIENT_MASS
from .elements import limiter_force

G = 9.81
STATIC_LOAD = (DECK_MASS + PATIENT_MASS) * G / 4.0  # N per mount, 282.0375
N = ports.N_MOUNTS
_NI = 6 * N  # first top input index


def _inputs():
    out = []
    for name in ports.isolator_inputs():
        vel = "_v" in name
        end = "floor" if name.startswith("base") else "deck"
        what = "absolute velocity" if vel else "displacement from static equilibrium"
        out.append(Port(name, "m/s" if vel else "m", f"{end} end {what}"))
    return tuple(out)


def _outputs():
    out = []
    for name in ports.isolator_outputs():
        if name.startswith("force"):
            out.append(Port(name, "N", "total force on the deck (static + dynamic)"))
        elif name.startswith("defl"):
            out.append(Port(name, "m", "total mount extension incl. static (negative = sag)"))
        else:
            out.append(Port(name, "", "1 while the rigid limiter is in contact, else 0"))
    return tuple(out)


def _feedthrough():
    """Outputs of mount i depend directly on the 12 inputs of mount i (and on states)."""
    names = ports.isolator_inputs()
    dep = {}
    for i in range(1, N + 1):
        mine = tuple(n for n in names if n.startswith((f"base{i}_", f"top{i}_")))
        for a in ports.AXES:
            dep[f"force{i}_{a}"] = mine
            dep[f"defl{i}_{a}"] = mine
        dep[f"limiter{i}_contact"] = mine
    return dep


def mass_spring_mode(k: float, c: float, m: float) -> tuple[float, float]:
    """Undamped natural frequency f_n = √(k/m)/2π and damping ratio ζ = c/(2√(k m)) of a mass m
    on a spring k and a viscous damper c.

    Parameters
    ----------
    k : float
        Stiffness (N/m).
    c : float
        Viscous damping (N s/m).
    m : float
        Mass (kg).

    Returns
    -------
    tuple of float
        (f_n in Hz, ζ); (nan, nan) unless k > 0 and m > 0.
    """
    if not (k > 0.0 and m > 0.0):
        return math.nan, math.nan
    return math.sqrt(k / m) / (2.0 * math.pi), c / (2.0 * math.sqrt(k * m))


def common_params(**defaults) -> tuple[Param, ...]:
    """The parameters every variant has.

    Parameters
    ----------
    **defaults
        New default values by parameter name (e.g. ``kz=2737.0``).

    Returns
    -------
    tuple of Param
        Stiffness, damping, softening, mount frame, layout, static loads, active flags and
        limiter parameters, in that order.

    Raises
    ------
    KeyError
        For a keyword that names no common parameter.
    """
    ps = [
        Param("kx", 20000.0, "N/m", 0.0, 1e8, "stiffness along the local x axis, per mount"),
        Param("ky", 20000.0, "N/m", 0.0, 1e8, "stiffness along the local y axis, per mount"),
        Param("kz", 30000.0, "N/m", 0.0, 1e8, "stiffness along the local z axis, per mount"),
        Param("cx", 100.0, "N.s/m", 0.0, 1e6, "viscous damping along local x, per mount"),
        Param("cy", 100.0, "N.s/m", 0.0, 1e6, "viscous damping along local y, per mount"),
        Param("cz", 150.0, "N.s/m", 0.0, 1e6, "viscous damping along local z, per mount"),
        Param("soft_ds", 0.03, "m", 1e-4, 10.0, "wire rope softening length d_s"),
        Param("soft_ratio", 1.0, "", 0.0, 1.0,
              "residual/initial stiffness of the softening law (1 = linear spring)"),
        Param("soft_p", 2.0, "", 1.0, 10.0, "sharpness p of the softening law"),
        Param("orient_roll", 0.0, "deg", -180.0, 180.0, "mount frame rotation about x"),
        Param("orient_pitch", 0.0, "deg", -180.0, 180.0, "mount frame rotation about y"),
        Param("orient_yaw", 0.0, "deg", -180.0, 180.0, "mount frame rotation about z"),
        Param("splay", 0, "", 0, 1, "1: right-hand mounts (mount_dy < 0) use -orient_roll",
              "boolean"),
    ]
    ps += mount_layout_params()  # used here only to find the right-hand side (splay)
    for i in range(1, N + 1):
        ps.append(Param(f"static_load{i}", STATIC_LOAD, "N", 0.0, 1e5,
                        f"vertical load carried by mount {i} at rest"))
    for i in range(1, N + 1):
        ps.append(Param(f"mount{i}_active", 1, "", 0, 1,
                        f"0: mount {i} is absent and carries no force", "boolean"))
    ps += [
        Param("limiter_enabled", 1, "", 0, 1, "1: rigid limiter acts", "boolean"),
        Param("limiter_clearance", 0.02, "m", 1e-4, 1.0,
              "free travel from the static position to each stop (compression and rebound)"),
        Param("limiter_k", 1e7, "", 0.0, 1e12,
              "IMPACT stiffness k, in N/m^e with e = limiter_e (so no fixed FMI unit)"),
        Param("limiter_e", 1.5, "", 1.0, 5.0, "IMPACT force exponent e"),
        Param("limiter_cmax", 2000.0, "N.s/m", 0.0, 1e7, "IMPACT maximum damping cmax"),
        Param("limiter_d", 0.001, "m", 1e-6, 0.1, "IMPACT penetration of full damping d"),
    ]
    known = {p.name for p in ps}
    for name in defaults:
        if name not in known:
            raise KeyError(name)
    return tuple(replace(p, default=defaults[p.name]) if p.name in defaults else p for p in ps)


def rotation(roll: float, pitch: float, yaw: float) -> list[list[float]]:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll); maps local to global.

    Parameters
    ----------
    roll, pitch, yaw : float
        Angles (rad), right-hand rule.

    Returns
    -------
    list of list of float
        R as three rows.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def solve_decreasing(g, target: float, scale: float, limit: float = 10.0):
    """D with g(D) = target for a continuous decreasing g (bisection to the last bit).

    Parameters
    ----------
    g : callable
        g(D) -> float, continuous and decreasing.
    target : float
        The value sought.
    scale : float
        First bracket width (m), e.g. |target|/stiffness; doubled until it brackets.
    limit : float, optional
        Largest |D| searched (default 10).

    Returns
    -------
    float or None
        The root, or None if |D| would exceed limit.
    """
    g0 = g(0.0)
    if g0 == target:
        return 0.0
    step = max(scale, 1e-9)
    if target < g0:  # extension needed
        lo, hi = 0.0, step
        while g(hi) > target:
            lo, hi = hi, 2.0 * hi
            if hi > limit:
                return None
    else:
        lo, hi = -step, 0.0
        while g(lo) < target:
            lo, hi = 2.0 * lo, lo
            if lo < -limit:
                return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid == lo or mid == hi:
            break
        if g(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def backbone(D, ka, kb, ids, p, ip):
    """Force on deck of the softening wire rope backbone, −[ka·D + kb·D/(1 + |D·ids|^p)^ip]
    (elements.softening_force with ka = r·k, kb = (1 − r)·k, ids = 1/d_s, ip = 1/p). The
    per-step code repeats this expression verbatim (p = 2: with a square root, see
    ``IsolatorBase._bb_fn``) so that f(D_s) − f(D_s) is exactly 0.

    Parameters
    ----------
    D : float
        Extension (m).
    ka, kb : float
        Linear and softening parts of the stiffness (N/m).
    ids : float
        1/d_s (1/m).
    p, ip : float
        Sharpness p and 1/p.

    Returns
    -------
    float
        Force on the deck (N).
    """
    return -(ka * D + kb * D / (1.0 + (abs(D) * ids) ** p) ** ip)


class Mount(NamedTuple):
    """One active mount's constants, fixed by ``IsolatorBase.setup()``.

    Readable code reads the fields by name; the hot loops unpack the same values whole, from
    the exact tuples of ``IsolatorBase._rows``, by these names in this order
    (tests/test_isolator_records.py holds every such unpacking to the field order).

    Attributes
    ----------
    j : int
        Mount index 0..N-1: its state and limiter-contact slot.
    bi, ti : int
        Input index of ``base{j+1}_x`` (floor end) and ``top{j+1}_x`` (deck end); y, z, vx, vy,
        vz follow each.
    W : float
        Static vertical load (N).
    ident : bool
        R is the identity: the rotation arithmetic is skipped.
    r00 ... r22 : float
        R = Rz(yaw)·Ry(pitch)·Rx(roll), local -> global, row by row.
    Dsx, Dsy, Dsz : float
        Static local extension D_s (m); z as the variant's ``_z_static`` gives it.
    gsx, gsy, gsz : float
        Local elastic force at D_s (N), subtracted so that zero inputs give exactly the static
        force.
    sgx, sgy, sgz : float
        Global static extension from the free reference (m): ``defl{i}_*`` at rest.
    """

    j: int
    bi: int
    ti: int
    W: float
    ident: bool
    r00: float
    r01: float
    r02: float
    r10: float
    r11: float
    r12: float
    r20: float
    r21: float
    r22: float
    Dsx: float
    Dsy: float
    Dsz: float
    gsx: float
    gsy: float
    gsz: float
    sgx: float
    sgy: float
    sgz: float


class IsolatorBase(Component):
    """Four mounts between floor and deck; the variants define the local force law.

    A variant implements ``_z_setup()`` (its local-z constants from self.p),
    ``_z_static(j, tz) -> (D_s, D_u, g_s)`` (static local z extension carrying the local z
    force tz, the free reference from which the reported deflection counts, and the local z
    elastic force at D_s that its law subtracts; 0 if it needs none) and
    ``_fz(m, lz, wz, x, u)`` (local z force minus its static value for the ``Mount`` m), or
    instead of the whole local law ``_local_force`` (``output_map``).
    Local x and y are wire rope springs: ``backbone`` with kx/ky and the softening parameters,
    plus viscous cx/cy.

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """

    INPUTS = _inputs()
    OUTPUTS = _outputs()
    FEEDTHROUGH = _feedthrough()
    LAZY_STEP_OUTPUTS = True  # fmu_glue: outputs formed when read (they depend on inputs)
    # False for a law with no tangent at rest (a skyhook switching there): the linear screen
    # refuses the variant (linear_chain.NOT_LINEARISABLE)
    TANGENT_AT_REST = True
    # a variant whose law is not rope x, y plus _fz sets a method
    # _local_force(m, lx, ly, lz, wx, wy, wz, x, u) -> (f_x, f_y, f_z) (output_map)
    _local_force = None

    # ---- setup -----------------------------------------------------------------------
    def setup(self) -> None:
        """Derive the per-step constants and each mount's static equilibrium from self.p.

        Per local axis, f_j(D_j) = [Rᵀ·(0, 0, W)]_j is solved by bisection; problems (no static
        deflection) are recorded and raised by ``check_consistency``/``initialize``.
        """
        p = self.p
        self._problems: list[tuple[str, str]] = []
        ratio = p["soft_ratio"]
        self._soft = ratio < 1.0
        self._ids, self._sp, self._sip = 1.0 / p["soft_ds"], p["soft_p"], 1.0 / p["soft_p"]
        self._kab = {a: (p[f"k{a}"] * (ratio if self._soft else 1.0),
                         p[f"k{a}"] * (1.0 - ratio) if self._soft else 0.0) for a in "xyz"}
        if p["limiter_enabled"]:
            self._lim = (p["limiter_clearance"], p["limiter_k"], p["limiter_e"],
                         p["limiter_cmax"], p["limiter_d"])
        else:
            self._lim = None
        self._z_setup()
        roll0 = math.radians(p["orient_roll"])
        pitch, yaw = math.radians(p["orient_pitch"]), math.radians(p["orient_yaw"])
        self._gxf = self._bb_fn(*self._kab["x"])
        self._gyf = self._bb_fn(*self._kab["y"])
        self._xy = (self._soft, self._gxf, self._gyf, self._kab["x"][0], self._kab["y"][0],
                    p["cx"], p["cy"])
        self._mounts, self._idle, self._static = [], [], []
        self._is_active = [bool(p[f"mount{j + 1}_active"]) for j in range(N)]
        for j in range(N):
            i = j + 1
            bi, ti = 6 * j, _NI + 6 * j
            if not p[f"mount{i}_active"]:
                self._idle.append((j, bi, ti))
                self._static.append((0.0, 0.0, 0.0))
                self._z_static(j, 0.0)
                continue
            roll = -roll0 if (p["splay"] and p[f"mount{i}_dy"] < 0.0) else roll0
            R = rotation(roll, pitch, yaw)
            ident = roll == 0.0 and pitch == 0.0 and yaw == 0.0
            W = p[f"static_load{i}"]
            t = [R[2][0] * W, R[2][1] * W, R[2][2] * W]  # local force = Rᵀ (0, 0, W)
            Ds, gs = [], []
            for a, ta, g in zip("xy", t, (self._gxf, self._gyf)):
                ka, kb = self._kab[a]
                D = solve_decreasing(g, ta, abs(ta) / max(ka + kb, 1e-12))
                if D is None:
                    self._problems.append((f"k{a}", f"gives no static deflection of mount {i} "
                                           f"under its local load {ta:g} N"))
                    D = 0.0
                Ds.append(D)
                gs.append(g(D))
            Dz, Du, gz = self._z_static(j, t[2])
            loc = (Ds[0], Ds[1], Dz - Du)  # static extension from the free reference
            sg = tuple(R[r][0] * loc[0] + R[r][1] * loc[1] + R[r][2] * loc[2] for r in range(3))
            self._static.append(sg)
            self._mounts.append(Mount(j, bi, ti, W, ident, *R[0], *R[1], *R[2],
                                      Ds[0], Ds[1], Dz, gs[0], gs[1], gz, *sg))
        # the same records as exact tuples for the hot loops: CPython 3.11 unpacks an exact
        # tuple in one specialised step, a NamedTuple through its iterator (+0.1 µs a mount)
        self._rows = [tuple(m) for m in self._mounts]
        self._active_x = self._active_states()

    def _bb_fn(self, ka, kb):
        if not self._soft:
            return lambda D: -ka * D
        ids, p, ip = self._ids, self._sp, self._sip
        if p == 2.0:
            ids2 = ids * ids
            return lambda D: -(ka * D + kb * D / sqrt(1.0 + D * D * ids2))
        return lambda D: backbone(D, ka, kb, ids, p, ip)

    def _active_states(self) -> bool:
        """True when the states must be integrated (overridden by stateful variants)."""
        return bool(self.STATES)

    # ---- for the variants (their hooks: class docstring) ---------------------------------
    def _problem(self, name: str, message: str) -> None:
        self._problems.append((name, message))

    # ---- checks --------------------------------------------------------------------------
    def check_consistency(self) -> None:
        """Run setup() and raise the first problem it found.

        Raises
        ------
        ParameterError
            Naming the parameter (e.g. no static deflection under the load).
        """
        self.setup()
        if self._problems:
            name, message = self._problems[0]
            raise ParameterError(self.NAME, name, message)

    def initialize(self, t0: float, u: list[float]) -> None:
        """Start at t0 with inputs u, after the parameter checks.

        Parameters
        ----------
        t0 : float
            Start time (s).
        u : list of float
            Inputs in INPUTS order.

        Raises
        ------
        ParameterError
            If setup() found a problem.
        """
        if self._problems:
            name, message = self._problems[0]
            raise ParameterError(self.NAME, name, message)
        super().initialize(t0, u)

    # ---- per step --------------------------------------------------------------------
    def output_map(self, t, x, u):
        """Outputs at time t for states x and inputs u: the output law of every variant.

        Per active mount (``Mount`` m), with d = top − base and v its rate (global axes):

            l = Rᵀ·d,  l̇ = Rᵀ·v                     local extension and its rate
            f = local force on the deck minus its static value:
                f_x = S_x(D_s + l_x) − S_x(D_s) − c_x·l̇_x   (wire rope; −k_x·l_x − c_x·l̇_x
                f_y likewise                               when linear: no static term)
                f_z = _fz(m, l_z, l̇_z, x, u)               (the variant's law)
              or all three from the variant's ``_local_force(m, l, l̇, x, u)`` if it has one
            force = (0, 0, W) + R·f, plus limiter_force(d_z, v_z) on z while |d_z| > clearance
            defl = (sgx, sgy, sgz) + d,   contact = 1 while the limiter acts

        Absent mounts carry no force and report their free relative motion. WireRope replaces
        this by an unrolled copy, held bit-equal to it by tests/test_isolator_records.py.

        Parameters as ``Component.output_map`` (the law does not depend on t).

        Returns
        -------
        list of float
            ``force{i}_x/y/z`` (N), ``defl{i}_x/y/z`` (m), ``limiter{i}_contact``, i = 1..N.
        """
        lim = self._lim
        clr = lim[0] if lim else 0.0
        soft, gxf, gyf, kx, ky, cx, cy = self._xy
        law = self._local_force
        fz = self._fz if law is None else None
        fo, do, co = [], [], [0.0] * N
        for m, row in zip(self._mounts, self._rows):
            (j, bi, ti, W, ident, r00, r01, r02, r10, r11, r12, r20, r21, r22,
             Dsx, Dsy, _Dsz, gsx, gsy, _gsz, sgx, sgy, sgz) = row
            dx = u[ti] - u[bi]
            dy = u[ti + 1] - u[bi + 1]
            dz = u[ti + 2] - u[bi + 2]
            vz = u[ti + 5] - u[bi + 5]
            if ident:
                lx, ly, lz = dx, dy, dz
                wx = u[ti + 3] - u[bi + 3]
                wy = u[ti + 4] - u[bi + 4]
                wz = vz
            else:
                vx = u[ti + 3] - u[bi + 3]
                vy = u[ti + 4] - u[bi + 4]
                lx = r00 * dx + r10 * dy + r20 * dz
                ly = r01 * dx + r11 * dy + r21 * dz
                lz = r02 * dx + r12 * dy + r22 * dz
                wx = r00 * vx + r10 * vy + r20 * vz
                wy = r01 * vx + r11 * vy + r21 * vz
                wz = r02 * vx + r12 * vy + r22 * vz
            if law is not None:
                ex, ey, ez = law(m, lx, ly, lz, wx, wy, wz, x, u)
            else:
                if soft:
                    ex = gxf(Dsx + lx) - gsx - cx * wx
                    ey = gyf(Dsy + ly) - gsy - cy * wy
                else:
                    ex = 0.0 - kx * lx - cx * wx  # 0.0 first: +0.0 rather than -0.0 at rest
                    ey = 0.0 - ky * ly - cy * wy
                ez = fz(m, lz, wz, x, u)
            if ident:
                fo += (ex, ey, ez + W)
            else:
                fo += (r00 * ex + r01 * ey + r02 * ez, r10 * ex + r11 * ey + r12 * ez,
                       r20 * ex + r21 * ey + r22 * ez + W)
            if lim is not None and (dz > clr or dz < -clr):
                fo[-1] += limiter_force(dz, vz, *lim)
                co[j] = 1.0
            do += (sgx + dx, sgy + dy, sgz + dz)
        if self._idle:
            return self._with_idle(fo, do, co, u)
        return fo + do + co

    def _with_idle(self, fo, do, co, u):
        """Put absent mounts (no force, free relative motion) back in their places."""
        F, D, a = [], [], 0
        for j in range(N):
            if self._is_active[j]:
                F += fo[3 * a:3 * a + 3]
                D += do[3 * a:3 * a + 3]
                a += 1
            else:
                bi, ti = 6 * j, _NI + 6 * j
                F += (0.0, 0.0, 0.0)
                D += (u[ti] - u[bi], u[ti + 1] - u[bi + 1], u[ti + 2] - u[bi + 2])
        return F + D + co

    def do_step(self, t: float, h: float, u: list[float]) -> None:
        """RK4 of the base class when there are live states; otherwise only the bookkeeping
        (input slopes for extrapolation, last inputs).

        Parameters
        ----------
        t, h : float
            Step start and length (s).
        u : list of float
            Inputs at t.
        """
        if self._active_x:
            super().do_step(t, h, u)
            return
        # the slopes are formed only if the extrapolated inputs are asked for (a
        # Gauss-Seidel master sets new inputs first)
        self._commit_lazy(u, h)

    # ---- reporting --------------------------------------------------------------------
    def static_deflection(self) -> list[tuple[float, float, float]]:
        """Per mount, the global static extension that ``defl{i}_*`` report at rest.

        Returns
        -------
        list of tuple of float
            (x, y, z) per mount (m); (0, 0, 0) for an absent one.
        """
        return list(self._static)

    def static_sag(self) -> list[float]:
        """Per mount, the static sag = −defl{i}_z at rest: the deck end's height change from
        the variant's reference (unloaded, or the set height of a levelled variant).

        Returns
        -------
        list of float
            Sag per mount (m, positive downwards; 0.0, not −0.0, when levelled).
        """
        return [0.0 - s[2] for s in self._static]

    def force_deflection(self, deflections, axis: str = "z", mount: int = 1) -> list[float]:
        """Quasi-static force on the deck for top displacements from the static position, at zero
        velocity and zero internal states: the curve to plot.

        Parameters
        ----------
        deflections : iterable of float
            Displacements of the deck end (m) along the global axis.
        axis : {"x", "y", "z"}, optional
            Global axis of displacement and force (default "z").
        mount : int, optional
            Mount number 1..N (default 1).

        Returns
        -------
        list of float
            Total force on the deck (N, incl. the static load on z), one per deflection.
        """
        k = "xyz".index(axis)
        ti = _NI + 6 * (mount - 1) + k
        x0 = [0.0] * len(self.STATES)
        res = []
        for d in deflections:
            u = [0.0] * _NI * 2
            u[ti] = float(d)
            res.append(self.output_map(0.0, x0, u)[3 * (mount - 1) + k])
        return res
