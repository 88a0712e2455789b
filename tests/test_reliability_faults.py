"""Faults during a run: a failing candidate of a sweep is recorded with its reason and the
others equal individual runs; several failures in one process do not crash it; Ctrl-C keeps
the results so far (marked partial, exit code 130); result files are written atomically.

Faults injected: a step the chain's model refuses (a 1e8 N/m isolator), a Fatal fmi2SetReal (a fixed parameter
set while running: pythonfmu's exception path), a NaN fed into an FMU (fmi2Discard), an exception in the master loop, a native crash of a worker, a hang,
KeyboardInterrupt at a communication point, SIGINT to `run` and to `compare`.
"""
import ctypes
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli.cmd_compare import NOT_RUN, sweep
from orchestrator.cosim.observers import Observer
from orchestrator.cosim.scenario import DEFAULT_STEP, Scenario, run
from stretcher_fmi.errors import SimulationError
from support.faults import Inject, RaiseAt, SetFixed  # tests/ is on sys.path

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')

ROOT = Path(__file__).resolve().parents[1]
VOLATILE = {"wall_time_s", "realtime_factor", "coupling_estimate_s"}

# within its range, but ω·h ≈ 2 at h = 1 ms (115 kg, rigid patient): the step is refused
STIFF = {"Isolator.kz": "1e8", "Occupant.patient_model": "0"}


def same_result(a, b):
    assert a.columns == b.columns
    np.testing.assert_array_equal(a.data, b.data)
    assert {k: v for k, v in a.summary.items() if k not in VOLATILE} == \
        {k: v for k, v in b.summary.items() if k not in VOLATILE}


def good_cases(duration=1.0):
    return {"damped": Scenario(isolator="Damped", duration=duration),
            "twostage-90kg": Scenario(isolator="TwoStage", duration=duration,
                                      overrides={"Occupant.patient_mass": "90"})}


@pytest.fixture(scope="module")
def individual(fmu_paths):
    return {k: run(sc, fmu_paths=fmu_paths) for k, sc in good_cases().items()}


class Crash(Observer):
    """A native crash of the process running the candidate (as a pythonfmu heap fault)."""

    def sample(self, k, t, master):
        if t >= 0.1:
            ctypes.string_at(0)


class Hang(Observer):
    def sample(self, k, t, master):
        if t >= 0.1:
            time.sleep(600)


@pytest.mark.parametrize("jobs", [1, 2])
def test_sweep_with_a_refused_candidate_finishes_the_others(jobs, individual):
    """A candidate whose step the chain's model shows cannot be stable (a 1e8 N/m mount) is
    refused before it runs, with the reason; the others run as they would alone."""
    cases = dict(good_cases())
    cases["stiff"] = Scenario(isolator="WireRope", duration=1.0, overrides=STIFF)
    cases = {k: cases[k] for k in ("damped", "stiff", "twostage-90kg")}
    res = sweep(cases, jobs=jobs)
    assert list(res) == list(cases)
    reason = res["stiff"]
    assert isinstance(reason, str)
    for word in ("cannot be stable", "--step", "WireRope", "s is stable"):
        assert word in reason, reason
    for k in ("damped", "twostage-90kg"):
        same_result(res[k], individual[k])


def test_every_kind_of_failure_is_recorded_and_contained(individual):
    """isolate (default): one process per candidate, so even a native crash or a hang costs
    only that candidate."""
    cases = {"hang": Scenario(isolator="Damped", duration=1.0)}  # first: waits in parallel
    cases.update(good_cases())
    cases.update({"fatal-1": Scenario(isolator="Damped", duration=1.0),
                  "fatal-2": Scenario(isolator="Damped", duration=1.0),
                  "nan": Scenario(isolator="Damped", duration=1.0),
                  "bug": Scenario(isolator="Damped", duration=1.0),
                  "crash": Scenario(isolator="Damped", duration=1.0),
                  "bad-input": Scenario(isolator="Damped", duration=1.0,
                                        overrides={"Occupant.patient_mass": "-1"})})
    observers = {"fatal-1": [SetFixed("Isolator.kz", 0.2, 5000.0)],
                 "fatal-2": [SetFixed("Occupant.patient_mass", 0.3, 90.0)],
                 "nan": [Inject("Isolator.force1_z", 0.5)],
                 "bug": [RaiseAt(0.25, ZeroDivisionError("injected"))],
                 "crash": [Crash()], "hang": [Hang()]}
    t0 = time.monotonic()
    res = sweep(cases, jobs=2, observers=observers, timeout=12)
    assert time.monotonic() - t0 < 120
    assert res["fatal-1"].startswith("Isolator fmi2SetReal t=0.2 s Fatal: "), res["fatal-1"]
    assert "parameter 'kz' is fixed after initialisation" in res["fatal-1"]
    assert res["fatal-2"].startswith("Occupant fmi2SetReal t=0.3 s Fatal"), res["fatal-2"]
    # the NaN force reaches the Vehicle and the Occupant in the next step
    assert res["nan"].startswith("Vehicle fmi2DoStep t=0.5 s Discard"), res["nan"]
    assert res["bug"] == "internal error: ZeroDivisionError: injected"
    assert res["crash"] == "worker process died (signal SIGSEGV) while running this candidate"
    assert res["hang"] == "timed out after 12 s"
    assert "patient_mass" in res["bad-input"] and "outside its range" in res["bad-input"]
    for k in ("damped", "twostage-90kg"):
        same_result(res[k], individual[k])


CHILD = textwrap.dedent("""
    import json, os, sys
    sys.path.insert(0, "tests")
    from orchestrator.cli.cmd_compare import sweep
    from orchestrator.cosim.scenario import Scenario
    from support.faults import Inject, SetFixed
    kind = sys.argv[1]
    bad = {"diverge": lambda: (Scenario(isolator="WireRope", duration=0.5, overrides={"Isolator.kz": "1e8", "Occupant.patient_model": "0"}), []),
           "nan": lambda: (Scenario(isolator="Damped", duration=0.5), [Inject("Isolator.force1_z", 0.2)]),
           "fatal": lambda: (Scenario(isolator="Damped", duration=0.5), [SetFixed("Isolator.kz", 0.1, 1.0)])}
    cases, obs = {}, {}
    for i in range(4):
        for name in kind.split(","):
            cases[f"{name}{i}"], obs[f"{name}{i}"] = bad[name]()
    cases["ok"] = Scenario(isolator="Damped", duration=0.5)
    res = sweep(cases, jobs=1, isolate=False, observers=obs)
    print(json.dumps({k: v if isinstance(v, str) else float(v.data[-1, 0]) for k, v in res.items()}),
          flush=True)
    os._exit(0)
""")


def in_process_sweep(kind):
    p = subprocess.run([sys.executable, "-c", CHILD, kind], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert p.returncode == 0, f"the process died ({p.returncode}): {p.stderr[-1500:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_several_failures_in_one_process_do_not_crash_it(fmu_paths):
    """jobs=1 in this process (isolate=False): four refused candidates (steps that cannot be
    stable) and four failed steps (fmi2Discard) in a row, then a good run."""
    res = in_process_sweep("diverge,nan")
    assert all("cannot be stable" in res[f"diverge{i}"] for i in range(4)), res
    assert all("fmi2DoStep t=0.2 s Discard" in res[f"nan{i}"] for i in range(4)), res
    assert res["ok"] == pytest.approx(0.5)


def test_repeated_fatal_calls_in_one_process_do_not_crash_it(fmu_paths):
    """Four Fatal fmi2SetReal in one process: pythonfmu 0.7 releases the slave once on an
    exception and again in fmi2FreeInstance; fmu_glue must keep it alive (its _fail)."""
    res = in_process_sweep("fatal")
    assert all(res[f"fatal{i}"].startswith("Isolator fmi2SetReal t=0.1 s Fatal") for i in range(4)), res
    assert res["ok"] == pytest.approx(0.5)


def test_the_failing_fmu_own_message_reaches_the_error(fmu_paths):
    """fmpy's logger proxy keeps one global Python logger (the last registered): a message
    of the Vehicle must still be reported as the Vehicle's (Jacobi feeds the NaN straight
    into the isolator's base input). Rigid patient: with the segment patient the deck pitches
    alone on the dampers (783 1/s), too fast for Jacobi at 1 ms (docs/design.md §7)."""
    sc = Scenario(isolator="Damped", duration=1.0, algorithm="jacobi",
                  overrides={"Occupant.patient_model": 0})
    with pytest.raises(SimulationError) as info:
        run(sc, fmu_paths=fmu_paths, observers=[Inject("Vehicle.mount1_z", 0.3)])
    msg = str(info.value)
    assert msg.startswith("Isolator fmi2DoStep t=0.3 s Discard"), msg
    assert "non-finite output" in msg, msg


# ---- interrupts ---------------------------------------------------------------------------------
def test_keyboard_interrupt_at_a_step_keeps_the_samples_so_far(fmu_paths):
    full = run(Scenario(isolator="Damped", duration=1.0), fmu_paths=fmu_paths)
    part = run(Scenario(isolator="Damped", duration=1.0), fmu_paths=fmu_paths,
               observers=[RaiseAt(0.4)])
    assert part.partial and part.summary["partial"] and not full.partial
    n = len(part.data)
    assert part.data[-1, 0] == pytest.approx(0.4) and n == round(0.4 / DEFAULT_STEP) + 1
    np.testing.assert_array_equal(part.data, full.data[:n])
    assert part.summary["duration_s"] == pytest.approx(0.4)


def test_sweep_interrupted_keeps_finished_and_partial_candidates(fmu_paths):
    cases = {"a": Scenario(isolator="Damped", duration=0.5),
             "b": Scenario(isolator="Damped", duration=0.5),
             "c": Scenario(isolator="Damped", duration=0.5)}
    res = sweep(cases, isolate=False, observers={"b": [RaiseAt(0.2)]})
    assert not res["a"].partial and res["b"].partial and res["c"] == NOT_RUN


def _fmus_loaded(pid) -> bool:
    """True once the process or one of its children has loaded the last FMU of the chain
    (the Occupant's binary is mapped)."""
    try:
        if "binaries/linux64/Occupant.so" in Path(f"/proc/{pid}/maps").read_text():
            return True
        kids = []
        for task in Path(f"/proc/{pid}/task").iterdir():
            kids += (task / "children").read_text().split()
        return any(_fmus_loaded(int(k)) for k in kids)
    except OSError:
        return False


def interrupt_cli(args, after=1.5, cwd=None):
    """Start the CLI, send SIGINT `after` s once its FMUs are loaded, return the outcome."""
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         cwd=cwd, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not _fmus_loaded(p.pid) and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    time.sleep(after)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    return p.returncode, out, err, time.monotonic() - sent


def test_sigint_during_run_keeps_a_readable_partial_result(tmp_path, fmu_paths):
    out = tmp_path / "run"
    code, stdout, stderr, took = interrupt_cli(["run", "--duration", "600", "--out", out,
                                                "--no-plots"])
    assert code == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert "[PARTIAL]" in stdout
    assert took < 60
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is True
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    assert header[0] == "time" and data.shape[1] == len(header) and len(data) > 10
    t = data[:, 0]
    assert np.all(np.diff(t) > 0) and 0 < t[-1] < 600
    assert summary["duration_s"] == pytest.approx(t[-1] - t[0], abs=1e-6)
    assert np.isfinite(data).all()
    assert not list(out.glob(".*.tmp"))


def test_sigint_during_compare_keeps_what_is_done(tmp_path, fmu_paths):
    out = tmp_path / "cmp"
    code, stdout, stderr, took = interrupt_cli(
        ["compare", "Damped", "WireRope", "TwoStage", "--duration", "600", "--out", out,
         "--json"])
    assert code == 130, stderr
    assert "Traceback" not in stderr and took < 60
    report = json.loads((out / "compare.json").read_text())
    assert report["partial"] is True
    assert report["variants"]["Damped"]["partial"] is True  # stopped at its next step
    assert report["failed"] == {"WireRope": NOT_RUN, "TwoStage": NOT_RUN}


# ---- atomic outputs ---------------------------------------------------------------------------
def test_a_failed_write_leaves_the_previous_file_intact(tmp_path):
    from orchestrator.files import write_csv, write_json
    path = write_json(tmp_path / "summary.json", {"a": 1})

    class Boom:
        pass
    with pytest.raises(TypeError):
        write_json(path, {"a": Boom()})
    assert json.loads(path.read_text()) == {"a": 1}
    csv = write_csv(tmp_path / "results.csv", ["time", "x"], np.array([[0.0, 1.0]]))
    with pytest.raises(TypeError, match="format specifier"):
        write_csv(csv, ["time", "x"], np.array([["a", object()]], dtype=object))
    assert csv.read_text().splitlines() == ["time,x", "0,1"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv", "summary.json"]
