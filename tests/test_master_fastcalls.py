"""FmuInstance's fast-call interface and the master's log router.

The prebuilt calls are checked against fmpy's own list-based calls on the same instances
(an independent path through the FMI API), a refused call's status and message reach the
importer through the router of the master that owns the instance, and two masters alive in
one process keep their FMUs' messages apart.
"""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim.instance import FMI2_WARNING, FastCalls
from orchestrator.cosim.master import Master
from orchestrator.cosim.scenario import Scenario, prepare
from stretcher_fmi.errors import SimulationError

pytestmark = pytest.mark.slow  # builds and instantiates the FMUs


def _master(fmu_paths, algorithm="gauss-seidel"):
    system, params = prepare(Scenario(duration=0.2, isolator="Damped", algorithm=algorithm))
    m = Master(system, fmu_paths, algorithm)
    m.initialize(system.start_time, system.start_time + 0.2, 0.001, params)
    return m


def test_fast_calls_read_and_write_what_fmpys_own_calls_do(fmu_paths):
    m = _master(fmu_paths)
    try:
        m.run()
        for inst in m.instances:
            f = inst.fast_calls()
            assert isinstance(f, FastCalls)
            vrs = [inst.variables[n].valueReference for n in inst.out_names]
            inst.out_buf[:] = np.nan
            get_real, get_args = f.get_outputs
            assert get_real(*get_args) <= FMI2_WARNING
            assert list(inst.out_buf) == inst.slave.getReal(vrs)  # fmpy's list API
            if inst.in_names:
                assert f.set_inputs is not None
                inst.in_buf[0] += 1e-4  # a new value through the fast call...
                set_real, set_args = f.set_inputs
                assert set_real(*set_args) <= FMI2_WARNING
                vr = inst.variables[inst.in_names[0]].valueReference
                assert inst.slave.getReal([vr]) == [inst.in_buf[0]]  # ...is what the FMU holds
            do_step, c = f.do_step
            assert do_step(c, m.stop_time, m.h, 1) <= FMI2_WARNING
            assert get_real(*get_args) <= FMI2_WARNING
            assert list(inst.out_buf) == inst.slave.getReal(vrs)
        road = m.by_name["Road"]
        assert road.fast_calls().set_inputs is None and road.fast_calls().pull is None
    finally:
        m.free()


def test_a_refused_call_is_a_status_and_a_message_in_the_owning_masters_router(fmu_paths):
    a, b = _master(fmu_paths), _master(fmu_paths, "jacobi")
    try:
        iso = a.by_name["Isolator"]
        iso.slave.terminate()
        do_step, c = iso.fast_calls().do_step
        status = do_step(c, a.stop_time, a.h, 1)
        assert status == 2  # fmi2Discard: a doStep out of turn, the instance stays usable
        with pytest.raises(SimulationError, match="fmi2DoStep.*not allowed in state TERMINATED"):
            iso.raise_status("fmi2DoStep", status, a.stop_time)
        assert any("TERMINATED" in msg for msg in a.log.boxes["Isolator"])
        assert not any("TERMINATED" in msg for msg in b.log.boxes["Isolator"])
        assert b.by_name["Isolator"].messages is b.log.boxes["Isolator"]
    finally:
        a.free()
        b.free()
