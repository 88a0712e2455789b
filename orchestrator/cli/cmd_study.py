"""`stretcher-fmi study thesis|design`: the thesis's design sequence (orchestrator.studies.thesis)
or the robust design of a support for every patient (orchestrator.studies.design_study)."""
from __future__ import annotations

import argparse
import sys

from ..files import ResultFolder, to_json, write_json
from .common import add_jobs_arguments, add_output_arguments, decimal, non_negative_int

STEPS = {"thesis": 14, "design": 23}  # progress() calls of each study (design: without alternates)


THESIS_TEXT = (
    "The thesis's design sequence: baseline wire rope -> wire-rope optimisation -> spring + "
    "damper K-C matching -> the four two-stage schemes -> semi-active -> QZS and "
    "self-levelling -> shock study of the finalists -> the thesis number by number (every "
    "quantitative statement beside ours with the reason for the difference, the readings it "
    "leaves open driven side by side, its optimisations re-run, a one-at-a-time sensitivity "
    "of our assumed parameters). Writes report.md, study.json and PNG figures to --out.")
DESIGN_TEXT = (
    "Per class of support (passive, adjustable passive, semi-active, active) every variant "
    "optimised for its worst patient's pelvis (--masses, both roads, the bump; static "
    "deflection <= 30 mm at the heaviest, stroke within the limiter clearance; a GA seeded "
    "with the shipped and contained designs, then Nelder-Mead from its best), the best "
    "checked through the FMUs and verified on 60 s drives with 3 road seeds per road and "
    "patient (the worst seed decides; a limiter contact is no pass); a class whose first "
    "choice fails its verification verifies up to 2 more distinct designs of the next-best "
    "screened ones and recommends the best that passes, or the best verified labelled as not "
    "meeting the target with the drives that fail it; its +-20 % sensitivity, the command "
    "that re-runs its worst drive, and the verdict against the pelvis targets (>= 30 % "
    "passive and adjustable, >= 40 % semi-active or 45 % at the deck, the active bound "
    "reported) with the physics where one is missed (semi-active: the valve lag, the c_max "
    "lock, the ideal skyhook, the other command laws and a softer spring, measured on its "
    "worst drive). Writes report.md, study.json and PNG figures to --out.")


def register(sub) -> None:
    p = sub.add_parser(
        "study", help="reproduce the thesis's design sequence, or design a support that holds "
                      "for every patient; writes a report",
        description="study thesis: the thesis's design sequence, number by number, beside "
                    "ours. study design: a support for every patient, per class of support, "
                    "optimised, checked through the FMUs and verified on long drives. Each "
                    "writes report.md, study.json and PNG figures; `stretcher-fmi study thesis "
                    "--help` and `study design --help` say what each does and its options.")
    which = p.add_subparsers(dest="which", metavar="{thesis,design}", required=True,
                             help="the study to run")
    thesis = which.add_parser("thesis", help="the thesis's design sequence, number by number",
                              description=THESIS_TEXT)
    design = which.add_parser("design", help="a support for every patient, per class, verified",
                              description=DESIGN_TEXT)
    thesis.add_argument("--quick", action="store_true",
                        help="reduced budget (short drives, tiny populations): about 2 minutes "
                             "on 2 cores")
    design.add_argument("--quick", action="store_true",
                        help="reduced budget: a screen of 10 minutes with --jobs 2 on 2 idle "
                             "cores, verified on 20 s drives, not a verdict (the same as "
                             "--budget quick)")
    design.add_argument("--budget", choices=["full", "quick", "smoke"], default=None,
                        help="the study's budget by name: full (the default, a verdict), quick "
                             "(as --quick), smoke (every step of the study on the least that "
                             "exercises it, 4 s drives and populations of 2-4: a check of an "
                             "installation or a change end to end in a few minutes; none of "
                             "its figures is a result)")
    design.add_argument("--masses", default=None, metavar="KG,KG,...",
                        help="patient masses every design is judged over (default 50,75,110: "
                             "the patients an ambulance stretcher carries)")
    design.add_argument("--quantile", type=decimal, default=None, metavar="Q",
                        help="judge the Q-quantile of the unfavourable tail over the patients "
                             "instead of the worst case (0 < Q <= 0.5)")
    # given to `study thesis`, these are named as `study design`'s (_design_inputs)
    for name in ("--budget", "--masses", "--quantile"):
        thesis.add_argument(name, default=None, help=argparse.SUPPRESS)
    for q, what in ((thesis, "the thesis table"), (design, "the design verdicts")):
        q.add_argument("--seed", type=non_negative_int, default=1,
                       help="optimiser seed (default 1)")
        add_jobs_arguments(q, "local processes (default 1)",
                           scheduler="evaluate on a Dask distributed cluster")
        add_output_arguments(q, json=f"print the checks ({what}) as JSON")
        q.set_defaults(func=main)


def _design_inputs(args):
    """Patient masses and quantile checked before any work (one line, exit 2)."""
    from stretcher_fmi.errors import InputError

    from ..studies.robust import DEFAULT_MASSES, check_masses, check_quantile
    if args.which != "design":
        if args.masses is not None or args.quantile is not None:
            raise InputError("--masses and --quantile belong to `study design`; `study thesis` "
                             "follows the thesis's one patient")
        if args.budget is not None:
            raise InputError("--budget belongs to `study design`; `study thesis` takes --quick")
        return None, None
    if args.quick and args.budget not in (None, "quick"):
        raise InputError(f"--quick is --budget quick; it contradicts --budget {args.budget}",
                         names=("budget",))
    if args.masses is None:
        return DEFAULT_MASSES, check_quantile(args.quantile)
    from .common import masses_list
    try:
        masses = masses_list(args.masses)
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"masses: {exc}", names=("masses",)) from None
    masses = check_masses(masses)
    q = check_quantile(args.quantile)
    if q is not None and len(masses) < 2:
        raise InputError("quantile: needs two or more patient masses", names=("quantile",))
    return masses, q


def main(args) -> int:
    from tqdm import tqdm

    from ..studies.scaleout import make_executor
    design = args.which == "design"
    masses, quantile = _design_inputs(args)
    out = ResultFolder(args.out, "study").claim().path
    bar = tqdm(total=STEPS[args.which], desc="study", unit="step", file=sys.stderr, leave=False,
               disable=args.json or not sys.stderr.isatty())

    def progress(msg):
        bar.set_postfix_str(msg)
        bar.update(1)
        if bar.disable and not args.json:  # a log, not a terminal: one line per step
            print(f"study: {msg}", file=sys.stderr, flush=True)
    try:
        with make_executor(args.jobs, args.scheduler) as ex:
            if design:
                from ..studies.design_study import run_design_study
                budget = args.budget or ("quick" if args.quick else "full")
                study = run_design_study(budget, ex, args.seed, progress, masses, quantile)
            else:
                from ..studies.thesis import run_thesis_study
                study = run_thesis_study(args.quick, ex, args.seed, progress)
    finally:
        bar.close()
    from ..cosim.interrupts import deferred_interrupt, interrupt_exit_code
    if design and study.get("partial"):
        return _partial_design(study, out, args.json)
    with deferred_interrupt() as stop:  # a signal while the report is written waits for it
        return _report(args, study, out, design, stop, interrupt_exit_code)


def screen_line(budget: dict) -> str:
    """The first line of a design study whose budget is a screen (``Budget.screen_only``)."""
    how = "without --quick" if budget["name"] == "quick" else f"without --budget {budget['name']}"
    return (f"SCREEN ({budget['name']} budget): verified on {budget['verify_duration']:g} s "
            f"drives, not the 60 s a verdict needs; run {how} for one.")


def _partial_design(study: dict, out, as_json: bool) -> int:
    """A study stopped after its verdicts: study.json with them, marked partial; the report
    and its figures need the steps that did not run."""
    from ..cosim.interrupts import interrupt_exit_code
    from ..studies.design_report import verdicts
    ver = verdicts(study)
    write_json(out / "study.json", {**study, "verdicts": ver})
    if as_json:
        print(to_json({"partial": study["partial"], "verdicts": ver}))
    else:
        for cls, v in ver.items():
            if v.get("variant") is None:
                print(f"{cls}: no design ({v['why']})")
                continue
            target = "reported" if v["target_pct"] is None else f"target {v['target_pct']:g} %"
            met = "" if v["target_pct"] is None else ("met" if v["met"] else "missed")
            print(f"{cls}: {v['variant']}, worst pelvis η {v['worst_pelvis_eta_pct']:.1f} %, "
                  f"deck {v['worst_eta_pct']:.1f} % ({target}{', ' + met if met else ''})"
                  + (f": {v['label']}" if v.get("label") else ""))
        print(f"PARTIAL: {study['partial']}; the verdicts above are final, the report and its "
              f"figures were not written")
    print(f"stretcher-fmi study: interrupted; verdicts kept in {out / 'study.json'} (marked "
          f"partial)", file=sys.stderr)
    return interrupt_exit_code()


def _report(args, study, out, design, stop, interrupt_exit_code) -> int:
    if design:
        from ..studies.design_report import write_report
        res = write_report(study, out)
        checks = res["verdicts"]
        summary = (out / "report.md").read_text().split("## Every variant")[0]
        summary = summary.split("## The answer")[-1].strip()
        if study["budget"].get("screen_only"):
            summary = f"{screen_line(study['budget'])}\n\n{summary}"
    else:
        from ..studies.thesis_report import write_report
        res = write_report(study, out)
        checks = res["checks"]
        summary = (out / "report.md").read_text().split("## Checks")[-1].strip()
    if args.json:
        print(to_json(checks))
    else:
        print(summary)
        print(f"report: {res['report']}")
    if stop.pending:
        print("stretcher-fmi study: interrupted while the report was written; it was finished "
              "first", file=sys.stderr)
        return interrupt_exit_code()
    return 0
