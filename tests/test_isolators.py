"""Isolator variants: port contract, static equilibrium, orientation and the element laws,
each against a closed form or a value worked by hand."""
import math
import random

import pytest

from stretcher_fmi import ports
from stretcher_fmi.errors import ParameterError
from stretcher_fmi.isolators import (REGISTRY, STATIC_LOAD, VARIANT_NAMES, VARIANTS, Damped, SemiActive,
                                    TwoStage, WireRope)
from stretcher_fmi.isolators import elements as el

NI = 24  # index of top1_x in the input list


def top(mount=1, axis="z", value=0.0, vel=False):
    """Input vector with one top-end displacement (or velocity) set."""
    u = [0.0] * 48
    u[NI + 6 * (mount - 1) + (3 if vel else 0) + "xyz".index(axis)] = value
    return u


def fz(out, mount=1):
    return out[3 * (mount - 1) + 2]


# ---- contract -----------------------------------------------------------------------------

def test_the_registry_names_each_variant_by_its_class():
    """REGISTRY (model identifier -> module) is what VARIANTS, the command line and the FMU
    table read; each entry's class carries that name, and each has its FMU script."""
    from orchestrator.cosim.fmu_build import fmu_scripts
    from orchestrator.cosim.system import ISOLATOR_VARIANTS
    assert list(VARIANTS) == list(REGISTRY) == list(VARIANT_NAMES) == list(ISOLATOR_VARIANTS)
    scripts = fmu_scripts()
    for name, cls in VARIANTS.items():
        assert cls.NAME == name and cls.__module__ == f"stretcher_fmi.isolators.{REGISTRY[name]}"
        assert scripts[name].parent.name == f"isolator_{name.lower()}", scripts[name]


def test_all_variants_have_the_port_lists_of_ports():
    assert len(VARIANTS) == 9
    shared = ports.isolator_outputs()  # then a variant's own outputs (ActiveSkyhook's actuators)
    for cls in VARIANTS.values():
        assert cls.input_names() == ports.isolator_inputs()
        assert cls.output_names()[:len(shared)] == shared
    ref = next(iter(VARIANTS.values()))
    for cls in VARIANTS.values():
        assert [(p.name, p.unit) for p in cls.INPUTS] == [(p.name, p.unit) for p in ref.INPUTS]
        assert [(p.name, p.unit) for p in cls.OUTPUTS[:len(shared)]] == [
            (p.name, p.unit) for p in ref.OUTPUTS]
        assert {k: v for k, v in cls.FEEDTHROUGH.items() if k in shared} == ref.FEEDTHROUGH
        assert set(cls.FEEDTHROUGH) == set(cls.output_names())
    assert set(ref.FEEDTHROUGH) == set(ports.isolator_outputs())
    assert ref.FEEDTHROUGH["force3_x"] == tuple(
        n for n in ports.isolator_inputs() if n.startswith(("base3_", "top3_")))


@pytest.mark.parametrize("name", sorted(VARIANTS))
@pytest.mark.parametrize("extra", [
    {},
    {"orient_roll": 25.0, "orient_pitch": -10.0, "orient_yaw": 40.0, "splay": 1},
    {"static_load1": 200.0, "static_load2": 300.0, "static_load3": 250.0,
     "static_load4": 320.0},
])
def test_zero_inputs_give_exactly_the_static_load(name, extra):
    c = VARIANTS[name](**extra)
    c.check_parameters()
    out = c.output_map(0.0, c.x, [0.0] * 48)
    for i in range(1, 5):
        assert out[3 * i - 3] == 0.0 and out[3 * i - 2] == 0.0
        assert fz(out, i) == c.p[f"static_load{i}"]
        assert out[24 + i - 1] == 0.0


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_inactive_mount_carries_nothing(name):
    c = VARIANTS[name](mount2_active=0)
    c.check_parameters()
    u = top(2, "z", -0.005)
    u[NI + 6 + 1] = 0.003  # top2_y
    out = c.output_map(0.0, c.x, u)
    assert out[3:6] == [0.0, 0.0, 0.0]
    assert out[15:18] == [0.0, 0.003, -0.005]  # free relative motion, no static part
    assert fz(out, 1) == STATIC_LOAD and fz(out, 4) == STATIC_LOAD


def test_stateless_do_step_keeps_the_bookkeeping():
    c = Damped()
    u = top(1, "z", 0.001)
    c.initialize(0.0, [0.0] * 48)
    c.do_step(0.0, 0.01, u)
    assert c._u_prev == u and c.x == []
    assert c.extrapolated_inputs(u)[NI + 2] == pytest.approx(0.002)


# ---- statics ----------------------------------------------------------------------------

@pytest.mark.parametrize("cls,k", [(Damped, 2737.0), (TwoStage, 11545.6), (SemiActive, 11545.6)])
def test_static_deflection_is_mg_over_k(cls, k):
    c = cls()
    out = c.output_map(0.0, c.x, [0.0] * 48)
    assert out[14] == pytest.approx(-STATIC_LOAD / k, rel=1e-12)  # defl1_z
    assert c.static_sag()[0] == pytest.approx(STATIC_LOAD / k, rel=1e-12)


def test_softening_rope_static_deflection_closed_form():
    # ratio 0, p 2: k·δ/√(1 + (δ/d_s)²) = W  ⇒  δ = W / (k·√(1 − (W/(k·d_s))²))
    k, ds, W = 30000.0, 0.012, 282.0375
    c = WireRope(soft_ratio=0.0, soft_ds=ds, kz=k)
    delta = W / (k * math.sqrt(1.0 - (W / (k * ds)) ** 2))
    assert c.static_sag()[0] == pytest.approx(delta, rel=1e-12)


def test_softening_rope_that_cannot_carry_the_load_is_refused():
    c = WireRope(soft_ratio=0.0, soft_ds=0.005, kz=30000.0)  # saturates at 150 N < 282 N
    with pytest.raises(ParameterError, match="kz"):
        c.check_parameters()


def test_tangent_stiffness_of_each_variant_at_rest():
    # −dF_z/dz at the static point: the spring's own stiffness there (closed forms)
    h = 1e-7
    for c, k in [(Damped(cz=0.0), 2737.0), (TwoStage(cz=0.0), 11545.6),
                 (WireRope(soft_ratio=1.0), 30000.0)]:
        up, dn = c.output_map(0.0, c.x, top(1, "z", h)), c.output_map(0.0, c.x, top(1, "z", -h))
        assert -(fz(up) - fz(dn)) / (2 * h) == pytest.approx(k, rel=1e-6)


# ---- orientation ------------------------------------------------------------------------

def _stiffness_matrix(c, mount=1):
    h = 1e-6
    K = []
    for a in "xyz":
        up = c.output_map(0.0, c.x, top(mount, a, h))
        dn = c.output_map(0.0, c.x, top(mount, a, -h))
        K.append([-(up[3 * (mount - 1) + r] - dn[3 * (mount - 1) + r]) / (2 * h)
                  for r in range(3)])
    return K  # K[column axis][row axis]; symmetric here


def test_yaw_90_swaps_x_and_y_stiffness():
    c = Damped(kx=1000.0, ky=5000.0, cz=0.0, orient_yaw=90.0)
    K = _stiffness_matrix(c)
    assert K[0][0] == pytest.approx(5000.0, rel=1e-6)
    assert K[1][1] == pytest.approx(1000.0, rel=1e-6)
    assert K[2][2] == pytest.approx(2737.0, rel=1e-6)
    assert abs(K[0][1]) < 1e-6


def test_roll_90_swaps_y_and_z_stiffness_and_static_deflection():
    c = Damped(ky=5000.0, kz=2737.0, orient_roll=90.0)
    K = _stiffness_matrix(c)
    assert K[1][1] == pytest.approx(2737.0, rel=1e-6)
    assert K[2][2] == pytest.approx(5000.0, rel=1e-6)
    assert c.static_sag()[0] == pytest.approx(STATIC_LOAD / 5000.0, rel=1e-9)


def test_splay_mirrors_the_roll_on_the_right_hand_mounts():
    c = Damped(ky=5000.0, orient_roll=30.0, splay=1)
    K1, K2 = _stiffness_matrix(c, 1), _stiffness_matrix(c, 2)  # left, right
    s, co = math.sin(math.radians(30)), math.cos(math.radians(30))
    kyz = (5000.0 - 2737.0) * s * co  # off-diagonal of R·diag(ky, kz)·Rᵀ
    assert K1[1][2] == pytest.approx(kyz, rel=1e-5)
    assert K2[1][2] == pytest.approx(-kyz, rel=1e-5)


# ---- limiter (ADAMS IMPACT) ---------------------------------------------------------------

def test_adams_step_by_hand():
    assert el.adams_step(-1.0, 0.0, 2.0, 1.0, 4.0) == 2.0
    assert el.adams_step(0.5, 0.0, 2.0, 1.0, 4.0) == pytest.approx(3.0)   # midpoint
    assert el.adams_step(0.25, 0.0, 0.0, 1.0, 1.0) == pytest.approx(0.15625)  # Δ²(3−2Δ)
    assert el.adams_step(2.0, 0.0, 2.0, 1.0, 4.0) == 4.0


def test_impact_force_by_hand():
    k, e, cmax, d = 1e5, 2.0, 100.0, 0.01
    # x = −0.005: k·0.005² = 2.5 N, STEP Δ = 0.5 → 50 N s/m, ẋ = −0.1 → +5 N
    assert el.impact_force(-0.005, -0.1, 0.0, k, e, cmax, d) == pytest.approx(7.5)
    # x = −0.0025: 0.625 N; Δ = 0.75 → 100 − 100·0.5625·1.5 = 15.625; ẋ = −0.2 → +3.125
    assert el.impact_force(-0.0025, -0.2, 0.0, k, e, cmax, d) == pytest.approx(3.75)
    # beyond d full damping; separating fast: 40 − 100·0.5 < 0 → 0 (no sticking)
    assert el.impact_force(-0.02, 0.5, 0.0, k, e, cmax, d) == 0.0
    assert el.impact_force(0.001, -1.0, 0.0, k, e, cmax, d) == 0.0


def test_limiter_in_the_isolator_on_both_sides():
    clr, k, e = 0.02, 1e7, 1.5
    c = Damped(cz=0.0, limiter_k=k, limiter_e=e, limiter_cmax=0.0)
    out = c.output_map(0.0, [], top(1, "z", -0.025))  # 5 mm into the compression stop
    assert fz(out) == pytest.approx(STATIC_LOAD + 2737.0 * 0.025 + k * 0.005 ** 1.5, rel=1e-12)
    assert out[24] == 1.0
    out = c.output_map(0.0, [], top(1, "z", 0.023))  # 3 mm into the rebound stop
    assert fz(out) == pytest.approx(STATIC_LOAD - 2737.0 * 0.023 - k * 0.003 ** 1.5, rel=1e-12)
    assert out[24] == 1.0
    out = c.output_map(0.0, [], top(1, "z", -0.019))
    assert out[24] == 0.0 and fz(out) == pytest.approx(STATIC_LOAD + 2737.0 * 0.019)
    assert c.output_map(0.0, [], top(1, "z", -0.025))[24] == 1.0
    off = Damped(cz=0.0, limiter_enabled=0).output_map(0.0, [], top(1, "z", -0.025))
    assert off[24] == 0.0 and fz(off) == pytest.approx(STATIC_LOAD + 2737.0 * 0.025)


# ---- two-stage springs --------------------------------------------------------------------

def _slope(f, d, h=1e-7):
    return -(f(d + h) - f(d - h)) / (2 * h)


@pytest.mark.parametrize("arr", [1, 2, 3, 4])
def test_two_stage_kink(arr):
    k1, k2, gap = 11545.6, 30101.4, 0.03
    f = lambda d: el.two_stage_force(d, k1, k2, gap, arr)  # noqa: E731
    if arr <= 2:
        s1, s2, kink = k1, k1 + k2, gap
    else:
        s1, s2, kink = k1 * k2 / (k1 + k2), k2, gap * (k1 + k2) / k2
    assert _slope(f, -0.5 * kink) == pytest.approx(s1, rel=1e-6)
    assert _slope(f, -kink + 1e-4) == pytest.approx(s1, rel=1e-6)
    assert _slope(f, -kink - 1e-4) == pytest.approx(s2, rel=1e-6)
    assert f(-kink) == pytest.approx(s1 * kink, rel=1e-12)  # continuous at the kink
    rebound = _slope(f, kink + 1e-3)
    assert rebound == pytest.approx(s2 if arr in (1, 3) else s1, rel=1e-6)


def test_two_stage_isolator_static_in_stage_two():
    # 110 kg patient: 367.9 N > k1·gap = 346.4 N, so the static point lies past the kink
    W = 150 * 9.81 / 4
    c = TwoStage(static_load1=W, cz=0.0)
    sag = W / 11545.6 if W < 11545.6 * 0.03 else 0.03 + (W - 11545.6 * 0.03) / (11545.6 + 30101.4)
    assert c.static_sag()[0] == pytest.approx(sag, rel=1e-12)
    assert _slope(lambda z: fz(c.output_map(0, [], top(1, "z", z))), 0.0) == pytest.approx(
        11545.6 + 30101.4, rel=1e-6)
    assert c.stage_stiffness() == (11545.6, 11545.6 + 30101.4, 0.03)


# ---- dampers --------------------------------------------------------------------------

def test_linear_damper_force_is_c_times_v():
    c = Damped(cz=2605.0)
    for v in (-0.3, 0.05, 0.2):
        out = c.output_map(0.0, [], top(1, "z", v, vel=True))
        assert fz(out) - STATIC_LOAD == pytest.approx(-2605.0 * v, rel=1e-12)
    assert el.damper_force(0.1, 500.0, 500.0) == pytest.approx(-50.0)


def test_bilinear_damper_asymmetry():
    c = Damped(cz=1000.0, rebound_factor=3.0)
    comp = fz(c.output_map(0.0, [], top(1, "z", -0.1, vel=True))) - STATIC_LOAD
    reb = fz(c.output_map(0.0, [], top(1, "z", 0.1, vel=True))) - STATIC_LOAD
    assert comp == pytest.approx(100.0) and reb == pytest.approx(-300.0)


def test_skyhook_bounds_and_law():
    rng = random.Random(3)
    c_sky, c_min, c_max = 2000.0, 100.0, 3000.0
    for _ in range(2000):
        vr, va = rng.uniform(-1, 1), rng.uniform(-1, 1)
        f = el.skyhook_force(vr, va, c_sky, c_min, c_max)
        assert c_min * abs(vr) * (1 - 1e-12) <= abs(f) <= c_max * abs(vr) * (1 + 1e-12)
        assert f * vr <= 0.0  # dissipative
        if va * vr > 0 and c_min <= c_sky * va / vr <= c_max:
            assert f == pytest.approx(-c_sky * va)  # the skyhook force itself
    sa = SemiActive(cz=0.0, valve_tau=0.0)  # an ideal valve: the law itself, no state
    u = top(1, "z", 0.1, vel=True)  # deck moving up 0.1 m/s, floor at rest
    assert fz(sa.output_map(0.0, sa.x, u)) - STATIC_LOAD == pytest.approx(-200.0)
    u[3 + 2] = 0.2  # floor faster than the deck: the damper would pull the deck up
    assert fz(sa.output_map(0.0, sa.x, u)) - STATIC_LOAD == pytest.approx(100.0 * 0.1)


def test_semiactive_valve_follows_its_command_with_its_time_constant():
    """Commanded from c_min to c_max at t = 0 (deck moving up 0.1 m/s with the floor at
    rest asks for c_sky = 2000 N s/m, inside the bounds): c(t) = c_min + (2000 − c_min)·
    (1 − e^(−t/τ)), and the force is −c(t)·v_rel, through do_step as the FMU takes it."""
    tau, c_min, c_sky, v = 0.015, 100.0, 2000.0, 0.1
    sa = SemiActive(cz=0.0, valve_tau=tau, c_min=c_min, c_sky=c_sky, input_extrapolation=0)
    sa.check_parameters()
    u = top(1, "z", 0.0, vel=True)
    for j in range(4):
        u[NI + 6 * j + 5] = v  # every deck end moving up, floor at rest
    sa.initialize(0.0, u)
    assert fz(sa.outputs(0.0, u)) - STATIC_LOAD == pytest.approx(-c_min * v)  # valve soft
    h, t = 1e-3, 0.0
    for _ in range(45):  # three time constants
        sa.do_step(t, h, u)
        t += h
        want = c_min + (c_sky - c_min) * (1.0 - math.exp(-t / tau))
        assert fz(sa.outputs(t, u)) - STATIC_LOAD == pytest.approx(-want * v, rel=1e-6)
        # the ODE the monolithic reference integrates: ċ = (c_cmd − c)/τ
        assert sa.derivatives(t, sa.x, u)[0] == pytest.approx((c_sky - want) / tau, rel=1e-6)
    # command back to c_min (the deck now moves down relative to a faster floor): decays
    sa.x = [c_sky - c_min] * 4
    u2 = list(u)
    for j in range(4):
        u2[6 * j + 5] = 2 * v  # floor up 0.2 m/s: v_rel = −0.1, c_sky·v_abs/v_rel < 0 → c_min
    for k in range(1, 16):
        sa.do_step(0.0, h, u2)
        c = c_min + (c_sky - c_min) * math.exp(-k * h / tau)
        assert fz(sa.outputs(0.0, u2)) - STATIC_LOAD == pytest.approx(c * v, rel=1e-6)


def test_semiactive_valve_stays_in_bounds_and_accurate_on_long_steps():
    """A 20 ms step (the largest --step) on a 5 ms valve: c stays within [c_min, c_max] and
    on the exponential (an explicit integrator at h/τ = 4 would diverge)."""
    tau, c_min, c_max = 0.005, 100.0, 3000.0
    sa = SemiActive(cz=0.0, valve_tau=tau, c_sky=1e5, input_extrapolation=0)
    sa.check_parameters()
    u = top(1, "z", 0.0, vel=True)
    u[NI + 5] = 0.1  # asks for c_max on mount 1
    sa.initialize(0.0, u)
    for k in range(1, 6):
        sa.do_step(0.0, 0.02, u)
        want = c_max - (c_max - c_min) * math.exp(-0.02 * k / tau)
        assert c_min <= c_min + sa.x[0] <= c_max
        assert c_min + sa.x[0] == pytest.approx(want, rel=1e-9)


def test_semiactive_min_above_max_is_refused():
    with pytest.raises(ParameterError, match="c_min"):
        SemiActive(c_min=500.0, c_max=400.0).check_parameters()


def test_softening_law_is_monotonic_and_saturates():
    k, ds = 30000.0, 0.03
    for d in [i * 1e-3 for i in range(-200, 201)]:
        assert el.softening_stiffness(d, k, ds, 0.0) > 0.0
        assert _slope(lambda x: el.softening_force(x, k, ds, 0.0), d) == pytest.approx(
            el.softening_stiffness(d, k, ds, 0.0), rel=1e-5)
    assert -el.softening_force(10.0, k, ds, 0.0) == pytest.approx(k * ds, rel=1e-5)


def test_linear_axes_are_adams_bushings():
    c = Damped(kx=1500.0, cx=40.0, ky=900.0, cy=25.0, cz=2605.0, rebound_factor=1.0)
    u = [0.0] * 48
    u[NI:NI + 6] = [0.004, -0.003, 0.002, 0.1, 0.2, -0.05]
    u[0:6] = [0.001, 0.001, -0.001, 0.02, -0.1, 0.05]  # the floor end moves too
    out = c.output_map(0.0, [], u)
    assert out[0] == pytest.approx(el.bushing_force(0.003, 0.08, 1500.0, 40.0), rel=1e-12)
    assert out[1] == pytest.approx(el.bushing_force(-0.004, 0.3, 900.0, 25.0), rel=1e-12)
    assert out[2] - STATIC_LOAD == pytest.approx(el.bushing_force(0.003, -0.1, 2737.0, 2605.0))
    assert out[12:15] == pytest.approx([0.003, -0.004, 0.003 - STATIC_LOAD / 2737.0])
