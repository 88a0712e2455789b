"""`stretcher-fmi run`: one scenario through the FMU chain, with a comfort summary."""
from __future__ import annotations

import sys
from contextlib import contextmanager
from pathlib import Path

from stretcher_fmi.errors import DivergenceError

from ..files import ResultFolder, to_json, write_csv, write_json
from ..files import versioned
from .common import (
    Progress,
    add_fmi_argument,
    add_output_arguments,
    add_scenario_arguments,
    fmi_from_args,
    scenario_from_args,
)
from .output import table


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="run one scenario (default: gravel road, 40 km/h, 60 s, WireRope)",
        description="Co-simulate Road -> Vehicle <-> Isolator <-> Occupant through the FMUs, "
                    "print the comfort summary and write results.csv, summary.json and plots.")
    add_scenario_arguments(p, step_auto=True)
    add_fmi_argument(p, "built-in FMUs the chain runs (a --isolator-fmu keeps its own)")
    add_output_arguments(p, json="print summary.json to stdout", plots="skip the PNG plots",
                         out="output folder (default runs/<timestamp>/)")
    p.set_defaults(func=main)


def summary_rows(s: dict) -> list[list]:
    rows = []
    for where in ("floor", "deck", "pelvis", "head"):
        block = s[where]
        rows.append([where, block.get("aw_x", float("nan")), block.get("aw_y", float("nan")),
                     block.get("aw_z", float("nan"))])
    return rows


def target_verdict(s: dict) -> str | None:
    """'meets', 'misses', or 'contacts' (η at or above the 30 % target while the deck hit
    its limiter: not a pass); None where η is n/a."""
    eff = s.get("isolation_efficiency_pct")
    if eff is None:
        return None
    if eff >= 30.0 and s.get("limiter_contacts", 0):
        return "contacts"
    return "meets" if s["isolation_target_met"] else "misses"


def efficiency_text(s: dict) -> str:
    """'−23.6 % (misses the 30 % target)', '66.0 % (not a pass: 5 limiter contacts)', or
    n/a with the reason when the floor is at rest."""
    from stretcher_fmi.comfort.ratios import no_excitation_note
    eff = s["isolation_efficiency_pct"]
    verdict = target_verdict(s)
    if verdict is None:
        return no_excitation_note("floor a_w,z", s["floor"]["aw_z"])
    if verdict == "contacts":
        n = s["limiter_contacts"]
        return (f"{eff:.1f} % (not a pass: {n} limiter contact{'s' if n != 1 else ''}; the "
                f"30 % target counts only without any)")
    return f"{eff:.1f} % ({verdict} the 30 % target)"


def coupling_text(s: dict) -> str:
    """The coupling error estimate in one line, or n/a with the reason."""
    est = s.get("coupling_error_pct")
    if est is None:
        return f"coupling error estimate: n/a ({s.get('coupling_error_note', 'not estimated')})"
    other = s.get("coupling_error", {})
    beside = ", ".join(f"{k} {other[k]:+.2f} %" for k in ("pelvis", "floor") if k in other)
    bound = " — a lower bound (the isolator's law switches)" if s.get("coupling_error_lower_bound") else ""
    if s.get("coupling_error_linear"):
        bound = " — by step halving (the isolator's law switches)"
    return f"coupling error estimate (step {s['step_s']:g} s): deck a_w,z {est:+.2f} %" + \
        (f" ({beside})" if beside else "") + bound


def print_summary(s: dict, out: Path | None, stream=sys.stdout) -> None:
    print(f"{s['isolator']} on {s['road']} at {s['speed_kmh']:g} km/h, {s['duration_s']:g} s, "
          f"step {s['step_s']:g} s ({s['algorithm']})" + ("  [PARTIAL]" if s.get("partial") else ""), file=stream)
    print(table(summary_rows(s), ["weighted r.m.s. (m/s²)", "x (Wd)", "y (Wd)", "z (Wk; head Wj)"]), file=stream)
    print(f"isolation efficiency (deck vs floor, vertical): {efficiency_text(s)}", file=stream)
    pe = s.get("pelvis_efficiency_pct")
    if pe is None:
        from stretcher_fmi.comfort.ratios import no_excitation_note
        pe_text = no_excitation_note("floor a_w,z", s["floor"]["aw_z"])
    else:
        pe_text = f"{pe:.1f} % (the figure `study design` judges)"
    print(f"isolation efficiency at the patient (pelvis vs floor, vertical): {pe_text}",
          file=stream)
    print(f"static deflection {s['static_deflection_mm']:.1f} mm, max stroke {s['max_stroke_mm']:.1f} mm, "
          f"limiter contacts {s['limiter_contacts']}", file=stream)
    if s.get("actuator_power_W"):
        pw = s["actuator_power_W"]
        print(f"actuator power supplied (sum over the mounts): mean {pw['mean']:.1f} W, "
              f"peak {pw['peak']:.1f} W", file=stream)
    print(coupling_text(s), file=stream)
    if s.get("step_choice"):
        print(f"step {s['step_s']:g} s (--step auto): {s['step_choice']}", file=stream)
    print(f"wall time {s['wall_time_s']:.2f} s, real-time factor {s['realtime_factor']:.1f}", file=stream)
    if out is not None:
        print(f"results in {out}/", file=stream)


RUN_FILES = ("results.csv", "summary.json", "time_histories.png", "psd.png")
# the summary's figures of the whole record, left out (null) when the drive ran away
RUNAWAY_FIGURES = ("floor", "deck", "pelvis", "head", "isolation_efficiency_pct",
                   "pelvis_efficiency_pct", "isolation_target_met", "max_stroke_mm",
                   "actuator_power_W")


def main(args) -> int:
    from ..cosim.interrupts import deferred_interrupt, interrupt_exit_code
    from ..cosim.scenario import prepare, run
    scenario = scenario_from_args(args)
    scenario.fmi = fmi_from_args(args)
    prepared = prepare(scenario)  # every input error before any output
    system, params = prepared
    with ResultFolder(args.out, owned=RUN_FILES) as folder, \
            _plot_worker(not args.no_plots) as worker:  # an unusable --out fails here
        out = folder.path
        bar = Progress("run", quiet=args.json)
        try:
            result = run(scenario, progress=bar, prepared=prepared, keep_failed=True)
        finally:
            bar.close()
        plots_due = not args.no_plots and len(result.data) > 32
        clearance_mm = None
        if plots_due and not result.partial:  # drawn in the worker while the files are written
            from . import plots
            from .plot_worker import Record
            clearance_mm = plots.limiter_clearance_mm(system, params)
            worker.submit(Record(result.columns, result.data, result.summary), clearance_mm)
        summary = versioned(dict(result.summary))
        if result.failure is not None:
            summary["failure"] = str(result.failure)
        if isinstance(result.failure, DivergenceError):  # its figures hold the runaway itself
            summary.update({k: None for k in RUNAWAY_FIGURES if k in summary})
            summary["figures_withheld"] = ("the drive diverged: a_w, η, stroke and power of a "
                                           "record that ends in the runaway would only mislead")
        # a signal while the results are written waits until they are complete
        with deferred_interrupt() as stop:
            write_csv(folder.file("results.csv"), result.columns, result.data)
            summary.update(files=["results.csv", "summary.json"],
                           partial=result.partial or plots_due)
            write_json(folder.file("summary.json"), summary)
        interrupted = result.partial or stop.pending
        if plots_due and not interrupted:
            try:
                _write_plots(result, folder, summary, clearance_mm, worker)
            except KeyboardInterrupt:  # the drive is complete: say what is kept
                if args.json:  # the summary as written: partial, the plots it lists
                    print(to_json(summary))
                print(f"stretcher-fmi run: interrupted while plotting; the complete drive's "
                      f"results.csv and summary.json are kept in {out}/ (the summary lists the "
                      f"plots that were written and says partial)", file=sys.stderr)
                return interrupt_exit_code()
        summary["partial"] = interrupted
        if args.json:
            print(to_json(summary))
        elif isinstance(result.failure, DivergenceError):
            # the record's end holds the runaway itself: its a_w would only mislead
            print(f"no comfort figures: the drive diverged after "
                  f"{result.summary['duration_s']:g} s simulated (the error below); "
                  f"results.csv keeps its samples, summary.json its failure\n"
                  f"results in {out}/")
        else:
            print_summary(summary, out)
    if result.failure is not None:  # the samples before it are kept; the run failed
        print(f"stretcher-fmi run: the drive failed after {result.summary['duration_s']:g} s "
              f"simulated; results so far kept in {out}/ (marked partial)", file=sys.stderr)
        raise result.failure
    if interrupted:
        print(f"stretcher-fmi run: interrupted after {result.summary['duration_s']:g} s simulated; "
              f"results so far kept in {out}/ (marked partial)", file=sys.stderr)
        return interrupt_exit_code()
    return 0


@contextmanager
def _plot_worker(wanted: bool):
    """The plot worker (plot_worker), started before the drive when plots are wanted and
    ended on every way out of the command."""
    from .plot_worker import PlotWorker
    worker = PlotWorker.start() if wanted else PlotWorker()
    try:
        yield worker
    finally:
        worker.close()


def _write_plots(result, folder, summary: dict, clearance_mm, worker) -> None:
    """The plots (as the worker drew them, or drawn here where it did not), then summary.json
    again listing them and no longer partial: a run stopped while plotting leaves a summary
    that says partial and lists only what exists."""
    from ..files import write_bytes, write_figure
    from .plot_worker import figure_for
    drawn = worker.figures()
    listed = list(summary["files"])
    written = list(listed)
    try:
        for kind, name in (("time_histories", "time_histories.png"), ("psd", "psd.png")):
            if kind in drawn:
                write_bytes(folder.file(name), drawn[kind])
            else:
                write_figure(folder.file(name), figure_for(kind, result, clearance_mm))
            written.append(name)
    finally:  # files lists exactly what is there, also when a plot cannot be written
        summary.update(files=written, partial=result.partial or len(written) < len(listed) + 2)
        try:
            write_json(folder.file("summary.json"), summary)
        except OSError:  # the summary cannot say more: what it does not list goes
            for name in set(written) - set(listed):
                folder.file(name).unlink(missing_ok=True)
            summary["files"] = listed
            raise
