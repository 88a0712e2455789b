"""Whole-process speed of the command line, as a user waits for it, in one invocation.

Each figure is the median of --repeats fresh processes (`python -m orchestrator.cli ...`,
after one warm-up each that is not counted: FMUs built, bytecode written, the coupled step's
matrices stored), wall and CPU seconds (the children's user + system time):

- `stretcher-fmi run` (the default 60 s drive on gravel, both plots), `run --no-plots`,
  and `run --duration 0.1 --no-plots` (the fixed cost: start-up, loading, the summary);
- the plots alone: both PNGs of a run (plots.time_histories and plots.psd_plot, matplotlib's
  import included) from the default run's results in a fresh process, and the difference
  default − --no-plots of the whole processes;
- start-up: from the process's start to the master's first step of a warm run
  (`run --duration 0.1 --no-plots`; the child reports when Master.run is entered);
- `stretcher-fmi --help` and `stretcher-fmi run --help`.

With `--baseline DIR` (a checkout of another commit, e.g. `git worktree add /tmp/base
COMMIT`) every command also runs with DIR's code first on PYTHONPATH, A and B in turn, and
the ratio A/B is taken pair by pair (the machine's speed may drift during the call); the
default run's results.csv of both is compared byte for byte. The load average is printed
before and after: the machine may be shared.

Usage:  python benchmarks/bench_command.py [--repeats 5] [--duration 60] [--baseline DIR]
                                           [--only NAME,...] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the child that reports when the master's first step starts (seconds since the epoch, and
# its own CPU seconds so far)
FIRST_STEP = r"""
import sys, time
import orchestrator.cosim.master as _m
_run = _m.Master.run
def _first(self, *a, **k):
    print(f"FIRST-STEP {time.time():.6f} {time.process_time():.6f}", file=sys.stderr, flush=True)
    return _run(self, *a, **k)
_m.Master.run = _first
sys.argv = ["stretcher-fmi"] + sys.argv[1:]
from orchestrator.cli.main import console_main
console_main()
"""

# the child that draws both plots of a run folder (results.csv, summary.json)
PLOTS = r"""
import json, sys, time
from pathlib import Path
import numpy as np
folder, out = Path(sys.argv[1]), Path(sys.argv[2])
from orchestrator.cosim.scenario import RunResult, Scenario
with open(folder / "results.csv") as fh:
    cols = fh.readline().strip().split(",")
data = np.loadtxt(folder / "results.csv", delimiter=",", skiprows=1)
res = RunResult(Scenario(), cols, data, 1.0, json.loads((folder / "summary.json").read_text()))
w, c = time.perf_counter(), time.process_time()
from orchestrator.cli import plots
plots.time_histories(res, out / "time_histories.png", 20.0)
plots.psd_plot(res, out / "psd.png")
print(f"PLOTS {time.perf_counter() - w:.6f} {time.process_time() - c:.6f}", file=sys.stderr)
"""


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def _commit(root: Path) -> str:
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "orchestrator", "src", "fmus"],
                               capture_output=True, text=True).stdout.strip()
        return sha + ("+changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _env(code: Path | None) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode
    env.setdefault("MPLBACKEND", "Agg")
    if code is not None:  # the other checkout's packages before the installed ones
        env["PYTHONPATH"] = os.pathsep.join([str(code), str(code / "src")]
                                            + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _child(argv: list[str], env: dict) -> tuple[float, float, str]:
    """(wall s, CPU s of the children, stderr) of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if p.returncode != 0:
        raise SystemExit(f"bench_command: {' '.join(argv)} failed ({p.returncode}):\n{p.stderr}")
    return wall, cpu, p.stderr


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", *args]


def measurements(duration: float, work: Path) -> dict:
    """name -> (label, function(env, tag, k) -> (wall, cpu))."""
    def command(name, *args, out=True):
        def go(env, tag, k):
            extra = ["--out", str(work / f"{tag}-{name}-{k}")] if out else []
            return _child(_cli(*args, *extra), env)[:2]
        return go

    def first_step(env, tag, k):
        t0 = time.time()
        _, _, err = _child([sys.executable, "-c", FIRST_STEP, "run", "--duration", "0.1",
                            "--no-plots", "--out", str(work / f"{tag}-first-{k}")], env)
        line = next(x for x in err.splitlines() if x.startswith("FIRST-STEP"))
        _, t, cpu = line.split()
        return float(t) - t0, float(cpu)

    def plots_alone(env, tag, k):
        folder = work / f"{tag}-plots-{k}"
        folder.mkdir(exist_ok=True)
        _, _, err = _child([sys.executable, "-c", PLOTS, str(work / f"{tag}-run-warm"),
                            str(folder)], env)
        _, wall, cpu = next(x for x in err.splitlines() if x.startswith("PLOTS")).split()
        return float(wall), float(cpu)

    d = ["--duration", f"{duration:g}"]
    return {
        "run": (f"run ({duration:g} s drive, both plots)", command("run", "run", *d)),
        "run_no_plots": (f"run --no-plots ({duration:g} s)",
                         command("run_no_plots", "run", *d, "--no-plots")),
        "run_fixed": ("run --duration 0.1 --no-plots (fixed cost)",
                      command("run_fixed", "run", "--duration", "0.1", "--no-plots")),
        "plots": ("both plots of the run alone (fresh process, imports included)", plots_alone),
        "first_step": ("start-up: process start to the first step (warm run)", first_step),
        "help": ("stretcher-fmi --help", command("help", "--help", out=False)),
        "run_help": ("stretcher-fmi run --help", command("run_help", "run", "--help", out=False)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=60.0, help="drive of the run rows (s)")
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="a checkout of another commit to measure beside this one (B)")
    ap.add_argument("--only", default=None, help="comma-separated row names")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench-command-"))
    rows = measurements(args.duration, work)
    names = [n for n in rows if args.only is None or n in args.only.split(",")]
    if "plots" in names and "run" not in names:
        names.insert(0, "run")  # the plots are drawn from the default run's results
    sides = {"A": _env(None)}
    if args.baseline is not None:
        sides["B"] = _env(args.baseline.resolve())
    report = {"commit": _commit(ROOT), "baseline": None, "repeats": args.repeats,
              "duration_s": args.duration, "cpus": os.cpu_count(), "load_before": _load(),
              "rows": {}}
    if args.baseline is not None:
        report["baseline"] = _commit(args.baseline)
    print(f"bench_command: A = {report['commit']}"
          + (f", B = {report['baseline']} ({args.baseline})" if args.baseline else "")
          + f"; medians of {args.repeats}; {os.cpu_count()} CPUs; load {report['load_before']}")
    for tag, env in sides.items():  # warm-up: FMUs built, bytecode written, not counted
        for n in names:
            if n != "plots":
                rows[n][1](env, tag, "warm")
    for n in names:
        label, fn = rows[n]
        got = {tag: [] for tag in sides}
        for k in range(args.repeats):
            for tag, env in sides.items():  # A and B in turn
                got[tag].append(fn(env, tag, k))
        row = {"label": label}
        for tag in sides:
            row[tag] = {"wall_s": statistics.median(w for w, _ in got[tag]),
                        "cpu_s": statistics.median(c for _, c in got[tag]),
                        "wall_all_s": [round(w, 4) for w, _ in got[tag]]}
        if "B" in sides:
            row["ratio_wall"] = statistics.median(a[0] / b[0] for a, b in zip(got["A"], got["B"]))
            row["ratio_cpu"] = statistics.median(a[1] / b[1] for a, b in zip(got["A"], got["B"]))
        report["rows"][n] = row
        _print_row(row, "B" in sides)
    rr = report["rows"]
    if "run" in rr and "run_no_plots" in rr:  # the plots as the whole process pays them
        diff = {tag: {k: rr["run"][tag][k] - rr["run_no_plots"][tag][k] for k in ("wall_s", "cpu_s")}
                for tag in sides}
        report["plots_by_difference_s"] = diff
        print("  plots as default − --no-plots (medians; on a busy machine read the CPU): "
              + ", ".join(f"{t} {v['wall_s']:.2f} s wall {v['cpu_s']:.2f} s cpu"
                          for t, v in diff.items()))
        if "run" in rr:
            rtf = {tag: args.duration / rr["run"][tag]["wall_s"] for tag in sides}
            report["end_to_end_rtf"] = rtf
            print("  end-to-end real-time factor of run: "
                  + ", ".join(f"{t} {v:.1f}" for t, v in rtf.items()))
    if "B" in sides and "run" in names:
        same = all((work / f"A-run-{k}" / "results.csv").read_bytes()
                   == (work / f"B-run-{k}" / "results.csv").read_bytes()
                   for k in list(range(args.repeats)) + ["warm"])
        report["results_csv_identical"] = same
        print(f"  results.csv of A and B byte-identical: {'yes' if same else 'NO'}")
    report["load_after"] = _load()
    print(f"load after: {report['load_after']}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


def _print_row(row: dict, ab: bool) -> None:
    a = row["A"]
    text = f"  {row['label']:<66} A {a['wall_s']:7.3f} s wall {a['cpu_s']:7.3f} s cpu"
    if ab:
        b = row["B"]
        text += (f" | B {b['wall_s']:7.3f} s wall {b['cpu_s']:7.3f} s cpu"
                 f" | A/B {row['ratio_wall']:.2f} wall {row['ratio_cpu']:.2f} cpu")
    print(text, flush=True)


if __name__ == "__main__":
    sys.exit(main())
