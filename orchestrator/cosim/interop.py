"""Run an exported SSP in another tool's FMI master, for `stretcher-fmi cross-check`:
libcosim (libcosimpy), ecos (ecospy) and FMPy's own SSP master (fmpy.ssp.simulate_ssp).

All three step every FMU from the previous step's outputs (Jacobi-like), so the isolator
force reaches the bodies one step later than in our Gauss-Seidel order; compare them with our
`--algorithm jacobi` at the same step. FMPy's master also applies no ssc:LinearTransformation
and exchanges nothing in initialisation mode (every connector starts at 0): the shipped
system's connections are identities, so only that first step differs.

`run_in_child` runs one of them in a fresh interpreter (``python -m
orchestrator.cosim.interop``), so a master that crashes or hangs costs one row, not the
command.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from stretcher_fmi.errors import InputError, MissingModuleError, SimulationError

# master name -> (module to import, package to install)
MASTERS = {"libcosim": ("libcosimpy", "libcosimpy"), "ecos": ("ecospy", "ecospy tbb"),
           "fmpy": ("fmpy.ssp.simulation", "fmpy")}


def run_libcosim(ssp_path: Path, step: float, duration: float, signals: list[str]) -> dict[str, np.ndarray]:
    """Simulate and return {"time": t, "Instance.var": samples} for the given signals.

    Parameters
    ----------
    ssp_path : Path
    step : float
        Communication step (s).
    duration : float
        Simulated time (s).
    signals : list of str
        "Instance.var" labels.

    Returns
    -------
    dict of str to numpy.ndarray
    """
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        raise MissingModuleError("libcosimpy", "the libcosim comparison") from None
    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    n_steps = int(round(duration / step))
    ex = CosimExecution.from_ssp_file(str(ssp_path), step_size=step_ns)
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    ex.add_observer(observer)
    refs = []
    for label in signals:
        inst, var = label.split(".", 1)
        idx = ex.slave_index_from_instance_name(inst)
        ref = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        observer.start_time_series(idx, ref, CosimVariableType.REAL)
        refs.append((label, idx, ref))
    if not ex.simulate_until(n_steps * step_ns):
        raise SimulationError("libcosim simulation failed", call="simulate_until")
    out = {}
    for label, idx, ref in refs:
        _steps, _times, values = observer.time_series_real_samples(idx, ref, from_step=0,
                                                                   sample_count=n_steps + 1)
        # time from the sample index (one sample per step from t = 0): the two index/time
        # lists libcosimpy returns are not in seconds (their order differs between versions)
        out["time"] = np.arange(len(values)) * step
        out[label] = np.asarray(values, float)
    return out


def run_ecos(ssp_path: Path, step: float, duration: float, signals: list[str]) -> dict[str, np.ndarray]:
    """Simulate the .ssp in ecos (ecospy, a C++ engine), {"time": t, "Instance.var": samples}.
    Like libcosim it steps Jacobi-like: compare with our Jacobi algorithm.

    Parameters
    ----------
    ssp_path : Path
    step : float
        Communication step (s).
    duration : float
        Simulated time (s).
    signals : list of str
        "Instance.var" labels.

    Returns
    -------
    dict of str to numpy.ndarray
    """
    from .system import PARAMETER_SET
    sim = load_ecospy().EcosSimulation(step_size=step, ssp_path=str(ssp_path))
    try:
        # ecos applies a system's parameters only by the set's name (every .ssv we write
        # names the same set); an archive without that set runs on the FMUs' start values
        if not sim.init(parameter_set=PARAMETER_SET) and not sim.init():
            raise SimulationError("ecos could not initialise the system", call="ecos init")
        ids = [label.replace(".", "::", 1) for label in signals]
        rows = [[sim.get_real(i) for i in ids]]
        for _ in range(int(round(duration / step))):
            sim.step()
            rows.append([sim.get_real(i) for i in ids])
        sim.terminate()
    finally:
        sim.free()
    data = np.asarray(rows, float)
    out = {"time": np.arange(len(rows)) * step}
    out.update({label: data[:, k] for k, label in enumerate(signals)})
    return out


def load_ecospy():
    """The ecospy module. Its wheel ships the engine without libtbb.so.12, which the `tbb`
    wheel installs into this environment's lib/: loaded first (RTLD_GLOBAL) so the engine
    finds it.

    Returns
    -------
    module
    """
    import ctypes
    import os
    import sys
    tbb = os.path.join(sys.prefix, "lib", "libtbb.so.12")
    try:
        if os.path.exists(tbb):
            ctypes.CDLL(tbb, mode=ctypes.RTLD_GLOBAL)
        import ecospy
    except (ImportError, OSError) as exc:
        raise SimulationError(f"ecospy is not usable ({exc}); pip install ecospy tbb", call="ecos") from None
    return ecospy


def run_fmpy(ssp_path: Path, step: float, duration: float, signals: list[str]) -> dict[str, np.ndarray]:
    """Simulate the .ssp with FMPy's SSP master (fmpy.ssp.simulation.simulate_ssp), setting
    the values of its parameter bindings: fmpy reads the .ssv files but applies only the
    ``parameter_set`` it is given. Values are typed as the .ssv declares them (fmpy keeps
    their text, and would take the Boolean "false" as true); strings are left at the FMU's
    start values (simulate_ssp cannot set them).

    Parameters and returns as ``run_libcosim``.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    typed = {"Real": float, "Integer": int, "Boolean": lambda text: float(text == "true")}
    values = ParameterSet(name="bindings")
    for component in read_ssd(str(ssp_path)).system.elements:
        for binding in component.parameterBindings:
            for parameter_set in binding.parameterValues:
                for p in parameter_set.parameters:
                    if p.type in typed:
                        values.parameters.append(Parameter(name=f"{component.name}.{p.name}",
                                                           type=p.type, value=typed[p.type](p.value)))
    r = simulate_ssp(str(ssp_path), stop_time=duration, step_size=step, parameter_set=values)
    out = {"time": np.asarray(r["time"], float)}
    out.update({label: np.asarray(r[label], float) for label in signals})
    return out


RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos, "fmpy": run_fmpy}


def check_masters(names) -> list[str]:
    """The masters asked for, each importable here; else a one-line InputError naming what
    to install.

    Parameters
    ----------
    names : iterable of str
        Master names (MASTERS).

    Returns
    -------
    list of str
    """
    import importlib.util
    out = []
    for name in names:
        name = name.strip().lower()
        if name not in MASTERS:
            raise InputError(f"unknown master '{name}' (known: {', '.join(MASTERS)})")
        module, package = MASTERS[name]
        if importlib.util.find_spec(module.split(".")[0]) is None:
            raise InputError(f"the {name} master needs {module.split('.')[0]}, which is not "
                             f"installed here: pip install {package}")
        if name not in out:
            out.append(name)
    return out


def installed_masters(names) -> tuple[list[str], list[str]]:
    """(the masters of `names` importable here, those that are not)."""
    ok, missing = [], []
    for name in names:
        try:
            ok += check_masters([name])
        except InputError:
            missing.append(name)
    return ok, missing


def master_version(name: str) -> str:
    """The installed version of a master's package ('' if unknown)."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(MASTERS[name][0].split(".")[0])
    except PackageNotFoundError:
        return ""


def run_in_child(name: str, ssp_path: Path, step: float, duration: float, signals: list[str],
                 timeout: float) -> dict[str, np.ndarray]:
    """One master on the .ssp in a fresh interpreter; its samples, or a SimulationError
    naming the master and what went wrong (its last line of stderr, a signal, the time-out).

    Parameters
    ----------
    name : str
        A key of MASTERS.
    ssp_path : Path
    step, duration : float
        Communication step and simulated time (s).
    signals : list of str
    timeout : float
        Seconds before the child is killed.

    Returns
    -------
    dict of str to numpy.ndarray
    """
    import json
    import os
    import signal
    import subprocess
    import sys
    import tempfile
    with tempfile.TemporaryDirectory(prefix="sfmi_xcheck_") as tmp:
        out = Path(tmp) / "samples.npz"
        job = {"master": name, "ssp": str(Path(ssp_path).resolve()), "step": step,
               "duration": duration, "signals": signals, "out": str(out)}
        try:
            # the child's own temporary files (fmpy unpacks the archive) go into this folder,
            # removed with it whatever ends the command
            env = dict(os.environ, TMPDIR=tmp, TEMP=tmp, TMP=tmp)
            proc = subprocess.run([sys.executable, "-m", "orchestrator.cosim.interop", json.dumps(job)],
                                  capture_output=True, text=True, timeout=timeout, cwd=tmp, env=env)
        except subprocess.TimeoutExpired:
            raise SimulationError(f"{name} did not finish within {timeout:g} s", call=name) from None
        if proc.returncode != 0 or not out.exists():
            if proc.returncode < 0:
                why = f"killed by {signal.Signals(-proc.returncode).name}"
            else:
                lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
                why = lines[-1].strip() if lines else f"exit code {proc.returncode}"
            raise SimulationError(f"{name} failed: {why}", call=name)
        with np.load(out) as data:
            return {k: data[k] for k in data.files}


def _child_main(argv) -> int:
    import json
    job = json.loads(argv[0])
    got = RUNNERS[job["master"]](Path(job["ssp"]), job["step"], job["duration"], job["signals"])
    np.savez(job["out"], **got)
    return 0


if __name__ == "__main__":
    import os
    import sys
    code = _child_main(sys.argv[1:])
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # no interpreter finalisation: pythonfmu's native library may crash in it
