"""A third party's isolator FMU in the Isolator slot (`--isolator-fmu`): the worked example
in docs/examples is built with plain pythonfmu and run as a user would; FMUs that break the
contract are refused before anything runs, with every problem in one line."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "linear_isolator" / "LinearMountIsolator.py"
K, C = {"kx": 20000, "ky": 20000, "kz": 20000}, {"cx": 100, "cy": 100, "cz": 800}

pytestmark = pytest.mark.slow


def _sets(values: dict) -> list[str]:
    return [a for k, v in values.items() for a in ("--set", f"Isolator.{k}={v}")]


@pytest.fixture(scope="module")
def example_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("example")
    p = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(EXAMPLE), "-d", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=out)
    assert p.returncode == 0, p.stderr
    fmu = out / "LinearMountIsolator.fmu"
    with zipfile.ZipFile(fmu) as zf:  # as pythonfmu writes it: outputs without dependencies
        md = zf.read("modelDescription.xml").decode()
    assert re.search(r"<Unknown index=\"\d+\"\s*/>", md) and "dependencies" not in md
    return fmu


def _run(tmp_path, *args):
    p = run_cli("run", "--no-plots", "--json", "--out", str(tmp_path), *args)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), p.stderr


def test_the_example_matches_damped_at_the_same_k_and_c(example_fmu, tmp_path, fmu_paths):
    """Below its limiter clearance, Damped with a linear spring is the example's law; with the
    outputs' missing dependencies read as FMI 2.0 says (every input), the master evaluates
    the FMU after its sources and the two agree to round-off."""
    # our variants' damping is taken implicitly by the Occupant on their tangent; a user's
    # FMU gets it only when told (no model of it): same coupling, same figures
    implicit = [a for i in range(1, 5) for a in ("--set", f"Occupant.coupling_c{i}={C['cz']}")]
    theirs, err = _run(tmp_path / "a", "--isolator-fmu", str(example_fmu), "--duration", "10",
                       *_sets({**K, **C}), *implicit)
    ours, _ = _run(tmp_path / "b", "--isolator", "Damped", "--duration", "10", *_sets({**K, **C}))
    assert theirs["isolator"] == "LinearMountIsolator.fmu"
    assert ours["limiter_contacts"] == 0
    for body in ("deck", "pelvis"):
        for axis in ("aw_x", "aw_y", "aw_z"):
            assert theirs[body][axis] == pytest.approx(ours[body][axis], rel=1e-3), (body, axis)
    # the optional layout parameters it lacks are named once, as a warning
    assert err.count("lacks the optional parameter(s)") == 1 and "mount1_dx" in err


def test_the_example_is_at_rest_under_a_heavy_patient_off_centre(example_fmu, tmp_path, fmu_paths):
    """The master derives static_load{i} from the Occupant for the user's FMU as for its own:
    90 kg, 0.3 m towards the head, on a flat road: no motion at all."""
    s, _ = _run(tmp_path, "--isolator-fmu", str(example_fmu), "--road", "flat", "--duration", "3",
                "--set", "Occupant.patient_mass=90", "--set", "Occupant.patient_dx=0.3", *_sets(K))
    assert s["max_stroke_mm"] < 1e-6
    assert s["deck"]["aw_z"] < 1e-9
    p = run_cli("params", "--isolator-fmu", str(example_fmu), "--set", "Occupant.patient_mass=90",
                "--set", "Occupant.patient_dx=0.3", "--json")
    rows = {r["name"]: r["value"] for r in json.loads(p.stdout) if r["instance"] == "Isolator"}
    loads = [rows[f"static_load{i}"] for i in range(1, 5)]
    assert sum(loads) == pytest.approx((40 + 90) * 9.81, rel=1e-9)  # deck + patient weight
    assert max(loads) - min(loads) > 50  # shifted towards the mounts under the patient


def test_an_isolator_that_adds_its_own_preload_is_refused_with_the_imbalance(tmp_path, fmu_paths):
    """A copy of the example whose mounts add 100 N of their own: not at rest after
    initialisation, refused before the drive with each mount's force beside its static
    load; the same FMU with static loads the user set runs, with the imbalance as a warning."""
    script = tmp_path / "HeavyMountIsolator.py"
    src = EXAMPLE.read_text().replace("class LinearMountIsolator", "class HeavyMountIsolator")
    src = src.replace("return f + self.static_load[i] if a == \"z\" else f",
                      "return f + self.static_load[i] + 100.0 if a == \"z\" else f")
    assert "+ 100.0" in src
    script.write_text(src)
    p = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    fmu = tmp_path / "HeavyMountIsolator.fmu"
    p = run_cli("run", "--isolator-fmu", str(fmu), "--duration", "2", "--no-plots",
                "--out", str(tmp_path / "r"), *_sets(K))
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip().splitlines()[-1]
    assert "not at rest after initialisation" in line
    # 4 × 100 N on the 40 kg deck alone (the segment patient rests on its cushion springs,
    # which hold it at t = 0): the deck starts at 400/40 = 10 m/s² upwards
    m = re.search(r"deck a_z = ([\d.]+) m/s²", line)
    assert m and float(m.group(1)) == pytest.approx(400 / 40, rel=1e-3)
    assert "mount 1 382.0 N (static load 282.0 N)" in line
    assert not (tmp_path / "r").exists()
    p = run_cli("run", "--isolator-fmu", str(fmu), "--duration", "1", "--no-plots",
                "--out", str(tmp_path / "r2"), *_sets(K),
                *[a for i in range(1, 5) for a in ("--set", f"Isolator.static_load{i}=182.0375")])
    assert p.returncode == 0, p.stderr  # the user balanced it by hand: runs, at rest
    assert "not at rest" not in p.stderr


def test_contract_breaches_are_one_line_listing_every_problem(example_fmu, tmp_path, fmu_paths):
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(example_fmu) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                md = data.decode()
                md = md.replace('name="top2_vz"', 'name="top2_vz_renamed"')
                md = md.replace('name="static_load3"', 'name="preload3"')
                md = re.sub(r'(name="force1_x"[^>]*>\s*<Real)', r'\1 unit="kN"', md)
                md = md.replace("<LogCategories>", '<UnitDefinitions><Unit name="kN"/></UnitDefinitions>'
                                "<LogCategories>", 1)
                data = md.encode()
            dst.writestr(item, data)
    p = run_cli("run", "--isolator-fmu", str(broken), "--duration", "1", "--no-plots",
                "--out", str(tmp_path / "r"))
    assert p.returncode == 2
    line = p.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "does not meet the isolator contract" in line
    for needle in ("input 'top2_vz' missing", "parameter 'static_load3' missing",
                   "'force1_x' is in [kN], the contract needs [N]",
                   "input(s) the chain does not connect: top2_vz_renamed"):
        assert needle in line, needle
    assert not (tmp_path / "r").exists()


def test_an_undefined_unit_is_one_line(example_fmu, tmp_path):
    broken = tmp_path / "Undefined.fmu"
    with zipfile.ZipFile(example_fmu) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.decode().replace('<Real', '<Real unit="furlong"', 1).encode()
            dst.writestr(item, data)
    p = run_cli("params", "--isolator-fmu", str(broken))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "Undefined.fmu" in p.stderr and "Traceback" not in p.stderr


def test_the_flag_works_in_compare_rig_shock_and_export(example_fmu, tmp_path, fmu_paths):
    implicit = [a for i in range(1, 5) for a in ("--set", f"Occupant.coupling_c{i}={C['cz']}")]
    p = run_cli("compare", "Damped", "--isolator-fmu", str(example_fmu), "--duration", "2",
                "--out", str(tmp_path / "c"), "--json", *_sets({**K, **C}), *implicit)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert set(rep["variants"]) == {"Damped", "LinearMountIsolator.fmu"}
    a, b = (rep["variants"][n]["deck"]["aw_z"] for n in ("Damped", "LinearMountIsolator.fmu"))
    assert a == pytest.approx(b, rel=1e-3)
    p = run_cli("rig", "--isolator-fmu", str(example_fmu), "--freqs", "2:6:3", "--no-plots",
                "--out", str(tmp_path / "rig"), "--json", "--set", "Occupant.patient_model=0",
                *_sets({**K, **C}))
    assert p.returncode == 0, p.stderr
    (curve,) = json.loads(p.stdout)["curves"]
    assert curve["variant"] == "LinearMountIsolator.fmu"
    p = run_cli("shock", "--isolator-fmu", str(example_fmu), "--duration", "3", "--no-plots",
                "--out", str(tmp_path / "sh"), "--json", *_sets({**K, **C}))
    assert p.returncode == 0, p.stderr
    assert list(json.loads(p.stdout)["variants"]) == ["LinearMountIsolator.fmu"]
    ssp = tmp_path / "mine.ssp"
    p = run_cli("export-ssp", str(ssp), "--isolator-fmu", str(example_fmu), *_sets(K))
    assert p.returncode == 0, p.stderr
    with zipfile.ZipFile(ssp) as zf:
        assert "resources/LinearMountIsolator.fmu" in zf.namelist()
        ssv = zf.read("resources/Isolator.ssv").decode()
    # the .ssv holds every parameter of the FMU, the user's value among them
    for name in ("kx", "ky", "kz", "cx", "cy", "cz", "static_load1", "static_load4"):
        assert f'name="{name}"' in ssv
    assert re.search(r'name="kz">\s*<ssv:Real value="20000.0"', ssv)


def test_debug_is_accepted_after_the_command(tmp_path):
    p = run_cli("run", "--isolator", "Foam", "--debug")
    assert p.returncode == 2 and "Traceback" in p.stderr and "Foam" in p.stderr


def test_the_contract_is_printed(tmp_path):
    p = run_cli("params", "--contract", "--json")
    assert p.returncode == 0
    c = json.loads(p.stdout)
    ports = {r["name"]: r for r in c["ports"]}
    assert len(ports) == 4 * (12 + 7)  # 12 inputs and 7 outputs per mount
    assert ports["force3_z"]["causality"] == "output" and ports["force3_z"]["unit"] == "N"
    assert ports["base2_vy"]["unit"] == "m/s"
    need = {r["name"]: r["need"] for r in c["parameters"]}
    assert need["static_load1"] == "required" and need["mount1_dx"] == "optional"


def test_a_diverging_run_is_one_line_naming_component_call_and_time(example_fmu, tmp_path,
                                                                    fmu_paths):
    """A user's isolator has no model to judge the step by, so a step its stiff damper
    cannot take explicitly (cz 5000 N s/m per mount: deck pitch ≈ 1500 1/s, 5 ms) runs and
    diverges: one line naming the component, the FMI call and the time, exit 1."""
    p = run_cli("run", "--isolator-fmu", str(example_fmu), "--step", "0.005", "--duration", "4",
                "--no-plots", "--out", str(tmp_path / "r"), *_sets({**K, **C, "cz": 5000}))
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert "Traceback" not in p.stderr
    errors = [ln for ln in lines if ln.startswith("stretcher-fmi run: error:")]
    assert len(errors) == 1 and errors[0] == lines[-1], p.stderr
    m = re.match(r"stretcher-fmi run: error: (\w+) (fmi2\w+) t=([\d.]+) s: ", errors[0])
    assert m, errors[0]
    assert m.group(1) in {"Road", "Vehicle", "Isolator", "Occupant"} and m.group(2) == "fmi2DoStep"
    assert 0 < float(m.group(3)) < 4
    assert "--step" in errors[0]  # says what to change
