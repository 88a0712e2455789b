"""The same system in other tools' FMI masters beside ours: do they read it as we do?

`cross_check` runs an .ssp (an exported archive, or the scenario exported into a private
temporary folder) through our master with Jacobi and Gauss–Seidel, and through libcosim,
ecos and FMPy's SSP master, each in a child process, and gives the Wk-weighted r.m.s. of
floor, deck and pelvis vertical acceleration of each, with the difference to ours under
Jacobi (the others step Jacobi-like: docs/design.md §7).
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stretcher_fmi.comfort.evaluate import weighted_rms
from stretcher_fmi.errors import SimulationError

from ..cosim.interop import master_version, run_in_child
from ..cosim.scenario import Scenario, run

SIGNALS = {"floor": "Vehicle.floor_az", "deck": "Occupant.deck_az", "pelvis": "Occupant.pelvis_az"}
REFERENCE = "stretcher-fmi (jacobi)"
NO_EXCITATION = 1e-6  # m/s²: below it a_w,z is numerical noise (README: "n/a")


@dataclass
class MasterRow:
    """One master's figures: a_w,z per body (m/s²), their difference to the reference (%),
    or the reason it has none."""
    master: str
    aw: dict = field(default_factory=dict)
    diff_pct: dict = field(default_factory=dict)
    error: str | None = None
    wall_s: float | None = None


def _weighted(samples: dict, step: float) -> dict:
    return {body: float(weighted_rms(np.asarray(samples[label], float), 1.0 / step, "Wk"))
            for body, label in SIGNALS.items() if label in samples}


def _ours(ssp: Path, step: float, duration: float, algorithm: str) -> dict:
    result = run(Scenario(isolator=None, road=None, duration=duration, step=step,
                          algorithm=algorithm, system_file=str(ssp)))
    if result.partial:
        raise KeyboardInterrupt
    return {label: result.column(label) for label in SIGNALS.values() if label in result.columns}


def cross_check(ssp: Path, masters: list[str], step: float, duration: float, timeout: float,
                progress=None) -> list[MasterRow]:
    """Every master on the same system at the same step over the same drive.

    Parameters
    ----------
    ssp : Path
        The system archive.
    masters : list of str
        Other masters (orchestrator.cosim.interop.MASTERS), checked to be installed.
    step, duration : float
        Communication step and simulated time (s).
    timeout : float
        Seconds each other master may take.
    progress : callable, optional
        ``progress(name)`` as each master starts.

    Returns
    -------
    list of MasterRow
        Ours under Jacobi (the reference) and Gauss–Seidel first, then the others in order.
    """
    import time
    rows = []
    for algorithm in ("jacobi", "gauss-seidel"):
        name = f"stretcher-fmi ({algorithm})"
        if progress:
            progress(name)
        t0 = time.perf_counter()
        rows.append(MasterRow(name, _weighted(_ours(ssp, step, duration, algorithm), step),
                              wall_s=time.perf_counter() - t0))
    for name in masters:
        label = f"{name} {master_version(name)}".strip()
        if progress:
            progress(label)
        t0 = time.perf_counter()
        try:
            samples = run_in_child(name, ssp, step, duration, list(SIGNALS.values()), timeout)
            rows.append(MasterRow(label, _weighted(samples, step), wall_s=time.perf_counter() - t0))
        except SimulationError as exc:
            rows.append(MasterRow(label, error=str(exc)))
    ref = rows[0].aw
    for row in rows:  # a ratio to an excitation that is not there is not a number
        row.diff_pct = {b: (v / ref[b] - 1.0) * 100.0 if ref.get(b, 0.0) >= NO_EXCITATION else None
                        for b, v in row.aw.items()}
    return rows


class ExportedScenario:
    """The scenario exported as an .ssp into a private temporary folder (mode 0700),
    removed on exit: what `cross-check` runs when no --system is given."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.folder = None

    def __enter__(self) -> Path:
        from ..cosim.ssp_export import export
        self.folder = Path(tempfile.mkdtemp(prefix="sfmi_xcheck_"))
        return export(self.scenario, self.folder / "system.ssp")

    def __exit__(self, *exc):
        shutil.rmtree(self.folder, ignore_errors=True)
