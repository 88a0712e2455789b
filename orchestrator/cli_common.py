"""Argument groups shared by the commands that run a scenario."""
from __future__ import annotations

import argparse
import sys

from stretcher_fmi.errors import InputError

from .scenario import DEFAULT_STEP, ROAD_CHOICES, Scenario
from .system import ISOLATOR_VARIANTS


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def add_scenario_arguments(p: argparse.ArgumentParser, isolator: bool = True) -> None:
    g = p.add_argument_group("scenario")
    if isolator:
        g.add_argument("--isolator", default=None, metavar="NAME",
                       help=f"isolator variant: {', '.join(ISOLATOR_VARIANTS)} (default WireRope, "
                            f"or the one in --system)")
    g.add_argument("--road", default="gravel", metavar="ROAD",
                   help=f"road: {ROAD_CHOICES} (default gravel = ISO 8608 class C at 40 km/h; "
                        f"asphalt = class B at 60 km/h)")
    g.add_argument("--speed", type=positive_float, default=None, metavar="KMH",
                   help="vehicle speed in km/h (default: the road's)")
    g.add_argument("--duration", type=positive_float, default=60.0, metavar="S",
                   help="simulated time in s (default 60)")
    g.add_argument("--step", type=positive_float, default=DEFAULT_STEP, metavar="S",
                   help=f"communication step in s (default {DEFAULT_STEP:g})")
    g.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                   help="master algorithm (default gauss-seidel)")
    g.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter, e.g. --set Occupant.patient_mass=90 (repeatable; "
                        "see `stretcher-fmi params`)")
    g.add_argument("--system", default=None, metavar="FILE.ssp",
                   help="run a system from an SSP archive instead of the embedded default")


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or "." not in key or not value.strip():
            raise InputError(f"--set '{item}': expected INSTANCE.PARAM=VALUE")
        out[key.strip()] = value.strip()
    return out


def scenario_from_args(args, isolator: str | None = None) -> Scenario:
    chosen = isolator or getattr(args, "isolator", None)
    if chosen is None and not args.system:
        chosen = "WireRope"
    return Scenario(isolator=chosen, road=args.road,
                    speed_kmh=args.speed, duration=args.duration, step=args.step,
                    algorithm=args.algorithm, overrides=parse_overrides(args.set),
                    system_file=args.system)


class Progress:
    """tqdm progress bar on stderr (silent when stderr is not a terminal and quiet=True)."""

    def __init__(self, desc: str, total: int = 100, quiet: bool = False):
        from tqdm import tqdm
        self.bar = tqdm(total=total, desc=desc, unit="%", file=sys.stderr, leave=False,
                        disable=quiet or not sys.stderr.isatty(), bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")
        self._last = 0

    def __call__(self, k: int, n: int) -> None:
        pct = int(100 * k / n)
        if pct > self._last:
            self.bar.update(pct - self._last)
            self._last = pct

    def close(self):
        self.bar.close()
