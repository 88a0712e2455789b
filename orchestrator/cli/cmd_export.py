"""`stretcher-fmi export-ssp`: the whole system as one SSP archive."""
from __future__ import annotations

from pathlib import Path

from .common import add_scenario_arguments, scenario_from_args


def register(sub) -> None:
    p = sub.add_parser("export-ssp", help="write the system (FMUs, .ssd, .ssv) as one .ssp archive",
                       description="Write the system with every parameter as the run would set "
                                   "it, so another SSP-capable FMI master (e.g. libcosim) can run it.")
    p.add_argument("output", type=Path, metavar="OUT.ssp")
    add_scenario_arguments(p)
    p.set_defaults(func=main)


def main(args) -> int:
    from ..cosim.ssp_export import export
    out = export(scenario_from_args(args), args.output)
    print(f"wrote {out}")
    return 0
