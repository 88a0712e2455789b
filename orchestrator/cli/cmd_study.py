"""`stretcher-fmi study thesis`: the thesis's design sequence as one command (orchestrator.studies.thesis)."""
from __future__ import annotations

import sys

from ..files import ResultFolder, to_json
from .common import add_jobs_arguments, add_output_arguments


def register(sub) -> None:
    p = sub.add_parser(
        "study", help="reproduce the thesis's design sequence and write a report",
        description="study thesis: baseline wire rope -> wire-rope optimisation -> spring + "
                    "damper K-C matching -> the four two-stage schemes -> semi-active -> "
                    "QZS and self-levelling -> shock study of the finalists -> the thesis "
                    "number by number (every quantitative statement beside ours with the "
                    "reason for the difference, the readings it leaves open driven side by "
                    "side, its optimisations re-run, a one-at-a-time sensitivity of our "
                    "assumed parameters); writes report.md, study.json and PNG figures to "
                    "--out.")
    p.add_argument("which", choices=["thesis"], help="the study to run")
    p.add_argument("--quick", action="store_true",
                   help="reduced budget (5 s drives, tiny populations): a few minutes")
    p.add_argument("--seed", type=int, default=1, help="optimiser seed (default 1)")
    add_jobs_arguments(p, "local processes (default 1)",
                       scheduler="evaluate on a Dask distributed cluster")
    add_output_arguments(p, json="print the checks (incl. the thesis table) as JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    from tqdm import tqdm

    from ..studies.scaleout import make_executor
    from ..studies.thesis import run_thesis_study
    from ..studies.thesis_report import write_report
    out = ResultFolder(args.out, "study").claim().path
    bar = tqdm(total=14, desc="study", unit="step", file=sys.stderr, leave=False,
               disable=args.json or not sys.stderr.isatty())

    def progress(msg):
        bar.set_postfix_str(msg)
        bar.update(1)
        if bar.disable and not args.json:  # a log, not a terminal: one line per step
            print(f"study: {msg}", file=sys.stderr, flush=True)
    try:
        with make_executor(args.jobs, args.scheduler) as ex:
            study = run_thesis_study(args.quick, ex, args.seed, progress)
    finally:
        bar.close()
    res = write_report(study, out)
    if args.json:
        print(to_json(res["checks"]))
    else:
        print((out / "report.md").read_text().split("## Checks")[-1].strip())
        print(f"report: {res['report']}")
    return 0
