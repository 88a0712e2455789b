"""FMUs that coexist in one host process, tried as a Python FMI user would: FMPy's
own functions in a plain venv that has fmpy and numpy and not this package.

All Python FMUs of a process share one interpreter (sys.modules, numpy, pythonfmu), so each
FMU carries its physics under a name of its own, sfmi_<model identifier>_<source hash>:
- every FMU still instantiates after fmpy.simulate_fmu has removed the folder of the FMU
  simulated before it (forwards and backwards through all of them), with the result it gives alone;
- two builds of different sources in one process each run their own code;
- fmpy's SSP master (fmpy.ssp.simulation.simulate_ssp, Jacobi, no exchange in initialisation
  mode) on the exported .ssp against our Jacobi deck a_w,z: an expected failure while fmpy
  drops the connections' LinearTransformation (the reason on the test).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from stretcher_fmi.isolators import VARIANTS

pytestmark = pytest.mark.slow  # a venv with fmpy, FMU builds and a 10 s co-simulation

ROOT = Path(__file__).resolve().parents[1]
USER_SCRIPT = Path(__file__).with_name("fmpy_user.py")
ALL = ("Road", "Vehicle", "Rig", "Occupant", *VARIANTS)


@pytest.fixture(scope="session")
def plain_python(tmp_path_factory):
    """The Python of a fresh venv with only fmpy and numpy (this process's versions)."""
    import fmpy
    venv = tmp_path_factory.mktemp("plain") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    proc = subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                           f"fmpy=={fmpy.__version__}", f"numpy=={np.__version__}"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return python


def as_user(python: Path, job: dict, cwd: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([str(python), str(USER_SCRIPT)], input=json.dumps(job), capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["stretcher_fmi_importable"] is False  # the FMUs bring everything they need
    return result


def off_rest_start_values(fmu: Path) -> dict:
    """Input start values that move the FMU off rest (outputs non-zero, not the defaults)."""
    from fmpy import read_model_description
    values = {}
    for v in read_model_description(str(fmu)).modelVariables:
        if v.causality != "input":
            continue
        if v.name.endswith("_z") and v.name.startswith(("top", "wheel")):
            values[v.name] = 0.003
        elif v.name.endswith("fz") or v.name.startswith("force") and v.name.endswith("_z"):
            values[v.name] = float(v.start) + 30.0
    return values


def slave_module(fmu: Path) -> str:
    import zipfile
    with zipfile.ZipFile(fmu) as zf:
        return zf.read("resources/slavemodule.txt").decode().strip()


def test_each_fmu_runs_after_the_folder_of_another_is_removed(fmu_paths, plain_python, tmp_path):
    """simulate_fmu on every FMU, one after another, then in reverse order, in one process: each
    run equals the same FMU simulated alone in a fresh process."""
    runs = [[str(fmu_paths[name]), off_rest_start_values(fmu_paths[name])] for name in ALL]
    job = {"kind": "sequence", "stop": 0.05, "interval": 0.005}
    both = as_user(plain_python, dict(job, runs=runs + runs[::-1]), tmp_path)
    failed = [(name, r["error"]) for name, r in zip(ALL + ALL[::-1], both["runs"]) if not r["ok"]]
    assert not failed, failed
    for k, name in enumerate(ALL):
        alone = as_user(plain_python, dict(job, runs=[runs[k]]), tmp_path)["runs"][0]
        assert np.abs(alone["last"]).max() > 1e-4, f"{name}: its outputs do not move"
        assert both["runs"][k] == alone, f"{name} after {ALL[:k]}"
        assert both["runs"][-1 - k] == alone, f"{name} after {ALL[::-1][:-1 - k] or ALL}"
    # one physics package per FMU, all of one source version
    assert sorted(both["bundles"]) == sorted(slave_module(fmu_paths[n]).removesuffix("_fmu") for n in ALL)
    assert len({b.rsplit("_", 1)[1] for b in both["bundles"]}) == 1


def _build_changed_road(tmp_path: Path) -> Path:
    """Road.fmu built from a copy of the sources whose default road class is D, not C."""
    tree = tmp_path / "tree"
    ignore = shutil.ignore_patterns("__pycache__", "build", "*.fmu", "*.fmu.d")
    shutil.copytree(ROOT / "src" / "stretcher_fmi", tree / "stretcher_fmi", ignore=ignore)
    shutil.copytree(ROOT / "fmus", tree / "stretcher_fmi_fmus", ignore=ignore)
    shutil.copytree(ROOT / "orchestrator", tree / "orchestrator", ignore=ignore)
    road = tree / "stretcher_fmi" / "road.py"
    text = road.read_text()
    assert text.count('Param("road_class", 3,') == 1
    road.write_text(text.replace('Param("road_class", 3,', 'Param("road_class", 4,'))
    env = dict(os.environ, PYTHONPATH=str(tree))  # before the editable install's finder
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cosim.fmu_build", str(tmp_path / "b"),
                           "Road"], cwd=tree, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return tmp_path / "b" / "Road.fmu"


def test_two_builds_of_different_sources_each_run_their_own(fmu_paths, plain_python, tmp_path):
    """This build's Road (default ISO 8608 class C) and one built from sources whose default is
    class D, in one process in either order: class D has 4 times the displacement PSD
    (ISO 8608: Gd(n0) 1024e-6 vs 256e-6 m³), so with the same seed and phases every wheel
    elevation is exactly twice class C's."""
    from fmpy import read_model_description
    a, b = fmu_paths["Road"], _build_changed_road(tmp_path)
    start = {v.name: v.start for v in read_model_description(str(b)).modelVariables}
    assert start["road_class"] == "4"  # b was built from the changed copy
    job = {"kind": "sequence", "stop": 1.5, "interval": 0.01}
    for first, second in ((a, b), (b, a)):
        runs = as_user(plain_python, dict(job, runs=[[str(first), {}], [str(second), {}]]),
                       tmp_path)["runs"]
        assert all(r["ok"] for r in runs), runs
        by = {first: runs[0]["last"], second: runs[1]["last"]}
        assert min(map(abs, by[a])) > 1e-4
        np.testing.assert_allclose(by[b], 2.0 * np.asarray(by[a]), rtol=1e-9,
                                   err_msg=f"{Path(second).parent.name}/Road after {Path(first).parent.name}/Road")
    assert slave_module(a) != slave_module(b)  # another source version, another name


def test_fmpy_ssp_master_runs_the_exported_system(plain_python, tmp_path):
    """fmpy.ssp.simulation.simulate_ssp (Jacobi; it applies no ssc:LinearTransformation and
    exchanges nothing in initialisation mode: every connector starts at 0) on the exported
    .ssp, whose connections are all identities: deck and floor a_w,z within 1 % of
    `stretcher-fmi run --algorithm jacobi` over the same 10 s at the same step (what is left
    is fmpy's first step with every force input at 0 N, fmus/README.md)."""
    from stretcher_fmi.comfort.evaluate import weighted_rms
    duration, step = 10.0, 0.001
    ssp = tmp_path / "system.ssp"
    proc = run_cli("export-ssp", str(ssp), "--duration", str(duration))
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("run", "--duration", str(duration), "--step", str(step), "--algorithm", "jacobi",
                   "--json", "--no-plots", "--out", str(tmp_path / "run"))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    ours = {"deck": summary["deck"]["aw_z"], "floor": summary["floor"]["aw_z"]}
    as_user(plain_python, {"kind": "ssp", "ssp": str(ssp), "stop": duration, "step": step,
                           "out": str(tmp_path / "fmpy.npy")}, tmp_path)
    t, deck_az, floor_az = np.load(tmp_path / "fmpy.npy").T
    assert len(t) == round(duration / step) + 1
    for where, signal in (("deck", deck_az), ("floor", floor_az)):
        theirs = float(weighted_rms(signal, 1.0 / step, "Wk"))
        assert abs(theirs - ours[where]) <= 0.01 * ours[where], \
            f"fmpy simulate_ssp {where} a_w,z {theirs:.4f} vs ours {ours[where]:.4f} m/s²"


def test_bundled_imports_are_renamed_or_refused(tmp_path):
    """In an FMU's copy, `from stretcher_fmi.x import y` becomes `from sfmi_<id>_<hash>.x ...`
    (at any indentation); `import stretcher_fmi` cannot be renamed and is one-line refused."""
    from orchestrator.cosim.fmu_build import _renamed
    from stretcher_fmi.errors import SimulationError
    src = "from .a import b\nfrom stretcher_fmi.x import y\ndef f():\n    from stretcher_fmi import z\n"
    assert _renamed(src, "sfmi_Road_0123", tmp_path / "m.py") == (
        "from .a import b\nfrom sfmi_Road_0123.x import y\ndef f():\n    from sfmi_Road_0123 import z\n")
    with pytest.raises(SimulationError, match=r"m.py: imports stretcher_fmi in a form .*line 2"):
        _renamed("import os\nimport stretcher_fmi.ports as p\n", "sfmi_Road_0123", tmp_path / "m.py")
