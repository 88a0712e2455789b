"""The system travels: an exported archive comes back with its scenario, carries its default
experiment and step, and other tools' masters (libcosim, ecos, FMPy) read it as ours does."""
import json
import zipfile

import pytest
from conftest import run_cli
from support.signals import default_stop_signals  # tests/ is on sys.path

pytestmark = pytest.mark.slow

SCENARIO = ["--isolator", "damped", "--road", "asphalt", "--speed", "60",
            "--set", "Occupant.patient_mass=110", "--set", "Isolator.kz=25000", "--duration", "4"]


def _figures(stdout: str) -> list[str]:
    """The printed result without what depends on the machine (wall time, folder)."""
    return [line for line in stdout.splitlines()
            if not line.startswith(("wall time", "results in"))]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("travel")
    proc = run_cli("export-ssp", str(tmp / "damped.ssp"), *SCENARIO)
    assert proc.returncode == 0, proc.stderr
    return tmp / "damped.ssp"


def test_run_system_gives_the_direct_run_to_the_last_digit(exported, tmp_path):
    direct = run_cli("run", *SCENARIO, "--no-plots", "--out", str(tmp_path / "direct"))
    back = run_cli("run", "--system", str(exported), "--no-plots", "--out", str(tmp_path / "back"))
    assert direct.returncode == 0 and back.returncode == 0, back.stderr
    assert _figures(back.stdout) == _figures(direct.stdout)
    assert _figures(back.stdout)[0].startswith("Damped on asphalt at 60 km/h, 4 s, step 0.002 s")
    assert "replaces" not in back.stderr  # nothing given beside --system: nothing replaced
    summary = json.loads((tmp_path / "back" / "summary.json").read_text())
    assert (summary["road"], summary["speed_kmh"], summary["duration_s"]) == ("asphalt", 60.0, 4.0)
    assert summary["system"] == str(exported.resolve())  # which archive the figures are of
    assert json.loads((tmp_path / "direct" / "summary.json").read_text())["system"] is None
    assert (tmp_path / "back" / "results.csv").read_bytes() == \
        (tmp_path / "direct" / "results.csv").read_bytes()


def test_params_system_shows_what_the_archive_stores(exported):
    proc = run_cli("params", "--system", str(exported), "--json")
    assert proc.returncode == 0, proc.stderr
    rows = {f"{r['instance']}.{r['name']}": r["value"] for r in json.loads(proc.stdout)}
    assert rows["Road.road_class"] == 2 and rows["Road.speed_kmh"] == 60.0
    assert rows["Occupant.patient_mass"] == 110.0 and rows["Isolator.kz"] == 25000.0
    # the static load each mount carries is that of the stored 110 kg patient + 40 kg deck
    loads = sum(rows[f"Isolator.static_load{i}"] for i in range(1, 5))
    assert loads == pytest.approx(150.0 * 9.81, rel=1e-9)


def test_a_flag_beside_system_replaces_the_stored_value_and_says_so(exported, tmp_path):
    proc = run_cli("run", "--system", str(exported), "--road", "gravel", "--duration", "2",
                   "--no-plots", "--json", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("note:")]
    assert f"note: --road gravel replaces the road that {exported.name} stores (asphalt at 60 km/h; now gravel at 40 km/h)" in notes
    assert f"note: --duration 2 replaces the 4 s that {exported.name} stores" in notes
    summary = json.loads(proc.stdout)
    assert (summary["road"], summary["speed_kmh"], summary["duration_s"]) == ("gravel", 40.0, 2.0)
    # the isolator, the patient and the stiffness the archive stores stay
    assert summary["isolator"] == "Damped"
    assert summary["static_deflection_mm"] == pytest.approx(150.0 * 9.81 / 4 / 25000.0 * 1e3, rel=1e-3)


def test_compare_system_runs_on_the_stored_road(exported, tmp_path):
    proc = run_cli("compare", "Damped", "WireRope", "--system", str(exported), "--json",
                   "--out", str(tmp_path / "c"))
    assert proc.returncode == 0, proc.stderr
    assert "replaces" not in proc.stderr  # compare's own variants swap by design
    scenario = json.loads((tmp_path / "c" / "compare.json").read_text())["scenario"]
    assert scenario == {"road": "asphalt", "speed_kmh": 60.0, "duration_s": 4.0, "step_s": 0.002}


def test_default_experiment_travels_in_the_archive_and_every_fmu(exported, fmu_paths):
    """fmpy reads each FMU's DefaultExperiment; the .ssd validates against the SSP 1.0 schema
    (fmpy's read_ssd checks it) and carries the step in the OSP annotation libcosim reads."""
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    from orchestrator.cosim.ssp_archive import load_ssp
    for name, path in fmu_paths.items():
        exp = read_model_description(str(path)).defaultExperiment
        assert exp is not None, name
        assert (float(exp.startTime), float(exp.stepSize), float(exp.stopTime)) == (0.0, 0.002, 60.0), name
    read_ssd(str(exported))  # schema-valid
    system = load_ssp(exported)
    assert (system.start_time, system.stop_time, system.step_size) == (0.0, 4.0, 0.002)
    with zipfile.ZipFile(exported) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert 'type="com.opensimulationplatform"' in ssd and 'baseStepSize="0.002"' in ssd
    assert "LinearTransformation" not in ssd  # every connection an identity


def test_libcosim_takes_the_step_from_the_archive(exported):
    """libcosim given no step builds its algorithm from the OSP annotation: after 100 steps
    its clock is at 100 × 2 ms."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(exported))
    assert ex.step(100)
    assert ex.status().current_time == pytest.approx(0.2e9, abs=1)  # ns


def test_cross_check_other_masters_read_the_system_as_ours(tmp_path):
    """The default system, 10 s at 1 ms: libcosim within 0.1 % of our Jacobi on floor, deck
    and pelvis a_w,z; ecos within 0.1 % on floor and pelvis and 0.2 % on the deck (it orders
    the isolator's force like our Gauss–Seidel: within 0.1 % of it); FMPy's SSP master within
    0.1 % on the floor and 1 % on the deck (its first step has every force input at 0 N)."""
    proc = run_cli("cross-check", "--duration", "10", "--step", "0.001", "--json", timeout=900)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    rows = {m["master"].split()[0] if not m["master"].startswith("stretcher") else m["master"]: m
            for m in report["masters"]}
    assert set(rows) == {"stretcher-fmi (jacobi)", "stretcher-fmi (gauss-seidel)", "libcosim", "ecos", "fmpy"}
    assert all(m["error"] is None for m in rows.values())
    assert rows["stretcher-fmi (jacobi)"]["aw_z"]["deck"] > 0.5
    lc, ec, fp = rows["libcosim"]["diff_pct"], rows["ecos"]["diff_pct"], rows["fmpy"]["diff_pct"]
    assert max(abs(v) for v in lc.values()) < 0.1, lc
    assert abs(ec["floor"]) < 0.1 and abs(ec["pelvis"]) < 0.1 and abs(ec["deck"]) < 0.2, ec
    gs = rows["stretcher-fmi (gauss-seidel)"]["diff_pct"]["deck"]
    assert abs(ec["deck"] - gs) < 0.1
    assert abs(fp["floor"]) < 0.1 and abs(fp["deck"]) < 1.0, fp


@pytest.mark.parametrize("args, message", [
    (["--with", "simulink"], "unknown master 'simulink' (known: libcosim, ecos, fmpy)"),
    (["--algorithm", "jacobi"], "cross-check runs our master with both algorithms"),
    (["--system", "missing.ssp"], "missing.ssp"),
])
def test_cross_check_bad_input_is_one_line(args, message, tmp_path):
    proc = run_cli("cross-check", *args, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def _edited(src, dst, old, new, count=1):
    """A copy of the archive with an edit of its SystemStructure.ssd (count -1: every
    occurrence)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert text.count(old) >= max(count, 1), old
                data = text.replace(old, new, count).encode()
            zout.writestr(item, data)
    return dst


def test_a_renamed_occupant_is_refused_before_the_run(exported, tmp_path):
    ssp = _edited(exported, tmp_path / "renamed.ssp", 'Occupant"', 'Patient"', count=-1)
    proc = run_cli("run", "--system", str(ssp), "--no-plots", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no component named 'Occupant'" in lines[0], proc.stderr
    assert "Patient" in lines[0] and not (tmp_path / "o").exists()


@pytest.mark.parametrize("factor", ["0.0", "-1.0", "1e-300"])
def test_a_changed_connection_factor_has_no_coupling_estimate_of_the_default_chain(exported, tmp_path, factor):
    """The coupling model is that of the shipped chain: with a factor on one of the
    Isolator -> Vehicle forces it says n/a and why, never the shipped chain's figure."""
    conn = '<ssd:Connection startElement="Isolator" startConnector="force1_z" endElement="Vehicle" endConnector="deck_force1_z" />'
    scaled = conn.replace(" />", f'><ssc:LinearTransformation factor="{factor}" offset="0.0" /></ssd:Connection>')
    ssp = _edited(exported, tmp_path / "f.ssp", conn, scaled)
    proc = run_cli("run", "--system", str(ssp), "--duration", "1.5", "--no-plots", "--json",
                   "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["coupling_error_pct"] is None
    assert "connections differ from the default chain's" in summary["coupling_error_note"]
    assert f"deck_force1_z with factor {float(factor):g}" in summary["coupling_error_note"]
    assert f"warning: the system's connections differ from the default chain's: Isolator.force1_z -> Vehicle.deck_force1_z with factor {float(factor):g}" in proc.stderr


def test_isolator_and_set_beside_system_say_what_they_replace(exported, tmp_path):
    proc = run_cli("run", "--system", str(exported), "--isolator", "wirerope",
                   "--set", "Occupant.patient_mass=90", "--set", "Occupant.deck_mass=40",
                   "--duration", "4", "--no-plots", "--json", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("note:")]
    name = exported.name
    assert notes == [f"note: --isolator WireRope replaces the isolator that {name} stores (Damped, with its parameters)",
                     f"note: --set Occupant.patient_mass=90.0 replaces the 110.0 that {name} stores"]
    summary = json.loads(proc.stdout)
    assert (summary["isolator"], summary["road"]) == ("WireRope", "asphalt")


def test_cross_check_system_runs_the_flags_given_beside_it(exported, tmp_path):
    """Every master runs the archive as resolved: --speed beside --system reaches them all,
    and ours under Jacobi is `run --system … --speed 30 --algorithm jacobi`."""
    proc = run_cli("cross-check", "--system", str(exported), "--speed", "30", "--with", "fmpy", "--json")
    assert proc.returncode == 0, proc.stderr
    assert f"note: --speed 30 replaces the 60 km/h that {exported.name} stores" in proc.stderr
    rows = {m["master"].split()[0]: m for m in json.loads(proc.stdout)["masters"]}
    run = run_cli("run", "--system", str(exported), "--speed", "30", "--algorithm", "jacobi",
                  "--no-plots", "--json", "--out", str(tmp_path / "r"))
    assert run.returncode == 0, run.stderr
    ours = json.loads(run.stdout)
    jacobi = json.loads(proc.stdout)["masters"][0]
    assert jacobi["master"] == "stretcher-fmi (jacobi)"
    for body in ("floor", "deck", "pelvis"):
        assert jacobi["aw_z"][body] == pytest.approx(ours[body]["aw_z"], rel=1e-9)
    assert abs(rows["fmpy"]["diff_pct"]["floor"]) < 0.5  # the same road at the same speed


def test_cross_check_on_a_flat_road_has_no_ratio(tmp_path):
    proc = run_cli("cross-check", "--road", "flat", "--duration", "1", "--with", "fmpy", "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert next(iter(report)) == "schema_version" and report["schema_version"] == 1
    assert all(v is None for m in report["masters"] for v in m["diff_pct"].values())
    assert any(n.startswith("n/a: the reference a_w,z is below 1e-6") for n in report["notes"])


def test_cross_check_interrupted_leaves_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "cross-check", "--duration", "30",
                             "--with", "fmpy"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env, cwd=tmp_path, start_new_session=True,
                            preexec_fn=default_stop_signals)
    t0 = time.monotonic()
    line = ""
    while "running fmpy" not in line and time.monotonic() - t0 < 300:
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "cross-check ended before fmpy started"
    time.sleep(3.0)  # fmpy has unpacked the archive and is stepping
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C at a terminal: the whole group
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("args, message", [
    (["cross-check", "--timeout", "99999999"], "--timeout 1e+08 s is more than a day"),
    (["cross-check", "--with", ""], "--with names no master"),
    (["compare", "--isolator", "damped"], "unrecognized arguments: --isolator"),
    (["export-ssp", "x.ssp", "--step", "0.2"], "cannot be stable"),
    (["export-ssp", "x.ssp", "--algorithm", "jacobi"], "export-ssp stores the step, not our master's algorithm"),
    (["run", "--fmu-timeout", "0.000001"], "--fmu-timeout: must be in [0.1, 86400] s"),
])
def test_travel_flags_bad_input_is_one_line(args, message, tmp_path):
    proc = run_cli(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_scaled_force_to_the_deck_is_named_as_the_cause(exported, tmp_path):
    conn = '<ssd:Connection startElement="Isolator" startConnector="force1_z" endElement="Occupant" endConnector="force1_z" />'
    scaled = conn.replace(" />", '><ssc:LinearTransformation factor="0" offset="0.0" /></ssd:Connection>')
    ssp = _edited(exported, tmp_path / "lt0.ssp", conn, scaled)
    proc = run_cli("run", "--system", str(ssp), "--no-plots", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    error = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(error) == 1, proc.stderr
    assert "connection Isolator.force1_z -> Occupant.force1_z scales the force by 0" in error[0]


def test_version_names_the_installed_package():
    from importlib.metadata import version
    proc = run_cli("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"stretcher-fmi {version('stretcher-fmi')}"
