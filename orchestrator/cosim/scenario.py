"""A scenario (road, speed, isolator, step, overrides): its settings checked, prepared (its
system and parameters configured, the step chosen and judged), run through the FMU chain,
and the comfort summary of the result."""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stretcher_fmi.errors import InputError, SimulationError

from .chain import (RECORDED, SWITCHING, check_at_rest, check_instances, comfort_figures,
                    coupling_summary, driven_speed, extra_isolator_outputs, wiring_warnings)
from .checks import Physics
from .configuration import (clear_notes, configure, flush_notes, load_system, user_fmu_paths,
                            warn_once)
from .contract import variant_label
from .experiment import DEFAULT_STEP  # re-exported: the CLI's default
from .interrupts import deferred_interrupt


@dataclass
class Scenario:
    """What to run. With `system_file`, a None isolator, road, speed, duration or step is
    the one the system stores (its Isolator, its Road's .ssv, its DefaultExperiment and step);
    `load_system` fills them in and says in one line where a given value replaces a stored
    one."""
    isolator: str | None = "WireRope"   # None with system_file: the system's own
    road: str | None = "gravel"         # None with system_file: the Road's stored settings
    speed_kmh: float | None = None        # None: the road preset's (or the system's) speed
    duration: float | None = 60.0
    step: float | str | None = DEFAULT_STEP  # "auto": chosen by prepare() (step_choice)
    algorithm: str = "gauss-seidel"
    overrides: dict = field(default_factory=dict)   # "Instance.param" -> value
    system_file: str | None = None
    record_interval: float | None = None   # None: every step
    stored_road_label: str | None = None     # the stored road's name (road_label), once read
    isolator_flag: str | None = "--isolator"  # how the user named the isolator (None: a sweep)
    vehicle: str = "Vehicle"
    step_reason: str | None = None  # why the step is the one `--step auto` chose
    # a switching isolator's coupling estimate by step halving (its first span run again at
    # half the step: +100 % wall time on a 10 s drive, +33 % on 60 s); False: the linear
    # chain's, marked a lower bound
    coupling_halving: bool = True
    fmi: int = 2  # the FMI version of the built-in FMUs (a user's FMU keeps its own)

    def check(self) -> None:
        """Check the run settings before any work.

        Raises
        ------
        InputError
            Naming the parameter: duration or step not positive, speed_kmh outside [1, 250],
            more than 5e7 steps, duration shorter than one step or not a whole number of
            steps, a record interval shorter than the step.
        """
        from .step_choice import AUTO
        for name, value in (("duration", self.duration), ("step", self.step)):
            if name == "step" and value == AUTO:
                continue  # chosen once the chain is known, and checked again then
            if value is None and self.system_file:
                continue  # the system's own, checked when it is read
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number of seconds, got {value}", names=(name,))
        if self.speed_kmh is not None and not (math.isfinite(self.speed_kmh) and 1 <= self.speed_kmh <= 250):
            raise InputError(f"speed_kmh must be in [1, 250] km/h, got {self.speed_kmh:g}",
                             names=("speed_kmh",))
        if self.duration is None or self.step is None or self.step == AUTO:
            return
        if self.duration / self.step > 5e7:
            raise InputError(f"duration {self.duration:g} s at step {self.step:g} s is more "
                             f"than 5e7 steps", names=("duration", "step"))
        if self.duration < self.step:
            raise InputError(f"duration {self.duration:g} s is shorter than one step {self.step:g} s",
                             names=("duration", "step"))
        n = self.duration / self.step
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            # time is start + k·h with integer k: a fraction of a step cannot be run
            lo, hi = math.floor(n) * self.step, math.ceil(n) * self.step
            raise InputError(f"duration {self.duration:g} s is not a whole number of {self.step:g} s "
                             f"steps ({n:.2f}); use {lo:.6g} or {hi:.6g} s, or a step that divides it",
                             names=("duration", "step"))
        if self.record_interval is not None and self.record_interval < self.step:
            raise InputError("record interval must not be shorter than the step")


def road_name(scenario: Scenario) -> str | None:
    """The road's name for tables and summaries: as given, or what the system stores."""
    if scenario.road is None:
        return scenario.stored_road_label or "the system's road"
    return scenario.road


@dataclass
class RunResult:
    scenario: Scenario
    columns: list[str]
    data: np.ndarray
    wall_time: float
    summary: dict
    partial: bool = False
    params: dict | None = None   # the parameters the run set (None: derive from the scenario)
    failure: SimulationError | None = None  # what stopped a run kept with `keep_failed`

    def column(self, label: str) -> np.ndarray:
        """Parameters
        ----------
        label : str
            "Instance.variable" or "time".

        Returns
        -------
        numpy.ndarray
            That column of `data`.
        """
        return self.data[:, self.columns.index(label)]


@dataclass(frozen=True)
class Prepared:
    """A scenario that passed every check, with what the checks derived: its system, the
    parameters per instance, the warnings of its design and the physics set up from them
    (checks.Physics), so that a run neither checks nor builds the physics again. Unpacks as
    ``system, params``."""
    scenario: Scenario
    system: System
    params: dict
    warnings: tuple = ()
    physics: Physics | None = None

    def __iter__(self):
        return iter((self.system, self.params))


def prepare(scenario: Scenario, check_step: bool = True) -> Prepared:
    """Check the scenario and derive every parameter: all input errors surface here, the
    coupling step refused where the chain's model says it cannot be stable.

    Parameters
    ----------
    scenario : Scenario
    check_step : bool
        Judge the step by the chain's model (coupling_check.check_step); False for a caller
        that only wants the parameters, e.g. to choose a step.

    Returns
    -------
    Prepared
        The system and its parameters per instance (``system, params = prepare(...)``), and
        the design warnings the run shows.
    """
    from .coupling_check import check_step as check_coupling_step
    scenario.check()
    clear_notes()  # those of a scenario that failed its checks are void
    system = load_system(scenario)
    check_instances(system)
    params, physics = configure(system, scenario)  # each value checked, the physics set up, once
    notes = physics.warnings
    from .step_choice import AUTO
    if scenario.step == AUTO:
        from .step_choice import choose_step
        scenario.step, scenario.step_reason = choose_step(system, params, scenario.duration,
                                                          scenario.algorithm, physics)
        scenario.check()
    from .step_choice import MAX_STEP
    interval = scenario.record_interval or scenario.step
    if interval > MAX_STEP * (1 + 1e-9):
        notes = list(notes) + [
            f"the record is sampled every {interval:g} s ({1 / interval:.0f} Hz): the "
            f"weightings reach 100 Hz (ISO 2631-1), which needs {1 / MAX_STEP:.0f} Hz; "
            f"a_w misses what lies above {0.5 / interval:.0f} Hz"]
    if check_step:
        check_coupling_step(system, params, scenario.step, scenario.algorithm, physics)
    flush_notes()
    return Prepared(scenario, system, params, tuple(wiring_warnings(system) + notes), physics)


def run(scenario: Scenario, fmu_paths: dict | None = None, progress=None, master=None,
        observers=(), prepared: Prepared | None = None, keep_failed: bool = False) -> RunResult:
    """Run one scenario through the FMUs. A given `master` is reset and reused; extra
    `observers` sample after the built-in ones. With `keep_failed`, a component that fails
    during the drive (an error status, a call past ``--fmu-timeout``) ends it as a signal
    does: the result holds the samples so far, is marked partial and carries the error in
    `failure` for the caller to report after it has kept them; otherwise the error is raised.

    Ctrl-C is deferred to the next communication point (orchestrator.cosim.interrupts): the result
    then holds the samples so far and is marked partial (a Ctrl-C while the FMUs load
    stops after the first step).

    Parameters
    ----------
    scenario : Scenario
    fmu_paths : dict of str to Path, optional
        The FMUs by source name; built (or taken from the cache) if not given.
    progress : callable, optional
        ``progress(k, n_steps)``.
    master : Master, optional
        A master of the same system to reuse.
    observers : sequence of Observer
    prepared : Prepared, optional
        What `prepare` returned for this scenario (checked and derived already); prepared
        here if not given.

    Returns
    -------
    RunResult
        The recorded signals and their comfort summary (`summarize`).
    """
    if prepared is not None and prepared.scenario is not scenario:
        raise ValueError("run: prepared is another scenario's")
    with deferred_interrupt() as interrupt:
        return _run(scenario, fmu_paths, progress, master, list(observers), interrupt, prepared,
                    keep_failed)


def _run(scenario, fmu_paths, progress, master, observers, interrupt, prepared,
         keep_failed=False) -> RunResult:
    from .coupling_check import RoadSamples
    from .fmu_cache import ensure_fmus
    from .master import Master
    from .observers import DivergenceGuard, Recorder

    if prepared is None:
        prepared = prepare(scenario)
    system, params = prepared
    notes = list(prepared.warnings)
    warn_once(notes)
    t_wall = time.perf_counter()
    if fmu_paths is None:
        fmu_paths = {}
        if scenario.system_file:
            from .ssp_archive import load_ssp_with_fmus
            fmu_paths.update(load_ssp_with_fmus(Path(scenario.system_file))[1])
        fmu_paths.update(user_fmu_paths(scenario))
        ours = sorted({el.source for el in system.elements.values()} - set(fmu_paths))
        fmu_paths.update(ensure_fmus(names=ours, fmi=scenario.fmi) if ours else {})
    else:
        fmu_paths = {**fmu_paths, **user_fmu_paths(scenario)}
    own = master is None
    if own:
        master = Master(system, fmu_paths, scenario.algorithm)
    try:
        signals = [s for s in RECORDED if s.split(".")[0] in system.elements
                   and s.split(".", 1)[1] in master.by_name[s.split(".")[0]].variables]
        signals += extra_isolator_outputs(master.by_name.get("Isolator"))
        for s in signals:
            master.request(s)
        with warnings.catch_warnings():  # the same design warnings again from in-process FMUs
            # (an FMU's physics is its own package sfmi_<id>_<hash>, fmu_build.bundle_name)
            warnings.filterwarnings("ignore", category=RuntimeWarning,
                                    module=r"(stretcher_fmi|sfmi_\w+)\b")
            master.initialize(system.start_time, system.start_time + scenario.duration, scenario.step, params)
        rest = check_at_rest(master, params, scenario)
        warn_once(rest)
        notes = notes + rest
        recorder = Recorder(signals, scenario.record_interval)
        road = RoadSamples()
        partial, failure = False, None
        try:
            master.run([recorder, DivergenceGuard(), road, interrupt] + observers, progress=progress)
        except KeyboardInterrupt:
            partial = True
        except SimulationError as exc:
            if not keep_failed or not len(recorder.data()):
                raise
            partial, failure = True, exc
        wall = time.perf_counter() - t_wall
        data = recorder.data()
        if failure is not None:  # keep the samples before the first non-finite one
            bad = np.flatnonzero(~np.isfinite(data).all(axis=1))
            data = data[:bad[0]] if len(bad) else data
            if len(data) < 2:
                raise failure
        result = RunResult(scenario, recorder.columns, data, wall, {}, partial, params, failure)
        result.summary = summarize(result)
        if _HALVING or failure is not None:
            # the half-step span of a run's estimate: its a_w are all it gives; a drive that
            # failed: an estimate of its coupling error (and its warning) would judge the failure
            result.summary["warnings"] = notes
            return result
        halving = None
        if system.elements["Isolator"].source in SWITCHING and not partial and \
                scenario.algorithm == "gauss-seidel" and scenario.coupling_halving:
            halving = _halved_step(scenario, fmu_paths, result)
        coupling = coupling_summary(system, params, scenario, road,
                                    result.summary.get("limiter_contacts", 0), halving,
                                    result.summary, prepared.physics)
        warning = coupling.pop("coupling_warning", None)
        result.summary.update(coupling)
        if warning:
            warn_once([warning])
            notes = notes + [warning]
        result.summary["warnings"] = notes
        return result
    finally:
        if own:
            master.free()


_HALVING: list = []  # non-empty while the half-step run of a switching isolator runs
_HALF_OUTPUTS = {"deck": "Occupant.deck_az", "pelvis": "Occupant.pelvis_az",
                 "floor": "Vehicle.floor_az"}


def _halved_step(scenario: Scenario, fmu_paths, result) -> dict | None:
    """The coupling error of a switching isolator's run by step halving: its first
    coupling_check.HALVING_SPAN s run again at half the step, the a_w,z of deck, pelvis and
    floor over that span compared (coupling_check.halved_step_errors)."""
    from dataclasses import replace

    from stretcher_fmi.comfort.evaluate import weighted_rms

    from .coupling_check import HALVING_SPAN, halved_step_errors
    span = min(scenario.duration, HALVING_SPAN)
    _HALVING.append(True)
    try:
        fine = run(replace(scenario, step=scenario.step / 2.0, duration=span),
                   fmu_paths=fmu_paths)
    finally:
        _HALVING.pop()
    if fine.partial or len(fine.data) < 64:  # interrupted: no estimate (a lower bound)
        return None

    def spans(res):
        t = res.data[:, 0]
        keep = t <= span + 1e-9 * span
        fs = 1.0 / (t[1] - t[0])
        return {k: float(weighted_rms(res.column(lab)[keep], fs, "Wk"))
                for k, lab in _HALF_OUTPUTS.items()}
    return {"span_s": span, "errors": halved_step_errors(spans(result), spans(fine)),
            "wall_s": fine.wall_time}


def summarize(result: RunResult) -> dict:
    """The summary of a run: what ran (isolator, road, speed, duration, step, algorithm), the
    chain's comfort figures (`chain.comfort_figures`), the wall time, the real-time factor
    and whether the run is partial.

    Parameters
    ----------
    result : RunResult

    Returns
    -------
    dict
    """
    sc = result.scenario
    t = result.data[:, 0]
    cols = result.columns

    def col(label):
        return result.data[:, cols.index(label)] if label in cols else None

    duration = float(t[-1] - t[0]) if len(t) else 0.0
    return {
        "isolator": variant_label(sc.isolator) if sc.isolator else sc.isolator,
        "road": road_name(sc),
        "speed_kmh": driven_speed(result.params if result.params is not None else prepare(sc).params),
        "duration_s": duration, "step_s": sc.step, "algorithm": sc.algorithm,
        "step_choice": sc.step_reason,
        "system": str(Path(sc.system_file).resolve()) if sc.system_file else None,
        **comfort_figures(t, col),
        "wall_time_s": result.wall_time,
        "realtime_factor": duration / result.wall_time if result.wall_time > 0 else float("nan"),
        "partial": result.partial,
    }
