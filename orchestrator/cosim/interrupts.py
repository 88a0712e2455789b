"""Stop signals during a run: Ctrl-C, SIGTERM and SIGHUP deferred to a step boundary.

Why defer Ctrl-C: the FMUs run Python code in this interpreter (pythonfmu), so a
KeyboardInterrupt raised at an arbitrary bytecode lands inside an FMU call most of the time;
pythonfmu turns it into fmi2Fatal and the run is lost. `deferred_interrupt()` replaces the
SIGINT handler with one that only records the request; `InterruptCheck` (an observer of
`master.Master.run`) raises KeyboardInterrupt at the next communication point, where every
FMU is between calls and the results recorded so far are consistent. A second Ctrl-C while
one is pending interrupts at once (the user insists).
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager, suppress

from .observers import Observer
from .watchdog import WATCHDOG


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


def die_with_parent(parent: int | None = None) -> None:
    """In a worker process: be killed (SIGKILL) when the parent dies, however it dies
    (Linux PR_SET_PDEATHSIG; elsewhere nothing), and end now if it already has.

    Parameters
    ----------
    parent : int, optional
        The parent's pid, to catch a parent that died before this call.
    """
    import ctypes
    import os
    with suppress(OSError, AttributeError):  # not Linux: no parent-death signal
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    if parent is not None and os.getppid() != parent:
        os._exit(1)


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
    finishes first). A second signal while one is pending stops at once, and so does the
    first during a call of a user's FMU (orchestrator.cosim.watchdog).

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
        # inside a call of a user's FMU (which may never return): stop that call now
        WATCHDOG.interrupt_for_stop()

    for sig, prev in previous.items():
        if prev not in (signal.SIG_IGN, None):
            signal.signal(sig, handler)
    try:
        yield guard
    finally:
        for sig, prev in previous.items():
            if prev not in (signal.SIG_IGN, None):
                signal.signal(sig, prev)
