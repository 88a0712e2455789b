"""Run an exported SSP in libcosim (libcosimpy), an independent FMI master, for comparison.

libcosim steps all slaves from the previous step's outputs (Jacobi-like), so the isolator
force reaches the bodies one step later than in our Gauss-Seidel order; compare it with our
`--algorithm jacobi` at the same step.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from stretcher_fmi.errors import MissingModuleError, SimulationError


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
    sim = load_ecospy().EcosSimulation(step_size=step, ssp_path=str(ssp_path))
    try:
        sim.init()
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
