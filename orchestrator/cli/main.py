"""`stretcher-fmi` command line: thin argparse subcommands over library functions.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (called with the parsed args, returns an exit code). Errors of this package print as
one line on stderr (exit 2 for bad input, 1 for a failed run); ``--debug`` shows the traceback.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import re
import sys
import traceback

# Command modules, in the order `--help` lists them.
COMMAND_MODULES = [
    "orchestrator.cli.cmd_run",
    "orchestrator.cli.cmd_compare",
    "orchestrator.cli.cmd_evaluate",
    "orchestrator.cli.cmd_params",
    "orchestrator.cli.cmd_build",
    "orchestrator.cli.cmd_export",
    "orchestrator.cli.cmd_cross_check",
    "orchestrator.cli.cmd_rig",
    "orchestrator.cli.cmd_shock",
    "orchestrator.cli.cmd_optimize",
    "orchestrator.cli.cmd_identify",
    "orchestrator.cli.cmd_validate",
    "orchestrator.cli.cmd_study",
]

# a ModuleNotFoundError naming one of these (or the standard library) is a bug, not an install
OWN_PACKAGES = {"orchestrator", "stretcher_fmi", "stretcher_fmi_fmus"}


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        # no abbreviations: `compare --isolator` must not become `--isolator-fmu`
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        # take "--step -1e-3" as a (negative) value, not as an unknown option, so that the
        # range check names the problem; argparse's own pattern misses exponents
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message):  # argparse's own usage errors: one line, exit 2, named by
        self.exit(2, f"{self.prog}: error: {message}\n")  # the command, as every other error


class _Once(argparse._StoreAction):
    """A single-valued option given twice is refused, never silently the last."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given_once", {})
        if self.dest in given:
            several = ("; several roads in one comparison: --road gravel,asphalt"
                       if self.dest == "road" and parser.prog.endswith(" compare") else "")
            parser.error(f"{option_string} given twice ({given[self.dest]}, then {values}): "
                         f"give it once{several}")
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


def _refuse_repeats(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:
        if type(action) is argparse._StoreAction and action.option_strings:
            action.__class__ = _Once
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _refuse_repeats(child)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("stretcher-fmi")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="stretcher-fmi",
        description="Co-simulate an ambulance stretcher isolator with FMI components, "
                    "evaluate ride comfort per ISO 2631-1, compare isolator variants.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"stretcher-fmi {_version()}",
                        help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a command not written yet
                continue
            raise
        module.register(sub)
    _refuse_repeats(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # --debug anywhere on the line, before or after the command (argparse takes no value
    # that starts with '--', so it is never an option's value)
    debug = "--debug" in argv
    args, extra = parser.parse_known_args([a for a in argv if a != "--debug"])
    if extra:  # named by the command they were given to, as its other errors are
        where = f"stretcher-fmi {args.command}" if getattr(args, "command", None) else parser.prog
        parser.exit(2, f"{where}: error: unrecognized arguments: {' '.join(extra)}\n")
    vars(args).pop("_given_once", None)
    args.debug = debug
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from ..cosim.interrupts import install_stop_handlers, interrupt_exit_code
    from ..cosim.watchdog import GIVE_UP, set_timeout
    from ..files import release_all as _release
    set_timeout(getattr(args, "fmu_timeout", None))  # the bound of every user-FMU call
    GIVE_UP.append(_release)  # a process the watchdog must end leaves its folders released
    install_stop_handlers()  # SIGTERM / SIGHUP stop a command as Ctrl-C does
    try:
        return _run_command(args, interrupt_exit_code)
    finally:
        _end_children()
        from ..files import release_all
        release_all()
        from ..cosim.ssp_archive import remove_extracted
        remove_extracted()  # the .ssp archives unpacked for this command
        from ..cosim.fmu_cache import remove_transient
        remove_transient()  # a cache made for this command alone


def _end_children() -> None:
    """Worker processes of this command end with it (a signal reaches only the parent)."""
    import multiprocessing
    for child in multiprocessing.active_children():
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(timeout=3.0)
        if child.is_alive():
            child.kill()


def _run_command(args, interrupt_exit_code) -> int:
    from stretcher_fmi.errors import MissingModuleError, StretcherError

    from .common import error_line
    try:
        return int(args.func(args) or 0)
    except StretcherError as exc:
        if args.debug:  # the traceback, then the same line and exit code as without --debug
            traceback.print_exc()
        print(f"stretcher-fmi {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except ModuleNotFoundError as exc:
        top = (exc.name or "").split(".")[0]
        if args.debug or not top or top in OWN_PACKAGES or top in sys.stdlib_module_names:
            raise
        err = MissingModuleError(top)  # an install problem: say what to install
        print(f"stretcher-fmi {args.command}: error: {err.one_line()}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"stretcher-fmi {args.command}: interrupted", file=sys.stderr)
        return interrupt_exit_code()
    except BrokenPipeError:  # the reader of stdout left (console_main), not an input error
        raise
    except (OSError, ValueError) as exc:
        if args.debug:
            traceback.print_exc()
        msg = " ".join(str(exc).split())
        if isinstance(exc, OSError) and exc.errno in WRITE_FAILURES:  # the machine's, not the input's
            where = f"cannot write {exc.filename}: " if exc.filename else "cannot write: "
            print(f"stretcher-fmi {args.command}: error: {where}{exc.strerror or msg}",
                  file=sys.stderr)
            return 1
        print(f"stretcher-fmi {args.command}: error: {msg}", file=sys.stderr)
        return 2


# errors of writing that are the machine's state, not the user's input: a failed run (exit 1)
WRITE_FAILURES = {getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EIO", "EROFS")
                  if hasattr(errno, n)}

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE (13): what a shell reports for `yes | head`


def console_main() -> None:
    """Entry point of the console script.

    Exits without interpreter finalisation once FMUs were loaded: pythonfmu 0.7's native
    library intermittently corrupts the heap during interpreter shutdown (about 1 run in 30
    aborts with 'corrupted double-linked list' after all output is written). Every result
    file is already written atomically and closed at this point.

    A reader that closes stdout early (`stretcher-fmi compare | head`) ends the command
    quietly: stdout goes to /dev/null (so no later flush fails) and the exit code is 141, the
    code of a process ended by SIGPIPE. Not 0: the lines the reader did not take may have
    said that a variant FAILED (exit 1), so success is not claimed; a pipeline without
    `pipefail` reports the reader's status anyway, as for any Unix tool.
    """
    import os
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        code = EXIT_BROKEN_PIPE
    except KeyboardInterrupt:  # before the command's own handling began (parsing, imports)
        # nothing is imported here: an import the signal cut short cannot be run again
        stops = sys.modules.get("orchestrator.cosim.interrupts")
        print("stretcher-fmi: interrupted before any work; nothing written", file=sys.stderr)
        code = stops.interrupt_exit_code() if stops else 130
    sys.stderr.flush()
    if "fmpy.fmi2" in sys.modules:
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()
