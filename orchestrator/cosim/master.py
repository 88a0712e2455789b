"""Fixed-step co-simulation master on fmpy's FMU2Slave.

Structure after libcosim: the `System` (structure) is instantiated into `FmuInstance`s
(execution), stepped by an algorithm strategy (`GaussSeidel` or `Jacobi`) and watched by
observers (recording, divergence guard). Time is start + k·h with integer k.

Per step and FMU there is one batched fmi2SetReal and one fmi2GetReal on preallocated numpy
buffers, called through fmpy's raw ctypes functions (fmpy's list-based getReal/setReal
spends most of its time converting lists, docs/design.md §8). Every instance's output
buffer is a view into one vector Y of all connected outputs, so a destination's inputs are
one ``Y.take(idx, out=in_buf)`` (plus an in-place sign change for factor −1 connections), or
no copy at all when they are a contiguous block of Y (the Occupant's forces); observers
(orchestrator.cosim.observers) read Y directly. Inputs and outputs are ordered by value
reference, so the FMU glue can treat them as slices (fmu_glue.ComponentSlave.set_real /
get_real).

Gauss-Seidel order, from the connection graph: FMUs whose connected outputs depend on
connected inputs (direct feedthrough: the isolator's forces) are evaluated after their
sources at each communication point, so the bodies step with forces consistent with their
own positions at the start of the step. Jacobi uses only last step's outputs everywhere (as
libcosim does), so the force reaches the bodies one step later.
"""
from __future__ import annotations

import ctypes
import math
import tempfile
import weakref
from contextlib import suppress
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from stretcher_fmi.errors import InputError, SimulationError

from .observers import _POSITION, DivergenceGuard, Observer, Recorder, Signal  # noqa: F401
from .components import physics_class
from .system import System

_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
FMI2_WARNING = 1  # the status check: a call returning more than fmi2Warning has failed
_EXTRACTED: dict[str, str] = {}
_MODEL_DESCRIPTIONS: dict[str, object] = {}


def model_description(fmu_path: Path):
    """fmpy's model description of an FMU (cached); a file that is no FMU or whose
    modelDescription fmpy refuses (e.g. an undefined unit) is bad input in one line.

    Parameters
    ----------
    fmu_path : Path
        The .fmu file.

    Returns
    -------
    fmpy.model_description.ModelDescription
        Read once per path and process.

    Raises
    ------
    InputError
        Not a readable FMU, or a modelDescription.xml fmpy refuses.
    """
    import zipfile
    from fmpy import read_model_description
    key = str(fmu_path)
    if key not in _MODEL_DESCRIPTIONS:
        try:
            _MODEL_DESCRIPTIONS[key] = read_model_description(key)
        except (zipfile.BadZipFile, KeyError, OSError) as exc:
            raise InputError(f"not a readable FMU ({type(exc).__name__}: {exc})", source=key) from None
        except Exception as exc:  # fmpy's ValidationError, lxml's XMLSyntaxError, ...
            detail = _bad_reference(key) or " ".join(str(exc).split())
            raise InputError(f"modelDescription.xml refused: {detail}", source=key) from None
    return _MODEL_DESCRIPTIONS[key]


def _bad_reference(fmu: str) -> str:
    """What in <ModelStructure> points past the model's variables (fmpy fails on it with a
    bare 'list index out of range'): the variable, its attribute and the index; '' if none."""
    import re
    import zipfile
    from xml.etree import ElementTree
    try:
        with zipfile.ZipFile(fmu) as zf:
            with zf.open("modelDescription.xml") as fh:
                root = ElementTree.parse(fh).getroot()
    except Exception:
        return ""
    variables = root.findall("./ModelVariables/ScalarVariable")
    n = len(variables)
    for section in root.findall("./ModelStructure/*"):
        for unknown in section.findall("Unknown"):
            refs = [("index", unknown.get("index", ""))]
            refs += [("dependencies", d) for d in (unknown.get("dependencies") or "").split()]
            for attr, text in refs:
                if not re.fullmatch(r"[0-9]+", text or "") or not 1 <= int(text) <= n:
                    k = unknown.get("index", "")
                    name = (variables[int(k) - 1].get("name") if re.fullmatch(r"[0-9]+", k)
                            and 1 <= int(k) <= n else f"index {k}")
                    return (f"<ModelStructure><{section.tag}> entry of '{name}': {attr} "
                            f"'{text}' is not the index of one of the {n} model variables "
                            f"(1..{n})")
    return ""


def output_dependencies(md) -> dict[str, set[str]]:
    """Output name -> the variables it depends on directly. FMI 2.0: an output listed
    without a `dependencies` attribute (pythonfmu writes none) depends on every input, and
    so does an output missing from <ModelStructure><Outputs>.

    Parameters
    ----------
    md : fmpy ModelDescription
        From `model_description`.

    Returns
    -------
    dict of str to set of str
        For every output, the names of the variables it depends on directly.
    """
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    listed = {u.variable.name: (set(inputs) if u.dependencies is None
                                else {d.name for d in u.dependencies}) for u in md.outputs}
    return {v.name: listed.get(v.name, set(inputs))
            for v in md.modelVariables if v.causality == "output"}


def unit_of(variable) -> str:
    """The unit of a Real variable: its own or its declared type's ('' if none).

    Parameters
    ----------
    variable : fmpy ScalarVariable

    Returns
    -------
    str
    """
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


def _extract(fmu_path: Path) -> str:
    """Unpack an FMU once: next to it (`<name>.fmu.d/`, reused by later processes while the
    FMU is unchanged) where that folder is writable, else into a temporary folder."""
    import os
    import shutil

    from fmpy import extract
    key = str(fmu_path)
    if key in _EXTRACTED:
        return _EXTRACTED[key]
    fmu_path = Path(fmu_path)
    target = fmu_path.with_name(fmu_path.name + ".d")
    stamp = target / ".source-mtime"
    mtime = str(fmu_path.stat().st_mtime_ns)
    if stamp.exists() and stamp.read_text() == mtime and _unpacked_intact(fmu_path, target):
        _EXTRACTED[key] = str(target)
        return _EXTRACTED[key]
    try:
        tmp = tempfile.mkdtemp(prefix=".sfmi_", dir=fmu_path.parent)
    except OSError:
        _EXTRACTED[key] = extract(key, tempfile.mkdtemp(prefix="sfmi_"))
        return _EXTRACTED[key]
    extract(key, tmp)
    Path(tmp, ".source-mtime").write_text(mtime)
    if target.exists():
        shutil.rmtree(target, ignore_errors=True)
    try:
        os.replace(tmp, target)
    except OSError:  # another process put it there first
        shutil.rmtree(tmp, ignore_errors=True)
    _EXTRACTED[key] = str(target)
    return _EXTRACTED[key]


def _unpacked_intact(fmu_path: Path, folder: Path) -> bool:
    """Every member of the FMU is in its unpacked folder with its size (a truncated or
    missing binary there is unpacked again instead of crashing the process)."""
    import zipfile
    try:
        with zipfile.ZipFile(fmu_path) as zf:
            return all((folder / m.filename).stat().st_size == m.file_size
                       for m in zf.infolist() if not m.is_dir())
    except (OSError, zipfile.BadZipFile):
        return False


def _raw_calls(slave, keep_gil: bool = True):
    """(fmi2DoStep, fmi2GetReal, fmi2SetReal, untyped) of the FMU's loaded library, called
    without releasing the GIL.

    fmpy loads the library with ctypes.CDLL, whose calls release the GIL; a Python FMU
    (pythonfmu) takes it straight back to run its Python code, so every call pays a GIL hand
    over for nothing. The same functions of the same loaded library through ctypes.PyDLL
    (same handle) keep it. fmi2DoStep keeps fmpy's argument types; fmi2GetReal/fmi2SetReal
    get none and are called with arguments that are already ctypes objects (component
    pointer, value-reference array, size, value pointer): ctypes then converts nothing,
    about 1 µs less per call than fmpy's POINTER argtypes (benchmarks/bench_cosim.py).
    Falls back to fmpy's typed functions (untyped False); keep_gil False takes them always
    (a user's FMU: its calls release the GIL, so the watchdog thread runs beside a native
    call that hangs)."""
    raw = slave._functions
    if not keep_gil:
        return raw["fmi2DoStep"], raw["fmi2GetReal"], raw["fmi2SetReal"], False
    try:
        lib = ctypes.PyDLL(None, handle=slave.dll._handle)
        do_step = lib["fmi2DoStep"]  # fresh function objects: fmpy's stay as they are
        do_step.argtypes, do_step.restype = raw["fmi2DoStep"].argtypes, raw["fmi2DoStep"].restype
        get_real, set_real = lib["fmi2GetReal"], lib["fmi2SetReal"]
        for f in (get_real, set_real):
            f.argtypes, f.restype = None, ctypes.c_int
        return do_step, get_real, set_real, True
    except (AttributeError, OSError, KeyError):  # pragma: no cover - unusual fmpy/library
        return raw["fmi2DoStep"], raw["fmi2GetReal"], raw["fmi2SetReal"], False


class LogRouter:
    """The FMU messages of one master's instances, the last ``keep`` per instance name.

    fmpy's native logger proxy keeps one Python logger for the whole process (the one
    registered last) and must never be left holding a freed one, so the ctypes callback is
    one process-wide function, `_route`; each instance's callbacks carry its router's key as
    componentEnvironment (which FMUs hand back with every message), and `_route` delivers
    the message to that router. A router that is gone drops its messages.
    """

    _live: "weakref.WeakValueDictionary[int, LogRouter]" = weakref.WeakValueDictionary()
    _callback = None  # the process-wide ctypes logger, created once

    def __init__(self, keep: int = 20):
        """Parameters
        ----------
        keep : int
            Messages kept per instance (the newest).
        """
        self.keep = keep
        self.boxes: dict[str, list[str]] = {}
        self.key = id(self)
        LogRouter._live[self.key] = self

    def mailbox(self, name: str) -> list[str]:
        """An empty message list for instance ``name`` (replacing an earlier one).

        Parameters
        ----------
        name : str
            The instance name the FMU logs with.

        Returns
        -------
        list of str
            Filled with that instance's messages as they arrive.
        """
        box = self.boxes[name] = []
        return box

    def deliver(self, instance: str, message: str) -> None:
        """Append one message to the mailbox of ``instance``, keeping the newest ``keep``.

        Parameters
        ----------
        instance : str
            The instance name the FMU logged with.
        message : str
        """
        box = self.boxes.setdefault(instance, [])
        box.append(message)
        del box[:-self.keep]

    def callbacks(self):
        """fmi2CallbackFunctions for one instance, routed here (keep them alive with it).

        Returns
        -------
        fmpy.fmi2.fmi2CallbackFunctions
            Logger (through fmpy's proxy where present), calloc/free, and this router's key
            as componentEnvironment.
        """
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        if LogRouter._callback is None:
            LogRouter._callback = fmi2CallbackLoggerTYPE(_route)
        cb = fmi2CallbackFunctions()
        cb.logger = LogRouter._callback
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = self.key
        with suppress(Exception):  # older fmpy without the proxy: the logger is called directly
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
        return cb


def _route(environment, instance, status, category, message):
    router = LogRouter._live.get(environment)
    if router is not None:
        router.deliver(instance.decode("utf-8", "replace") if instance else "",
                       message.decode("utf-8", "replace") if message else "")


class FastCalls(NamedTuple):
    """The per-step FMI calls of one instance, prebuilt on its current buffers.

    Each call is a raw function and its prebuilt first arguments, called as below (no
    wrapper in between: a lambda or functools.partial around each call costs a few % of
    the co-simulation); each returns the FMI status, to compare with FMI2_WARNING
    (`FmuInstance.raise_status` turns a failure into the error). None: nothing to call.
    """

    pull: Callable[[], None] | None          # pull(): inputs from the master's Y
    set_inputs: tuple | None                 # (fn, args): fn(*args), fmi2SetReal of the inputs
    do_step: tuple                           # (fn, c): fn(c, t, h, 1), fmi2DoStep
    get_outputs: tuple | None                # (fn, args): fn(*args), fmi2GetReal of the outputs


class FmuInstance:
    """One FMU instance with preallocated input/output buffers and raw FMI calls."""

    def __init__(self, name: str, fmu_path: Path, router: LogRouter | None = None,
                 watched: bool = False):
        """Instantiate one FMU.

        Parameters
        ----------
        name : str
            Instance name (the SSP element name).
        fmu_path : Path
            The .fmu file.
        router : LogRouter, optional
            Where the FMU's messages go (the master's); a private one if not given.
        watched : bool
            A user's FMU: every FMI call is bounded by the watchdog (orchestrator.cosim.watchdog).
        """
        from fmpy.fmi2 import FMU2Slave
        self.name = name
        self.watched = bool(watched)
        self.path = Path(fmu_path)
        self.md = model_description(self.path)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.router = router if router is not None else LogRouter()
        self.messages = self.router.mailbox(name)
        self._callbacks = self.router.callbacks()
        self.initialized = False  # fmi2ExitInitializationMode succeeded since the last reset
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=_extract(self.path),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=name)
        self._call("fmi2Instantiate", lambda: self.slave.instantiate(callbacks=self._callbacks, loggingOn=True))
        self._c = self.slave.component
        self._do_step, self._get_real, self._set_real, untyped = _raw_calls(self.slave,
                                                                             not self.watched)
        if self.watched:
            from .watchdog import Watched
            self._do_step = clock = Watched(self._do_step, name, "fmi2DoStep")
            self._get_real = Watched(self._get_real, name, "fmi2GetReal", clock)
            self._set_real = Watched(self._set_real, name, "fmi2SetReal", clock)
        self._c_arg = ctypes.c_void_p(self._c) if untyped else self._c
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.dependencies = output_dependencies(self.md)
        self.configure([], [])

    # ---- buffers ----------------------------------------------------------------------
    def configure(self, in_names: list[str], out_names: list[str], out_buf=None) -> None:
        """Set the connected inputs and requested outputs (each in value-reference order).

        Parameters
        ----------
        in_names : list of str
            The inputs the master sets.
        out_names : list of str
            The outputs it reads.
        out_buf : numpy.ndarray, optional
            A float64 view to use as the output buffer (the master's Y block); a new array if
            not given.

        Raises
        ------
        InputError
            A name that is no variable of the FMU.
        """
        for n in list(in_names) + list(out_names):
            if n not in self.variables:
                raise InputError(f"{self.name} ({self.path.stem}) has no variable '{n}'")
        vref = lambda n: self.variables[n].valueReference  # noqa: E731
        self.in_names = sorted(dict.fromkeys(in_names), key=vref)
        self.out_names = sorted(dict.fromkeys(out_names), key=vref)
        self.in_index = {n: k for k, n in enumerate(self.in_names)}
        self.out_index = {n: k for k, n in enumerate(self.out_names)}
        self.in_vr = (ctypes.c_uint * max(1, len(self.in_names)))(*[vref(n) for n in self.in_names])
        self.out_vr = (ctypes.c_uint * max(1, len(self.out_names)))(*[vref(n) for n in self.out_names])
        self.out_buf = np.zeros(len(self.out_names)) if out_buf is None else out_buf
        self._n_in, self._n_out = len(self.in_names), len(self.out_names)
        self._out_ptr = self.out_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        # the argument tuples of the per-step calls, built once (see _raw_calls)
        self._get_args = (self._c_arg, self.out_vr, ctypes.c_size_t(self._n_out), self._out_ptr)
        self.set_input_buffer(np.zeros(len(self.in_names)))
        self.sources_of: set[str] = set()
        self._take = None          # (Y.take, index array) or None: nothing to copy
        self._scale: list = []     # (view of in_buf, factor) for factors other than 1

    def set_pull(self, take, idx, scale) -> None:
        """How `pull` fills the inputs: ``take(idx, out=in_buf)`` (the master's Y.take),
        then each (view of the input buffer, factor) scaled in place (Master._plan_pull).

        Parameters
        ----------
        take : callable
            ``Y.take`` of the master's output vector.
        idx : numpy.ndarray of intp
            Position in Y of each input, in input order.
        scale : list of (numpy.ndarray, float)
            Views of the input buffer and the factor other than 1 each is multiplied by.
        """
        self._take = (take, idx)
        self._scale = list(scale)

    def fast_calls(self) -> FastCalls:
        """The per-step calls on the current buffers (build them after `configure`, the
        input buffer and the pull plan are final).

        Returns
        -------
        FastCalls
            pull / set_inputs / get_outputs (None where nothing is connected) and do_step.
        """
        return FastCalls(
            pull=self.pull if self._take is not None else None,
            set_inputs=(self._set_real, self._set_args) if self._n_in else None,
            do_step=(self._do_step, self._c),
            get_outputs=(self._get_real, self._get_args) if self._n_out else None)

    def set_input_buffer(self, buf) -> None:
        """Use ``buf`` as the input buffer (e.g. a view of the master's Y: no copy at all).

        Parameters
        ----------
        buf : numpy.ndarray
            float64, one value per connected input.
        """
        self.in_buf = buf
        self._in_ptr = buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._set_args = (self._c_arg, self.in_vr, ctypes.c_size_t(self._n_in), self._in_ptr)

    def pull(self) -> None:
        """Copy connected source outputs (from the master's Y) into the input buffer."""
        if self._take is not None:
            take, idx = self._take
            take(idx, out=self.in_buf)
            for view, fac in self._scale:
                if fac == -1.0:
                    np.negative(view, out=view)
                else:
                    np.multiply(view, fac, out=view)

    def set_inputs(self, t: float) -> None:
        """fmi2SetReal of every connected input from the input buffer.

        Parameters
        ----------
        t : float
            Current time (s), for the error message.
        """
        if self._n_in:
            status = self._set_real(*self._set_args)
            if status > 1:
                self.raise_status("fmi2SetReal", status, t)

    def get_outputs(self, t: float) -> None:
        """fmi2GetReal of every requested output into the output buffer.

        Parameters
        ----------
        t : float
            Current time (s), for the error message.
        """
        if self._n_out:
            status = self._get_real(*self._get_args)
            if status > 1:
                self.raise_status("fmi2GetReal", status, t)

    def do_step(self, t: float, h: float) -> None:
        """fmi2DoStep from t over h.

        Parameters
        ----------
        t : float
            Current communication point (s).
        h : float
            Communication step (s).
        """
        status = self._do_step(self._c, t, h, 1)
        if status > 1:
            self.raise_status("fmi2DoStep", status, t)

    # ---- lifecycle --------------------------------------------------------------------
    def set_parameters(self, values: dict) -> None:
        """Set parameter (or input start) values by name, each with the setter of its type.

        Parameters
        ----------
        values : dict of str to value
            Converted to the variable's FMI type (Real, Integer, Boolean, String).

        Raises
        ------
        InputError
            An unknown parameter, or a value that does not convert.
        """
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None or var.causality not in ("parameter", "input"):
                raise InputError(f"{self.name} ({self.path.stem}) has no parameter '{name}'")
            setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                      "Boolean": self.slave.setBoolean, "String": self.slave.setString}[var.type]
            if var.type == "String":
                value = value.decode() if isinstance(value, bytes) else str(value)  # fmpy encodes
                self._call("fmi2SetString", lambda: self.slave.setString([var.valueReference], [value]))
                continue
            try:
                conv = {"Real": float, "Integer": int, "Boolean": bool}[var.type](value)
                if var.type == "Integer" and float(value) != int(float(value)):
                    raise ValueError
            except (TypeError, ValueError):
                raise InputError(f"{self.name}.{name}: '{value}' is not a valid {var.type}") from None
            self._call(f"fmi2Set{var.type}", lambda: setter([var.valueReference], [conv]))

    def enter_initialization(self, start: float, stop: float | None) -> None:
        """fmi2SetupExperiment and fmi2EnterInitializationMode.

        Parameters
        ----------
        start : float
            Start time (s).
        stop : float or None
            Stop time (s), if defined.
        """
        self._call("fmi2SetupExperiment", lambda: self.slave.setupExperiment(startTime=start, stopTime=stop))
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode)
        self.initialized = True

    def reset(self) -> None:
        self._call("fmi2Reset", self.slave.reset)
        self.initialized = False

    def free(self) -> None:
        """Best effort: fmi2Terminate if initialised (FMI allows it only then; a failed
        instance may refuse it), then fmi2FreeInstance."""
        def call(name, fn):  # a user's FMU: bounded by the watchdog here too
            if self.watched:
                from .watchdog import watched_call
                return watched_call(self.name, name, None, fn)
            return fn()
        # a stop signal while a user's FMU is freed stops that call only (the run's own
        # interrupt check has it already): the results stand
        if self.initialized:
            with suppress(Exception, KeyboardInterrupt):
                call("fmi2Terminate", self.slave.terminate)
        with suppress(Exception, KeyboardInterrupt):
            # fmi2FreeInstance only: fmpy's freeInstance also dlclose()s the library, and
            # unloading pythonfmu's native library while the interpreter lives is unsafe.
            call("fmi2FreeInstance", lambda: self.slave.fmi2FreeInstance(self.slave.component))

    def _call(self, name, fn, t=None):
        from fmpy.fmi1 import FMICallException
        try:
            if self.watched:
                from .watchdog import watched_call
                return watched_call(self.name, name, t, fn)
            return fn()
        except FMICallException as exc:
            self.raise_status(name, exc.status, t)
        except Exception as exc:
            if isinstance(exc, InputError):
                raise
            raise SimulationError(str(exc), component=self.name, call=name, time=t) from exc

    def raise_status(self, call: str, status: int, t: float | None) -> None:
        """Raise the SimulationError of a failed call (status > FMI2_WARNING), with the
        FMU's last message.

        Parameters
        ----------
        call : str
            The FMI function, e.g. "fmi2DoStep".
        status : int
            The fmi2Status it returned.
        t : float or None
            Time of the call (s).
        """
        detail = self._last_message() or "no message from the FMU"
        raise SimulationError(detail, component=self.name, call=call, time=t,
                              status=_STATUS[status] if status < len(_STATUS) else str(status))

    def _last_message(self) -> str:
        """The FMU's newest message that says something; for an exception in a pythonfmu
        FMU ("Fatal py exception encountered: [doStep] PyObject_CallMethod" and the
        exception's repr on the next line) the exception itself."""
        for msg in reversed(self.messages):
            if msg.startswith("Fatal py exception"):
                head, _, text = msg.partition("\n")
                text = " ".join(text.split())
                if text and text != "unknown error" and \
                        not text.startswith(("FmuHang", "FmuAbort", "KeyboardInterrupt")):
                    return f"the FMU raised {text}"
                continue
            if msg and msg != "unknown error":
                return msg.split(": ", 1)[-1] if msg.startswith(self.name) else msg
        return ""


# ---- algorithms ---------------------------------------------------------------------------
def exchange_plan(instances: list[FmuInstance]) -> list[tuple]:
    """(instance, its FastCalls) per instance, for `exchange`.

    Parameters
    ----------
    instances : list of FmuInstance
        In evaluation order; configured and wired.

    Returns
    -------
    list of (FmuInstance, FastCalls)
    """
    return [(inst, inst.fast_calls()) for inst in instances]


def exchange(plan: list[tuple], t: float) -> None:
    """Each instance in turn takes its inputs from Y and gives its outputs at time t: the
    direct-feedthrough pass of a Gauss–Seidel step and of the initialisation.

    Parameters
    ----------
    plan : list of tuple
        From `exchange_plan`, in evaluation order.
    t : float
        Time of the exchange (s), for error messages.
    """
    for inst, (pull, set_inputs, _, get_outputs) in plan:
        if pull is not None:
            pull()
        if set_inputs is not None:
            status = set_inputs[0](*set_inputs[1])
            if status > FMI2_WARNING:
                inst.raise_status("fmi2SetReal", status, t)
        if get_outputs is not None:
            status = get_outputs[0](*get_outputs[1])
            if status > FMI2_WARNING:
                inst.raise_status("fmi2GetReal", status, t)


class GaussSeidel:
    """Sources (state outputs) set their inputs and step; then every FMU steps; sources give
    their outputs at t + h; direct-feedthrough FMUs then take their inputs at t + h and give
    their outputs; last, sources with observed outputs that depend on their inputs (the
    bodies' accelerations on the isolator forces) take their inputs at t + h once more, so
    what the observers record at t + h is consistent with the inputs at t + h (formed with
    the extrapolated inputs instead, the deck a_w,z reads (ωh)² high: +2.9 % at 5 ms).
    ``prepare`` flattens that order into lists of each instance's FastCalls, so a step runs
    no per-instance Python method and no wrapper around an FMI call."""

    name = "gauss-seidel"

    def prepare(self, m: "Master") -> None:
        """Flatten the step order of master ``m`` (after its initialisation).

        Parameters
        ----------
        m : Master
            Wired and initialised.
        """
        src = exchange_plan(m.sources)
        self._pre_all = [(inst, f.pull, *f.set_inputs) for inst, f in src
                         if f.set_inputs is not None]
        # a refreshed source got the inputs of t at the end of the last step: set again only
        # when an observer may have changed Y since (a fault injection does, ``observe``)
        self._pre_held = [p for p in self._pre_all if p[0] not in m.refreshed]
        self._pre = self._pre_all
        self._steps = [(inst, *inst.fast_calls().do_step) for inst in m.instances]
        self._post = [(inst, *f.get_outputs) for inst, f in src if f.get_outputs is not None]
        self._feed = exchange_plan(m.feedthrough + m.refreshed)

    def observe(self, observers) -> None:
        """Skip the refreshed sources' repeated fmi2SetReal unless an observer writes Y.

        Parameters
        ----------
        observers : list of Observer
        """
        writes = any(getattr(o, "writes_outputs", False) for o in observers)
        self._pre = self._pre_all if writes else self._pre_held

    def step(self, m: "Master", t: float, h: float) -> None:
        """One communication step from t to t + h.

        Parameters
        ----------
        m : Master
        t : float
            Communication point (s).
        h : float
            Communication step (s).
        """
        t1 = t + h
        for inst, pull, set_real, args in self._pre:
            if pull is not None:
                pull()
            status = set_real(*args)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2SetReal", status, t)
        for inst, do_step, c in self._steps:
            status = do_step(c, t, h, 1)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2DoStep", status, t)
        for inst, get_real, args in self._post:
            status = get_real(*args)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2GetReal", status, t1)
        exchange(self._feed, t1)


class Jacobi:
    """Every FMU takes last step's outputs, then all step, then all give their outputs."""

    name = "jacobi"

    def prepare(self, m: "Master") -> None:
        """Each instance's FastCalls, in the master's order.

        Parameters
        ----------
        m : Master
            Wired and initialised.
        """
        plan = exchange_plan(m.instances)
        self._pull = [f.pull for _, f in plan if f.pull is not None]
        self._set = [(inst, *f.set_inputs) for inst, f in plan if f.set_inputs is not None]
        self._steps = [(inst, *f.do_step) for inst, f in plan]
        self._get = [(inst, *f.get_outputs) for inst, f in plan if f.get_outputs is not None]

    def step(self, m: "Master", t: float, h: float) -> None:
        """One communication step from t to t + h (parameters as GaussSeidel.step)."""
        for pull in self._pull:
            pull()
        for inst, set_real, args in self._set:
            status = set_real(*args)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2SetReal", status, t)
        for inst, do_step, c in self._steps:
            status = do_step(c, t, h, 1)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2DoStep", status, t)
        t1 = t + h
        for inst, get_real, args in self._get:
            status = get_real(*args)
            if status > FMI2_WARNING:
                inst.raise_status("fmi2GetReal", status, t1)


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}


# ---- master -------------------------------------------------------------------------------
class Master:
    """Instantiates a System, initialises it to a consistent start and steps it."""

    def __init__(self, system: System, fmu_paths: dict[str, Path], algorithm: str = "gauss-seidel"):
        """Instantiate every element of the system (freed again if one fails).

        Parameters
        ----------
        system : System
            Elements and connections.
        fmu_paths : dict of str to Path
            The FMU of each element source.
        algorithm : str
            "gauss-seidel" or "jacobi".

        Raises
        ------
        InputError
            An unknown algorithm or an element without an FMU.
        """
        if algorithm not in ALGORITHMS:
            raise InputError(f"unknown algorithm '{algorithm}' (use {' or '.join(ALGORITHMS)})")
        self.system = system
        self.algorithm = ALGORITHMS[algorithm]()
        self.instances: list[FmuInstance] = []
        self.by_name: dict[str, FmuInstance] = {}
        self.log = LogRouter()  # the FMU messages of this master's instances
        try:
            for el in system.elements.values():
                if el.source not in fmu_paths:
                    raise InputError(f"component '{el.name}': no FMU '{el.source}' available")
                inst = FmuInstance(el.name, fmu_paths[el.source], self.log,
                                   watched=physics_class(el.source) is None)
                self.instances.append(inst)
                self.by_name[el.name] = inst
        except Exception:
            self.free()
            raise
        self.extra_outputs: dict[str, list[str]] = {}

    def request(self, label: str) -> None:
        """Make `Instance.variable` available in the output buffers (for observers).

        Parameters
        ----------
        label : str
            "Instance.variable".

        Raises
        ------
        InputError
            An unknown instance or variable.
        """
        name, _, var = label.partition(".")
        if name not in self.by_name:
            raise InputError(f"unknown component '{name}' in signal '{label}'")
        if var not in self.by_name[name].variables:
            raise InputError(f"component '{name}' has no variable '{var}'")
        self.extra_outputs.setdefault(name, [])
        if var not in self.extra_outputs[name]:
            self.extra_outputs[name].append(var)

    def _wire(self) -> None:
        ins = {i.name: [] for i in self.instances}
        outs = {i.name: [] for i in self.instances}
        for c in self.system.connections:
            src, dst = self.by_name[c.start_element], self.by_name[c.end_element]
            if c.start_connector not in src.outputs:
                raise InputError(f"connection {c.label()}: '{c.start_connector}' is not an output of {src.name}")
            if c.end_connector not in dst.inputs:
                raise InputError(f"connection {c.label()}: '{c.end_connector}' is not an input of {dst.name}")
            if c.end_connector in ins[dst.name]:
                raise InputError(f"connection {c.label()}: input already connected")
            u_src = unit_of(src.variables[c.start_connector])
            u_dst = unit_of(dst.variables[c.end_connector])
            if u_src and u_dst and u_src != u_dst:
                raise InputError(f"connection {c.label()} joins different units: "
                                 f"{src.name}.{c.start_connector} [{u_src}] to "
                                 f"{dst.name}.{c.end_connector} [{u_dst}]")
            ins[dst.name].append(c.end_connector)
            if c.start_connector not in outs[src.name]:
                outs[src.name].append(c.start_connector)
        for name, extra in self.extra_outputs.items():
            outs[name] += [v for v in extra if v not in outs[name]]
        # one vector Y of every instance's outputs; each out_buf is a view of its block
        sizes = [len(set(outs[i.name])) for i in self.instances]
        self.Y = np.zeros(max(1, sum(sizes)))
        self.y_offset: dict[str, int] = {}
        off = 0
        for inst, n in zip(self.instances, sizes):
            inst.configure(ins[inst.name], outs[inst.name], self.Y[off:off + n])
            self.y_offset[inst.name] = off
            off += n
        for inst in self.instances:
            idx = np.zeros(len(inst.in_names), dtype=np.intp)
            fac = np.ones(len(inst.in_names))
            for c in self.system.connections:
                if c.end_element != inst.name:
                    continue
                src = self.by_name[c.start_element]
                k = inst.in_index[c.end_connector]
                idx[k] = self.y_offset[src.name] + src.out_index[c.start_connector]
                fac[k] = c.factor
                inst.sources_of.add(src.name)
            self._plan_pull(inst, idx, fac)
        self._order()

    def _plan_pull(self, inst: FmuInstance, idx, fac) -> None:
        """How `inst.pull` fills its inputs: nothing (no inputs), no copy (the inputs are a
        contiguous block of Y with factor 1: the input buffer is that view of Y), or one
        take from Y plus an in-place scaling of each run of equal factors other than 1."""
        n = len(idx)
        if n == 0:
            return
        if (fac == 1.0).all() and (np.diff(idx) == 1).all():
            inst.set_input_buffer(self.Y[idx[0]:idx[0] + n])
            return
        scale = []
        k = 0
        while k < n:
            j = k
            while j + 1 < n and fac[j + 1] == fac[k]:
                j += 1
            if fac[k] != 1.0:
                scale.append((inst.in_buf[k:j + 1], float(fac[k])))
            k = j + 1
        inst.set_pull(self.Y.take, idx, scale)

    def _order(self) -> None:
        """Split FMUs into state-output sources and direct-feedthrough ones (topologically)."""
        feeds = {}
        for inst in self.instances:
            connected_in = set(inst.in_names)
            feeds[inst.name] = any(inst.dependencies.get(o, set()) & connected_in
                                   for o in inst.out_names
                                   if any(c.start_element == inst.name and c.start_connector == o
                                          for c in self.system.connections))
        self.sources = [i for i in self.instances if not feeds[i.name]]
        pending = [i for i in self.instances if feeds[i.name]]
        ordered, done = [], {i.name for i in self.sources}
        while pending:
            ready = [i for i in pending if i.sources_of <= done]
            if not ready:
                names = ", ".join(i.name for i in pending)
                raise InputError(f"algebraic loop between direct-feedthrough components: {names}")
            for i in ready:
                ordered.append(i)
                done.add(i.name)
                pending.remove(i)
        self.feedthrough = ordered
        # sources whose observed, unconnected outputs depend on connected inputs
        connected = {(c.start_element, c.start_connector) for c in self.system.connections}
        self.refreshed = [i for i in self.sources if i.in_names and any(
            i.dependencies.get(o, set()) & set(i.in_names)
            for o in i.out_names if (i.name, o) not in connected)]

    def initialize(self, start: float, stop: float, h: float, parameters: dict[str, dict]) -> None:
        """Wire the instances, set the parameters and initialise to a consistent start.

        In initialisation mode the values are propagated n + 1 times (n instances) through the
        evaluation order, so every input equals its source's output at t = start before
        fmi2ExitInitializationMode; after it the sources give their outputs and the
        direct-feedthrough FMUs are evaluated once more, then the algorithm prepares its step.

        Parameters
        ----------
        start, stop : float
            Start and stop time (s).
        h : float
            Communication step (s), positive and finite.
        parameters : dict of str to dict
            Parameter values per instance name.

        Raises
        ------
        InputError
            A bad step, a bad connection, an algebraic loop or a bad parameter.
        SimulationError
            An FMU refuses its initialisation.
        """
        if not (h > 0 and math.isfinite(h)):
            raise InputError(f"step must be a positive number of seconds, got {h}")
        self.start_time, self.stop_time, self.h = float(start), float(stop), float(h)
        self._wire()
        for inst in self.instances:
            inst.enter_initialization(start, stop)
            inst.set_parameters(parameters.get(inst.name, {}))
        # Propagate values so that every input is consistent with its source at t = start.
        everything = exchange_plan(self.sources + self.feedthrough)
        for _ in range(len(self.instances) + 1):
            exchange(everything, start)
        for inst in self.instances:
            inst.exit_initialization()
        for inst in self.sources:
            inst.get_outputs(start)
        exchange(exchange_plan(self.feedthrough + self.refreshed), start)
        self.algorithm.prepare(self)

    def run(self, observers: list[Observer] = (), progress=None) -> None:
        """Step from start to stop at t_k = start + k·h (never by adding h).

        Parameters
        ----------
        observers : list of Observer
            Started, sampled after every step k (in order) and finished.
        progress : callable, optional
            ``progress(k, n_steps)``, called about 100 times.

        Raises
        ------
        InputError
            The duration is shorter than one step.
        SimulationError
            A failed FMI call (or an observer's, e.g. DivergenceError).
        """
        n_steps = int(round((self.stop_time - self.start_time) / self.h))
        if n_steps < 1:
            raise InputError(f"duration {self.stop_time - self.start_time:g} s is shorter than one step {self.h:g} s")
        for obs in observers:
            obs.start(self)
        observe = getattr(self.algorithm, "observe", None)
        if observe is not None:
            observe(observers)
        step = self.algorithm.step
        samplers = [obs.sample for obs in observers]
        t0, h = self.start_time, self.h
        report = max(1, n_steps // 100) if progress is not None else n_steps + 1
        t = t0
        for k in range(1, n_steps + 1):
            step(self, t, h)
            t = t0 + k * h  # start + k·h, never by adding h
            for sample in samplers:
                sample(k, t, self)
            if k % report == 0:
                progress(k, n_steps)
        for obs in observers:
            obs.finish(self)

    def reset(self) -> None:
        for inst in self.instances:
            inst.reset()

    def free(self) -> None:
        for inst in self.instances:
            inst.free()
        self.instances = []
