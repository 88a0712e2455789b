"""Faults during a run: Ctrl-C deferred to a step boundary, and fault injection for tests.

Why defer Ctrl-C: the FMUs run Python code in this interpreter (pythonfmu), so a
KeyboardInterrupt raised at an arbitrary bytecode lands inside an FMU call most of the time;
pythonfmu turns it into fmi2Fatal and the run is lost. `deferred_interrupt()` replaces the
SIGINT handler with one that only records the request; `InterruptCheck` (an observer of
`master.Master.run`) raises KeyboardInterrupt at the next communication point, where every
FMU is between calls and the results recorded so far are consistent. A second Ctrl-C while
one is pending interrupts at once (the user insists).

Fault injection (observers, picklable, for tests and for studies that want to probe their
own failure handling): `Inject` overwrites an output buffer value at a given time (the
next step feeds it to the connected inputs, e.g. a NaN makes the downstream FMU fail its
step); `SetFixed` makes an FMU call fail with fmi2Fatal (a fixed parameter set while
running); `RaiseAt` raises a given exception at a given time.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from .observers import Observer


class InterruptCheck(Observer):
    """Raises KeyboardInterrupt at the first communication point after a deferred Ctrl-C."""

    def __init__(self):
        self.pending = False

    def check(self) -> None:
        """Raise KeyboardInterrupt if an interrupt is pending (outside the stepping)."""
        if self.pending:
            raise KeyboardInterrupt

    def sample(self, k, t, master):
        """Raise KeyboardInterrupt if an interrupt is pending.

        Parameters
        ----------
        k : int
            Step index.
        t : float
            Time after step k (s).
        master : Master
        """
        if self.pending:
            raise KeyboardInterrupt


# The signals that stop a run the way Ctrl-C does: results so far kept, marked partial.
STOP_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
                     if s is not None)
_RECEIVED: list[int] = []   # signals that stopped (or are stopping) this process


def interrupt_exit_code() -> int:
    """The shell's code for the signal that stopped this process: 128 + its number (130
    for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP)."""
    return 128 + (_RECEIVED[-1] if _RECEIVED else signal.SIGINT)


def stop_signal_raises(signum, frame):
    """A signal handler: record the signal and stop at once (as Ctrl-C does by default).

    Parameters
    ----------
    signum : int
    frame : frame or None
    """
    _RECEIVED.append(signum)
    raise KeyboardInterrupt


def install_stop_handlers() -> None:
    """SIGTERM and SIGHUP act as Ctrl-C does (KeyboardInterrupt), so every command keeps
    what it finished and says so, instead of dying mid-write."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) not in (signal.SIG_IGN, None):
            signal.signal(sig, stop_signal_raises)


@contextmanager
def deferred_interrupt():
    """Context manager yielding an `InterruptCheck`; SIGINT, SIGTERM and SIGHUP only mark it
    pending (the run stops at the next communication point, or the writing of results
    finishes first). A second signal while one is pending stops at once.

    Outside the main thread (where handlers cannot be installed) the handlers are left
    alone and the check never fires; an ignored signal stays ignored.
    """
    guard = InterruptCheck()
    if threading.current_thread() is not threading.main_thread():
        yield guard
        return
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}

    def handler(signum, frame):
        _RECEIVED.append(signum)
        if guard.pending:  # a second signal: do not wait for the step boundary
            for sig, prev in previous.items():
                signal.signal(sig, prev)
            raise KeyboardInterrupt
        guard.pending = True

    for sig, prev in previous.items():
        if prev not in (signal.SIG_IGN, None):
            signal.signal(sig, handler)
    try:
        yield guard
    finally:
        for sig, prev in previous.items():
            if prev not in (signal.SIG_IGN, None):
                signal.signal(sig, prev)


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
            inst, vr = self._inst, self._vr
            inst._call("fmi2SetReal", lambda: inst.slave.setReal([vr], [self.value]), t)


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
