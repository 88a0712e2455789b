"""Every FMI call of a user's FMU is bounded in time, and a stop signal reaches into it.

A user's FMU (one of no physics class of this package: `--isolator-fmu`, a foreign FMU of an
`.ssp`) runs code we did not write; a doStep that never returns would hang the run, and a
stop signal that only marks the run for stopping at the next step (interrupts.deferred_interrupt)
would never be acted on. So each FMI call of such an FMU goes through `Watched`, which
records the call under way in the process's `WATCHDOG`:

- a watchdog thread looks every ``min(1, timeout / 4)`` s; a call running longer than
  `timeout` s (``--fmu-timeout``, default `DEFAULT_TIMEOUT`) is interrupted with SIGALRM,
  whose handler raises `FmuHang` in the main thread, inside the FMU's Python code (a
  pythonfmu FMU turns it into an fmi2Fatal status); the call then fails with one line naming
  the component, the FMI function and the time. A call that does not come back within
  `GRACE` s of that (native code that never returns to Python) ends the process with that
  line on stderr (exit 1), after the `GIVE_UP` hooks (the command's result folders are
  released): a hang is never unbounded.
- a stop signal (SIGINT, SIGTERM, SIGHUP) during such a call raises `FmuAbort` in it (a
  KeyboardInterrupt): the run stops there with the results so far, marked partial.

Calls of the package's own FMUs are not wrapped (the stepping stays as fast as it was).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from contextlib import suppress

from stretcher_fmi.errors import SimulationError

DEFAULT_TIMEOUT = 60.0   # s per FMI call of a user's FMU
GRACE = 10.0             # s after the interrupt before the process ends itself
FMI_ERROR = 3            # fmi2Error: the status of a call the watchdog or a signal stopped


class FmuHang(BaseException):
    """Raised into a user FMU's call that outlived the timeout (not an Exception, so user
    code catching ``Exception`` does not swallow it)."""


class FmuAbort(KeyboardInterrupt):
    """Raised into a user FMU's call by a stop signal."""


class Watchdog:
    """The user-FMU call under way in this process (`busy`) and the thread that bounds it."""

    def __init__(self, timeout: float = DEFAULT_TIMEOUT):
        self.timeout = float(timeout)
        self.busy = None      # (component, FMI function, time, monotonic start) or None
        self.fired = None     # the call the watchdog interrupted, until its caller reports it
        self.aborted = False  # a stop signal interrupted the call under way
        self._pid = None      # the process whose thread runs (a forked child starts its own)

    # -- the watched call ---------------------------------------------------------------
    def enter(self, component: str, call: str, t) -> None:
        if self._pid != os.getpid():
            self._start()
        self.fired = None
        self.busy = (component, call, t, time.monotonic())

    def leave(self) -> None:
        self.busy = None

    def outcome(self) -> None:
        """After a watched call: raise what interrupted it (a timeout, a stop signal)."""
        if self.fired is not None:
            component, call, t, _ = self.fired
            self.fired = None
            raise SimulationError(f"no answer within {self.timeout:g} s (fmu_timeout); the "
                                  f"FMU hangs or is far too slow", component=component,
                                  call=call, time=t, names=("fmu_timeout",))
        if self.aborted:
            self.aborted = False
            raise KeyboardInterrupt

    def interrupt_for_stop(self) -> None:
        """Called by a stop-signal handler (main thread): inside a user FMU's call, stop it."""
        if self.busy is not None:
            self.aborted = True
            raise FmuAbort

    # -- the thread ---------------------------------------------------------------------
    def _start(self) -> None:
        self._pid = os.getpid()
        self.busy = self.fired = None
        self.aborted = False
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGALRM, _on_alarm)
            self._main = threading.main_thread().ident
        else:  # no signal handler outside the main thread: only the last resort applies
            self._main = None
        threading.Thread(target=self._watch, name="fmu-watchdog", daemon=True).start()

    def _watch(self) -> None:
        pid = os.getpid()
        while os.getpid() == pid:
            time.sleep(max(0.05, min(1.0, self.timeout / 4)))
            busy = self.busy
            if busy is None or time.monotonic() - busy[3] <= self.timeout:
                continue
            self.fired = busy
            if self._main is not None and self.busy is busy:
                signal.pthread_kill(self._main, signal.SIGALRM)
            t0 = time.monotonic()
            while self.busy is busy and time.monotonic() - t0 < GRACE:
                time.sleep(0.05)
            if self.busy is busy:  # native code that never returns: end the process
                for hook in list(GIVE_UP):  # e.g. the command's result folders released
                    with suppress(Exception):  # the process ends anyway
                        hook()
                component, call, t, _ = busy
                at = f" t={t:g} s" if isinstance(t, (int, float)) else ""
                sys.stderr.write(f"stretcher-fmi: error: {component} {call}{at}: no answer "
                                 f"within {self.timeout:g} s (--fmu-timeout) and not "
                                 f"interruptible; stopped\n")
                sys.stderr.flush()
                os._exit(1)


def _on_alarm(signum, frame):
    if WATCHDOG.busy is not None and WATCHDOG.fired is WATCHDOG.busy:
        raise FmuHang


WATCHDOG = Watchdog()
GIVE_UP: list = []  # called (from the watchdog thread) before the process ends itself


def set_timeout(seconds: float | None) -> None:
    """The per-call bound of user FMUs in this process (and the children it forks)."""
    if seconds is not None:
        WATCHDOG.timeout = float(seconds)


class Watched:
    """An FMI function of a user's FMU, called under the watchdog. A call without a time
    argument (fmi2SetReal, fmi2GetReal) is at the time its `clock` (the FMU's fmi2DoStep)
    last reached."""

    __slots__ = ("fn", "component", "call", "clock", "t")

    def __init__(self, fn, component: str, call: str, clock=None):
        self.fn, self.component, self.call, self.clock, self.t = fn, component, call, clock, None

    def __call__(self, *args):
        wd = WATCHDOG
        if self.clock is None:  # fmi2DoStep(c, t, h, ...)
            t = args[1]
        else:
            t = self.clock.t
        wd.enter(self.component, self.call, t)
        try:
            status = self.fn(*args)
        except (FmuHang, FmuAbort):
            status = FMI_ERROR
        finally:
            wd.leave()
        wd.outcome()
        if self.clock is None:
            self.t = args[1] + args[2]
        return status


def watched_call(component: str, call: str, t, fn):
    """``fn()`` (an fmpy call of a user's FMU: instantiate, setup, initialisation, set a
    parameter) under the watchdog."""
    wd = WATCHDOG
    wd.enter(component, call, t)
    try:
        return fn()
    finally:  # a timeout or a stop signal replaces whatever fmpy raised for it
        wd.leave()
        wd.outcome()
