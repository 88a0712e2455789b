"""The CLI driven through subprocess, as a user would."""
import json

import pytest

from conftest import run_cli


def test_help_lists_the_commands():
    p = run_cli("--help")
    assert p.returncode == 0
    for cmd in ("run", "compare", "evaluate", "params", "build", "export-ssp"):
        assert cmd in p.stdout


@pytest.mark.slow
def test_run_writes_results_summary_and_plots(tmp_path, fmu_paths):
    out = tmp_path / "r"
    p = run_cli("run", "--duration", "3", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "isolation efficiency" in p.stdout and "weighted r.m.s." in p.stdout
    for name in ("results.csv", "summary.json", "time_histories.png", "psd.png"):
        assert (out / name).stat().st_size > 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("isolator", "road", "speed_kmh", "duration_s", "step_s", "isolation_efficiency_pct",
                "static_deflection_mm", "max_stroke_mm", "limiter_contacts", "wall_time_s", "realtime_factor"):
        assert key in s
    for block in ("floor", "deck", "pelvis"):
        assert set(s[block]) == {"aw_x", "aw_y", "aw_z"}
    assert s["isolator"] == "WireRope" and s["road"] == "gravel" and s["speed_kmh"] == 40
    assert s["duration_s"] == pytest.approx(3.0)
    eff = (1 - s["deck"]["aw_z"] / s["floor"]["aw_z"]) * 100
    assert s["isolation_efficiency_pct"] == pytest.approx(eff)
    at_patient = (1 - s["pelvis"]["aw_z"] / s["floor"]["aw_z"]) * 100  # the patient's η
    assert s["pelvis_efficiency_pct"] == pytest.approx(at_patient)
    assert (f"isolation efficiency at the patient (pelvis vs floor, vertical): "
            f"{at_patient:.1f} %") in p.stdout
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "Occupant.deck_az" in header
    assert not list(out.glob(".*.tmp"))


@pytest.mark.slow
def test_run_options_and_json(tmp_path, fmu_paths):
    p = run_cli("run", "--isolator", "Damped", "--road", "asphalt", "--speed", "50", "--duration", "2",
                "--step", "0.0005", "--algorithm", "jacobi", "--set", "Occupant.patient_mass=90",
                "--json", "--no-plots", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert (s["isolator"], s["road"], s["speed_kmh"], s["step_s"], s["algorithm"]) == \
        ("Damped", "asphalt", 50.0, 0.0005, "jacobi")
    # the heavier patient sags further on the linear Damped spring: (40+90) g / (4 k)
    assert s["static_deflection_mm"] == pytest.approx(130 * 9.81 / (4 * 2737) * 1000, rel=5e-3)


@pytest.mark.slow
def test_run_from_an_exported_ssp(tmp_path, fmu_paths):
    ssp = tmp_path / "s.ssp"
    assert run_cli("export-ssp", str(ssp), "--isolator", "TwoStage", "--duration", "1").returncode == 0
    p = run_cli("run", "--system", str(ssp), "--isolator", "TwoStage", "--duration", "1", "--json",
                "--no-plots", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["isolator"] == "TwoStage"


def test_params_lists_values_units_ranges(fmu_paths):
    p = run_cli("params", "--isolator", "TwoStage", "--json")
    assert p.returncode == 0, p.stderr
    rows = {f"{r['instance']}.{r['name']}": r for r in json.loads(p.stdout)}
    assert rows["Isolator.k2"]["value"] == pytest.approx(30101.4)
    assert rows["Occupant.patient_mass"]["unit"] == "kg" and rows["Occupant.patient_mass"]["min"] >= 0
    assert rows["Isolator.static_load1"]["value"] == pytest.approx(115 * 9.81 / 4)
    assert rows["Road.speed_kmh"]["value"] == 40


@pytest.mark.slow
def test_compare_two_variants_in_parallel(tmp_path, fmu_paths):
    out = tmp_path / "c"
    p = run_cli("compare", "WireRope", "Damped", "--duration", "2", "--jobs", "2", "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert set(report["variants"]) == {"WireRope", "Damped"} and not report["failed"]
    for name in ("compare.json", "efficiency.png", "psd_overlay.png", "deflection_vs_efficiency.png", "compare.csv"):
        assert (out / name).exists()
    header = (out / "compare.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", "Vehicle.floor_az:WireRope", "Occupant.deck_az:WireRope",
                      "Vehicle.floor_az:Damped", "Occupant.deck_az:Damped"]


BAD = [
    (["run", "--isolator", "Foam"], "unknown isolator variant 'Foam'"),
    (["run", "--road", "cobbles"], "unknown road 'cobbles'"),
    (["run", "--road", "csv:/nonexistent.csv"], "/nonexistent.csv: file not found"),
    (["run", "--step", "0"], "--step"),
    (["run", "--step", "-1e-3"], "--step"),
    (["run", "--step", "0.5"], "cannot be stable"),
    (["run", "--duration", "-3"], "--duration"),
    (["run", "--speed", "0"], "--speed"),
    (["run", "--speed", "900"], "--speed"),
    (["run", "--set", "Occupant.patient_mass=-75"], "patient_mass"),
    (["run", "--set", "Occupant.patient_mass=heavy"], "must be a number"),
    (["run", "--set", "Isolator.stiffness=3"], "no parameter 'stiffness'"),
    (["run", "--set", "patient_mass=3"], "INSTANCE.PARAM=VALUE"),
    (["run", "--set", "Trolley.mass=3"], "INSTANCE one of"),
    (["run", "--system", "/nonexistent.ssp"], "not found"),
    (["run", "--algorithm", "newton"], "invalid choice"),
    (["compare", "Foam"], "unknown isolator variant"),
    (["compare", "--jobs", "0"], "--jobs"),
    (["params", "--isolator", "Foam"], "unknown isolator variant"),
    (["export-ssp", "out.zip"], "must end in .ssp"),
]


@pytest.fixture(scope="module")
def bad_outcomes(tmp_path_factory):
    """Every BAD case run once, four at a time, each a process of its own forked from one
    started command line (support.cli_fork; the start itself is test_help's)."""
    from concurrent.futures import ThreadPoolExecutor

    from support.cli_fork import ForkedCli

    base = tmp_path_factory.mktemp("bad")
    with ForkedCli() as forked:
        def one(k):
            args, _ = BAD[k]
            cwd = base / f"case{k}"
            cwd.mkdir()
            extra = ["--duration", "1"] if args[0] == "run" and "--duration" not in args else []
            return k, (forked.run(*args, *extra, cwd=cwd), cwd)
        with ThreadPoolExecutor(max_workers=4) as pool:
            return dict(pool.map(one, range(len(BAD))))


@pytest.mark.parametrize("k", range(len(BAD)), ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_gives_one_line_error_and_exit_2(k, bad_outcomes):
    _, message = BAD[k]
    p, tmp_path = bad_outcomes[k]
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert message in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("summary.json"))


@pytest.mark.slow
def test_run_on_a_flat_road_prints_a_summary(tmp_path, fmu_paths):
    """At rest the a_w values are round-off (~1e-15 m/s²): their ratio is no efficiency, so
    it is n/a with the reason in text and null in JSON (it printed −102.7 %)."""
    p = run_cli("run", "--isolator", "damped", "--road", "flat", "--duration", "1", "--out",
                str(tmp_path / "f"))
    assert p.returncode == 0, p.stderr
    assert "Damped on flat at 40 km/h" in p.stdout
    line = next(x for x in p.stdout.splitlines() if x.startswith("isolation efficiency"))
    assert "n/a (floor a_w,z" in line and "below 1e-06 m/s²" in line and "%" not in line
    s = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert s["floor"]["aw_z"] < 1e-6 and s["speed_kmh"] == 40
    assert s["isolation_efficiency_pct"] is None and s["isolation_target_met"] is None
    assert s["pelvis_efficiency_pct"] is None
    line = next(x for x in p.stdout.splitlines() if x.startswith("isolation efficiency at the"))
    assert "n/a (floor a_w,z" in line and "%" not in line
    assert (tmp_path / "f" / "time_histories.png").stat().st_size > 0


def test_compare_names_any_case_shows_deck_heave_and_the_driven_speed(tmp_path, fmu_paths):
    out = tmp_path / "c"
    p = run_cli("compare", "DAMPED", "selflevelling", "damped", "--road", "asphalt",
                "--duration", "0.5", "--out", str(out))
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "compare.json").read_text())
    assert list(rep["variants"]) == ["Damped", "SelfLevelling"]
    assert rep["scenario"]["speed_kmh"] == 60.0  # the asphalt preset's (was null)
    h = rep["variants"]["Damped"]["deck_heave"]
    # 115 kg on 4 × 2737 N/m and the thesis's 2605 N s/m for the support: 1.55 Hz, ζ 1.16
    assert h["natural_frequency_hz"] == pytest.approx((4 * 2737 / 115) ** 0.5 / (2 * 3.141592653589793), rel=1e-6)
    assert h["damping_ratio"] == pytest.approx(2605 / (2 * (4 * 2737 * 115) ** 0.5), rel=1e-6)
    # the table says what it ran: road, the speed driven, drive and step
    assert p.stdout.splitlines()[0] == "asphalt at 60 km/h, 0.5 s, step 0.002 s; aw_z in m/s² (Wk)"
    assert "target  static mm  deck peak Hz  |T| peak" in p.stdout.splitlines()[1]
    row = next(x for x in p.stdout.splitlines() if x.startswith("Damped")).split()
    # static mm; the deck's peak with the segment patient (the rig's 1.12 at 1.03 Hz),
    # below the rigid estimate's f_n, which compare.json keeps
    assert row[6] == "103"
    r = rep["variants"]["Damped"]["deck_resonance"]
    assert 0.9 < r["peak_frequency_hz"] < h["natural_frequency_hz"]
    assert row[7:9] == [f"{r['peak_frequency_hz']:.4g}", f"{r['peak_transmissibility']:.4g}"]
    note = next(x for x in p.stdout.splitlines() if "damped optimum" in x)
    assert "for the whole support, 651.25 per mount): 103 mm static sag" in note
    assert "zeta ≈ 1.16" in note
    assert any(n.startswith("Damped = the thesis's damped optimum") for n in rep["notes"])


def test_compare_on_a_flat_road_has_no_efficiency(tmp_path, fmu_paths):
    out = tmp_path / "c"
    p = run_cli("compare", "Damped", "TwoStage", "--road", "flat", "--duration", "0.5",
                "--out", str(out))
    assert p.returncode == 0, p.stderr
    rows = {x.split()[0]: x.split() for x in p.stdout.splitlines()[3:5]}  # below the scenario line
    assert rows["Damped"][4] == "n/a" and rows["TwoStage"][4] == "n/a"
    assert "efficiency of Damped, TwoStage: n/a (floor a_w,z" in p.stdout
    rep = json.loads((out / "compare.json").read_text())
    assert all(v["isolation_efficiency_pct"] is None for v in rep["variants"].values())
    assert (out / "efficiency.png").stat().st_size > 0


def test_params_calls_the_damped_default_what_it_is(fmu_paths):
    p = run_cli("params", "--isolator", "damped")
    assert p.returncode == 0, p.stderr
    note = p.stdout.strip().splitlines()[-1]
    assert note.startswith("note: Damped = the thesis's damped optimum (K = 2737 N/m per mount, "
                           "C = 2605 N s/m for the whole support, 651.25 per mount)")
    assert "103 mm static sag" in note and "reproduces the thesis's 32.53 / 34.26 % best" in note
    rows = {r["name"]: r for r in json.loads(run_cli("params", "--isolator", "Damped", "--json").stdout)
            if r["instance"] == "Isolator"}
    assert rows["kz"]["note"] == rows["cz"]["note"] == note[len("note: "):]
    p = run_cli("params", "--isolator", "Damped", "--set", "Isolator.cz=300")
    assert "damped optimum" not in p.stdout  # not the thesis's values: nothing to say


def test_output_cut_by_the_reader_ends_quietly():
    """`stretcher-fmi params | head`: the reader closes the pipe; no 'Broken pipe' error,
    exit 141 (128 + SIGPIPE, as a shell reports for `yes | head`)."""
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "params"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the first line
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141
    assert err == ""


@pytest.mark.parametrize("columns", [100, 220])
def test_params_fits_the_terminal_and_cuts_no_description(columns):
    import os
    import subprocess
    import sys
    env = dict(os.environ, COLUMNS=str(columns), MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "params"], capture_output=True,
                       text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert max(len(x) for x in lines if not x.startswith("note:")) <= columns
    descriptions = {r["name"]: r["description"] for r in json.loads(run_cli(
        "params", "--json").stdout)}
    text = " ".join(" ".join(x.split()) for x in lines)
    long = [d for d in descriptions.values() if len(d) > 70]
    assert long and all(" ".join(d.split()) in text for d in long)


def test_a_drive_that_runs_away_prints_no_comfort_figures(tmp_path, fmu_paths):
    """A no-jerk semi-active design that the 2 ms step cannot hold once it reaches its
    limiter on gravel: the run fails (exit 1) naming the runaway signal and keeps its samples,
    and prints no a_w table, whose figures would hold the runaway itself."""
    out = tmp_path / "r"
    p = run_cli("run", "--isolator", "LevelledSemiActive", "--road", "gravel", "--duration", "20",
                "--set", "Isolator.control_law=1", "--set", "Isolator.kz=2601",
                "--set", "Isolator.c_max=6905", "--set", "Isolator.nojerk_gain=14460",
                "--set", "Isolator.c_min=5.633", "--set", "Occupant.patient_mass=50",
                "--set", "Road.seed=1", "--no-plots", "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert "is runaway" in p.stderr.splitlines()[-1]
    assert p.stdout.startswith("no comfort figures: the drive diverged after ")
    assert "weighted r.m.s." not in p.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["partial"] is True and "runaway" in s["failure"]
    assert s["duration_s"] < 20.0 and (out / "results.csv").stat().st_size > 0
    # nor does summary.json hold them: null, and it says why
    assert s["deck"] is None and s["floor"] is None and s["isolation_efficiency_pct"] is None
    assert s["pelvis_efficiency_pct"] is None
    assert s["isolation_target_met"] is None and "diverged" in s["figures_withheld"]
    assert "coupling_error" not in s and not s["warnings"]  # no estimate judges the runaway
    assert s["limiter_contacts"] > 0  # counted up to the runaway: the contact that began it
