"""`stretcher-fmi compare`: every isolator variant (or those named) on the same scenario."""
from __future__ import annotations

from pathlib import Path

from stretcher_fmi.errors import InputError, StretcherError

from .cli_common import add_scenario_arguments, scenario_from_args
from .output import default_out_dir, table, to_json, write_csv, write_json
from .system import ISOLATOR_VARIANTS


def register(sub) -> None:
    p = sub.add_parser(
        "compare", help="run isolator variants side by side on one scenario",
        description="Run each isolator variant on the same road and speed; print a table, write "
                    "compare.json, an efficiency bar chart, a deck PSD overlay and a static "
                    "deflection vs efficiency chart.")
    p.add_argument("variants", nargs="*", metavar="VARIANT",
                   help=f"variants to compare (default all: {', '.join(ISOLATOR_VARIANTS)})")
    add_scenario_arguments(p, isolator=False)
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run variants in N parallel processes (default 1)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(func=main)


def _run_one(scenario):
    from .scenario import run
    try:
        return scenario.isolator, run(scenario), None
    except StretcherError as exc:
        return scenario.isolator, None, exc.one_line()


def run_variants(scenarios: list, jobs: int = 1, progress=None) -> dict:
    """variant -> RunResult or error string. Failures do not stop the others."""
    from .fmu_build import ensure_fmus
    ensure_fmus()  # build once in the parent, not in every worker
    results = {}
    if jobs > 1 and len(scenarios) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork")) as pool:
            for name, res, err in pool.map(_run_one, scenarios):
                results[name] = res if res is not None else err
                if progress:
                    progress(name)
    else:
        for sc in scenarios:
            name, res, err = _run_one(sc)
            results[name] = res if res is not None else err
            if progress:
                progress(name)
    return results


def main(args) -> int:
    import sys

    from tqdm import tqdm

    from . import plots
    variants = args.variants or list(ISOLATOR_VARIANTS)
    for v in variants:
        if v not in ISOLATOR_VARIANTS:
            raise InputError(f"unknown isolator variant '{v}' (known: {', '.join(ISOLATOR_VARIANTS)})")
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    scenarios = [scenario_from_args(args, isolator=v) for v in variants]
    from .scenario import prepare
    for sc in scenarios:
        prepare(sc)
    out = args.out or default_out_dir("compare")
    bar = tqdm(total=len(variants), desc="compare", unit="variant", file=sys.stderr, leave=False,
               disable=args.json)
    try:
        results = run_variants(scenarios, args.jobs, progress=lambda name: bar.update(1))
    finally:
        bar.close()
    ok = {n: r for n, r in results.items() if not isinstance(r, str)}
    failed = {n: r for n, r in results.items() if isinstance(r, str)}
    out.mkdir(parents=True, exist_ok=True)
    report = {"scenario": {"road": args.road, "speed_kmh": args.speed, "duration_s": args.duration,
                           "step_s": args.step},
              "variants": {n: r.summary for n, r in ok.items()},
              "failed": failed}
    write_json(out / "compare.json", report)
    if ok:
        plots.compare_plots(ok, out)
        first = next(iter(ok.values()))
        import numpy as np
        cols = ["time", "floor_az"] + [f"deck_az_{n}" for n in ok]
        data = np.column_stack([first.data[:, 0], first.column("Vehicle.floor_az")]
                               + [r.column("Occupant.deck_az") for r in ok.values()])
        write_csv(out / "compare.csv", cols, data)
    if args.json:
        print(to_json(report))
    else:
        rows = [[n, r.summary["floor"]["aw_z"], r.summary["deck"]["aw_z"], r.summary["pelvis"]["aw_z"],
                 r.summary["isolation_efficiency_pct"], r.summary["static_deflection_mm"],
                 r.summary["max_stroke_mm"], r.summary["limiter_contacts"]] for n, r in ok.items()]
        print(table(rows, ["variant", "floor aw_z", "deck aw_z", "pelvis aw_z", "efficiency %",
                           "static mm", "stroke mm", "contacts"]))
        for n, err in failed.items():
            print(f"{n}: FAILED: {err}")
        print(f"results in {out}/")
    return 1 if failed else 0
