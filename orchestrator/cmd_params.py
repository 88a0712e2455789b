"""`stretcher-fmi params`: every parameter of the system with value, unit, range, description."""
from __future__ import annotations

from .cli_common import add_scenario_arguments, scenario_from_args
from .output import table, to_json


def register(sub) -> None:
    p = sub.add_parser("params", help="list every parameter of the system",
                       description="List each component's parameters as the run would set them "
                                   "(road preset, derived static loads and --set overrides applied).")
    add_scenario_arguments(p)
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=main)


def parameter_table(scenario) -> list[dict]:
    from .components import physics_class
    from .scenario import load_system, parameters_for
    system = load_system(scenario)
    values = parameters_for(system, scenario)
    rows = []
    for name, el in system.elements.items():
        cls = physics_class(el.source)
        if cls is None:
            rows += [{"instance": name, "component": el.source, "name": k, "value": v, "unit": "",
                      "min": None, "max": None, "description": ""} for k, v in values[name].items()]
            continue
        for spec in cls.parameter_specs():
            rows.append({"instance": name, "component": el.source, "name": spec.name,
                         "value": values[name].get(spec.name, spec.default), "unit": spec.unit,
                         "min": spec.min if spec.min != float("-inf") else None,
                         "max": spec.max if spec.max != float("inf") else None,
                         "description": spec.description})
    return rows


def main(args) -> int:
    rows = parameter_table(scenario_from_args(args))
    if args.json:
        print(to_json(rows))
        return 0
    def rng(r):
        lo = "" if r["min"] is None else f"{r['min']:g}"
        hi = "" if r["max"] is None else f"{r['max']:g}"
        return f"[{lo}, {hi}]" if lo or hi else ""
    print(table([[f"{r['instance']}.{r['name']}", r["value"], r["unit"], rng(r), r["description"][:70]]
                 for r in rows], ["parameter", "value", "unit", "range", "description"]))
    return 0
