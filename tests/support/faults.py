"""Fault injection into a run, for the tests: observers of `master.Master.run` (picklable,
so a sweep's worker processes take them too).

`Inject` overwrites an output buffer value at a given time (the next step feeds it to the
connected inputs, e.g. a NaN makes the downstream FMU fail its step); `SetFixed` makes an FMU
call fail with fmi2Fatal (a fixed parameter set while running); `RaiseAt` raises a given
exception at a given time.
"""
from __future__ import annotations

from fmpy.fmi1 import FMICallException

from orchestrator.cosim.observers import Observer


class Inject(Observer):
    """At the first communication point t >= at_time, set output `label` ("Instance.var",
    which must be connected or requested) to `value` in the master's buffer."""

    writes_outputs = True

    def __init__(self, label: str, at_time: float, value: float = float("nan")):
        """Parameters
        ----------
        label : str
            "Instance.var" of an output in the master's buffers.
        at_time : float
            Time (s) from which it fires, once.
        value : float
            The value written (NaN: a non-finite output).
        """
        self.label, self.at_time, self.value = label, float(at_time), float(value)
        self.fired = False

    def start(self, master):
        """Find the output's place in the master's buffer.

        Parameters
        ----------
        master : Master
        """
        name, _, var = self.label.partition(".")
        inst = master.by_name[name]
        self._buf, self._idx = inst.out_buf, inst.out_index[var]

    def sample(self, k, t, master):
        """Write `value` at the first t >= at_time.

        Parameters
        ----------
        k : int
            Step index.
        t : float
            Time after step k (s).
        master : Master
        """
        if not self.fired and t >= self.at_time - 1e-12:
            self._buf[self._idx] = self.value
            self.fired = True


class SetFixed(Observer):
    """At the first communication point t >= at_time, set the fixed parameter `label`
    ("Instance.param") through fmi2SetReal, as a misbehaving importer would: the FMU
    refuses it with fmi2Fatal (pythonfmu's exception path) and the run stops with a
    SimulationError naming the component, the call and the time."""

    def __init__(self, label: str, at_time: float, value: float):
        """Parameters
        ----------
        label : str
            "Instance.param" of a fixed Real parameter.
        at_time : float
            Time (s) from which it fires, once.
        value : float
        """
        self.label, self.at_time, self.value = label, float(at_time), float(value)
        self.fired = False

    def start(self, master):
        """Find the parameter's value reference.

        Parameters
        ----------
        master : Master
        """
        name, _, var = self.label.partition(".")
        self._inst = master.by_name[name]
        self._vr = self._inst.variables[var].valueReference

    def sample(self, k, t, master):
        """fmi2SetReal of the parameter at the first t >= at_time.

        Parameters
        ----------
        k : int
            Step index.
        t : float
            Time after step k (s).
        master : Master

        Raises
        ------
        SimulationError
            The FMU's refusal.
        """
        if not self.fired and t >= self.at_time - 1e-12:
            self.fired = True
            try:
                self._inst.slave.setReal([self._vr], [self.value])
            except FMICallException as exc:  # the instance's own message and context
                self._inst.raise_status("fmi2SetReal", exc.status, t)


class RaiseAt(Observer):
    """Raises `exc` (an exception instance or class) at the first communication point
    t >= at_time."""

    def __init__(self, at_time: float, exc=KeyboardInterrupt):
        """Parameters
        ----------
        at_time : float
            Time (s).
        exc : BaseException instance or class
        """
        self.at_time, self.exc = float(at_time), exc

    def sample(self, k, t, master):
        """Raise `exc` at the first t >= at_time.

        Parameters
        ----------
        k : int
            Step index.
        t : float
            Time after step k (s).
        master : Master
        """
        if t >= self.at_time - 1e-12:
            raise self.exc
