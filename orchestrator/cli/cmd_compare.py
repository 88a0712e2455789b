"""`stretcher-fmi compare`: every isolator variant (or those named) on the same scenario."""
from __future__ import annotations

from stretcher_fmi.errors import InputError, StretcherError

from ..cosim.system import ISOLATOR_VARIANTS, isolator_variant
from ..files import ResultFolder, to_json, write_csv, write_json
from .common import (add_output_arguments, add_scenario_arguments, error_line, integer,
                     isolator_fmu_from_args, scenario_from_args)
from .output import table


def register(sub) -> None:
    p = sub.add_parser(
        "compare", help="run isolator variants side by side on one scenario",
        description="Run each isolator variant on the same road and speed; print a table, write "
                    "compare.json, an efficiency bar chart, a deck PSD overlay and a static "
                    "deflection vs efficiency chart.")
    p.add_argument("variants", nargs="*", metavar="VARIANT",
                   help=f"variants to compare, any case (default all: "
                        f"{', '.join(ISOLATOR_VARIANTS)})")
    add_scenario_arguments(p, isolator=False)
    p.add_argument("--jobs", type=integer, default=1, metavar="N",
                   help="run up to N variants at once (default 1); each runs in its own "
                        "process, so a crashing variant costs only itself")
    add_output_arguments(p, json="print the comparison as JSON")
    p.set_defaults(func=main)


NOT_RUN = "not run: interrupted before it started"
STOP_GRACE = 20.0  # s a running candidate has to stop after an interrupt, then it is killed
HEAVE_NOTE = ("f_n, zeta: deck heave with deck + patient as one mass on the mounts' vertical "
              "tangent stiffness and damping at rest, floor held (zeta > 1: no oscillation)")


def _run_one(label, scenario, observers=()):
    """(label, RunResult, None) or (label, None, reason): never raises an Exception."""
    from ..cosim.scenario import run
    try:
        return label, run(scenario, observers=observers), None
    except StretcherError as exc:
        return label, None, error_line(exc)
    except Exception as exc:  # a bug, not the user's input: still only this candidate's loss
        return label, None, " ".join(f"internal error: {type(exc).__name__}: {exc}".split())


def sweep(cases: dict, jobs: int = 1, progress=None, isolate: bool = True,
          observers: dict | None = None, timeout: float | None = None) -> dict:
    """Run labelled scenarios: label -> RunResult, or the one-line reason it failed.

    A failing candidate (bad input, FMU error, divergence, an unexpected exception) is
    recorded and the others go on. isolate=True runs each candidate in its own forked
    process (at most `jobs` at once), so even a native crash or a hang (`timeout` s) costs
    only that candidate; isolate=False runs them here, one after the other. Results come
    in the order of `cases` and equal individual `scenario.run` calls. Ctrl-C: running
    candidates stop at their next step (partial results), the others are NOT_RUN.
    observers: label -> extra observers for that candidate.
    """
    from ..cosim.interrupts import deferred_interrupt
    from ..cosim.fmu_build import ensure_fmus
    if jobs < 1:
        raise InputError(f"jobs must be at least 1, got {jobs}")
    from ..cosim import fmu_file
    for path in ensure_fmus().values():  # build and unpack once here, not in every worker
        fmu_file.model_description(path)
        if isolate:
            fmu_file._extract(path)
    observers = observers or {}
    results: dict = {}
    with deferred_interrupt() as interrupt:
        if isolate:
            _sweep_isolated(cases, jobs, progress, observers, timeout, interrupt, results)
        else:
            for label, sc in cases.items():
                if interrupt.pending:
                    break
                _, res, err = _run_one(label, sc, observers.get(label, ()))
                results[label] = res if res is not None else err
                if progress:
                    progress(label)
                if res is not None and res.partial:
                    break
    return {label: results.get(label, NOT_RUN) for label in cases}


def _sweep_isolated(cases, jobs, progress, observers, timeout, interrupt, results):
    import multiprocessing as mp
    import os
    import signal
    import time
    from multiprocessing.connection import wait
    ctx = mp.get_context("fork")
    todo = list(cases.items())
    running = {}  # sentinel -> (label, process, connection, start time)

    parent = os.getpid()

    def child(conn, label, sc, obs):
        from ..cosim.interrupts import die_with_parent
        die_with_parent(parent)  # a parent killed outright takes its workers with it
        # not the parent's deferring handler: a Ctrl-C before run() defers it stops here
        signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            try:
                outcome = _run_one(label, sc, obs)
            except KeyboardInterrupt:
                outcome = (label, None, "interrupted before its first step")
            conn.send(outcome)
        finally:
            conn.close()
            os._exit(0)  # no interpreter finalisation (pythonfmu, see orchestrator.cli.main)

    def done(label, proc, outcome):
        proc.join(5)
        if proc.is_alive():
            proc.kill()
            proc.join()
        results[label] = outcome
        if progress:
            progress(label)

    forwarded = None  # when the interrupt was forwarded to the running candidates
    while todo or running:
        while todo and len(running) < jobs and not interrupt.pending:
            label, sc = todo.pop(0)
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=child, args=(send, label, sc, observers.get(label, ())),
                               daemon=True)
            proc.start()
            send.close()
            running[proc.sentinel] = (label, proc, recv, time.monotonic())
        if interrupt.pending and forwarded is None:
            forwarded = time.monotonic()  # the children stop at their next step, partial
            for _, proc, _, _ in running.values():
                os.kill(proc.pid, signal.SIGINT)
            todo.clear()
        if not running:
            break
        ready = set(wait([r[2] for r in running.values()] + list(running), timeout=0.2))
        now = time.monotonic()
        for sentinel, (label, proc, recv, t0) in list(running.items()):
            if recv in ready or sentinel in ready:
                try:
                    _, res, err = recv.recv()
                    outcome = res if res is not None else err
                except (EOFError, OSError):
                    proc.join(5)
                    code = proc.exitcode
                    why = f"signal {signal.Signals(-code).name}" if code and code < 0 else f"exit code {code}"
                    outcome = f"worker process died ({why}) while running this candidate"
            elif timeout is not None and now - t0 > timeout:
                proc.kill()
                outcome = f"timed out after {timeout:g} s"
            elif forwarded is not None and now - forwarded > STOP_GRACE:
                proc.kill()  # it did not stop at the interrupt: a stop is never unbounded
                outcome = f"killed: it did not stop within {STOP_GRACE:g} s of the interrupt"
            else:
                continue
            recv.close()
            del running[sentinel]
            done(label, proc, outcome)


def run_variants(scenarios: list, jobs: int = 1, progress=None) -> dict:
    """variant -> RunResult or error string. Failures do not stop the others (`sweep`)."""
    from ..cosim.contract import variant_label
    return sweep({variant_label(sc.isolator): sc for sc in scenarios}, jobs, progress)


def _row_label(name: str, result, duration: float) -> str:
    """The variant's name, and for a drive cut short how much of it its figures cover."""
    if not result.partial:
        return name
    return f"{name} (partial: {result.summary['duration_s']:.3g} of {duration:g} s)"


def main(args) -> int:
    import sys

    from tqdm import tqdm

    from . import plots
    variants = list(dict.fromkeys(isolator_variant(v) for v in args.variants or ISOLATOR_VARIANTS))
    fmu = isolator_fmu_from_args(args)
    variants = variants + [fmu] if fmu else variants  # one more candidate
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    scenarios = [scenario_from_args(args, isolator=v) for v in variants]
    from ..cosim.contract import variant_label
    from ..cosim.scenario import driven_speed, prepare, road_name
    from ..studies.screen import deck_heave
    from ..studies.thesis import damped_optimum_note
    params = {variant_label(sc.isolator): prepare(sc)[1] for sc in scenarios}
    # a user's FMU has no physics class here to linearise: its heave is unknown (n/a)
    heave = {v: None if v.lower().endswith(".fmu") else deck_heave(p, v) for v, p in params.items()}
    notes = [damped_optimum_note(p, heave[v]) for v, p in params.items() if v == "Damped"]
    out = ResultFolder(args.out, "compare").claim().path
    bar = tqdm(total=len(variants), desc="compare", unit="variant", file=sys.stderr, leave=False,
               disable=args.json or not sys.stderr.isatty())
    try:
        results = run_variants(scenarios, args.jobs, progress=lambda name: bar.update(1))
    finally:
        bar.close()
    ok = {n: r for n, r in results.items() if not isinstance(r, str)}
    failed = {n: r for n, r in results.items() if isinstance(r, str)}
    partial = any(r.partial for r in ok.values()) or NOT_RUN in failed.values()  # Ctrl-C
    first_sc = scenarios[0]  # resolved by prepare (a --system's stored values filled in)
    report = {"scenario": {"road": road_name(first_sc),
                           "speed_kmh": driven_speed(next(iter(params.values()))),
                           "duration_s": first_sc.duration, "step_s": first_sc.step},
              "variants": {n: dict(r.summary, deck_heave=heave[n]) for n, r in ok.items()},
              "partial_variants": [n for n, r in ok.items() if r.partial],
              "failed": failed, "partial": partial,
              "notes": [HEAVE_NOTE] + [n for n in notes if n]}
    write_json(out / "compare.json", report)
    if ok:
        plots.compare_plots(ok, out)
        first = next(iter(ok.values()))
        import numpy as np
        cols = ["time", "floor_az"] + [f"deck_az_{n}" for n in ok]
        n = min(len(r.data) for r in ok.values())  # interrupted runs may be shorter
        data = np.column_stack([first.data[:n, 0], first.column("Vehicle.floor_az")[:n]]
                               + [r.column("Occupant.deck_az")[:n] for r in ok.values()])
        write_csv(out / "compare.csv", cols, data)
    if args.json:
        print(to_json(report))
    else:
        rows = [[_row_label(n, r, args.duration), r.summary["floor"]["aw_z"], r.summary["deck"]["aw_z"], r.summary["pelvis"]["aw_z"],
                 r.summary["isolation_efficiency_pct"], r.summary["static_deflection_mm"],
                 (heave[n] or {}).get("natural_frequency_hz", "n/a"),
                 (heave[n] or {}).get("damping_ratio", "n/a"),
                 r.summary["max_stroke_mm"], r.summary["limiter_contacts"]] for n, r in ok.items()]
        print(table(rows, ["variant", "floor aw_z", "deck aw_z", "pelvis aw_z", "efficiency %",
                           "static mm", "f_n Hz", "zeta", "stroke mm", "contacts"]))
        from .cmd_run import efficiency_text
        na = [n for n, r in ok.items() if r.summary["isolation_efficiency_pct"] is None]
        if na:
            print(f"efficiency of {', '.join(na)}: {efficiency_text(ok[na[0]].summary)}")
        for note in report["notes"]:
            print(f"note: {note}")
        for n, err in failed.items():
            print(f"{n}: FAILED: {err}")
        cut = [n for n, r in ok.items() if r.partial]
        if partial:
            print(f"PARTIAL: interrupted; {len(cut)} row(s) marked partial cover only the "
                  f"part of the drive done" + (f", {len(failed)} variant(s) not finished"
                                               if failed else "")
                  + "; compare.json says partial")
        print(f"results in {out}/")
    from ..cosim.interrupts import interrupt_exit_code
    return interrupt_exit_code() if partial else 1 if failed else 0
