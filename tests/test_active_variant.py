"""ActiveSkyhook: the skyhook transmissibility in closed form, the
actuator's lag, force and power limits, its energy bookkeeping, the FMU and the CLI run."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from conftest import run_cli
from stretcher_fmi.isolators import ActiveSkyhook
from stretcher_fmi.isolators.base import G, N

M = 28.75  # kg on one mount: a quarter of deck 40 kg + patient 75 kg
NO_LIMITS = {"act_force_max": 1e9, "act_power_max": 1e9}
ONE_MOUNT = {"mount2_active": 0, "mount3_active": 0, "mount4_active": 0,
             "static_load1": M * G, "level_frozen": 1, "limiter_enabled": 0}
IDX = {name: k for k, name in enumerate(ActiveSkyhook.input_names())}
OUT = {name: k for k, name in enumerate(ActiveSkyhook.output_names())}


def _inputs(zf, vf, z, v):
    """Inputs of mount 1 along z: floor end (zf, vf), deck end (z, v); the rest 0."""
    u = [0.0] * len(IDX)
    u[IDX["base1_z"]], u[IDX["base1_vz"]] = zf, vf
    u[IDX["top1_z"]], u[IDX["top1_vz"]] = z, v
    return u


def _mass_on_mount(iso, floor, T, dt, z0=0.0, v0=0.0):
    """A deck mass M on mount 1 (m·z̈ = force1_z − M·g), the floor end following
    floor(t) -> (z_f, ż_f); classic RK4 of [z, ż, actuator states] on the component's
    continuous form. Returns t and, per RK4 node, the state and the outputs."""
    nx = len(iso.STATES)

    def rhs(t, y):
        zf, vf = floor(t)
        u = _inputs(zf, vf, y[0], y[1])
        x = [0.0] * N + list(y[2:])
        out = iso.output_map(t, x, u)
        dx = iso.derivatives(t, x, u)[N:]
        return np.array([y[1], (out[OUT["force1_z"]] - M * G) / M] + dx), out

    y = np.array([z0, v0] + [0.0] * (nx - N))
    n = int(round(T / dt))
    t = np.arange(n + 1) * dt
    ys, outs = [y], [rhs(0.0, y)[1]]
    for k in range(n):
        tk = t[k]
        k1 = rhs(tk, y)[0]
        k2 = rhs(tk + dt / 2, y + dt / 2 * k1)[0]
        k3 = rhs(tk + dt / 2, y + dt / 2 * k2)[0]
        k4 = rhs(tk + dt, y + dt * k3)[0]
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ys.append(y)
        outs.append(rhs(t[k + 1], y)[1])
    return t, np.array(ys), np.array(outs)


# ---- the ideal case: skyhook transmissibility -------------------------------------------
@pytest.mark.parametrize("f_hz", [0.5, 1.0, 2.0, 4.0, 8.0])
def test_ideal_skyhook_transmissibility_closed_form(f_hz):
    """Infinite bandwidth (act_bandwidth = 0), no limits, the levelling held: a mass on
    kz, cz and the skyhook force −c_sky·ż has |X/Z| = |k + jωc| / |k − mω² + jω(c + c_sky)|,
    measured from the steady sinusoidal response (the last 2 s of 5 s)."""
    k, c, c_sky, Z = 4000.0, 300.0, 500.0, 0.005
    iso = ActiveSkyhook(kz=k, cz=c, c_sky=c_sky, act_bandwidth=0.0, **NO_LIMITS, **ONE_MOUNT)
    w = 2.0 * math.pi * f_hz
    t, ys, _ = _mass_on_mount(iso, lambda t: (Z * math.sin(w * t), Z * w * math.cos(w * t)),
                              5.0, 5e-4)
    last = t >= 3.0
    basis = np.column_stack([np.sin(w * t[last]), np.cos(w * t[last])])
    a, b = np.linalg.lstsq(basis, ys[last, 0], rcond=None)[0]
    want = abs(k + 1j * w * c) / abs(k - M * w * w + 1j * w * (c + c_sky))
    assert math.hypot(a, b) / Z == pytest.approx(want, rel=1e-4)
    passive = abs(k + 1j * w * c) / abs(k - M * w * w + 1j * w * c)
    assert abs(want - passive) > 0.01 * passive  # the skyhook term is seen at every frequency


# ---- the actuator: lag, limits ---------------------------------------------------------
def test_lag_step_response_is_exact_at_the_default_step():
    """A constant deck velocity v: command −c_sky·v, the actuator force
    f(t) = −c_sky·v·(1 − e^(−2π·bw·t)) at every 2 ms step (the exact exponential update),
    and the continuous form's ḟ = 2π·bw·(f_cmd − f)."""
    bw, c_sky, v = 15.0, 800.0, 0.02
    iso = ActiveSkyhook(act_bandwidth=bw, c_sky=c_sky, level_frozen=1, input_extrapolation=0,
                        **NO_LIMITS)
    u = [0.0] * len(IDX)
    for i in range(1, 5):
        u[IDX[f"top{i}_vz"]] = v
    iso.initialize(0.0, u)
    h = 0.002
    for k in range(1, 60):
        y = iso.step_outputs((k - 1) * h, h, u)
        want = -c_sky * v * (1.0 - math.exp(-2.0 * math.pi * bw * k * h))
        for i in range(1, 5):
            assert y[OUT[f"actuator{i}_force"]] == pytest.approx(want, rel=1e-12, abs=1e-12)
    f = iso.x[N]
    assert iso.derivatives(0.0, iso.x, u)[N] == pytest.approx(2 * math.pi * bw * (-c_sky * v - f),
                                                              rel=1e-12)


def _drive_inputs(n, h):
    """Floor and deck of every mount moving independently (multi-sine, 1-9 Hz)."""
    rows = []
    for k in range(n):
        t = k * h
        u = [0.0] * len(IDX)
        for i in range(1, 5):
            for end, amp, f0 in (("base", 0.01, 1.3 + i), ("top", 0.004, 0.7 + 2 * i)):
                w = 2 * math.pi * f0
                u[IDX[f"{end}{i}_z"]] = amp * math.sin(w * t + i)
                u[IDX[f"{end}{i}_vz"]] = amp * w * math.cos(w * t + i)
        rows.append(u)
    return rows


def test_force_and_power_limits_hold_on_every_step():
    """Driven hard with 60 N and 5 W limits: on every 2 ms step |f| ≤ 60 N and
    |P| = |f·l̇| ≤ 5 W (l̇ from the inputs the outputs were formed with), both limits bind on
    some steps, and the actuator force is what force{i}_z gains over the same law without
    actuator (act_force_max = 0)."""
    f_max, p_max, h = 60.0, 5.0, 0.002
    iso = ActiveSkyhook(c_sky=3000.0, act_force_max=f_max, act_power_max=p_max, level_frozen=1)
    passive = ActiveSkyhook(c_sky=3000.0, act_force_max=0.0, level_frozen=1)
    rows = _drive_inputs(800, h)
    iso.initialize(0.0, rows[0])
    at_f = at_p = 0
    for k, u in enumerate(rows):
        y = iso.step_outputs(k * h, h, u)
        ue = iso.extrapolated_inputs(u)
        y0 = passive.output_map(0.0, iso.x, ue)
        for i in range(1, 5):
            f, p = y[OUT[f"actuator{i}_force"]], y[OUT[f"actuator{i}_power"]]
            ldot = ue[IDX[f"top{i}_vz"]] - ue[IDX[f"base{i}_vz"]]
            assert abs(f) <= f_max * (1 + 1e-12) and abs(p) <= p_max * (1 + 1e-12)
            assert p == pytest.approx(f * ldot, rel=1e-12, abs=1e-12)
            assert y[OUT[f"force{i}_z"]] - y0[OUT[f"force{i}_z"]] == pytest.approx(f, abs=1e-9)
            at_f += abs(f) > 0.99 * f_max  # the lag approaches the clipped command
            at_p += abs(p) > p_max * (1 - 1e-9)
    assert at_f > 50 and at_p > 50  # both limits do bind


@pytest.mark.parametrize("c_rel, sign", [(0.0, -1), (-600.0, +1)])
def test_power_sign_by_energy_bookkeeping(c_rel, sign):
    """Floor held, the deck mass launched at 0.3 m/s on kz, cz with the lagging actuator
    (20 Hz) under a binding 2 W limit: the mechanical energy E = ½mż² + ½kz·z² changes by
    ∫P dt − ∫cz·ż² dt, P the actuator{1}_power output. The skyhook (c_rel = 0) absorbs
    energy (∫P < 0); c_rel = −600 N s/m (the floor held: f_cmd = +200·ż, net damping cz − 200 > 0)
    supplies it (∫P > 0)."""
    k, c = 4000.0, 300.0
    iso = ActiveSkyhook(kz=k, cz=c, c_sky=400.0, c_rel=c_rel, act_bandwidth=20.0,
                        act_power_max=2.0, **ONE_MOUNT)
    t, ys, outs = _mass_on_mount(iso, lambda t: (0.0, 0.0), 1.0, 2e-4, v0=0.3)
    z, v = ys[:, 0], ys[:, 1]
    P = outs[:, OUT["actuator1_power"]]
    energy = 0.5 * M * v ** 2 + 0.5 * k * z ** 2
    work = np.trapezoid(P, t) - np.trapezoid(c * v ** 2, t)
    assert energy[-1] - energy[0] == pytest.approx(work, abs=1e-4 * energy[0])
    assert np.sign(np.trapezoid(P, t)) == sign
    assert abs(np.trapezoid(P, t)) > 0.02 * energy[0]
    assert np.abs(P).max() == pytest.approx(2.0, rel=1e-9)  # the power limit binds


def test_bad_actuator_parameters_are_refused():
    from stretcher_fmi.errors import ParameterError
    for name, value in (("act_bandwidth", -1.0), ("act_force_max", -5.0), ("c_sky", -1.0)):
        with pytest.raises(ParameterError, match=name):
            ActiveSkyhook(**{name: value})


# ---- the chain: linear screen, monolithic signals, FMU, CLI ----------------------------
def test_linear_screen_matches_the_monolithic_drive():
    """Below its limits the law is linear (lag and skyhook), so the linear screen takes its
    tangent: on gravel, 10 s, η and the deck a_w agree with the monolithic drive, whose
    signals carry the actuator outputs."""
    from orchestrator.cosim.scenario import Scenario, prepare
    from orchestrator.studies.design_eval import EvalSpec, evaluate
    from orchestrator.studies.screen import monolithic_signals
    spec = dict(isolator="ActiveSkyhook", roads=("gravel",), duration=10.0)
    lin = evaluate({}, EvalSpec(backend="linear", **spec))
    mono = evaluate({}, EvalSpec(backend="monolithic", **spec))
    assert lin["ok"] and mono["ok"] and not lin["notes"]
    a, b = lin["roads"]["gravel"], mono["roads"]["gravel"]
    assert a["efficiency_pct"] == pytest.approx(b["efficiency_pct"], abs=0.05)
    assert a["aw_deck"] == pytest.approx(b["aw_deck"], rel=1e-3)
    assert b["power_w"] > 0.1 and a["power_w"] == 0.0  # the linear screen has no power signal
    _, params = prepare(Scenario(isolator="ActiveSkyhook", road="gravel", duration=2.0),
                        check_step=False)
    _, sig = monolithic_signals(params, "ActiveSkyhook", 2.0)
    assert np.abs(sig["Isolator.actuator1_power"]).max() > 0.0
    assert np.abs(sig["Isolator.actuator1_force"]).max() > 1.0


@pytest.mark.slow
def test_fmu_lag_and_state_through_fmpy(fmu_paths):
    """The built FMU through fmpy: the actuator's step response 1 − e^(−2π·bw·t) on its
    force output and its state, the power output f·l̇."""
    from fmu_host import Host
    bw, c_sky, v = 25.0, 600.0, 0.01
    host = Host(fmu_paths["ActiveSkyhook"], "act")
    names = ActiveSkyhook.input_names()
    u = [0.0] * len(names)
    for i in range(1, 5):
        u[IDX[f"top{i}_vz"]] = v
    host.initialize({"act_bandwidth": bw, "c_sky": c_sky, "level_frozen": 1,
                     "input_extrapolation": 0}, dict(zip(names, u)))
    h = 0.002
    for k in range(1, 40):
        host.set_real(names, u)
        host.do_step((k - 1) * h, h)
        f, p, s = host.get_real(["actuator2_force", "actuator2_power", "state.act2_f"])
        want = -c_sky * v * (1.0 - math.exp(-2.0 * math.pi * bw * k * h))
        assert f == pytest.approx(want, rel=1e-12) and s == f
        assert p == pytest.approx(f * v, rel=1e-12)
    host.free()


@pytest.mark.slow
def test_run_reports_the_actuator_power(tmp_path):
    """`run --isolator ActiveSkyhook`: the actuator outputs are in results.csv, summary.json
    carries the mean and peak of Σ max(P_i, 0) (recomputed here from the csv), within the
    4 × 50 W the drives can give, and the summary line prints them; a passive variant has
    none (null)."""
    p = run_cli("run", "--isolator", "ActiveSkyhook", "--duration", "10", "--no-plots",
                "--out", str(tmp_path / "a"))
    assert p.returncode == 0, p.stderr
    line = next(x for x in p.stdout.splitlines() if x.startswith("actuator power"))
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    with open(tmp_path / "a" / "results.csv") as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], np.array(rows[1:], float)
    power = [data[:, head.index(f"Isolator.actuator{i}_power")] for i in range(1, 5)]
    supplied = np.sum(np.maximum(power, 0.0), axis=0)
    pw = s["actuator_power_W"]
    assert pw["mean"] == pytest.approx(supplied.mean(), rel=1e-6)
    assert pw["peak"] == pytest.approx(supplied.max(), rel=1e-6)
    assert 0.2 < pw["mean"] < pw["peak"] <= 4 * 50.0 * (1 + 1e-9)
    assert f"mean {pw['mean']:.1f} W, peak {pw['peak']:.1f} W" in line
    assert s["isolation_efficiency_pct"] > 30.0
    q = run_cli("run", "--isolator", "Damped", "--duration", "2", "--no-plots", "--json",
                "--out", str(tmp_path / "b"))
    assert q.returncode == 0, q.stderr
    assert json.loads(q.stdout)["actuator_power_W"] is None
    bad = run_cli("run", "--isolator", "ActiveSkyhook", "--set", "Isolator.act_bandwidth=-2",
                  "--out", str(tmp_path / "c"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "act_bandwidth" in bad.stderr and not (tmp_path / "c" / "results.csv").exists()


def test_deck_heave_sees_the_settled_skyhook():
    """The deck-heave tangent (compare's f_n and ζ) with the actuator settled: K = 4(kz +
    cz/τ) as SelfLevelling, C = 4(cz + c_sky + c_rel) on a held floor, not the passive cz."""
    from orchestrator.cosim.scenario import Scenario, prepare
    from orchestrator.studies.screen import deck_heave
    _, params = prepare(Scenario(isolator="ActiveSkyhook", duration=1.0,
                                 overrides={"Isolator.c_rel": 120.0}))
    h = deck_heave(params, "ActiveSkyhook")
    assert h["stiffness_N_per_m"] == pytest.approx(4 * (4000.0 + 300.0 / 10.0), rel=1e-6)
    assert h["damping_N_s_per_m"] == pytest.approx(4 * (300.0 + 500.0 + 120.0), rel=1e-6)
