"""The FMUs in FMI 2.0 hosts that are not Python, and what any host sees first.

- a C host (orchestrator/cosim/native_host.c, compiled here with the machine's C compiler)
  in a clean environment (PATH=/usr/bin:/bin, no LD_PRELOAD / PYTHONHOME / PYTHONPATH) loads
  every FMU with each legal file-URI form, steps, terminates, frees and exits normally, 40
  processes in a row; nothing is written into resources/; bad URIs come back as a NULL
  instance with a message, never a crash (a Python that is missing, unsuitable or cannot
  start, and other machines' Pythons: tests/test_native_portable.py);
- ecos (ecospy's C++ engine) runs the exported .ssp as its native command-line tool in a
  clean environment (in-process within 0.5 % of our Jacobi: tests/test_system_runs.py);
- `stretcher-fmi build --check-host`;
- every FMU alone, with its default inputs, is at rest; a master that sets inputs only from
  the first step gets no step load with the default stretcher, and a logged warning naming
  the inputs when they differ from the start values;
- unit definitions with SI BaseUnit in every FMU and an ssd:Units section in the .ssp.
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from orchestrator.cosim.native_loader import clean_env, compile_host, run_native

STATIC_LOAD = (40.0 + 75.0) * 9.81 / 4  # N per mount: default deck + patient, equal split
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host") / "native_host")


def _unzip(fmu: Path, where: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    return where


def _files(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")}


def _vr(fmu_dir: Path, name: str) -> int:
    md = ET.parse(fmu_dir / "modelDescription.xml").getroot()
    return int(next(v for v in md.iter("ScalarVariable") if v.get("name") == name).get("valueReference"))


def _uri_forms(resources: Path) -> list[str]:
    p = resources.resolve().as_posix()
    return [resources.resolve().as_uri(), f"file:{p}", f"file://localhost{p}", p]


@pytest.mark.slow
def test_every_fmu_runs_in_a_native_host_with_a_clean_environment(fmu_paths, host, tmp_path):
    # What each FMU reports after 50 steps at rest, from the closed form: the deck stays in
    # equilibrium, an isolator carries the default stretcher's weight share.
    expect = {"Occupant": ("deck_az", 0.0), "Vehicle": ("floor_az", 0.0),
              **{iso: ("force1_z", STATIC_LOAD) for iso in
                 ("Damped", "WireRope", "TwoStage", "SemiActive", "QuasiZeroStiffness", "SelfLevelling",
                  "LevellingQZS", "LevelledSemiActive")}}
    runs = 0
    for name, fmu in sorted(fmu_paths.items()):
        d = _unzip(fmu, tmp_path / name)
        before = _files(d / "resources")
        var, value = expect.get(name, (None, None))
        vrs = (_vr(d, var),) if var else ()
        for uri in _uri_forms(d / "resources"):
            proc = run_native(host, d, uri, steps=50, vrs=vrs)
            runs += 1
            assert proc.returncode == 0, f"{name} {uri}: exit {proc.returncode}: {proc.stderr[-600:]}"
            assert "status=3" not in proc.stderr and "status=4" not in proc.stderr, proc.stderr
            if var:
                got = float(proc.stdout.split("=")[1])
                assert got == pytest.approx(value, abs=1e-9), (name, var, got)
        assert _files(d / "resources") == before, f"{name} wrote into its resources/"
    assert runs >= 20


@pytest.mark.slow
@pytest.mark.parametrize("uri, says", [
    ("file://otherhost/tmp/x", "is not a local file URI"),
    ("http://localhost/resources", "is not a local file URI"),
    ("resources", "is not a local file URI"),
    ("file:///", "is not this FMU's resources folder"),
])
def test_a_bad_resource_location_is_refused_with_a_message(fmu_paths, host, tmp_path, uri, says):
    d = _unzip(fmu_paths["Occupant"], tmp_path / "occ")
    proc = run_native(host, d, uri)
    assert proc.returncode == 5, proc.stderr  # fmi2Instantiate returned NULL: no crash
    assert says in proc.stderr and "fmi2Instantiate returned NULL" in proc.stderr


@pytest.mark.slow
def test_check_host_says_yes_here_and_why_not_for_a_python_only_fmu(fmu_paths, tmp_path):
    from orchestrator.cosim.native_loader import PYTHONFMU_LIB, check_host
    r = run_cli("build", "--check-host")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("\n") == 1 and r.stdout.startswith("native FMI host: yes")
    # the FMU as pythonfmu builds it (its own binary in front): Python hosts only
    bare = tmp_path / "Occupant.fmu"
    with zipfile.ZipFile(fmu_paths["Occupant"]) as zin, zipfile.ZipFile(bare, "w") as zout:
        for info in zin.infolist():
            if info.filename == "binaries/linux64/Occupant.so":
                continue
            data = zin.read(info.filename)
            name = info.filename.replace(PYTHONFMU_LIB, "Occupant.so")
            zout.writestr(name, data)
    ok, line = check_host(bare)
    assert not ok and line.startswith("no: Occupant.fmu has no native loader")
    # a loader that fails: its message reaches the line
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmu_paths["Occupant"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for info in zin.infolist():
            if info.filename != "resources/slavemodule.txt":
                zout.writestr(info, zin.read(info.filename))
    ok, line = check_host(broken)
    assert not ok and "no slavemodule.txt" in line and "(exit 5)" in line


@pytest.mark.slow
def test_ecos_command_line_tool_runs_the_ssp_in_a_clean_environment(tmp_path, fmu_paths):
    from orchestrator.cosim.ssp_export import export
    from orchestrator.cosim.interop import load_ecospy
    from orchestrator.cosim.scenario import Scenario
    ecospy = load_ecospy()  # test extra (with tbb): a missing one fails, never skips
    ssp = export(Scenario(duration=0.2), tmp_path / "sys.ssp")
    tool = tmp_path / "ecos"  # the wheel ships it without the execute bit
    shutil.copy(Path(ecospy.__file__).parent / "binaries" / "ecos", tool)
    tool.chmod(0o755)
    work = tmp_path / "run"
    work.mkdir()
    env = dict(clean_env(), LD_LIBRARY_PATH=str(Path(sys.prefix) / "lib"))  # ecos's own libtbb
    proc = subprocess.run([str(tool), "simulate", "--path", str(ssp), "--stepSize", "0.001",
                           "--stopTime", "0.2", "--noParallel", "-l", "warn"],
                          capture_output=True, text=True, cwd=work, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-600:]
    lines = (work / "sys.csv").read_text().splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    col = header.index("Occupant::deck_az[REAL]")
    deck = np.array([float(r.split(",")[col]) for r in lines[1:]])
    assert len(deck) == 200 and np.all(np.isfinite(deck)) and np.abs(deck).max() > 0.01


# ---- every FMU alone: at rest ----------------------------------------------------------------
@pytest.mark.slow
def test_each_fmu_alone_with_its_default_inputs_is_at_rest(fmu_paths):
    from fmpy import read_model_description, simulate_fmu
    final = {}
    for name in ("Occupant", "Vehicle", "Damped", "WireRope", "SelfLevelling", "QuasiZeroStiffness"):
        md = read_model_description(str(fmu_paths[name]))
        outs = [v.name for v in md.modelVariables if v.causality == "output"]
        r = simulate_fmu(str(fmu_paths[name]), stop_time=1.0, output_interval=1e-3, output=outs)
        for out in outs:  # nothing changes over 1 s
            assert np.ptp(r[out]) < 1e-9, (name, out, r[out][0], r[out][-1])
            final[f"{name}.{out}"] = r[out][-1]
    # and the values are those of static equilibrium: a still deck and body, each mount
    # carrying a quarter of 115 kg on the default Damped spring kz = 2737 N/m
    for out in ("deck_az", "deck_z", "pelvis_az", "head_az"):
        assert abs(final[f"Occupant.{out}"]) < 1e-9, out
    for out in ("floor_az", "body_z", "mount1_z"):
        assert abs(final[f"Vehicle.{out}"]) < 1e-9, out
    for iso in ("Damped", "WireRope", "SelfLevelling", "QuasiZeroStiffness"):
        assert final[f"{iso}.force2_z"] == pytest.approx(STATIC_LOAD, abs=1e-9)
        assert abs(final[f"{iso}.force2_x"]) < 1e-9
    assert final["Damped.defl1_z"] == pytest.approx(-STATIC_LOAD / 2737.0, rel=1e-9)
    starts = {v.name: float(v.start) for v in read_model_description(str(fmu_paths["Occupant"])).modelVariables
              if v.causality == "input"}
    assert starts["force1_z"] == pytest.approx(STATIC_LOAD) and starts["force1_x"] == 0.0
    starts = {v.name: float(v.start) for v in read_model_description(str(fmu_paths["Vehicle"])).modelVariables
              if v.causality == "input"}
    assert starts["deck_force3_z"] == pytest.approx(STATIC_LOAD) and starts["wheel_fl_z"] == 0.0


@pytest.mark.slow
def test_a_master_that_sets_inputs_only_from_the_first_step(fmu_paths):
    from fmu_host import Host
    forces = [f"deck_force{i}_{a}" for i in range(1, 5) for a in "xyz"]

    def first_step(fz):
        h = Host(fmu_paths["Vehicle"], f"vehicle_{fz}")
        h.initialize()  # no input set in initialisation mode
        h.set_real(forces, [fz if f.endswith("_z") else 0.0 for f in forces])
        h.do_step(0.0, 1e-3)
        az = h.get_real(["body_az"])[0]
        warnings = [m for s, m in h.messages if s == 1]  # fmi2Warning
        h.free()
        return az, warnings

    # the default stretcher's weight, as the chain delivers it: no step load, no warning
    az, warnings = first_step(STATIC_LOAD)
    assert abs(az) < 1e-9 and warnings == []
    # 350 N per mount instead: the difference is a step load on the body, and the FMU says
    # what the master must do. At the end of the step the body sees the inputs extrapolated
    # from the start values (input_extrapolation = 1): u + (u - u_start), so 2·ΣΔF / m_sprung
    az, warnings = first_step(350.0)
    assert az == pytest.approx(2 * 4 * (STATIC_LOAD - 350.0) / 2700.0, rel=0.02)
    assert len(warnings) == 1
    assert "no input was set in initialisation mode" in warnings[0]
    assert "deck_force1_z 282.038 -> 350 N" in warnings[0] and "4 input(s) differ" in warnings[0]
    assert "before fmi2ExitInitializationMode" in warnings[0]


# ---- units -----------------------------------------------------------------------------------
# SI base-unit exponents and factors, written out independently of cosim/units.py
_SI = {"N": {"kg": 1, "m": 1, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
       "m/s2": {"m": 1, "s": -2}, "kg.m2": {"kg": 1, "m": 2}, "Hz": {"s": -1},
       "deg": {"rad": 1, "factor": math.pi / 180}, "km/h": {"m": 1, "s": -1, "factor": 1 / 3.6}}
_MODELICA_UNIT = re.compile(r"^(1|[A-Za-z]+\d*)([./][A-Za-z]+\d*)*$")


@pytest.mark.slow
def test_every_unit_is_defined_with_its_si_base_unit(fmu_paths):
    from orchestrator.cosim.fmu_build import validate
    seen = set()
    for name, fmu in fmu_paths.items():
        assert validate(fmu) == []
        root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
        defs = {u.get("name"): u for u in root.iter("Unit")}
        used = {r.get("unit") for r in root.iter("Real") if r.get("unit")}
        assert used and used <= set(defs), (name, used - set(defs))
        for unit, el in defs.items():
            assert _MODELICA_UNIT.match(unit), unit
            base = el.find("BaseUnit")
            assert base is not None, (name, unit)
            if unit in _SI:
                got = {k: float(v) for k, v in base.attrib.items()}
                assert got == pytest.approx({k: float(v) for k, v in _SI[unit].items()}), unit
                seen.add(unit)
    assert seen == set(_SI)


@pytest.mark.slow
def test_exported_ssp_has_a_units_section_fmpy_validates(tmp_path, fmu_paths):
    from fmpy.ssp.ssd import read_ssd
    out = tmp_path / "sys.ssp"
    r = run_cli("export-ssp", str(out), "--duration", "1")
    assert r.returncode == 0, r.stderr
    ssd = read_ssd(str(out), validate=True)  # against the SSP 1.0 schema
    units = {u.name: u for u in ssd.units}
    root = ET.fromstring(zipfile.ZipFile(out).read("SystemStructure.ssd"))
    used = {e.get("unit") for e in root.iterfind(".//ssd:Connector/ssc:Real", NS) if e.get("unit")}
    assert used == set(units) == {"N", "m", "m/s", "m/s2", "rad"}
    assert (units["N"].kg, units["N"].m, units["N"].s) == (1, 1, -2)
    assert (units["m/s2"].m, units["m/s2"].s, units["rad"].rad) == (1, -2, 1)
