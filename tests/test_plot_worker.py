"""The run's plot worker (orchestrator.cli.plot_worker) on its own: the figures it draws in its
child are the bytes the command draws itself, and a record too large to copy stays with the
command."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cli.plot_worker import KINDS, MAX_RECORD_BYTES, PlotWorker, Record, figure_for
from orchestrator.files import figure_bytes


@pytest.fixture(scope="module")
def record(fmu_paths):
    from orchestrator.cosim.scenario import Scenario, run
    result = run(Scenario(duration=2.0), fmu_paths=fmu_paths)
    return Record(result.columns, result.data, result.summary)


def test_the_child_draws_the_bytes_the_command_would(record):
    worker = PlotWorker.start()
    try:
        assert worker.proc is not None
        worker.submit(record, 20.0)
        drawn = worker.figures(timeout=120.0)
    finally:
        worker.close()
    assert sorted(drawn) == sorted(KINDS)
    for kind in KINDS:
        here = figure_bytes(figure_for(kind, record, 20.0), "png")
        assert drawn[kind] == here, kind
        assert here[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_record_too_large_to_copy_is_not_sent(record):
    n = int(MAX_RECORD_BYTES // (8 * len(record.columns))) + 1
    big = Record(record.columns, np.zeros((n, len(record.columns))), record.summary)
    assert big.data.nbytes > MAX_RECORD_BYTES
    worker = PlotWorker.start()
    try:
        worker.submit(big, None)
        assert worker.figures(timeout=1.0) == {}  # nothing sent: the command draws it
        assert worker.proc.poll() is None  # the child still waits for a record
    finally:
        proc = worker.proc
        worker.close()
    assert proc.poll() is not None  # closed: the child is gone


def test_a_worker_that_never_started_draws_nothing():
    worker = PlotWorker()
    worker.submit(Record(["time"], np.zeros((40, 1)), {}), None)
    assert worker.figures(timeout=0.1) == {}
    worker.close()
