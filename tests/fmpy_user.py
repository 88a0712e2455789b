"""What a Python FMI user does with our FMUs, using FMPy's own functions only (never this
package): run by tests/test_fmu_coexist.py with the Python of a plain venv holding fmpy and
numpy. Reads one JSON job on stdin, prints one JSON result line.

- ``{"kind": "sequence", "runs": [[fmu, start_values], ...], "stop": s, "interval": s}``:
  ``fmpy.simulate_fmu`` on each in turn in this one process (each call unpacks the FMU and
  removes its folder when done); per run the last output row or the error.
- ``{"kind": "ssp", "ssp": path, "stop": s, "step": s, "out": file.npy}``:
  ``fmpy.ssp.simulation.simulate_ssp`` on the archive, with the parameter values of its
  ParameterBindings (fmpy 0.3 reads them but applies only the ``parameter_set`` it is
  given); time, Occupant.deck_az and Vehicle.floor_az saved to ``out``.
"""
from __future__ import annotations

import importlib.util
import json
import sys


def sequence(job):
    import fmpy
    runs = []
    for fmu, start_values in job["runs"]:
        try:
            r = fmpy.simulate_fmu(fmu, stop_time=job["stop"], output_interval=job["interval"],
                                  start_values=start_values)
            runs.append({"ok": True, "names": list(r.dtype.names[1:]),
                         "last": [float(v) for v in list(r[-1])[1:]]})
        except Exception as exc:  # noqa: BLE001 - the failure is the result
            runs.append({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
    bundles = sorted(n for n, m in list(sys.modules.items())  # packages, not the scripts
                     if n.startswith("sfmi_") and "." not in n and hasattr(m, "__path__"))
    return {"runs": runs, "bundles": bundles}


def ssp(job):
    import numpy as np
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    # read_ssd keeps every value as its text, and simulate_ssp's set_value takes a Boolean
    # as `value != 0.0` (so "false" would be true): typed here as the .ssv declares them
    typed = {"Real": float, "Integer": int, "Boolean": lambda text: float(text == "true")}
    values = ParameterSet(name="bindings")
    for component in read_ssd(job["ssp"]).system.elements:
        for binding in component.parameterBindings:
            for parameter_set in binding.parameterValues:
                for p in parameter_set.parameters:
                    if p.type in typed:  # simulate_ssp cannot set strings (all empty here)
                        values.parameters.append(Parameter(name=f"{component.name}.{p.name}",
                                                           type=p.type, value=typed[p.type](p.value)))
    r = simulate_ssp(job["ssp"], stop_time=job["stop"], step_size=job["step"],
                     parameter_set=values)
    np.save(job["out"], np.column_stack([r["time"], r["Occupant.deck_az"], r["Vehicle.floor_az"]]))
    return {"rows": len(r)}


def main():
    job = json.loads(sys.stdin.read())
    result = {"stretcher_fmi_importable": importlib.util.find_spec("stretcher_fmi") is not None}
    result.update({"sequence": sequence, "ssp": ssp}[job["kind"]](job))
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
    # skip interpreter finalisation (as tests/fmu_host.py): pythonfmu 0.7's native part can
    # corrupt the heap at shutdown; everything under test has happened by now
    import os
    sys.stderr.flush()
    os._exit(0)
