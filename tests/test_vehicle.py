"""Vehicle 7-DOF ride model against closed forms (docs/design.md §5)."""
import math

import numpy as np
import pytest

from stretcher_fmi import ports
from stretcher_fmi.component import Component
from stretcher_fmi.layout import static_mount_loads
from stretcher_fmi.vehicle import Vehicle

G = 9.81
MDX = [0.95, 0.95, -0.95, -0.95]
MDY = [0.275, -0.275, 0.275, -0.275]


def stretcher_forces(mass=115.0):
    """Static isolator forces on the deck (upward; the floor takes them downward) for a
    centred stretcher load."""
    L = static_mount_loads(MDX, MDY, mass)
    return [c for l in L for c in (0.0, 0.0, l)]


def idx(name):
    return Vehicle.output_names().index(name)


def undamped_freqs(v):
    A, _, _ = v.linear_matrices()
    w = np.linalg.eigvals(A)
    w = w[w.imag > 1e-9]
    return np.sort(np.abs(w.imag)) / (2 * math.pi), A


def test_ports_match_contract():
    assert Vehicle.input_names() == ports.road_outputs() + ports.mount_forces("deck_force")
    assert Vehicle.output_names() == (ports.mount_motion("mount", accel=True) + ["floor_az"]
                                      + ["body_z", "body_roll", "body_pitch", "body_vz",
                                         "body_az"])
    names = [s.name for s in Vehicle.STATES]
    assert len(set(names)) == len(names) == len(Vehicle().x)


def test_static_equilibrium_no_motion():
    v = Vehicle()
    u = [0.0] * 8 + stretcher_forces()
    v.initialize(0.0, u)
    h = 1e-3
    for k in range(2000):
        v.do_step(k * h, h, u)
    assert max(abs(x) for x in v.x) < 1e-13
    assert max(abs(y) for y in v.outputs(2.0, u)) < 1e-12


def test_decoupled_rigid_tyres_closed_form():
    """a = b, equal corners, axle mode with fixed axles: bounce √(4k/m), pitch √(4ka²/Iyy),
    roll √(k t²/Ixx)."""
    m, k, a, t, Ixx, Iyy = 2400.0, 60e3, 1.5, 1.6, 1300.0, 5000.0
    v = Vehicle(sprung_mass=m, k_front=k, k_rear=k, a=a, b=a, track=t, Ixx=Ixx, Iyy=Iyy,
                c_front=0.0, c_rear=0.0, excitation_mode=1)
    f, _ = undamped_freqs(v)
    expect = sorted([math.sqrt(4 * k / m), math.sqrt(4 * k * a * a / Iyy),
                     math.sqrt(k * t * t / Ixx)])
    np.testing.assert_allclose(f, np.array(expect) / (2 * math.pi), rtol=1e-10)


def test_four_quarter_cars_closed_form():
    """a = b, Iyy = m a², Ixx = m (t/2)²: heave, pitch and roll each reduce to the quarter
    car (m/4 on k, m_u on k_t) and the warp mode is the wheel alone on k + k_t."""
    m, mu, k, kt, a, t = 2400.0, 150.0, 60e3, 250e3, 1.5, 1.6
    v = Vehicle(sprung_mass=m, k_front=k, k_rear=k, a=a, b=a, track=t, Ixx=m * t * t / 4,
                Iyy=m * a * a, unsprung_front=mu, unsprung_rear=mu, tyre_k=kt,
                c_front=0.0, c_rear=0.0)
    f, _ = undamped_freqs(v)
    ms = m / 4
    # ms mu ω⁴ − (k mu + (k + kt) ms) ω² + k kt = 0
    p = [ms * mu, -(k * mu + (k + kt) * ms), k * kt]
    w2 = np.sort(np.roots(p).real)
    expect = sorted([math.sqrt(w2[0])] * 3 + [math.sqrt(w2[1])] * 3
                    + [math.sqrt((k + kt) / mu)])
    np.testing.assert_allclose(f, np.array(expect) / (2 * math.pi), rtol=1e-9)


def test_default_frequencies_vs_uncoupled_estimates():
    """Defaults: coupled eigenfrequencies near the uncoupled closed forms; bounce in the
    1.2-1.6 Hz expected of a light van."""
    v = Vehicle(c_front=0.0, c_rear=0.0)
    p = v.p
    kt = p["tyre_k"]
    kf = p["k_front"] * kt / (p["k_front"] + kt)  # spring in series with tyre
    kr = p["k_rear"] * kt / (p["k_rear"] + kt)
    a, b, t2 = p["a"], p["b"], p["track"] / 2
    bounce = math.sqrt((2 * kf + 2 * kr) / p["sprung_mass"]) / (2 * math.pi)
    pitch = math.sqrt((2 * kf * a * a + 2 * kr * b * b) / p["Iyy"]) / (2 * math.pi)
    roll = math.sqrt((2 * kf + 2 * kr) * t2 * t2 / p["Ixx"]) / (2 * math.pi)
    hop_f = math.sqrt((p["k_front"] + kt) / p["unsprung_front"]) / (2 * math.pi)
    hop_r = math.sqrt((p["k_rear"] + kt) / p["unsprung_rear"]) / (2 * math.pi)
    _, A = undamped_freqs(v)
    w, V = np.linalg.eig(A)
    modes = {}
    mass = np.array([p["sprung_mass"], p["Ixx"], p["Iyy"]] + [p["unsprung_front"]] * 2
                    + [p["unsprung_rear"]] * 2)
    for j in np.flatnonzero(w.imag > 1e-9):
        dof = int(np.argmax(mass * np.abs(V[:7, j]) ** 2))  # where the kinetic energy is
        modes.setdefault(dof, []).append(abs(w[j].imag) / (2 * math.pi))
    assert modes[0][0] == pytest.approx(bounce, rel=0.06)
    assert 1.2 <= modes[0][0] <= 1.6
    assert modes[1][0] == pytest.approx(roll, rel=0.02)
    assert modes[2][0] == pytest.approx(pitch, rel=0.04)
    front = sorted(modes.get(3, []) + modes.get(4, []))
    rear = sorted(modes.get(5, []) + modes.get(6, []))
    assert len(front) == 2 and len(rear) == 2
    np.testing.assert_allclose(front, hop_f, rtol=0.01)
    np.testing.assert_allclose(rear, hop_r, rtol=0.015)


def _inputs(t):
    road = [0.004 * math.sin(2 * math.pi * (1.3 + 0.7 * j) * t + j) for j in range(4)]
    rate = [0.004 * 2 * math.pi * (1.3 + 0.7 * j) * math.cos(2 * math.pi * (1.3 + 0.7 * j) * t
                                                              + j) for j in range(4)]
    base = stretcher_forces()
    forces = [f + 30.0 * math.sin(9.0 * t + 0.3 * k) for k, f in enumerate(base)]
    return road + rate + forces


@pytest.mark.slow
@pytest.mark.parametrize("mode", [0, 1])
def test_linear_stepper_matches_rk4(mode):
    h = 1e-3
    lin = Vehicle(excitation_mode=mode)
    rk4 = Vehicle(excitation_mode=mode, substeps=20)
    u0 = [0.0] * 8 + stretcher_forces()
    lin.initialize(0.0, u0)
    rk4.initialize(0.0, u0)
    ref_max = 0.0
    err = 0.0
    for k in range(1500):
        u = _inputs(k * h)
        lin.do_step(k * h, h, u)
        Component.do_step(rk4, k * h, h, u)
        err = max(err, max(abs(a - b) for a, b in zip(lin.x, rk4.x)))
        ref_max = max(ref_max, max(abs(b) for b in rk4.x))
    assert ref_max > 1e-3
    assert err < 1e-8 * ref_max
    ya, yb = lin.outputs(1.5, u), rk4.outputs(1.5, u)
    np.testing.assert_allclose(ya, yb, atol=1e-8 * max(map(abs, yb)))


def _settle(v, u, h=5e-3, n=6000):
    for k in range(n):
        v.do_step(k * h, h, u)


def test_static_sag_under_extra_mount_force():
    """ΔF down on the four mounts: axles share it by the lever rule, each corner sags by
    its load over spring-in-series-with-tyre; the floor follows the line between axles."""
    dF = 2000.0
    v = Vehicle()
    u0 = [0.0] * 8 + stretcher_forces()
    v.initialize(0.0, u0)
    u = list(u0)
    for i in range(4):
        u[8 + 3 * i + 2] += dF / 4  # the deck pushes up, the floor down
    _settle(v, u)
    p = v.p
    a, b, L, kt = p["a"], p["b"], p["a"] + p["b"], p["tyre_k"]
    xF = p["stretcher_x"]
    Ff, Fr = dF * (b + xF) / L, dF * (a - xF) / L
    kf = p["k_front"] * kt / (p["k_front"] + kt)
    kr = p["k_rear"] * kt / (p["k_rear"] + kt)
    df, dr = Ff / 2 / kf, Fr / 2 / kr
    z_at = lambda x: -(dr + (df - dr) * (x + b) / L)  # noqa: E731
    y = v.outputs(30.0, u)
    assert y[idx("body_z")] == pytest.approx(z_at(0.0), rel=1e-9)
    assert y[idx("body_pitch")] == pytest.approx((df - dr) / L, rel=1e-9)
    assert abs(y[idx("body_roll")]) < 1e-15
    for i in range(4):
        assert y[idx(f"mount{i + 1}_z")] == pytest.approx(z_at(xF + MDX[i]), rel=1e-9)
    # unsprung sag = corner load / tyre rate
    np.testing.assert_allclose(v.x[3:7], [-Ff / 2 / kt] * 2 + [-Fr / 2 / kt] * 2, rtol=1e-9)


def test_static_sag_axle_mode_springs_only():
    dF = 1000.0
    v = Vehicle(excitation_mode=1, stretcher_x=0.0, a=1.65, b=1.65, k_rear=70e3)
    u0 = [0.0] * 8 + stretcher_forces()
    v.initialize(0.0, u0)
    u = list(u0)
    for i in range(4):
        u[8 + 3 * i + 2] += dF / 4  # the deck pushes up, the floor down
    _settle(v, u)
    assert v.x[0] == pytest.approx(-dF / (4 * 70e3), rel=1e-9)
    assert abs(v.x[2]) < 1e-14


def test_mount_kinematics_pure_pitch_and_roll():
    v = Vehicle(floor_z=-0.35, stretcher_x=-1.1, stretcher_y=0.1)
    ph, th, wp, wt = 0.01, -0.02, 0.3, 0.5
    x = [0.0] * 14
    x[1], x[2], x[8], x[9] = ph, th, wp, wt
    u = [0.0] * 20
    v.initialize(0.0, u)
    y = v.output_map(0.0, x, u)
    rz = -0.35
    for i in range(4):
        rx, ry = -1.1 + MDX[i], 0.1 + MDY[i]
        n = f"mount{i + 1}_"
        assert y[idx(n + "x")] == pytest.approx(th * rz, rel=1e-14)
        assert y[idx(n + "y")] == pytest.approx(-ph * rz, rel=1e-14)
        assert y[idx(n + "z")] == pytest.approx(ph * ry - th * rx, rel=1e-13)
        assert y[idx(n + "vx")] == pytest.approx(wt * rz, rel=1e-14)
        assert y[idx(n + "vy")] == pytest.approx(-wp * rz, rel=1e-14)
        assert y[idx(n + "vz")] == pytest.approx(wp * ry - wt * rx, rel=1e-13)


def test_mount_forces_act_on_body():
    """From rest: vertical and fore-aft mount loads give heave, roll and pitch accelerations
    of r × F over the inertias; no suspension force yet. The inputs are the isolator's
    forces on the deck: the floor takes F = −input."""
    v = Vehicle()
    u0 = [0.0] * 20
    v.initialize(0.0, u0)
    p = v.p
    u = list(u0)
    Fz, Fx, i = -500.0, 200.0, 2  # mount 3 (rear left)
    u[8 + 3 * i + 2] = -Fz
    u[8 + 3 * i] = -Fx
    rx, ry, rz = p["stretcher_x"] + MDX[i], p["stretcher_y"] + MDY[i], p["floor_z"]
    zdd = Fz / p["sprung_mass"]
    pdd = ry * Fz / p["Ixx"]
    tdd = (rz * Fx - rx * Fz) / p["Iyy"]
    y = v.output_map(0.0, [0.0] * 14, u)
    assert y[idx("body_az")] == pytest.approx(zdd, rel=1e-13)
    assert y[idx("mount1_az")] == pytest.approx(zdd + pdd * (p["stretcher_y"] + MDY[0])
                                                - tdd * (p["stretcher_x"] + MDX[0]), rel=1e-12)
    assert y[idx("mount1_ax")] == pytest.approx(tdd * rz, rel=1e-13)
    assert y[idx("mount1_ay")] == pytest.approx(-pdd * rz, rel=1e-13)
    assert y[idx("floor_az")] == pytest.approx(zdd - tdd * p["stretcher_x"], rel=1e-12)


def test_feedthrough_declaration():
    """Positions and velocities do not depend on inputs; accelerations only on declared."""
    for mode in (0, 1):
        v = Vehicle(excitation_mode=mode)
        x = list(np.random.default_rng(1).normal(size=14) * 1e-2)
        base = v.output_map(0.0, x, [0.0] * 20)
        for k, name in enumerate(Vehicle.input_names()):
            u = [0.0] * 20
            u[k] = 1.0
            y = v.output_map(0.0, x, u)
            for j, out in enumerate(Vehicle.output_names()):
                if y[j] != base[j]:
                    assert name in Vehicle.FEEDTHROUGH.get(out, ()), (out, name)


def test_static_tyre_loads_closed_form():
    v = Vehicle()
    p = v.p
    L = p["a"] + p["b"]
    front = p["sprung_mass"] * G * p["b"] / L / 2 + p["unsprung_front"] * G
    rear = p["sprung_mass"] * G * p["a"] / L / 2 + p["unsprung_rear"] * G
    np.testing.assert_allclose(v.static_tyre_loads(), [front, front, rear, rear], rtol=1e-12)
    W = 115.0 * G  # stretcher at stretcher_x carried by the axles by the lever rule
    v.initialize(0.0, [0.0] * 8 + stretcher_forces())
    xF = p["stretcher_x"]
    np.testing.assert_allclose(v.static_tyre_loads(),
                               [front + W * (p["b"] + xF) / L / 2] * 2
                               + [rear + W * (p["a"] - xF) / L / 2] * 2, rtol=1e-12)


def test_tyre_liftoff_force_law():
    """Road dropped under the fl wheel by δ: tyre force −k_t δ until it would pull, then 0."""
    v = Vehicle()
    T0 = v.static_tyre_loads()[0]
    kt, mu = v.p["tyre_k"], v.p["unsprung_front"]
    x = [0.0] * 14
    for delta, lift in ((0.5 * T0 / kt, 1), (2.0 * T0 / kt, 1), (2.0 * T0 / kt, 0)):
        v.set_parameters({"tyre_liftoff": lift})
        v.setup()
        u = [0.0] * 20
        u[0] = -delta
        acc = v.derivatives(0.0, x, u)[10]
        expect = -T0 / mu if (lift and kt * delta > T0) else -kt * delta / mu
        assert acc == pytest.approx(expect, rel=1e-12)


@pytest.mark.slow
def test_liftoff_step_falls_back_and_matches_rk4():
    """A deep short pit under fl throws the wheel off the road: stepping must switch to the
    nonlinear model for those steps (compare with fine RK4 of the same model)."""
    h = 1e-3
    # substeps only refine the RK4 fallback steps; the linear steps are exact anyway
    fast, ref, lin = Vehicle(substeps=40), Vehicle(substeps=40), Vehicle(tyre_liftoff=0)
    T0 = fast.static_tyre_loads()[0]
    depth, length = 0.1, 0.08  # 10 cm pit over 80 ms
    u0 = [0.0] * 8 + stretcher_forces()
    for v in (fast, ref, lin):
        v.initialize(0.0, u0)
    lifted = False
    for k in range(400):
        t = k * h
        s = min(max((t - 0.05) / length, 0.0), 1.0)
        u = list(u0)
        u[0] = -depth * 0.5 * (1 - math.cos(2 * math.pi * s))
        u[4] = (-depth * math.pi / length * math.sin(2 * math.pi * s)) if 0 < s < 1 else 0.0
        fast.do_step(t, h, u)
        Component.do_step(ref, t, h, u)
        lin.do_step(t, h, u)
        if T0 + fast.p["tyre_k"] * (u[0] - fast.x[3]) < 0:
            lifted = True
    assert lifted
    scale = max(abs(c) for c in ref.x)
    assert max(abs(a - b) for a, b in zip(fast.x, ref.x)) < 1e-6 * scale
    assert max(abs(a - b) for a, b in zip(lin.x, ref.x)) > 1e-3 * scale


def test_asymmetric_damper_law():
    """Bump and rebound coefficients 2c/(1+ρ), 2cρ/(1+ρ): body heave acceleration from a pure
    body velocity (axle mode, positions zero)."""
    rho = 3.0
    v = Vehicle(excitation_mode=1, damper_rebound_ratio=rho)
    p = v.p
    c_sum_b = 2 * (2 * p["c_front"] + 2 * p["c_rear"]) / (1 + rho)
    for vz, c_sum in ((-0.2, c_sum_b), (0.2, c_sum_b * rho)):
        x = [0.0] * 14
        x[7] = vz
        zdd = v.derivatives(0.0, x, [0.0] * 20)[7]
        assert zdd == pytest.approx(-c_sum * vz / p["sprung_mass"], rel=1e-13)


@pytest.mark.parametrize("mode", [0, 1])
def test_initial_offset_is_equilibrium(mode):
    """Wheel inputs raised by δ at t0: the vehicle starts raised by δ and stays there."""
    d = 0.012
    v = Vehicle(excitation_mode=mode)
    u = [d] * 4 + [0.0] * 4 + stretcher_forces()
    v.initialize(0.0, u)
    for k in range(500):
        v.do_step(k * 1e-3, 1e-3, u)
    expect = [d, 0, 0] + ([d] * 4 if mode == 0 else [0.0] * 4) + [0.0] * 7
    np.testing.assert_allclose(v.x, expect, atol=1e-13)
