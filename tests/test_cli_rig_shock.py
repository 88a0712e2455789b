"""`stretcher-fmi rig` and `stretcher-fmi shock` through subprocess, as a user would."""
import csv
import json
import math

import pytest
from scipy.optimize import brentq

from conftest import run_cli

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')


def test_rig_sine_two_variants_csv_plot_json(tmp_path, fmu_paths):
    out = tmp_path / "rig"
    p = run_cli("rig", "--isolator", "Damped", "--isolator", "WireRope", "--freqs", "2:8:3",
                "--amplitude", "0.2", "--set", "Occupant.patient_model=0",  # one mass (below)
                "--jobs", "2", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert json.loads((out / "rig.json").read_text())["curves"] == rep["curves"]
    assert [c["variant"] for c in rep["curves"]] == ["Damped", "WireRope"]
    assert (out / "transmissibility.png").stat().st_size > 0
    rows = list(csv.DictReader((out / "transmissibility.csv").open()))
    grid = [r for r in rows if r["refined"] == "0"]
    assert len(grid) == 6 and {r["variant"] for r in grid} == {"Damped", "WireRope"}
    # WireRope at small amplitude: linear about its static point, with the tangent stiffness
    # of the softening law k·[r + (1 − r)(1 + (D/d_s)²)^(−3/2)] (kz = 30 kN/m, r = 0.5,
    # d_s = 30 mm) at the static sag D under 115 kg / 4; cz = 150 N s/m per mount; the rigid
    # patient makes deck + patient one 115 kg mass
    kz, r, ds, W = 30000.0, 0.5, 0.03, 115.0 * 9.81 / 4
    D = brentq(lambda d: kz * (r * d + (1 - r) * d / math.sqrt(1 + (d / ds) ** 2)) - W, 0, 1)
    kt = kz * (r + (1 - r) * (1 + (D / ds) ** 2) ** -1.5)
    k, c, m, w = 4 * kt, 4 * 150.0, 115.0, 2 * math.pi * 8.0
    wr = [r for r in rows if r["variant"] == "WireRope" and float(r["frequency_hz"]) == 8.0][0]
    assert float(wr["T_deck"]) == pytest.approx(abs((k + 1j * w * c) / (k - m * w * w + 1j * w * c)),
                                                rel=0.02)
    wire = rep["curves"][1]
    assert wire["seat"] > 0 and wire["resonance"]["frequency_hz"] is not None


def base_excited(f, k, c, m=115.0):
    """|T| of the base-excited 1-DOF: deck 40 kg + rigid patient 75 kg on 4 mounts."""
    w = 2 * math.pi * f
    return abs((k + 1j * w * c) / (k - m * w * w + 1j * w * c))


def test_rig_resolves_a_sharp_resonance_between_grid_points(tmp_path, fmu_paths):
    out = tmp_path / "sharp"
    p = run_cli("rig", "--isolator", "Damped", "--set", "Isolator.kz=18160", "--set",
                "Isolator.cz=72.3", "--set", "Occupant.patient_model=0", "--input", "sine",
                "--freqs", "1:12:11", "--jobs", "2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    k, c, m = 4 * 18160.0, 4 * 72.3, 115.0
    zeta = c / (2 * math.sqrt(k * m))
    r = math.sqrt(math.sqrt(1 + 8 * zeta ** 2) - 1) / (2 * zeta)
    f_peak = math.sqrt(k / m) / (2 * math.pi) * r  # 3.990 Hz
    res = json.loads((out / "rig.json").read_text())["curves"][0]["resonance"]
    assert res["peak"] == pytest.approx(base_excited(f_peak, k, c), rel=0.02)  # 10.06
    assert res["frequency_hz"] == pytest.approx(f_peak, rel=0.005)
    row = next(ln for ln in p.stdout.splitlines() if ln.startswith("Damped "))
    assert row.split()[1:3] == [f"{res['frequency_hz']:.4g}", f"{res['peak']:.4g}"]
    assert "drift (%)" in p.stdout and "refined" in p.stdout
    rows = list(csv.DictReader((out / "transmissibility.csv").open()))
    assert sum(r["refined"] == "0" for r in rows) == 11 and any(r["refined"] == "1" for r in rows)
    assert all(float(r["drift_pct"]) < 0.5 for r in rows)


def test_rig_over_damped_mount_reports_no_resonance(tmp_path, fmu_paths):
    """The thesis optimum read per mount (ζ = 4.6) peaks at 1.010: no resonance; isolation
    where |T| < 0.98 (the closed form's 3.66 Hz; |T| = 1 at r = √2, 2.20 Hz, where it only
    starts)."""
    out = tmp_path / "od"
    p = run_cli("rig", "--isolator", "Damped", "--set", "Occupant.patient_model=0",
                "--set", "Isolator.cz=2605",
                "--freqs", "0.5:20:8", "--jobs", "2", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    k, c = 4 * 2737.0, 4 * 2605.0
    onset = brentq(lambda f: base_excited(f, k, c) - 0.98, 1.0, 20.0)
    cv = json.loads((out / "rig.json").read_text())["curves"][0]
    assert cv["resonance"]["frequency_hz"] is None
    assert cv["isolation_onset_hz"] == pytest.approx(onset, rel=0.01)
    row = next(ln for ln in p.stdout.splitlines() if ln.startswith("Damped "))
    assert row.split()[1:4] == ["none", "max", "1.01"]
    assert "|T| <= 1.02 everywhere" in p.stdout


def test_rig_help_explains_drift_and_margin():
    p = run_cli("rig", "--help", timeout=60)
    assert p.returncode == 0
    text = " ".join(p.stdout.split())
    assert "drift (%) = change of |T| between the first and second half" in text
    assert "|T| < 0.98" in text


def test_rig_random_table_and_files(tmp_path, fmu_paths):
    out = tmp_path / "rr"
    p = run_cli("rig", "--isolator", "Damped", "--input", "random", "--freqs", "1:20",
                "--record", "16", "--amplitude", "0.5", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "coherence" in p.stdout and "SEAT" in p.stdout
    rep = json.loads((out / "rig.json").read_text())
    c = rep["curves"][0]
    # the r.m.s. of the replayed floor is the requested one (Rig's deterministic spectrum)
    assert c["floor_rms"] == pytest.approx(0.5, rel=0.02)
    # the input PSD written beside it is the one driven: its area is the requested variance
    rows = list(csv.reader((out / "rig_input_psd_1.csv").open()))
    f, g = zip(*[(float(a), float(b)) for a, b in rows[1:]])
    assert math.sqrt(sum(0.5 * (g[k] + g[k + 1]) * (f[k + 1] - f[k])
                         for k in range(len(f) - 1))) == pytest.approx(0.5, rel=0.02)


def test_shock_table_json_and_plot(tmp_path, fmu_paths):
    out = tmp_path / "sh"
    p = run_cli("shock", "--isolator", "Damped,TwoStage", "--profile", "pit", "--height", "30",
                "--length", "1", "--speed", "20", "--jobs", "2", "--duration", "3", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "shock eff. %" in p.stdout
    rep = json.loads((out / "shock.json").read_text())
    assert set(rep["variants"]) == {"Damped", "TwoStage"}
    rows = {line.split()[0]: line.split() for line in p.stdout.splitlines()
            if line.split() and line.split()[0] in rep["variants"]}
    for name, f in rep["variants"].items():  # the table prints the JSON's figures
        assert float(rows[name][1]) == pytest.approx(f["peak_floor_acc"], rel=1e-3)
        assert float(rows[name][2]) == pytest.approx(f["peak_deck_acc"], rel=1e-3)
    for f in rep["variants"].values():
        assert f["shock_efficiency_pct"] == pytest.approx(
            100 * (1 - f["peak_deck_acc"] / f["peak_floor_acc"]))
        assert f["peak_relative_displacement_mm"] > 0
    assert (out / "shock_time_histories.png").stat().st_size > 0
    header = (out / "shock.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time", "Vehicle.floor_az:Damped", "Occupant.deck_az:Damped"]


def test_shock_without_floor_acceleration_has_no_efficiency(tmp_path, fmu_paths):
    """A triangular bump on the shock table: the floor acceleration is 0 inside the obstacle
    (the slope steps are impulses the record does not hold), so the shock efficiency is n/a
    with the reason, null in JSON, not a ratio to 0."""
    out = tmp_path / "t"
    p = run_cli("shock", "--isolator", "twostage", "--base", "table", "--shape", "triangular",
                "--duration", "1.5", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr
    row = next(x for x in p.stdout.splitlines() if x.startswith("TwoStage")).split()
    assert row[1] == "0" and row[3] == "n/a"
    assert "TwoStage: shock efficiency n/a (peak floor acceleration 0 m/s² is below 1e-06" in p.stdout
    f = json.loads((out / "shock.json").read_text())["variants"]["TwoStage"]
    assert f["peak_floor_acc"] == 0.0 and f["shock_efficiency_pct"] is None


@pytest.mark.parametrize("args, message", [
    (["rig", "--freqs=-1:20:10"], "outside"),
    (["rig", "--freqs", "-1:20:10"], "--freqs"),  # argparse takes it for an option
    (["rig", "--freqs", "5:2:10"], "F1 < F2"),
    (["rig", "--freqs", "3:3:4"], "F1 < F2"),
    (["rig", "--amplitude", "0"], "--amplitude"),
    (["rig", "--amplitude", "1,-2"], "--amplitude"),
    (["rig", "--amplitude", "1e-9"], "below 1e-06 m/s² carries no information"),
    (["rig", "--isolator", "damped", "--amplitude", "2e-7"], "carries no information"),
    (["rig", "--isolator", "Spring"], "unknown isolator"),
    (["rig", "--input", "random", "--psd", "floor-of:bump"], "random road"),
    (["rig", "--input", "random", "--psd", "/nonexistent.csv"], "psd"),
    (["rig", "--set", "Vehicle.amplitud=2"], "no parameter"),
    (["shock", "--profile", "ramp"], "unknown profile"),
    (["shock", "--height", "0"], "--height"),
    (["shock", "--speed", "-3"], "--speed"),
    (["shock", "--isolator", "Damped", "--set", "Road.bump_height=9"], "bump_height"),
])
def test_bad_input_one_line_exit_2(args, message, tmp_path):
    p = run_cli(*args, "--out", str(tmp_path / "never"), timeout=120)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], p.stderr
    assert not (tmp_path / "never").exists()
