"""Exceptions that carry their context; the CLI turns them into one-line messages.

`InputError` is the user's fault (bad file, bad value): exit code 2.
`SimulationError` is a failure during a run (FMU error, divergence): exit code 1.
"""
from __future__ import annotations


class StretcherError(Exception):
    """Base class: every error of this package renders as one line.

    ``names``: the parameters the message names, as the library calls them (e.g. "step");
    a front end that sets them under other names (the CLI's --step) substitutes its own.
    """

    exit_code = 1
    names: tuple[str, ...] = ()

    def one_line(self) -> str:
        """Returns
        -------
        str
            The message with every run of white space (newlines too) as one blank.
        """
        return " ".join(str(self).split())


class InputError(StretcherError, ValueError):
    """Bad user input: a wrong file, a missing column, a value out of range.

    Parameters
    ----------
    message : str
        What is wrong.
    source : str, optional
        The file or input it concerns.
    """

    exit_code = 2

    def __init__(self, message: str, *, source: str | None = None, names: tuple[str, ...] = ()):
        self.source = source
        self.names = tuple(names)
        super().__init__(f"{source}: {message}" if source else message)


# optional third-party modules -> the extra of pyproject.toml that installs them
EXTRAS = {"distributed": "studies", "dask": "studies", "libcosimpy": "test", "asammdf": "daq",
          "nptdms": "daq", "h5py": "daq", "pyuff": "daq"}


class MissingModuleError(InputError):
    """A third-party module is not installed: says what to install (exit 2, before any work).

    Parameters
    ----------
    module : str
        The module's import name.
    needed_for : str, optional
        What needs it.
    """

    def __init__(self, module: str, needed_for: str | None = None):
        self.module = module.split(".")[0]
        extra = EXTRAS.get(self.module)
        how = (f'pip install "stretcher-fmi[{extra}]"' if extra else
               "a dependency of stretcher-fmi; reinstall it: pip install stretcher-fmi")
        what = f"{needed_for} needs" if needed_for else "missing"
        super().__init__(f"{what} the Python module '{self.module}' ({how})",
                         names=(needed_for,) if needed_for else ())


class ParameterError(InputError):
    """A parameter value outside its declared range, or unknown.

    Parameters
    ----------
    component : str
        Component (or instance) name.
    name : str
        Parameter name.
    message : str
        What is wrong with it, e.g. "= 5 is outside its range [0, 1]".
    """

    def __init__(self, component: str, name: str, message: str):
        self.component = component
        self.name = name
        super().__init__(f"parameter '{name}' {message}", source=component)


class SimulationError(StretcherError, RuntimeError):
    """A run failed: names the component, the FMI call and the time.

    Parameters
    ----------
    message : str
        What went wrong.
    component : str, optional
        Instance name.
    call : str, optional
        The FMI call (e.g. "fmi2DoStep").
    time : float, optional
        Simulation time (s).
    status : str, optional
        The FMI status returned.
    """

    exit_code = 1

    def __init__(self, message: str, *, component: str | None = None,
                 call: str | None = None, time: float | None = None,
                 status: str | None = None, names: tuple[str, ...] = ()):
        self.component, self.call, self.time, self.status = component, call, time, status
        self.names = tuple(names)
        where = []
        if component:
            where.append(component)
        if call:
            where.append(call)
        if time is not None:
            where.append(f"t={time:.6g} s")
        if status:
            where.append(status)
        prefix = " ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class DivergenceError(SimulationError):
    """A non-finite or runaway signal: suggests a smaller step."""


class WriteError(StretcherError, OSError):
    """A result file could not be written (a full disk, a quota, an I/O error): the run
    failed, exit code 1, and the line names the file. An OSError, so code that tolerates a
    file it cannot write still does.

    Parameters
    ----------
    message : str
        Which file and why.
    """

    exit_code = 1
