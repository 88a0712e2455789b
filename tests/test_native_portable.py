"""The FMUs on another machine: built with the test interpreter, run by a native C host where
that interpreter and its venv are gone (a mount namespace binds an empty folder over both)
and another CPython minor version's venv with numpy is first on PATH, no PYTHON* variable
set; and what the host hears when no suitable Python is there.

Each other minor version the loader serves that pyenv has (3.10, 3.12, 3.13 beside a 3.11
build) gets a venv with numpy from the package index once per module.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from orchestrator.cosim.native_loader import SERVED_VERSIONS, compile_host, host_facts, served_text

G = 9.81
STATIC_LOAD = (40.0 + 75.0) * G / 4  # N per mount: default deck + patient, equal split
THIS = f"{sys.version_info.major}.{sys.version_info.minor}"
BUILT_WITH = host_facts()["executable"]  # the interpreter the loader records
SERVED_TEXT = served_text()
STEPS, H = 50, 0.002


def _pyenv_versions() -> dict[str, Path]:
    """The newest pyenv CPython of each served minor version other than this one."""
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    found: dict[str, Path] = {}
    for d in sorted(root.glob("3.*"), key=lambda p: tuple(int(x) for x in p.name.split(".") if x.isdigit())):
        minor = ".".join(d.name.split(".")[:2])
        if minor in SERVED_VERSIONS and minor != THIS and (d / "bin" / "python3").exists():
            found[minor] = d
    return found


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host") / "native_host")


@pytest.fixture(scope="module")
def other_venvs(tmp_path_factory) -> dict[str, Path]:
    """A venv with numpy per other served minor version (made side by side: pip of this
    interpreter installs into each, no bytecode compiled)."""
    versions = _pyenv_versions()
    assert versions, f"no pyenv CPython of {SERVED_TEXT} other than {THIS} under ~/.pyenv/versions"
    venvs, jobs = {}, {}
    for minor, prefix in versions.items():
        venv = venvs[minor] = tmp_path_factory.mktemp(f"venv{minor}")
        subprocess.run([str(prefix / "bin" / "python3"), "-m", "venv", "--without-pip", str(venv)],
                       check=True, timeout=120)
        jobs[minor] = subprocess.Popen([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"),
                                        "install", "-q", "--no-compile", "numpy"],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for minor, job in jobs.items():
        _, err = job.communicate(timeout=300)
        assert job.returncode == 0, f"pip install numpy into a {minor} venv: {err[-400:]}"
    return venvs


def _unzip(fmu: Path, where: Path) -> tuple[Path, dict[str, int], str]:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    md = ET.parse(where / "modelDescription.xml").getroot()
    vrs = {v.get("name"): int(v.get("valueReference")) for v in md.iter("ScalarVariable")}
    return where, vrs, md.get("guid")


def _hidden() -> list[str]:
    """The building interpreter's folders: its venv and the installation behind it."""
    folders = {os.path.realpath(sys.prefix), os.path.realpath(sys.base_prefix)}
    assert "/usr" not in folders and "/" not in folders, "the test interpreter must not be the system Python"
    return sorted(folders, key=len, reverse=True)  # a venv inside the installation first


def _run_hidden(host: Path, fmu_dir: Path, guid: str, args: list[str], path: str,
                extra_env: dict | None = None) -> subprocess.CompletedProcess:
    """The native host in a mount namespace where the building interpreter's folders are
    empty, with only PATH (and extra_env) in its environment. Before the host starts, the
    namespace proves that the interpreter recorded in the FMU is not reachable (exit 97)."""
    empty = fmu_dir.parent / "empty"
    empty.mkdir(exist_ok=True)
    ident = fmu_dir.name
    binary = fmu_dir / "binaries" / "linux64" / f"{ident}.so"
    mounts = " && ".join(f"mount --bind {empty} {folder}" for folder in _hidden())
    env_args = " ".join(f"{k}={v}" for k, v in {"PATH": path, **(extra_env or {})}.items())
    script = (f"{mounts} && if [ -e {BUILT_WITH} ] || [ -n \"$(ls -A {sys.base_prefix})\" ]; "
              f"then echo 'the building interpreter is still visible' >&2; exit 97; fi; "
              f"exec env -i {env_args} {host} {binary} {guid} {(fmu_dir / 'resources').as_uri()} "
              f"{STEPS} {H} {' '.join(args)}")
    unshare = ["unshare", "-m"] if os.geteuid() == 0 else ["unshare", "-r", "-m"]
    return subprocess.run([*unshare, "/bin/sh", "-c", script], capture_output=True, text=True,
                          timeout=120, env={"PATH": "/usr/sbin:/usr/bin:/sbin:/bin"})


def _values(stdout: str) -> dict[int, float]:
    return {int(k): float(v) for k, v in (line.split("=") for line in stdout.split())}


@pytest.mark.slow
def test_an_isolator_and_the_occupant_run_with_another_minor_version(fmu_paths, host, other_venvs, tmp_path):
    for minor, venv in sorted(other_venvs.items()):
        path = f"{venv / 'bin'}:/usr/bin:/bin"
        # Damped: linear spring and damper per mount. The floor end raised 4 mm at rest with
        # kz = 5000 N/m: F = F_static + kz·δ, extension = −F_static/kz − δ.
        d, vrs, guid = _unzip(fmu_paths["Damped"], tmp_path / minor / "Damped")
        kz, delta = 5000.0, 0.004
        proc = _run_hidden(host, d, guid, [f"{vrs['kz']}={kz}", f"{vrs['base1_z']}={delta}",
                                           str(vrs["force1_z"]), str(vrs["defl1_z"]), str(vrs["force2_z"])], path)
        assert proc.returncode == 0, f"{minor}: exit {proc.returncode}: {proc.stderr[-800:]}"
        assert f"Python {minor} from {venv / 'bin' / 'python3'}" in proc.stderr, proc.stderr
        got = _values(proc.stdout)
        assert got[vrs["force1_z"]] == pytest.approx(STATIC_LOAD + kz * delta, rel=1e-12)
        assert got[vrs["defl1_z"]] == pytest.approx(-STATIC_LOAD / kz - delta, rel=1e-12)
        assert got[vrs["force2_z"]] == pytest.approx(STATIC_LOAD, rel=1e-12)
        # Occupant with the patient as one rigid mass: 25 N more on each mount lifts deck +
        # patient (115 kg) at a = 100/115 m/s²; after t = 50 · 2 ms, z = a t²/2
        d, vrs, guid = _unzip(fmu_paths["Occupant"], tmp_path / minor / "Occupant")
        forces = [f"{vrs[f'force{i}_z']}={STATIC_LOAD + 25.0}" for i in range(1, 5)]
        proc = _run_hidden(host, d, guid, [f"i{vrs['patient_model']}=0", *forces, str(vrs["deck_az"]),
                                           str(vrs["deck_z"])], path)
        assert proc.returncode == 0, f"{minor}: exit {proc.returncode}: {proc.stderr[-800:]}"
        got = _values(proc.stdout)
        a, t = 100.0 / 115.0, STEPS * H
        assert got[vrs["deck_az"]] == pytest.approx(a, rel=1e-9)
        assert got[vrs["deck_z"]] == pytest.approx(a * t * t / 2, rel=1e-9)


@pytest.mark.slow
def test_no_suitable_python_is_one_line_and_a_clean_exit(fmu_paths, host, other_venvs, tmp_path):
    d, vrs, guid = _unzip(fmu_paths["Damped"], tmp_path / "Damped")
    minor, venv = sorted(other_venvs.items())[0]
    bare = tmp_path / "bare"  # a venv of a served version without numpy
    subprocess.run([str(Path(os.path.realpath(venv / "bin" / "python3"))), "-m", "venv", "--without-pip",
                    str(bare)], check=True, timeout=120)
    empty_path = tmp_path / "nothing"
    empty_path.mkdir()
    cases = [
        (str(empty_path), {}, "no suitable Python for this FMU (none on PATH, and the one it was built "
                              f"with ({BUILT_WITH}) is gone)"),
        (f"{bare / 'bin'}:{empty_path}", {}, f"{bare / 'bin' / 'python3'}: Python {minor} has no numpy"),
        (str(empty_path), {"STRETCHER_FMI_PYTHON": str(bare)},
         f"STRETCHER_FMI_PYTHON names no suitable Python ({bare / 'bin' / 'python3'}: Python {minor} has no numpy"),
    ]
    for path, extra, says in cases:
        proc = _run_hidden(host, d, guid, [str(vrs["force1_z"])], path, extra)
        assert proc.returncode == 5, proc.stderr  # fmi2Instantiate returned NULL, the host went on
        logged = [line for line in proc.stderr.splitlines() if line.startswith("[native status=3")]
        assert len(logged) == 1, proc.stderr
        assert says in logged[0], logged[0]
        assert logged[0].endswith(f"install CPython {SERVED_TEXT} (a shared build) with numpy and put it "
                                  "first on PATH, or name its python in STRETCHER_FMI_PYTHON")
        assert "fmi2Instantiate returned NULL" in proc.stderr


def _fake_python(where: Path, lines: list[str]) -> Path:
    """An executable that answers the loader's question as a Python would (fixed lines)."""
    exe = where / "python3"
    exe.write_text("#!/bin/sh\n" + "".join(f"echo '{line}'\n" for line in lines))
    exe.chmod(0o755)
    return exe


@pytest.mark.slow
def test_each_unsuitable_python_is_named_and_the_host_goes_on(fmu_paths, host, tmp_path):
    import sysconfig
    d, vrs, guid = _unzip(fmu_paths["Damped"], tmp_path / "Damped")
    binary = d / "binaries" / "linux64" / "Damped.so"
    cmd = [str(host), str(binary), guid, (d / "resources").as_uri(), "1", "0.001"]
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    home = os.path.realpath(sys.base_prefix)
    broken_numpy = tmp_path / "site"
    (broken_numpy / "numpy").mkdir(parents=True)
    (broken_numpy / "numpy" / "__init__.py").write_text("raise ImportError('this numpy is broken')\n")
    # what the probe answers (version; libpython; home; numpy's folder; found) -> the line
    cases = [
        (["3.9"], "Python 3.9 (this FMU serves {served})"),
        (["3.13t"], "Python 3.13t (this FMU serves {served})"),
        (["pypy 3.10"], "Python pypy 3.10 (this FMU serves {served})"),
        ([THIS, "", home, str(broken_numpy), "found"], f"Python {THIS} is not a shared build"),
        # a home without a standard library: Py_Initialize would end the host process
        ([THIS, str(libpython), "/nonexistent", str(broken_numpy), "found"],
         f"Python {THIS} ({{fake}}) did not start with home /nonexistent"),
    ]
    for k, (answer, says) in enumerate(cases):
        where = tmp_path / f"py{k}"
        where.mkdir()
        fake = _fake_python(where, answer)
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60,
                              env={"PATH": "/usr/bin:/bin", "STRETCHER_FMI_PYTHON": str(fake)})
        assert proc.returncode == 5, proc.stderr  # fmi2Instantiate returned NULL, no crash
        logged = [line for line in proc.stderr.splitlines() if line.startswith("[native status=3")]
        assert len(logged) == 1 and says.format(served=SERVED_TEXT, fake=fake) in logged[0], proc.stderr
    # a numpy that is found but does not import: the interpreter starts, then says why
    fake = _fake_python(tmp_path, [THIS, str(libpython), home, str(broken_numpy), "found"])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "STRETCHER_FMI_PYTHON": str(fake)})
    assert proc.returncode == 5, proc.stderr
    assert (f"Python {THIS} ({fake}) started but cannot import numpy from {broken_numpy} (this numpy is "
            "broken)") in proc.stderr
