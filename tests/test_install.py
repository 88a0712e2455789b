"""A non-editable install (the wheel `pip install .` builds) works from another folder.

The wheel is built from the repository, unpacked into a folder of its own (for a pure-Python
wheel that is what pip installs) and put first on PYTHONPATH, so the modules, the shipped
default system and the FMU scripts all come from the installed copy, never from the source
tree; a package missing from pyproject.toml or a data file outside package-data fails here.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                        "-w", str(wheels), str(ROOT)],
                       capture_output=True, text=True, timeout=600, cwd=tmp)
    assert p.returncode == 0, p.stderr[-2000:]
    (wheel,) = wheels.glob("stretcher_fmi-*.whl")
    site = tmp / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    return site


def _packages_in_tree() -> set[str]:
    out = set()
    for top, name in ((ROOT / "src" / "stretcher_fmi", "stretcher_fmi"),
                      (ROOT / "orchestrator", "orchestrator")):
        for init in top.rglob("__init__.py"):
            rel = init.parent.relative_to(top)
            out.add(".".join((name, *rel.parts)))
    return out


def test_wheel_holds_every_package_and_the_default_system(installed):
    for pkg in _packages_in_tree():
        assert (installed / Path(*pkg.split(".")) / "__init__.py").is_file(), pkg
    system = installed / "orchestrator" / "cosim" / "default_system"
    assert (system / "stretcher.ssd").is_file()
    assert sorted(p.name for p in (system / "resources").glob("*.ssv")) == \
        ["Isolator.ssv", "Occupant.ssv", "Road.ssv", "Vehicle.ssv"]
    for source in ("fmu_loader.c", "fmu_python.c", "fmu_loader.h"):  # the native loader
        assert (installed / "orchestrator" / "cosim" / source).is_file(), source
    scripts = sorted(p.name for p in (installed / "stretcher_fmi_fmus").glob("*/sfmi_*.py"))
    assert scripts == sorted(p.name for p in (ROOT / "fmus").glob("*/sfmi_*.py"))


def test_installed_copy_runs_from_another_folder(installed, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(installed), "MPLBACKEND": "Agg",
           "STRETCHER_FMI_CACHE": str(tmp_path / "cache")}
    where = subprocess.run(
        [sys.executable, "-c", "import orchestrator.cosim.system as s, stretcher_fmi as p, "
         "stretcher_fmi_fmus as f; print(s.SYSTEM_DIR); print(p.__file__); print(f.__file__)"],
        capture_output=True, text=True, cwd=elsewhere, env=env, timeout=60)
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert Path(line).resolve().is_relative_to(installed.resolve()), line
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--duration", "2",
                        "--no-plots", "--json", "--out", "r"],
                       capture_output=True, text=True, cwd=elsewhere, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    s = json.loads(p.stdout)
    assert (elsewhere / "r" / "results.csv").is_file()
    # the embedded default scenario: WireRope on gravel, a moving floor and deck
    assert s["isolator"] == "WireRope" and s["road"] == "gravel"
    assert s["floor"]["aw_z"] > 0.1 and s["deck"]["aw_z"] > 0.1
    # the first run builds the FMUs into the empty cache and says so in one line; the next
    # run finds them cached and says nothing
    built = [x for x in p.stderr.splitlines() if "building FMUs" in x]
    assert len(built) == 1 and str(tmp_path / "cache") in built[0], p.stderr
    again = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--duration", "0.2",
                            "--no-plots", "--json", "--out", "r2"],
                           capture_output=True, text=True, cwd=elsewhere, env=env, timeout=600)
    assert again.returncode == 0 and "building" not in again.stderr, again.stderr


def test_a_changed_source_rebuilds_the_fmus(installed, tmp_path):
    """The cache is keyed by the sources: edit one physics file of the installed copy and the
    next run builds new FMUs that carry the edit, beside the old ones."""
    site = tmp_path / "site"
    import shutil
    shutil.copytree(installed, site)
    cache = tmp_path / "cache"
    env = {**os.environ, "PYTHONPATH": str(site), "MPLBACKEND": "Agg",
           "STRETCHER_FMI_CACHE": str(cache)}

    def run():
        p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--duration", "1",
                            "--no-plots", "--json", "--out", str(tmp_path / "r")],
                           capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        return json.loads(p.stdout)

    first = run()
    (old,) = cache.glob("fmus-*")
    marker = "# edited after the install: the FMUs must carry this line"
    physics = site / "stretcher_fmi" / "isolators" / "elements.py"
    physics.write_text(physics.read_text() + "\n" + marker + "\n")
    second = run()
    new = [d for d in cache.glob("fmus-*") if d != old]
    assert len(new) == 1
    with zipfile.ZipFile(new[0] / "WireRope.fmu") as zf:
        bundled = next(n for n in zf.namelist() if n.endswith("isolators/elements.py"))
        assert marker in zf.read(bundled).decode()
    assert second["deck"]["aw_z"] == first["deck"]["aw_z"]  # a comment changes no physics
