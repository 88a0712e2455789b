"""Mount layout geometry and the linear-stepping helper shared by Vehicle, Occupant and Rig.

Kinematics convention (the one used by every module of the package, small angles,
right-hand rule): roll φ about x, pitch θ about y (positive pitch = nose down). A point at
(rx, ry, rz) from a body's reference point moves by

    dx = x_b + θ·rz,    dy = y_b − φ·rz,    dz = z_b + φ·ry − θ·rx.

By virtual work the same point carries a force (Fx, Fy, Fz) into the body's generalised
forces as: heave Fz, roll Mx = ry·Fz − rz·Fy, pitch My = rz·Fx − rx·Fz (that is r × F).

numpy + stdlib only: this module runs inside FMUs.
"""
from __future__ import annotations

import struct

import numpy as np

from .component import LinearStepper
from .errors import InputError

_frombuffer = np.frombuffer
DEFAULT_MOUNTS = ((0.95, 0.275), (0.95, -0.275), (-0.95, 0.275), (-0.95, -0.275))


def mount_layout_params():
    """The mount layout parameters (`mount{i}_dx`, `mount{i}_dy`), one set shared by Vehicle,
    Isolator and Occupant.

    Returns
    -------
    list of Param
        ``mount{i}_dx`` (forward) and ``mount{i}_dy`` (left) of the stretcher centre (m).
    """
    from .component import Param
    out = []
    for i, (dx, dy) in enumerate(DEFAULT_MOUNTS, start=1):
        out.append(Param(f"mount{i}_dx", dx, "m", -3.0, 3.0,
                         f"mount {i} position forward of the stretcher centre"))
        out.append(Param(f"mount{i}_dy", dy, "m", -1.5, 1.5,
                         f"mount {i} position left of the stretcher centre"))
    return out


def static_mount_loads(mount_dx, mount_dy, total_mass, cg_dx=0.0, cg_dy=0.0, g=9.81):
    """Vertical load (N, upward on the supported body) each mount carries at rest.

    Solves  Σ L_i = W,  Σ dy_i·L_i = W·cg_dy,  Σ dx_i·L_i = W·cg_dx  (W = total_mass·g;
    heave, roll and pitch balance about the layout origin) with the minimum-norm solution.
    The minimum-norm solution lies in the row space of the balance equations, i.e. it has
    the form L_i = k·(z + φ·dy_i − θ·dx_i): the loads of a rigid deck on equal-stiffness
    mounts. With three non-collinear mounts it is the unique statically determinate answer.

    Parameters
    ----------
    mount_dx, mount_dy : sequence of float
        Mount positions from the layout origin (m).
    total_mass : float
        Supported mass (kg).
    cg_dx, cg_dy : float, optional
        Its centre of gravity from the origin (m, default 0).
    g : float, optional
        Gravity (m/s², default 9.81).

    Returns
    -------
    list of float
        L_i per mount (N).
    """
    dx = np.asarray(mount_dx, float).ravel()
    dy = np.asarray(mount_dy, float).ravel()
    if dx.shape != dy.shape or dx.size < 3:
        raise InputError(f"static_mount_loads needs >= 3 mounts with dx and dy each, got "
                         f"{dx.size} dx and {dy.size} dy")
    A = np.vstack([np.ones_like(dx), dy, dx])
    if np.linalg.matrix_rank(A) < 3:
        raise InputError("static_mount_loads: the mounts are collinear, so roll or pitch "
                         "cannot be balanced")
    w = float(total_mass) * float(g)
    b = np.array([w, w * float(cg_dy), w * float(cg_dx)])
    loads = A.T @ np.linalg.solve(A @ A.T, b)
    return [float(v) for v in loads]


class LinearSteppingMixin:
    """Exact step of dx/dt = A x + B u + b for inputs linear over the step, and y = C x + D u + d.

    The component implements ``linear_matrices()`` -> (A, B, b) (numpy) and, for the linear
    output shortcut, ``_outputs_py(x, u)`` (its plain-Python output map, affine in x and u).
    With u(τ) = u + (u − u_prev)·τ/h the step is
        x⁺ = Φ x + (Γ0 + Γ1/h) u − (Γ1/h) u_prev + γ_b,
    one product of a cached matrix with [x; u; u_prev; 1] (γ_b: Γ0 of b taken as an input
    fixed at 1). Passing u_prev = u holds the inputs constant. Matrices are built lazily per
    step size and cached (a master may use a few sizes, e.g. a shorter last step).

    Fused step (``_fast_step_outputs``, for ``Component.step_outputs``): with an affine
    output map y = C x + D u + d, the outputs at the end of the step with the inputs
    extrapolated to 2u − u_prev are y⁺ = C x⁺ + D (2u − u_prev) + d, also linear in
    [x; u; u_prev; 1], so the state, the outputs and any check rows (``_check_rows``) come
    from ONE product with the stacked matrix [[W], [C·W + (0, 2D, −D, d)], [K]]. A step the
    check rows refuse, or of a non-positive size, is taken by Component.do_step.

    Mixed into a ``Component``; it takes no constructor parameters of its own.
    """

    _LIN_CACHE_SIZE = 8

    def _lin_invalidate(self) -> None:
        self._lin_cache = {}
        self._lin_abc = None
        self._lin_out = None
        self._fast = {}

    def _lin_matrix(self, h: float):
        cache = getattr(self, "_lin_cache", None)
        if cache is None:
            self._lin_invalidate()
            cache = self._lin_cache
        W = cache.get(h)
        if W is None:
            if self._lin_abc is None:
                self._lin_abc = self.linear_matrices()
            A, B, b = self._lin_abc
            st = LinearStepper(A, np.hstack([B, np.reshape(b, (-1, 1))]), h)
            g1 = st.gamma1[:, :-1] / h
            W = np.hstack([st.phi, st.gamma0[:, :-1] + g1, -g1, st.gamma0[:, -1:]])
            if len(cache) >= self._LIN_CACHE_SIZE:
                cache.pop(next(iter(cache)))
            cache[h] = W
        return W

    def _linear_outputs(self, x, u) -> list:
        """The output map through its cached matrix [C D d] (valid while it is affine)."""
        return self._lin_out_matrix().dot(np.array([*x, *u, 1.0])).tolist()

    def _lin_out_matrix(self):
        """[C D d] of ``_outputs_py``, probed once (valid while the output map is affine)."""
        Wo = getattr(self, "_lin_out", None)
        if Wo is None:
            Wo = self._lin_out = probe_affine(self._outputs_py, len(self.STATES),
                                              len(self.INPUTS), stack=True)
        return Wo

    # ---- the per-step path: one cached matrix, one product --------------------------------
    def _fused_out_matrix(self):
        """[C D d] of the outputs at the end of a fused step (override where it is cached)."""
        return self._lin_out_matrix()

    def _check_rows(self, W):
        """Rows K over [x; u; u_prev; 1] that must stay >= 0 for the linear step to hold
        (e.g. tyre loads), or None. W is the state rows of the step."""
        return None

    def _fast_entry(self, h: float):
        """(h, dot, n, n + ny, pack): ``dot`` of the stacked [W; Y; K] (state, outputs at
        t + h, check rows) and ``pack`` of [x; u; u_prev; 1] into the vector it takes."""
        W = self._lin_matrix(h)
        Wo = self._fused_out_matrix()
        n = len(self.STATES)
        m = (W.shape[1] - n - 1) // 2
        C, D, d = Wo[:, :n], Wo[:, n:n + m], Wo[:, -1]
        Y = C @ W
        Y[:, n:n + m] += 2.0 * D
        Y[:, n + m:n + 2 * m] -= D
        Y[:, -1] += d
        K = self._check_rows(W)
        M = np.vstack([W, Y] if K is None else [W, Y, K])
        # [x; u; u_prev; 1] packed as doubles by struct: half the time of np.array(list)
        pack = struct.Struct(f"{W.shape[1]}d").pack
        return (h, np.ascontiguousarray(M).dot, n, n + Y.shape[0], pack)

    def _fast_step_outputs(self, h: float, u):
        """One communication step and its end outputs from ONE product (the fused step of
        the class docstring, plus any check rows); the step is committed. Returns the outputs,
        or None without committing when a check row is negative (the caller falls back)."""
        e = self._fast.get(h)
        if e is None:  # a few step sizes are kept: an importer's h may vary in its last bits
            if len(self._fast) >= self._LIN_CACHE_SIZE:
                self._fast.pop(next(iter(self._fast)))
            e = self._fast[h] = self._fast_entry(h)
        prev = self._u_prev
        up = u if prev is None or not self.p["input_extrapolation"] else prev
        r = e[1](_frombuffer(e[4](*self.x, *u, *up, 1.0))).tolist()
        n, ny = e[2], e[3]
        if len(r) > ny and min(r[ny:]) < 0.0:
            return None
        self.x = r[:n]
        self._commit_lazy(u, h)
        return r[n:ny]

def probe_affine(f, n, m, stack=False):
    """(A, B, b) of an affine f(x, u) -> list, exact column by column (f(e_j) − f(0)).

    Parameters
    ----------
    f : callable
        f(x, u) -> list of float, affine in x and u.
    n, m : int
        Lengths of x and u.
    stack : bool, optional
        Return the single matrix [A B b] instead (default False).

    Returns
    -------
    tuple of numpy.ndarray or numpy.ndarray
        (A, B, b), or [A B b] with stack=True.
    """
    zx, zu = [0.0] * n, [0.0] * m
    f0 = np.array(f(zx, zu), float)
    A = np.empty((len(f0), n))
    B = np.empty((len(f0), m))
    for j in range(n):
        e = list(zx)
        e[j] = 1.0
        A[:, j] = np.array(f(e, zu), float) - f0
    for k in range(m):
        e = list(zu)
        e[k] = 1.0
        B[:, k] = np.array(f(zx, e), float) - f0
    if stack:
        return np.hstack([A, B, f0[:, None]])
    return A, B, f0
