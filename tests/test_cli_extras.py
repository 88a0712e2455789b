"""The README's `pip install .` runs every command: pymoo is a base
dependency, and a missing optional module (Dask for --scheduler) is a one-line error naming
the extra to install, exit 2, before any output folder exists."""
from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the CLI under a broken install; the fast tier is physics and bad input

ROOT = Path(__file__).resolve().parents[1]

# the CLI as installed, with some modules made unimportable (None in sys.modules is what
# Python itself does for a module that must not be imported)
WRAPPER = ("import sys; missing = sys.argv[1].split(','); sys.modules.update(dict.fromkeys(missing)); "
           "sys.argv = ['stretcher-fmi', *sys.argv[2:]]; "
           "from orchestrator.cli.main import console_main; console_main()")


def _run_without(modules: str, *args, cwd: Path):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", WRAPPER, modules, *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd, env=env)


def _requirement_names(reqs: list[str]) -> set[str]:
    import re
    return {re.split(r"[<>=\[ ;]", r, maxsplit=1)[0].lower() for r in reqs}


def test_pymoo_is_a_base_dependency_and_the_extras_hold_the_rest():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    base = _requirement_names(project["dependencies"])
    extras = {k: _requirement_names(v) for k, v in project["optional-dependencies"].items()}
    assert "pymoo" in base  # optimize, identify and study thesis run on the base install
    assert extras["studies"] == {"dask"}
    # the test suite imports these beyond the base install
    assert {"pytest", "hypothesis", "libcosimpy", "dask"} <= extras["test"]


@pytest.mark.parametrize("command", [
    ["optimize", "--var", "Isolator.kz=2500:20000", "--pop", "4", "--gens", "1",
     "--duration", "2", "--scheduler", "tcp://127.0.0.1:8786"],
    ["study", "thesis", "--quick", "--scheduler", "tcp://127.0.0.1:8786"],
])
def test_scheduler_without_dask_names_the_extra(tmp_path, fmu_paths, command):
    p = _run_without("distributed,dask", *command, cwd=tmp_path)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr[-2000:]
    assert "--scheduler" in lines[0] and "'distributed'" in lines[0]
    assert 'pip install "stretcher-fmi[studies]"' in lines[0]
    assert not (tmp_path / "runs").exists()


def test_a_broken_install_without_pymoo_is_one_line_and_leaves_no_folder(tmp_path, fmu_paths):
    p = _run_without("pymoo", "optimize", "--var", "Isolator.kz=2500:20000", "--pop", "4",
                     "--gens", "1", "--duration", "2", cwd=tmp_path)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "'pymoo'" in lines[0] and "pip install stretcher-fmi" in lines[0]
    assert not (tmp_path / "runs").exists()


def test_libcosim_without_libcosimpy_names_the_test_extra(monkeypatch, tmp_path):
    from orchestrator.cosim.interop import run_libcosim
    from stretcher_fmi.errors import InputError
    monkeypatch.setitem(sys.modules, "libcosimpy", None)
    for name in [m for m in sys.modules if m.startswith("libcosimpy.")]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(InputError, match=r'pip install "stretcher-fmi\[test\]"'):
        run_libcosim(tmp_path / "x.ssp", 1e-3, 1.0, ["Occupant.deck_az"])
