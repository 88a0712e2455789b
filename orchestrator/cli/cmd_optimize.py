"""`stretcher-fmi optimize`: GA / NSGA-II design of an isolator (orchestrator.studies.optimize)."""
from __future__ import annotations

import math
from pathlib import Path

from stretcher_fmi.errors import InputError

from ..cosim.experiment import DEFAULT_STEP
from ..cosim.system import ISOLATOR_VARIANTS, isolator_variant
from ..files import ResultFolder, to_json, write_figure, write_json
from ..files import versioned
from .common import (
    add_jobs_arguments,
    add_output_arguments,
    add_set_argument,
    decimal,
    integer,
    masses_list,
    non_negative_int,
    parse_overrides,
    positive_float,
)
from .output import table

MAX_ROWS = 15


def register(sub) -> None:
    p = sub.add_parser(
        "optimize", help="optimise isolator parameters and mount layout (GA / NSGA-II)",
        description="Search design variables of the isolator (and mount layout) for the best "
                    "isolation: one objective -> genetic algorithm, several -> NSGA-II Pareto "
                    "front (pareto.png). Constraints: static deflection, stroke within the "
                    "limiter clearance, optionally no limiter contact on the bump. Writes "
                    "optimize.json and a checkpoint after every generation.")
    p.add_argument("--isolator", default="Damped", metavar="NAME",
                   help=f"isolator variant: {', '.join(ISOLATOR_VARIANTS)} (default Damped)")
    p.add_argument("--var", action="append", default=[], metavar="[INST.]PARAM[,PARAM]=LO:HI",
                   help="design variable with bounds, e.g. Isolator.kz=2000:40000 (repeatable; "
                        "'-mount2_dy' mirrors a linked parameter; integer parameters such as "
                        "mount4_active=0:1 are rounded)")
    p.add_argument("--objective", default="efficiency-gravel,efficiency-asphalt", metavar="LIST",
                   help="comma list of efficiency-ROAD, pelvis-efficiency, pelvis-aw, head-aw, "
                        "deck-aw, vdv, stroke, power, static, shock (a metric without -ROAD is "
                        "the worst over --roads); default efficiency-gravel,efficiency-asphalt")
    p.add_argument("--roads", default=None, metavar="LIST",
                   help="random roads of the metrics without a road (default: the roads the "
                        "objectives name, else gravel)")
    p.add_argument("--max-static-mm", type=_limit, default=30.0, metavar="MM",
                   help="largest static deflection under the patient (default 30; inf: none)")
    p.add_argument("--check-bump", action="store_true",
                   help="also require no limiter contact on the default bump")
    p.add_argument("--masses", type=_masses, default=None, metavar="KG,KG,...",
                   help="judge every design over these patient masses: each metric is its "
                        "worst case over them (static deflection at the heaviest); default "
                        "50,75,110 (the patients an ambulance stretcher carries), or the one "
                        "patient --set Occupant.patient_mass=KG names; --masses 75 for one")
    p.add_argument("--quantile", type=decimal, default=None, metavar="Q",
                   help="with --masses: optimise the Q-quantile of the unfavourable tail "
                        "instead of the worst case (0 < Q <= 0.5; 0.5 = the median patient)")
    p.add_argument("--pop", type=integer, default=16, help="population size (default 16)")
    p.add_argument("--gens", type=integer, default=8, help="generations (default 8)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="random seed (default 1)")
    p.add_argument("--screen", choices=["monolithic", "linear"], default=None,
                   help="evaluate candidates on a fast path (monolithic reference, or the chain "
                        "linearised at equilibrium); the best designs are re-run through the FMUs")
    p.add_argument("--rerun", type=integer, default=3, metavar="N",
                   help="designs re-run through the FMUs after a screen (default 3)")
    p.add_argument("--checkpoint", type=Path, default=None, metavar="FILE",
                   help="checkpoint written after every generation (default OUT/optimize.ckpt)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--force", action="store_true",
                   help="replace --checkpoint FILE even if it is not an optimize checkpoint")
    add_jobs_arguments(p, "evaluate in N local processes (default 1)",
                       scheduler="evaluate on a Dask distributed cluster (e.g. tcp://host:8786)")
    g = p.add_argument_group("scenario")
    g.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                   help="simulated time per road in s (default 20)")
    g.add_argument("--step", type=positive_float, default=DEFAULT_STEP, metavar="S",
                   help=f"communication step in s (default {DEFAULT_STEP:g})")
    g.add_argument("--speed", type=positive_float, default=None, metavar="KMH",
                   help="vehicle speed (default: each road's)")
    add_set_argument(g, "fixed parameter override (repeatable)")
    add_output_arguments(p, json="print optimize.json to stdout")
    p.set_defaults(func=main)


def _limit(text: str) -> float:
    """A positive number of mm, or inf (no limit)."""
    import argparse
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive (or inf), got {text}")
    return value


def _masses(text: str) -> tuple:
    return masses_list(text)


def config_from_args(args):
    from ..cosim.scenario import prepare
    from ..studies.optimize import OptimizeConfig, parse_objectives, parse_var
    args.isolator = isolator_variant(args.isolator)
    if not args.var:
        raise InputError("name at least one design variable, e.g. --var Isolator.kz=2000:40000")
    variables = [parse_var(v, args.isolator) for v in args.var]
    objectives = parse_objectives(args.objective)
    roads = tuple(r.strip().lower() for r in args.roads.split(",") if r.strip()) if args.roads else ()
    overrides = parse_overrides(args.set)
    if args.masses is None:  # robust by default, unless the user fixed the patient
        from ..studies.robust import DEFAULT_MASSES
        args.masses = () if "Occupant.patient_mass" in overrides else DEFAULT_MASSES
    config = OptimizeConfig(
        isolator=args.isolator, variables=variables, objectives=objectives, roads=roads,
        duration=args.duration, step=args.step, overrides=tuple(sorted(overrides.items())),
        max_static_mm=args.max_static_mm, check_bump=args.check_bump, pop=args.pop,
        gens=args.gens, seed=args.seed, screen=args.screen, rerun=args.rerun,
        speed_kmh=args.speed, masses=args.masses or (), quantile=args.quantile)
    spec = config.spec()
    for road in spec.roads + (("bump",) if spec.bump else ()):  # input errors before any run
        # the FMU step of each design is chosen by the study (design_eval.fmu_step)
        _, params = prepare(spec.scenario(road, {}), check_step=False)
        if road in spec.roads:
            _check_past_fade_in(road, params["Road"], spec.duration)
    if args.screen == "linear":
        from ..studies.screen import NOT_LINEARISABLE
        if args.isolator in NOT_LINEARISABLE:
            raise InputError(f"--screen linear cannot represent {args.isolator}; use "
                             f"--screen monolithic")
    return config


def _check_past_fade_in(road: str, road_params: dict, duration: float) -> None:
    """A drive no longer than the road's fade-in measures the ramp, not the road."""
    from stretcher_fmi.road import full_profile_time
    t_full = full_profile_time(road_params)
    if duration <= t_full:
        fade = road_params.get("fade_in", 1.0)
        raise InputError(f"--duration {duration:g} s ends inside the fade-in of road {road}: its "
                         f"profile ramps in over {fade:g} s and the rear wheels reach the full "
                         f"profile at {t_full:.2f} s, so the efficiency would measure the ramp; "
                         f"use --duration > {t_full:.2f} s (default 20)")


def _is_checkpoint(path: Path) -> bool:
    """Whether the file at `path` is an optimize checkpoint (its format tag, first key)."""
    from ..studies.optimize import CHECKPOINT_FORMAT
    try:
        with open(path, "rb") as fh:
            head = fh.read(256).decode("utf-8", "replace")
    except OSError:
        return False
    return head.lstrip().startswith("{") and f'"{CHECKPOINT_FORMAT}"' in head


def main(args) -> int:
    from ..studies.optimize import optimize
    from ..studies.scaleout import make_executor
    config = config_from_args(args)
    if args.resume and args.out is None and args.checkpoint is None:
        raise InputError("--resume: no checkpoint given: name the study's --out folder (or --checkpoint)")
    checkpoint = args.checkpoint or (args.out / "optimize.ckpt" if args.out else None)
    if checkpoint is not None:  # replaced after every generation: a regular file, and ours
        from ..files import check_output
        check_output(checkpoint, f"--checkpoint {checkpoint}", names=("checkpoint",),
                     ours=None if args.resume else _is_checkpoint, force=args.force)
    if args.resume and not checkpoint.exists():
        raise InputError(f"--resume: no checkpoint {checkpoint}")
    out = ResultFolder(args.out, "optimize", keep=(checkpoint,)).claim().path
    checkpoint = checkpoint or out / "optimize.ckpt"
    with make_executor(args.jobs, args.scheduler) as executor:
        rep = optimize(config, executor, checkpoint=checkpoint, resume=args.resume,
                       progress=not args.json, keep_on_interrupt=True)
    rep["checkpoint"] = str(checkpoint)
    if rep.get("interrupted"):  # the generations done are kept, marked partial
        return _interrupted(rep, out, checkpoint, args.json)
    rep = versioned(rep)
    write_json(out / "optimize.json", rep)
    figures = write_plots(rep, out)
    if args.json:
        print(to_json(rep))
    else:
        print_report(rep)
        for f in figures:
            print(f"figure: {f}")
        print(f"results in {out}/")
    return 0 if rep["best"] else 1


def _interrupted(rep: dict, out, checkpoint, as_json: bool) -> int:
    import sys

    from ..cosim.interrupts import deferred_interrupt, interrupt_exit_code
    rep["partial"] = True
    with deferred_interrupt():  # a second signal waits for the report
        write_json(out / "optimize.json", rep)
    if as_json:
        print(to_json(rep))
    else:
        print_report(rep)
        print(f"PARTIAL: interrupted after {rep['generations_done']} of "
              f"{rep['config']['gens']} generations; the figures above are of those")
        print(f"results in {out}/")
    print(f"stretcher-fmi optimize: interrupted; {rep['generations_done']} generations kept in "
          f"{checkpoint} (continue with --resume)", file=sys.stderr)
    return interrupt_exit_code()


def _fmt_design(design: dict) -> str:
    return ", ".join(f"{k.split('.', 1)[1]}={v:.4g}" for k, v in design.items())


def print_report(rep: dict) -> None:
    cfg = rep["config"]
    print(f"{cfg['algorithm']} on {cfg['isolator']}: {rep['generations_done']} generations x "
          f"{cfg['pop']}, {rep['n_evaluations']} designs evaluated ({rep['n_feasible']} feasible, "
          f"{rep['n_failed']} failed) on {rep['executor']}, {rep['wall_s']:.0f} s")
    if cfg.get("masses"):
        how = (f"the {cfg['quantile']:g}-quantile of the unfavourable tail" if cfg["quantile"]
               else "the worst case")
        print(f"robust: every figure is {how} over patients "
              f"{', '.join(f'{m:g}' for m in cfg['masses'])} kg on {' and '.join(cfg['roads'])} "
              f"(static deflection at the heaviest)")
    if rep["failures"]:
        print(f"failed designs (penalised): {rep['failures'][0]['error']}"
              + (f" (+{len(rep['failures']) - 1} more)" if len(rep["failures"]) > 1 else ""))
    if not rep["best"]:
        print(f"no feasible design (static deflection <= {cfg['max_static_mm']:g} mm, stroke "
              f"within the limiter clearance); widen the bounds or the limits")
        return
    screened = bool(cfg["screen"])
    objs = [o for o in cfg["objectives"] if o != "static"]
    head = ["#", "design"]
    for o in objs:
        head += [f"{o} ({cfg['screen']})", f"{o} (FMU)"] if screened else [o]
    head += ["static mm", "stroke mm" + (" (FMU)" if screened else ""), "feasible"]
    best = rep["best"]
    shown = list(range(len(best)))
    if len(best) > MAX_ROWS:  # the re-run designs and an even spread along the front
        spread = {round(k * (len(best) - 1) / (MAX_ROWS - 1)) for k in range(MAX_ROWS)}
        shown = sorted(spread | {k for k, b in enumerate(best) if b.get("fmu") and screened})
    rows = []
    for k in shown:
        b = best[k]
        main_ = b.get("screen") or b.get("fmu")
        fmu = b.get("fmu") if screened else None
        row = [k + 1, _fmt_design(b["design"])]
        for o in objs:
            row += [main_[o], fmu[o] if fmu else math.nan] if screened else [main_[o]]
        ref = fmu if (screened and fmu) else main_
        row += [main_["static_mm"], ref["stroke_mm"] if ref["stroke_mm"] is not None else math.nan,
                "yes" if ref["feasible"] else "NO"]
        rows.append(row)
    title = "Pareto front" if len(cfg["objectives"]) > 1 else "best designs"
    more = f", {len(shown)} of {len(best)} shown (all in optimize.json)" if len(shown) < len(best) else ""
    print(title + (" (screened; '-' = not re-run through the FMUs)" if screened else "") + more + ":")
    print(table(rows, head))


def write_plots(rep: dict, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cfg = rep["config"]
    objs = cfg["objectives"]
    ev = [e for e in rep["evaluations"] if e["feasible"]]
    paths = []
    if len(objs) == 1:
        hist = [h for h in rep["history"]]
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(range(1, len(hist) + 1), [h if h is not None else math.nan for h in hist], "o-")
        ax.set_xlabel("generation")
        ax.set_ylabel(f"best feasible {objs[0]}")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(write_figure(out / "convergence.png", fig))
        return paths
    pairs = [(i, j) for i in range(len(objs)) for j in range(i + 1, len(objs))]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.5 * len(pairs), 4.5), squeeze=False)
    front = rep["best"]
    key = "screen" if cfg["screen"] else "fmu"
    for ax, (i, j) in zip(axes[0], pairs):
        a, b = objs[i], objs[j]
        ax.scatter([e[a] for e in ev], [e[b] for e in ev], s=10, c="0.7", label="feasible designs")
        fx = [f[key][a] for f in front]
        fy = [f[key][b] for f in front]
        tag = f" ({cfg['screen']})" if cfg["screen"] else ""
        ax.plot(fx, fy, "o-", c="tab:blue", ms=5, label="front" + tag)
        if cfg["screen"]:
            re_ = [f for f in front if f.get("fmu")]
            ax.scatter([f["fmu"][a] for f in re_], [f["fmu"][b] for f in re_], marker="*", s=120,
                       c="tab:red", label="re-run through FMUs", zorder=5)
        ax.set_xlabel(_label(a))
        ax.set_ylabel(_label(b))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{cfg['isolator']}: NSGA-II, {rep['n_evaluations']} designs")
    fig.tight_layout()
    paths.append(write_figure(out / "pareto.png", fig))
    return paths


def _label(objective: str) -> str:
    from ..studies.design_eval import METRICS
    metric = next(m for m in sorted(METRICS, key=len, reverse=True) if objective.startswith(m))
    return f"{objective} ({METRICS[metric][1]})"
