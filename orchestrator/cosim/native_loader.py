"""What makes a built FMU load in a native (non-Python) FMI host, here or on another machine.

pythonfmu 0.7's linux64 binary works only inside a Python process (docs/design.md §8). The
build therefore puts a small C loader (fmu_loader.c + fmu_python.c, compiled here with the
machine's C compiler, no Python headers) in its place as ``binaries/linux64/<id>.so`` and
keeps pythonfmu's binary beside it as ``libpythonfmu-export.so``. At the first
fmi2Instantiate the loader finds a Python (``STRETCHER_FMI_PYTHON``, else the interpreter
that built the FMU if it still exists, else ``python3`` / ``python3.1x`` on PATH) of one of
the minor versions in ``SERVED_VERSIONS`` (or the building one) with numpy, and starts it. Without a C compiler
the FMUs are built as before and load in Python hosts only; ``check_host`` says which.

The facts recorded (``host_facts``) go into the FMU cache key, so another building Python
rebuilds the FMUs (its .pyc are in them).
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sysconfig
import tempfile
from contextlib import suppress
from functools import lru_cache
from pathlib import Path

LOADER_SOURCE = Path(__file__).with_name("fmu_loader.c")
LOADER_SOURCES = (LOADER_SOURCE, Path(__file__).with_name("fmu_python.c"), Path(__file__).with_name("fmu_loader.h"))
HOST_SOURCE = Path(__file__).with_name("native_host.c")
PYTHONFMU_LIB = "libpythonfmu-export.so"  # pythonfmu's binary, renamed (its SONAME)
# CPython minor versions pythonfmu 0.7's one linux64 binary was run with through the native
# host (load, step, free; tests/test_native_portable.py): a host with another version is told so.
# The building version is served as well (a newer CPython builds FMUs that serve it).
SERVED_VERSIONS = ("3.10", "3.11", "3.12", "3.13")


def served_text() -> str:
    """The minor versions an FMU built here serves, as the loader's messages say them."""
    import sys
    this = f"{sys.version_info.major}.{sys.version_info.minor}"
    text = f"{SERVED_VERSIONS[0]}\u2013{SERVED_VERSIONS[-1]}"
    return text if this in SERVED_VERSIONS else f"{text} and {this}"


def host_facts() -> dict:
    """The building Python as the loader records it, and why a native loader cannot be built
    (``missing``, empty when it can).

    Returns
    -------
    dict
    """
    import sys
    facts = {
        "version": f"{sys.version_info.major}.{sys.version_info.minor}",
        "full_version": sys.version.split()[0],
        "executable": _building_python(),
        "served": " ".join(dict.fromkeys(SERVED_VERSIONS + (f"{sys.version_info.major}.{sys.version_info.minor}",))),
        "compiler": _compiler() or "",
    }
    missing = []
    if not sys.platform.startswith("linux"):
        missing.append(f"native loader only for linux64 (this is {sys.platform})")
    if not facts["compiler"]:
        missing.append("no C compiler (cc) on PATH")
    facts["missing"] = "; ".join(missing)
    return facts


def _building_python() -> str:
    """This interpreter as the loader records it: ``<prefix>/bin/python3.X`` when that is
    this interpreter (``python`` and ``python3`` of one venv are one interpreter and one cache
    key), else ``sys.executable``."""
    import sys
    canonical = Path(sys.prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    with suppress(OSError):  # an unreadable prefix: the executable as it was started
        if canonical.is_file() and os.path.samefile(canonical, sys.executable):
            return str(canonical)
    return sys.executable


def _compiler() -> str | None:
    for candidate in (os.environ.get("CC"), sysconfig.get_config_var("CC"), "cc", "gcc"):
        if candidate:
            exe = shutil.which(shlex.split(candidate)[0])
            if exe:
                return exe
    return None


def _c_string(text: str) -> str:
    """A C string literal holding text's UTF-8 bytes exactly."""
    out = []
    for b in text.encode():
        ch = chr(b)
        out.append(ch if 32 <= b < 127 and ch not in '"\\?' else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _fmi_headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


@lru_cache(maxsize=None)
def loader_binary() -> bytes | None:
    """The compiled loader for this machine's Python (None if it cannot be built; the
    reason is ``host_facts()['missing']``). Compiled once per process.

    Returns
    -------
    bytes or None
    """
    facts = host_facts()
    if facts["missing"]:
        return None
    config = {"SFMI_PY_SERVED": facts["served"], "SFMI_PY_SERVED_TEXT": served_text(),
              "SFMI_PY_BUILT_WITH": facts["executable"], "SFMI_PYTHONFMU_LIB": PYTHONFMU_LIB}
    with tempfile.TemporaryDirectory(prefix="sfmi_loader_") as tmp:
        tmp = Path(tmp)
        (tmp / "sfmi_loader_config.h").write_text(
            "".join(f"#define {k} {_c_string(v)}\n" for k, v in config.items()))
        out = tmp / "loader.so"
        sources = [p for p in LOADER_SOURCES if p.suffix == ".c"]
        _compile(facts["compiler"], sources, out, ["-shared", "-fPIC", f"-I{tmp}",
                 f"-I{LOADER_SOURCE.parent}", "-ldl", "-lpthread"])
        return out.read_bytes()


def compile_host(out: Path) -> Path:
    """The minimal native FMI host (native_host.c) as an executable at out.

    Parameters
    ----------
    out : Path

    Returns
    -------
    Path
    """
    compiler = _compiler()
    if not compiler:
        from stretcher_fmi.errors import SimulationError
        raise SimulationError("no C compiler (cc) on PATH to build the native test host", call="build")
    _compile(compiler, [HOST_SOURCE], Path(out), ["-ldl"])
    return Path(out)


def _compile(compiler: str, sources: list[Path], out: Path, flags: list[str]) -> None:
    from stretcher_fmi.errors import SimulationError
    cmd = [compiler, "-O2", "-Wall", "-Werror", f"-I{_fmi_headers()}", "-o", str(out), *map(str, sources), *flags]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        first = (proc.stderr.strip().splitlines() or ["no message"])[0]
        raise SimulationError(f"compiling {sources[0].name} failed: {first}", call="build")


def clean_env() -> dict[str, str]:
    """The environment of a native tool started from a desktop: no Python variables.

    Returns
    -------
    dict of str to str
    """
    return {"PATH": "/usr/bin:/bin"}


def run_native(host: Path, fmu_dir: Path, uri: str, steps: int = 1, step: float = 1e-3,
               vrs: tuple[int, ...] = (), timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run the native host on an extracted FMU in a clean environment.

    Parameters
    ----------
    host : Path
        From `compile_host`.
    fmu_dir : Path
        The unpacked FMU.
    uri : str
        The resource location handed to fmi2Instantiate.
    steps : int
        fmi2DoStep calls.
    step : float
        Communication step (s).
    vrs : tuple of int
        Value references read (fmi2GetReal) after the steps.
    timeout : float
        Seconds.

    Returns
    -------
    subprocess.CompletedProcess
    """
    import xml.etree.ElementTree as ET
    md = ET.parse(Path(fmu_dir) / "modelDescription.xml").getroot()
    ident = md.find("CoSimulation").get("modelIdentifier")
    binary = Path(fmu_dir) / "binaries" / "linux64" / f"{ident}.so"
    cmd = [str(host), str(binary), md.get("guid"), uri, str(steps), repr(step), *map(str, vrs)]
    return subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), timeout=timeout)


def check_host(fmu: Path) -> tuple[bool, str]:
    """Whether the FMU loads in a native FMI host on this machine, as one line: by running
    the native host on it in a clean environment when a C compiler is there, otherwise from
    the facts the FMU recorded at build time.

    Parameters
    ----------
    fmu : Path

    Returns
    -------
    (bool, str)
    """
    import zipfile
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
    if f"binaries/linux64/{PYTHONFMU_LIB}" not in names:
        why = host_facts()["missing"] or "the FMU was built by an older stretcher-fmi"
        return False, (f"no: {Path(fmu).name} has no native loader ({why}); it loads in Python "
                       f"hosts only (fmus/README.md)")
    if not host_facts()["compiler"]:
        return True, (f"probably: {Path(fmu).name} carries a native loader for CPython {served_text()} "
                      f"with numpy (not run: no C compiler)")
    from fmpy import extract
    with tempfile.TemporaryDirectory(prefix="sfmi_check_") as tmp:
        host = compile_host(Path(tmp) / "native_host")
        unzipped = Path(extract(str(fmu), os.path.join(tmp, "fmu")))
        proc = run_native(host, unzipped, (unzipped / "resources").as_uri(), steps=10)
    if proc.returncode == 0:
        used = next((line.split("] ", 1)[1] for line in proc.stderr.splitlines()
                     if "] Python " in line and " from " in line), "the Python it found")
        return True, (f"yes: a native FMI host with a clean environment (no LD_PRELOAD, PYTHONHOME, "
                      f"PYTHONPATH) loaded, stepped and freed {Path(fmu).name} and exited 0; "
                      f"it used {used}")
    said = " | ".join(line for line in proc.stderr.strip().splitlines()[-3:]) or f"exit code {proc.returncode}"
    return False, f"no: a native FMI host failed on {Path(fmu).name} (exit {proc.returncode}): {said}"
