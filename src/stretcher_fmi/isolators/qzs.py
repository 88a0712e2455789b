"""QuasiZeroStiffness isolator.

Per mount, along local z: a load-bearing vertical spring k_v = ``kz`` in parallel with two
horizontal springs k_h of free length L0 = ``qzs_L0`` anchored at half-span a = ``qzs_a``
(pre-compressed, since a < L0). For the extension d of the deck end from the horizontal position
the exact geometry gives the force on the deck (elements.qzs_force)

    F(d) = P − [k_v·d + 2·k_h·d·(1 − L0/√(a² + d²))],

where the preload P = ``qzs_design_load`` is the vertical spring's pre-compression k_v·d_pre,
set so that the design load sits exactly at d = 0. The tangent stiffness
k_v + 2k_h(1 − L0·a²/(a² + d²)^{3/2}) is smallest at d = 0, where it equals
k_dyn = k_v − 2k_h(L0/a − 1) = ``qzs_factor``·k_v; k_h follows from the factor
(elements.qzs_horizontal_stiffness). With factor > 0 the curve is strictly monotonic, so the
static equilibrium is unique and stable for every load (no snap-through; over-compensation,
factor ≤ 0, is refused by the parameter range). A load off the design value moves the
equilibrium to d_s ≠ 0 where the mount is stiffer; the stated working range is the set of loads
whose equilibrium stays within ±``qzs_offset_max`` (default 12.5 mm, inside the 20 mm
limiter clearance): with the defaults 192–372 N per mount, i.e. patients of about 38–112 kg
on a 40 kg deck shared by 4 mounts (``patient_mass_range``), which covers the stated
50–110 kg. check_consistency() warns outside that range and raises when the equilibrium would
lie on the limiter (loads above ≈ 500 N per mount, patients above ≈ 160 kg).

Reported deflection counts from the unloaded position d_u (F(d_u) = 0), so the static sag is
d_u − d_s (≈ 23 mm with the defaults, against 63 mm for a linear spring of the same k_dyn).
Local x and y: wire rope springs as in every variant. Assumed defaults: k_v = 30 kN/m,
factor 0.15 (k_dyn = 4.5 kN/m, ≈ 2 Hz under 28.75 kg), a = 50 mm, L0 = 70 mm, cz = 300 N s/m.
"""
from __future__ import annotations

import warnings

from ..component import Param
from ..errors import ParameterError
from ..occupant import DECK_MASS
from .base import N, STATIC_LOAD, IsolatorBase, common_params, solve_decreasing
from .elements import qzs_force, qzs_horizontal_stiffness, qzs_stiffness


class QuasiZeroStiffness(IsolatorBase):
    """High static, low dynamic stiffness from a negative-stiffness spring pair (module doc).

    Parameters
    ----------
    **params
        Parameter values by name (``parameter_specs()``); the rest keep their defaults.
    """

    NAME = "QuasiZeroStiffness"
    DESCRIPTION = "vertical spring in parallel with two pre-compressed horizontal springs"
    PARAMETERS = common_params(kz=30000.0, cz=300.0) + (
        Param("qzs_factor", 0.15, "", 0.01, 1.0,
              "designed dynamic stiffness at equilibrium / kz"),
        Param("qzs_a", 0.05, "m", 0.005, 1.0, "half-span a of the horizontal spring anchors"),
        Param("qzs_L0", 0.07, "m", 0.005, 2.0, "free length L0 of each horizontal spring (> a)"),
        Param("qzs_design_load", STATIC_LOAD, "N", 0.0, 1e5,
              "local z load at which the equilibrium sits at the horizontal position"),
        Param("qzs_offset_max", 0.0125, "m", 0.0, 1.0,
              "largest static offset from the horizontal position of the working range"),
    )

    def _z_setup(self):
        self._mechanism_setup()
        self._P = self.p["qzs_design_load"]

    def _mechanism_setup(self):
        """The spring mechanism's constants (k_v, k_h, a, L0) and its parameter checks."""
        p = self.p
        a, L0, kv = p["qzs_a"], p["qzs_L0"], p["kz"]
        if L0 <= a:
            self._problem("qzs_L0", f"= {L0:g} m must exceed qzs_a = {a:g} m "
                                    "(the horizontal springs must be pre-compressed)")
            kh = 0.0
        else:
            kh = qzs_horizontal_stiffness(kv, p["qzs_factor"], a, L0)
        if kv <= 0.0:
            self._problem("kz", "must be > 0 for the QZS vertical spring")
        self._q = (kv, kh, a, L0)
        self._zD = [0.0] * N  # per mount incl. absent ones, for the design figures

    def _g(self, D):
        kv, kh, a, L0 = self._q
        return self._P + qzs_force(D, kv, kh, a, L0)

    def _z_static(self, j, tz):
        scale = 1e-3
        D = solve_decreasing(self._g, tz, scale)
        Du = solve_decreasing(self._g, 0.0, scale)
        if D is None or Du is None:
            self._problem("kz", f"gives no QZS equilibrium of mount {j + 1} under {tz:g} N")
            D, Du = 0.0, 0.0
        self._zD[j] = D
        kv, kh, a, L0 = self._q
        return D, Du, qzs_force(D, kv, kh, a, L0)

    def _fz(self, m, lz, wz, x, u):
        kv, kh, a, L0 = self._q
        return qzs_force(m.Dsz + lz, kv, kh, a, L0) - m.gsz - self.p["cz"] * wz

    # ---- design figures --------------------------------------------------------------
    def dynamic_stiffness(self) -> float:
        """Closed-form stiffness at the horizontal position, k_v − 2k_h(L0/a − 1).

        Returns
        -------
        float
            k_dyn (N/m).
        """
        kv, kh, a, L0 = self._q
        return kv - 2.0 * kh * (L0 / a - 1.0)

    def equilibrium_stiffness(self) -> list[float]:
        """Tangent stiffness k_v + 2k_h(1 − L0·a²/(a² + d_s²)^{3/2}) at each mount's static
        equilibrium d_s.

        Returns
        -------
        list of float
            Per mount (N/m).
        """
        kv, kh, a, L0 = self._q
        return [qzs_stiffness(D, kv, kh, a, L0) for D in self._zD]

    def equilibrium_offset(self) -> list[float]:
        """Static extension of each mount from the horizontal position.

        Returns
        -------
        list of float
            Per mount (m; < 0 = below).
        """
        return list(self._zD)

    def load_range(self) -> tuple[float, float]:
        """Local z loads whose equilibrium lies within ±qzs_offset_max: P ∓ F(qzs_offset_max).

        Returns
        -------
        tuple of float
            (lowest, highest) load per mount (N).
        """
        kv, kh, a, L0 = self._q
        f = -qzs_force(self.p["qzs_offset_max"], kv, kh, a, L0)  # restoring force, > 0
        return self._P - f, self._P + f

    def patient_mass_range(self, deck_mass: float = DECK_MASS, g: float = 9.81,
                           n_mounts: int = N) -> tuple[float, float]:
        """``load_range`` as patient masses, the deck and patient shared by n_mounts:
        m = n·W/g − deck_mass.

        Parameters
        ----------
        deck_mass : float, optional
            Deck mass (kg, default 40).
        g : float, optional
            Gravity (m/s², default 9.81).
        n_mounts : int, optional
            Mounts sharing the load (default N).

        Returns
        -------
        tuple of float
            (lightest, heaviest) patient (kg).
        """
        lo, hi = self.load_range()
        return n_mounts * lo / g - deck_mass, n_mounts * hi / g - deck_mass

    def check_consistency(self) -> None:
        """Base checks, then each active mount's equilibrium against the limiter and the
        working range.

        Raises
        ------
        ParameterError
            ``static_load{i}`` when the equilibrium lies on the limiter.

        Warns
        -----
        RuntimeWarning
            When an equilibrium lies outside ±qzs_offset_max (stiffer there).
        """
        super().check_consistency()
        p = self.p
        lo, hi = self.load_range()
        clr = p["limiter_clearance"]
        for j, D in enumerate(self._zD):
            i = j + 1
            if not p[f"mount{i}_active"]:
                continue
            W = p[f"static_load{i}"]
            where = (f"= {W:g} N puts the QZS equilibrium {D * 1e3:+.1f} mm from the "
                     f"horizontal position")
            if p["limiter_enabled"] and abs(D) >= clr:
                raise ParameterError(self.NAME, f"static_load{i}",
                                     f"{where}, on the limiter (clearance {clr * 1e3:g} mm); "
                                     f"working range {lo:.0f}-{hi:.0f} N per mount")
            if abs(D) > p["qzs_offset_max"]:
                warnings.warn(f"{self.NAME}: parameter 'static_load{i}' {where}, outside the "
                              f"working range {lo:.0f}-{hi:.0f} N per mount (stiffer there)",
                              RuntimeWarning, stacklevel=2)
