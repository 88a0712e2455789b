"""A run's plots drawn beside the work, in a child process: it imports matplotlib while the
drive runs (half a second that otherwise follows the drive) and draws the figures while the
parent writes results.csv. One child draws both: a child per figure was measured slower on
two cores (its second import of matplotlib competes with the drive).

The child touches no file: it gives back each figure's PNG bytes and the parent writes them
where the user asked, atomically, as it writes everything else. It ignores Ctrl-C (the parent
decides what a signal stops) and dies with its parent (interrupts.die_with_parent). Whatever goes
wrong in it — it cannot start, dies, answers nothing within `ANSWER_S`, or a figure fails —
the parent draws that figure itself, so an error surfaces there as before.
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
from contextlib import suppress
from pathlib import Path

# s the parent waits for the figures before it draws them itself: both take about 0.6 s on
# an idle core, a few s on a loaded machine; past this the child is taken as stuck
ANSWER_S = 15.0
# a record larger than this (bytes) is drawn by the command itself: the child's copy would
# double its memory (observers.Recorder spills records this large to disk)
MAX_RECORD_BYTES = 64e6
KINDS = ("time_histories", "psd")


class Record:
    """What the run plots read of a RunResult (columns, data, summary), picklable."""

    def __init__(self, columns, data, summary):
        self.columns, self.data, self.summary = list(columns), data, dict(summary)

    def column(self, label: str):
        return self.data[:, self.columns.index(label)]


def figure_for(kind: str, record, clearance_mm):
    from . import plots
    if kind == "time_histories":
        return plots.time_histories_figure(record, clearance_mm)
    return plots.psd_figure(record)


class PlotWorker:
    """The child process, started before the drive (`start`), given the record after it
    (`submit`), its figures collected by `figures`; `close` ends it on every path."""

    def __init__(self, proc=None):
        self.proc = proc
        self._answer, self._sender, self._reader = None, None, None

    @classmethod
    def start(cls) -> "PlotWorker":
        """A worker, or one that draws nothing (`figures` gives {}) where no child starts."""
        import orchestrator
        import stretcher_fmi
        roots = [str(Path(m.__file__).resolve().parents[1]) for m in (orchestrator, stretcher_fmi)]
        # -I: neither the working folder nor PYTHON* variables decide what the child imports;
        # it imports the same packages as this process, from where this process found them
        code = (f"import sys; sys.path[:0] = {roots!r}; "
                f"from orchestrator.cli.plot_worker import serve; serve({os.getpid()})")
        try:
            proc = subprocess.Popen([sys.executable, "-I", "-c", code], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        except (OSError, subprocess.SubprocessError):
            proc = None
        return cls(proc)

    def submit(self, record: Record, clearance_mm) -> None:
        """Send the record (from a thread: the pipe takes it while the parent writes)."""
        if self.proc is None or record.data.nbytes > MAX_RECORD_BYTES:
            return
        payload = pickle.dumps((record, clearance_mm), protocol=pickle.HIGHEST_PROTOCOL)
        self._sender = threading.Thread(target=self._send, args=(payload,), daemon=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._sender.start()
        self._reader.start()

    def _send(self, payload: bytes) -> None:
        with suppress(OSError, ValueError):  # a child that died, or closed already
            self.proc.stdin.write(payload)
            self.proc.stdin.close()

    def _read(self) -> None:
        try:
            self._answer = pickle.load(self.proc.stdout)
        except Exception:  # a child that died or wrote garbage: the parent draws
            self._answer = None

    def figures(self, timeout: float = ANSWER_S) -> dict:
        """{kind: PNG bytes} of the figures the child drew; {} if it drew none in time."""
        if self._reader is None:
            return {}
        self._reader.join(timeout)
        answer = self._answer if not self._reader.is_alive() else None
        return {k: v for k, v in answer.items() if k in KINDS and isinstance(v, bytes)} \
            if isinstance(answer, dict) else {}

    def close(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for pipe in (self.proc.stdin, self.proc.stdout):
            with suppress(OSError):
                pipe.close()
        self.proc = None


def serve(parent: int) -> None:
    """The child of process `parent`: warm up, read one record from stdin, answer
    {kind: PNG bytes} on stdout."""
    from ..cosim.interrupts import die_with_parent
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)
    from ..files import figure_bytes
    from ..studies.figstyle import figure
    fig, ax = figure((1, 1))  # loads the fonts and the Agg canvas while the drive runs
    ax.set_title("warm")
    figure_bytes(fig, "png")
    try:
        record, clearance_mm = pickle.load(sys.stdin.buffer)
    except (EOFError, pickle.UnpicklingError):
        return
    answer = {}
    for kind in KINDS:
        with suppress(Exception):  # a figure left out: the parent draws it, and reports it
            answer[kind] = figure_bytes(figure_for(kind, record, clearance_mm), "png")
    pickle.dump(answer, sys.stdout.buffer, protocol=pickle.HIGHEST_PROTOCOL)
    sys.stdout.buffer.flush()
