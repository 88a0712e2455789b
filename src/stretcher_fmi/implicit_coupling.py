"""Interface-Jacobian coupling of a linear body: the deck's own share of the mount damping
forces taken implicitly within a communication step (after Sadjina et al. 2016).

A body that steps exactly for inputs linear over the step (``layout.LinearSteppingMixin``)
receives the isolator forces at the step start and extrapolates them,
F̃(τ) = F_k + (F_k − F_{k−1})·τ/h. On stiffly damped mounts that explicit force makes the
deck's fast real modes (deck pitch on the dampers: c·Σdx²/I_yy, 783 1/s for cz = 2605 N s/m
per mount) diverge once |λ|h ≳ 1. With each mount's vertical tangent damping c_i known (the
runner takes it from the isolator at rest), the force the deck feels is

    F_i(τ) = F̃_i(τ) − [q_i(τ) − q̃_i(τ)],   q_i = c_i ż_i,

ż_i the deck end of mount i and q̃ extrapolated from the step start like F̃. The correction
vanishes to second order in the step (consistency is kept) and moves the deck-side part of
the damping force into the body's own matrix: ẋ = (A − B_z L) x + B F̃ + B_z q̃ + b with
q = L x. The step stays exact for inputs linear over it, one matrix product over
[x; u; u_prev; q_prev; 1] (q_prev = L x of the step before), so the deck's damped modes are
integrated exactly at any step; the floor's motion and the departure of the isolator's law
from its tangent stay explicit. c = 0 is the explicit coupling.

Damping only, measured: taking the stiffness implicitly as well leaves the floor side's
extrapolation alone in the spring force, and WireRope's deck a_w,z at 5 ms goes from −0.35 %
(explicit) to +3.1 %, against −0.19 % with the damping alone; the stiff modes are the
damped ones (the deck's spring modes are 5–30 Hz, ωh ≤ 0.4 at 2 ms).
"""
from __future__ import annotations

import struct

import numpy as np

from .component import LinearStepper


def implicit_step_matrix(A, B, b, L, z_cols, out, h: float):
    """The stacked step [W; Y; Q] over [x; u; u_prev; q_prev; 1].

    Parameters
    ----------
    A, B, b : ndarray
        The body: ẋ = A x + B u + b (n states, m force inputs).
    L : ndarray
        (nq, n) rows q = L x (c_i·ż_i of each mount's deck end).
    z_cols : list of int
        The input (column of B) of each row of L: the vertical force of that mount.
    out : ndarray
        [C D d] of the body's outputs y = C x + D u + d.
    h : float
        Communication step (s).

    Returns
    -------
    tuple
        (dot, n, n + ny, n + ny + nq, pack): ``dot`` of the stacked matrix, whose product
        with the packed vector gives x⁺ (n), the outputs at t + h with the forces as the
        step saw them at its end (ny), and q at the step start (nq, kept as the next
        q_prev); ``pack`` packs [x; u; u_prev; q_prev; 1].
    """
    n, m = B.shape
    nq = L.shape[0]
    Bz = B[:, z_cols]
    st = LinearStepper(A - Bz @ L, np.hstack([B, Bz, np.reshape(b, (-1, 1))]), h)
    g0, g1 = st.gamma0, st.gamma1 / h
    Gu = g0[:, :m] + g1[:, :m]
    Gq = g0[:, m:m + nq] + g1[:, m:m + nq]
    cols = n + 2 * m + nq + 1
    W = np.zeros((n, cols))
    W[:, :n] = st.phi + Gq @ L            # q_k = L x_k
    W[:, n:n + m] = Gu
    W[:, n + m:n + 2 * m] = -g1[:, :m]
    W[:, n + 2 * m:n + 2 * m + nq] = -g1[:, m:m + nq]
    W[:, -1] = g0[:, -1]
    # the forces at τ = h: 2u − u_prev on every input, minus q(h) − q̃(h) on the vertical ones
    Ez = np.zeros((m, nq))
    Ez[z_cols, np.arange(nq)] = 1.0
    U = np.zeros((m, cols))
    U[:, n:n + m] = 2.0 * np.eye(m)
    U[:, n + m:n + 2 * m] = -np.eye(m)
    U[:, :n] += 2.0 * Ez @ L
    U[:, n + 2 * m:n + 2 * m + nq] -= Ez
    U -= Ez @ L @ W
    C, D, d = out[:, :n], out[:, n:n + m], out[:, -1]
    Y = C @ W + D @ U
    Y[:, -1] += d
    Q = np.zeros((nq, cols))
    Q[:, :n] = L
    M = np.ascontiguousarray(np.vstack([W, Y, Q]))
    ny = Y.shape[0]
    return M.dot, n, n + ny, n + ny + nq, struct.Struct(f"{cols}d").pack
