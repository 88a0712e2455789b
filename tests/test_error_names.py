"""Library errors name parameters; only the CLI names its flags.

- no error raised in the library (stretcher_fmi, orchestrator.cosim, orchestrator.studies,
  orchestrator.files) has a CLI flag in its text (a pointer to a whole command, as
  `stretcher-fmi params --contract`, aside);
- a library error names the parameter and lists it in ``names``;
- the CLI's one line names the flag instead (through a subprocess, as a user sees it).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from conftest import run_cli
from orchestrator.cli.common import FLAGS, error_line
from orchestrator.cosim.scenario import Scenario
from stretcher_fmi.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = [*sorted((ROOT / "src" / "stretcher_fmi").rglob("*.py")),
           *sorted((ROOT / "orchestrator" / "cosim").rglob("*.py")),
           *sorted((ROOT / "orchestrator" / "studies").rglob("*.py")),
           ROOT / "orchestrator" / "files.py"]
_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]+")
_COMMAND = re.compile(r"`stretcher-fmi [^`]*`")  # a pointer to a whole command is no flag


def _error_texts(tree):
    """(line, text) of every string literal in the arguments of a call to a *Error class."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            fn = node.func
            name = fn.id if isinstance(fn, ast.Name) else getattr(fn, "attr", "")
            if name.endswith("Error"):
                for arg in [*node.args, *(k.value for k in node.keywords)]:
                    for sub in ast.walk(arg):
                        if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                            yield sub.lineno, sub.value


def test_no_library_error_names_a_cli_flag():
    found = []
    for path in LIBRARY:
        for line, text in _error_texts(ast.parse(path.read_text())):
            if _FLAG.search(_COMMAND.sub("", text)):
                found.append(f"{path.relative_to(ROOT)}:{line}: {text!r}")
    assert not found, "\n".join(found)


def test_a_library_error_names_the_parameter_and_the_cli_maps_it_to_the_flag():
    from orchestrator.cosim.scenario import prepare
    with pytest.raises(InputError) as info:
        prepare(Scenario(duration=10.0, step=0.05))
    exc = info.value
    assert str(exc).startswith("step 0.05 s cannot be stable") and exc.names == ("step",)
    assert error_line(exc).startswith("--step 0.05 s cannot be stable")
    # two parameters; a quoted or dotted name and a word that merely contains one stay
    exc = InputError("duration 9 s at step 1 s is more than 5e7 steps; 'step' and x.step",
                     names=("duration", "step"))
    assert error_line(exc) == ("--duration 9 s at --step 1 s is more than 5e7 steps; "
                               "'step' and x.step")
    assert FLAGS["speed_kmh"] == "--speed"


@pytest.mark.parametrize("args, line", [
    (["run", "--step", "0.05", "--duration", "1"], "error: --step 0.05 s cannot be stable"),
    (["run", "--duration", "0.0005"], "error: --duration 0.0005 s is shorter than one --step 0.002 s"),
    (["rig", "--freqs", "0.5:20:1"], "error: --freqs N must be in [2, 200], got 1"),
    # the parameter quoted as the component names it stays; the settings it came from are flags
    (["run", "--duration", "0.05"], "parameter 'duration' = 0.05 is outside its range [0.1, "
                                    "36000] s (from --road, --speed and --duration)"),
    (["optimize", "--var", "Isolator.kz=-5:2"], "error: --var Isolator.kz=-5:2: Isolator: "
                                                 "parameter 'kz' = -5 is outside its range"),
])
def test_the_cli_line_still_names_the_flag(args, line):
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    assert line in r.stderr, r.stderr
