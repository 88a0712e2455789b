"""`stretcher-fmi study thesis`: the thesis's design sequence as one command (orchestrator.study)."""
from __future__ import annotations

import sys
from pathlib import Path

from .output import default_out_dir, to_json


def register(sub) -> None:
    p = sub.add_parser(
        "study", help="reproduce the thesis's design sequence and write a report",
        description="study thesis: baseline wire rope -> wire-rope optimisation -> spring + "
                    "damper K-C matching -> the four two-stage schemes -> semi-active -> "
                    "QZS and self-levelling -> shock study of the finalists; writes report.md, "
                    "study.json and PNG figures to --out, each figure beside the thesis's.")
    p.add_argument("which", choices=["thesis"], help="the study to run")
    p.add_argument("--quick", action="store_true",
                   help="reduced budget (5 s drives, tiny populations): a few minutes")
    p.add_argument("--seed", type=int, default=1, help="optimiser seed (default 1)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="local processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="evaluate on a Dask distributed cluster")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder")
    p.add_argument("--json", action="store_true", help="print the checks as JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    from tqdm import tqdm

    from .scaleout import make_executor
    from .study import run_thesis_study
    from .study_report import write_report
    out = args.out or default_out_dir("study")
    bar = tqdm(total=10, desc="study", unit="step", file=sys.stderr, leave=False,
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
