"""Observers of a master run (recording, divergence guard), re-exported by
orchestrator.cosim.master: ``Master.run`` calls ``start`` once, ``sample(k, t, master)`` after
every communication step (k steps done, t = start + k·h) and ``finish`` at the end. They read
the master's output vector ``master.Y`` (every instance's out_buf is a view of it) through
``master.y_offset`` and each instance's ``out_index``.
"""
from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass

import numpy as np

from stretcher_fmi.errors import DivergenceError


# ---- observers ----------------------------------------------------------------------------
class Observer:
    """Base observer: every hook does nothing unless overridden. One that changes the
    master's Y between steps sets ``writes_outputs`` (the algorithm then re-reads it)."""

    writes_outputs = False

    def start(self, master: "Master") -> None:
        """Once, after initialisation, before the first step.

        Parameters
        ----------
        master : Master
            The running master (its Y holds every connected output).
        """

    def sample(self, k: int, t: float, master: "Master") -> None:
        """After step k (t = start + k·h).

        Parameters
        ----------
        k : int
            Step index (1 for the first step).
        t : float
            Time after step k (s).
        master : Master
        """

    def finish(self, master: "Master") -> None:
        """Once, after the last step.

        Parameters
        ----------
        master : Master
            The running master (its Y holds every connected output).
        """


_POSITION = re.compile(r"^((mount|top|base)\d+_[xyz]|defl\d+_[xyz]|wheel_\w+_z|body_z|deck_z)$")


class DivergenceGuard(Observer):
    """Stops a run whose signals go non-finite or run away, naming the signal.

    Every `every` steps it checks all of the master's Y at once (three numpy calls on
    preallocated buffers); only a failing check looks for the signal to name."""

    def __init__(self, every: int = 10, position_limit: float = 2.0, value_limit: float = 1e7):
        """Parameters
        ----------
        every : int
            Check every `every` steps.
        position_limit : float
            Bound on the magnitude of position-like outputs (m): mount, top, base, deflection,
            wheel, body and deck positions.
        value_limit : float
            Bound on the magnitude of every other output.
        """
        self.every, self.position_limit, self.value_limit = every, position_limit, value_limit

    def start(self, master):
        """Per-output bounds and buffers for the master's Y.

        Parameters
        ----------
        master : Master
            The running master (its Y holds every connected output).
        """
        lim = np.full(master.Y.shape, self.value_limit)
        self._names = [""] * len(master.Y)
        for inst in master.instances:
            off = master.y_offset[inst.name]
            for k, n in enumerate(inst.out_names):
                self._names[off + k] = (inst, n)
                if _POSITION.search(n):
                    lim[off + k] = self.position_limit
        self._lim = lim
        self._abs = np.empty_like(lim)
        self._ok = np.empty(lim.shape, dtype=bool)
        # with a user's FMU in the chain every step is checked: its first non-finite output
        # is caught in the step it appears, before it spreads to the components it feeds
        self._every = 1 if any(getattr(i, "watched", False) for i in master.instances) \
            else self.every

    def sample(self, k, t, master):
        """Check every output against its bound, every `every` steps.

        Parameters
        ----------
        k : int
            Step index (1 for the first step).
        t : float
            Time after step k (s).
        master : Master

        Raises
        ------
        DivergenceError
            Naming the first signal that is non-finite or beyond its bound.
        """
        if k % self._every:
            return
        Y = master.Y
        np.abs(Y, out=self._abs)
        np.less_equal(self._abs, self._lim, out=self._ok)  # False for NaN as well
        if not self._ok.all():
            origin = self._origin(master)
            if origin is not None:
                inst, name = origin
                raise DivergenceError(
                    f"{name} is non-finite while every input of {inst.name} is finite: the "
                    f"fault is in {inst.name} ({inst.path.name}), not in the coupling step",
                    component=inst.name, call="fmi2GetReal", time=t)
            bad = int(np.argmin(self._ok))
            inst, name = self._names[bad]
            value = Y[bad]
            what = "non-finite" if not math.isfinite(value) else f"runaway ({value:.3g})"
            raise DivergenceError(
                f"{name} is {what}; step {master.h:g} s may be too large for stability, try "
                f"a smaller step", component=inst.name, call="fmi2DoStep", time=t, names=("step",))

    def _origin(self, master):
        """(instance, output) of a non-finite output whose instance had only finite inputs:
        where a NaN or inf came from (None: it came from no single component's inputs)."""
        Y = master.Y
        for inst in master.instances:
            off = master.y_offset[inst.name]
            block = Y[off:off + len(inst.out_names)]
            finite = np.isfinite(block)
            if finite.all() or not np.isfinite(inst.in_buf).all():
                continue
            return inst, inst.out_names[int(np.argmin(finite))]
        return None


@dataclass
class Signal:
    instance: str
    variable: str

    @property
    def label(self) -> str:
        """Returns
        -------
        str
            "instance.variable".
        """
        return f"{self.instance}.{self.variable}"


class Recorder(Observer):
    """Records signals every `every` steps into preallocated numpy rows (no per-sample
    Python objects): one ``Y.take`` per sample into a chunk of rows.

    Long recordings stream to disk: with ``spill`` True, or "auto" (default) and a recording
    larger than ``spill_bytes``, every full chunk goes into a column-major np.memmap in a
    temporary file (unlinked at once; the mapping lives as long as the data), and ``data()``
    returns a read-only (n, columns) view of it, whose columns are contiguous on disk, so a
    comfort evaluation reading one column pages in only that column.
    """

    def __init__(self, signals: list[str], interval: float | None = None, chunk: int = 8192,
                 spill: bool | str = "auto", spill_bytes: float = 64e6, spill_dir=None):
        """Parameters
        ----------
        signals : list of str
            "Instance.variable" labels, requested from the master before its initialisation.
        interval : float, optional
            Sampling interval (s), a multiple of the step; None: every step.
        chunk : int
            Rows per preallocated block.
        spill : bool or "auto"
            Stream full chunks to a temporary file (True), never (False), or when the recording
            would exceed `spill_bytes` ("auto").
        spill_bytes : float
            Size (bytes) above which "auto" spills.
        spill_dir : str or Path, optional
            Folder of the temporary file (default: the system's).
        """
        self.signals = [Signal(*s.split(".", 1)) for s in signals]
        self.interval = interval
        self.chunk = chunk
        self.spill, self.spill_bytes, self.spill_dir = spill, spill_bytes, spill_dir

    def start(self, master):
        """Allocate the rows and record the initial point (k = 0).

        Parameters
        ----------
        master : Master
            The running master (its Y holds every connected output).
        """
        h = master.h
        self.every = max(1, int(round((self.interval or h) / h)))
        self._idx = np.array([master.y_offset[s.instance] + master.by_name[s.instance].out_index[s.variable]
                              for s in self.signals], dtype=np.intp)
        self._take = master.Y.take
        n_steps = int(round((master.stop_time - master.start_time) / h))
        self._capacity = n_steps // self.every + 1
        ncol = len(self.signals) + 1
        spill = self.spill is True or (self.spill == "auto" and
                                       self._capacity * ncol * 8 > self.spill_bytes)
        self._disk = self._open_disk(ncol) if spill else None
        rows = self.chunk if spill else self._capacity
        self._store = None if spill else np.empty((rows, ncol))
        self._cur = np.empty((rows, ncol)) if spill else self._store
        self._vals = self._cur[:, 1:]
        self._n = 0      # rows in the current chunk
        self._done = 0   # rows already on disk
        self.sample(0, master.start_time, master, force=True)

    def _open_disk(self, ncol):
        fd, name = tempfile.mkstemp(prefix="sfmi_rec_", suffix=".f64", dir=self.spill_dir)
        os.close(fd)
        try:
            mm = np.memmap(name, dtype=np.float64, mode="w+", shape=(ncol, self._capacity))
        finally:
            os.unlink(name)  # the mapping keeps the data; nothing is left behind on disk
        return mm

    def sample(self, k, t, master, force=False):
        """Record one row every `every` steps.

        Parameters
        ----------
        k : int
            Step index (1 for the first step).
        t : float
            Time after step k (s).
        master : Master
        force : bool
            Record this step even if it is not a sampling step.
        """
        if k % self.every and not force:
            return
        n = self._n
        if n == len(self._cur):  # only when spilling (in memory the store has every row)
            self._flush()
            n = 0
        self._cur[n, 0] = t
        self._take(self._idx, out=self._vals[n])
        self._n = n + 1

    def _flush(self):
        a = self._done
        self._disk[:, a:a + self._n] = self._cur[:self._n].T
        self._done += self._n
        self._n = 0

    def finish(self, master):
        """Write the last chunk (when spilling).

        Parameters
        ----------
        master : Master
            The running master (its Y holds every connected output).
        """
        if self._disk is not None and self._n:
            self._flush()
            self._disk.flush()

    def data(self) -> np.ndarray:
        """Returns
        -------
        numpy.ndarray
            (samples, 1 + signals): time, then each signal; a read-only view of the disk
            copy when spilled.
        """
        ncol = len(self.signals) + 1
        if not hasattr(self, "_cur"):
            return np.empty((0, ncol))
        if self._disk is None:
            return self._store[:self._n]
        if self._n:  # an interrupted run: the rows still in memory
            self._flush()
        view = self._disk[:, :self._done].T
        view.flags.writeable = False
        return view

    @property
    def columns(self) -> list[str]:
        """Returns
        -------
        list of str
            "time", then the signal labels (the columns of `data`).
        """
        return ["time"] + [s.label for s in self.signals]
