"""Fixed-step co-simulation master on fmpy's FMU2Slave.

Structure after libcosim: the `System` (structure) is instantiated into `FmuInstance`s
(execution), stepped by an algorithm strategy (`GaussSeidel` or `Jacobi`) and watched by
observers (recording, divergence guard). Time is start + k·h with integer k.

Per step and FMU there is one batched fmi2SetReal and one fmi2GetReal on preallocated numpy
buffers, called through fmpy's raw ctypes functions (fmpy's list-based getReal/setReal
spends most of its time converting lists, DESIGN.md section 6).

Gauss-Seidel order, from the connection graph: FMUs whose connected outputs depend on
connected inputs (direct feedthrough: the isolator's forces) are evaluated after their
sources at each communication point, so the bodies step with forces consistent with their
own positions at the start of the step. Jacobi uses only last step's outputs everywhere (as
libcosim does), so the force reaches the bodies one step later.
"""
from __future__ import annotations

import ctypes
import math
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stretcher_fmi.errors import DivergenceError, InputError, SimulationError

from .system import System

_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
_EXTRACTED: dict[str, str] = {}
_MODEL_DESCRIPTIONS: dict[str, object] = {}


def model_description(fmu_path: Path):
    from fmpy import read_model_description
    key = str(fmu_path)
    if key not in _MODEL_DESCRIPTIONS:
        _MODEL_DESCRIPTIONS[key] = read_model_description(key)
    return _MODEL_DESCRIPTIONS[key]


def _extract(fmu_path: Path) -> str:
    from fmpy import extract
    key = str(fmu_path)
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract(key, tempfile.mkdtemp(prefix="sfmi_"))
    return _EXTRACTED[key]


class FmuInstance:
    """One FMU instance with preallocated input/output buffers and raw FMI calls."""

    def __init__(self, name: str, fmu_path: Path):
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy import calloc, free
        self.name = name
        self.path = Path(fmu_path)
        self.md = model_description(self.path)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []

        def logger(component, instance, status, category, message):
            text = message.decode("utf-8", "replace") if message else ""
            self.messages.append(text)
            del self.messages[:-20]

        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # pragma: no cover - older fmpy without the proxy
            pass
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=_extract(self.path),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=name)
        self._call("fmi2Instantiate", lambda: self.slave.instantiate(callbacks=self._callbacks, loggingOn=True))
        raw = self.slave._functions
        self._c = self.slave.component
        self._do_step = raw["fmi2DoStep"]
        self._get_real = raw["fmi2GetReal"]
        self._set_real = raw["fmi2SetReal"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.dependencies = {u.variable.name: {d.name for d in (u.dependencies or [])}
                             for u in self.md.outputs}
        self.configure([], [])

    # ---- buffers ----------------------------------------------------------------------
    def configure(self, in_names: list[str], out_names: list[str]) -> None:
        for n in list(in_names) + list(out_names):
            if n not in self.variables:
                raise InputError(f"{self.name} ({self.path.stem}) has no variable '{n}'")
        self.in_names, self.out_names = list(in_names), list(out_names)
        self.in_index = {n: k for k, n in enumerate(self.in_names)}
        self.out_index = {n: k for k, n in enumerate(self.out_names)}
        self.in_vr = (ctypes.c_uint * max(1, len(in_names)))(*[self.variables[n].valueReference for n in in_names])
        self.out_vr = (ctypes.c_uint * max(1, len(out_names)))(*[self.variables[n].valueReference for n in out_names])
        self.in_buf = np.zeros(len(in_names))
        self.out_buf = np.zeros(len(out_names))
        self._in_ptr = self.in_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._out_ptr = self.out_buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._n_in, self._n_out = len(in_names), len(out_names)
        self.pulls: list[tuple] = []   # (source instance, src idx, dst idx, factors)

    def pull(self) -> None:
        """Copy connected source outputs into the input buffer."""
        buf = self.in_buf
        for src, sidx, didx, fac in self.pulls:
            buf[didx] = src.out_buf[sidx] * fac

    def set_inputs(self, t: float) -> None:
        if self._n_in:
            status = self._set_real(self._c, self.in_vr, self._n_in, self._in_ptr)
            if status > 1:
                self._raise("fmi2SetReal", status, t)

    def get_outputs(self, t: float) -> None:
        if self._n_out:
            status = self._get_real(self._c, self.out_vr, self._n_out, self._out_ptr)
            if status > 1:
                self._raise("fmi2GetReal", status, t)

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self._c, t, h, 1)
        if status > 1:
            self._raise("fmi2DoStep", status, t)

    # ---- lifecycle --------------------------------------------------------------------
    def set_parameters(self, values: dict) -> None:
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None or var.causality not in ("parameter", "input"):
                raise InputError(f"{self.name} ({self.path.stem}) has no parameter '{name}'")
            setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                      "Boolean": self.slave.setBoolean, "String": self.slave.setString}[var.type]
            if var.type == "String":
                value = str(value).encode() if not isinstance(value, bytes) else value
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
        self._call("fmi2SetupExperiment", lambda: self.slave.setupExperiment(startTime=start, stopTime=stop))
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode)

    def reset(self) -> None:
        self._call("fmi2Reset", self.slave.reset)

    def free(self) -> None:
        try:
            self.slave.terminate()
        except Exception:
            pass
        try:
            # fmi2FreeInstance only: fmpy's freeInstance also dlclose()s the library, and
            # unloading pythonfmu's native library while the interpreter lives is unsafe.
            self.slave.fmi2FreeInstance(self.slave.component)
        except Exception:
            pass

    def _call(self, name, fn, t=None):
        from fmpy.fmi1 import FMICallException
        try:
            return fn()
        except FMICallException as exc:
            self._raise(name, exc.status, t)
        except Exception as exc:
            if isinstance(exc, InputError):
                raise
            raise SimulationError(str(exc), component=self.name, call=name, time=t) from exc

    def _raise(self, call, status, t):
        detail = self._last_message() or "no message from the FMU"
        raise SimulationError(detail, component=self.name, call=call, time=t,
                              status=_STATUS[status] if status < len(_STATUS) else str(status))

    def _last_message(self) -> str:
        for msg in reversed(self.messages):
            if msg and not msg.startswith("Fatal py exception") and msg != "unknown error":
                return msg.split(": ", 1)[-1] if msg.startswith(self.name) else msg
        return ""


# ---- algorithms ---------------------------------------------------------------------------
class GaussSeidel:
    name = "gauss-seidel"

    def step(self, m: "Master", t: float, h: float) -> None:
        t1 = t + h
        for inst in m.sources:
            inst.pull()
            inst.set_inputs(t)
        for inst in m.instances:
            inst.do_step(t, h)
        for inst in m.sources:
            inst.get_outputs(t1)
        for inst in m.feedthrough:
            inst.pull()
            inst.set_inputs(t1)
            inst.get_outputs(t1)


class Jacobi:
    name = "jacobi"

    def step(self, m: "Master", t: float, h: float) -> None:
        for inst in m.instances:
            inst.pull()
        for inst in m.instances:
            inst.set_inputs(t)
        for inst in m.instances:
            inst.do_step(t, h)
        t1 = t + h
        for inst in m.instances:
            inst.get_outputs(t1)


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}


# ---- observers ----------------------------------------------------------------------------
class Observer:
    def start(self, master: "Master") -> None: ...
    def sample(self, k: int, t: float, master: "Master") -> None: ...
    def finish(self, master: "Master") -> None: ...


_POSITION = re.compile(r"^((mount|top|base)\d+_[xyz]|defl\d+_[xyz]|wheel_\w+_z|body_z|deck_z)$")


class DivergenceGuard(Observer):
    """Stops a run whose signals go non-finite or run away, naming the signal."""

    def __init__(self, every: int = 10, position_limit: float = 2.0, value_limit: float = 1e7):
        self.every, self.position_limit, self.value_limit = every, position_limit, value_limit

    def start(self, master):
        self._limits = []
        for inst in master.instances:
            lim = np.array([self.position_limit if _POSITION.search(n) else self.value_limit
                            for n in inst.out_names])
            self._limits.append((inst, lim))

    def sample(self, k, t, master):
        if k % self.every:
            return
        for inst, lim in self._limits:
            buf = inst.out_buf
            if not (np.abs(buf) <= lim).all():
                bad = int(np.argmax(~(np.abs(buf) <= lim)))
                value = buf[bad]
                what = "non-finite" if not math.isfinite(value) else f"runaway ({value:.3g})"
                raise DivergenceError(
                    f"{inst.out_names[bad]} is {what}; the step {master.h:g} s may be too large "
                    f"for stability, try a smaller --step", component=inst.name, call="fmi2DoStep", time=t)


@dataclass
class Signal:
    instance: str
    variable: str

    @property
    def label(self) -> str:
        return f"{self.instance}.{self.variable}"


class Recorder(Observer):
    """Records signals every `every` steps into chunks (no per-sample Python objects)."""

    def __init__(self, signals: list[str], interval: float | None = None, chunk: int = 8192):
        self.signals = [Signal(*s.split(".", 1)) for s in signals]
        self.interval = interval
        self.chunk = chunk

    def start(self, master):
        h = master.h
        self.every = max(1, int(round((self.interval or h) / h)))
        self._sources = []
        for s in self.signals:
            inst = master.by_name[s.instance]
            self._sources.append((inst.out_buf, inst.out_index[s.variable]))
        self._groups = {}
        for col, (buf, idx) in enumerate(self._sources):
            self._groups.setdefault(id(buf), (buf, [], []))
            self._groups[id(buf)][1].append(idx)
            self._groups[id(buf)][2].append(col + 1)
        self._groups = [(buf, np.array(si), np.array(ci)) for buf, si, ci in self._groups.values()]
        self._chunks: list[np.ndarray] = []
        self._cur = np.empty((self.chunk, len(self.signals) + 1))
        self._n = 0
        self.sample(0, master.start_time, master, force=True)

    def sample(self, k, t, master, force=False):
        if k % self.every and not force:
            return
        row = self._cur[self._n]
        row[0] = t
        for buf, si, ci in self._groups:
            row[ci] = buf[si]
        self._n += 1
        if self._n == self.chunk:
            self._chunks.append(self._cur)
            self._cur = np.empty_like(self._cur)
            self._n = 0

    def data(self) -> np.ndarray:
        parts = self._chunks + [self._cur[:self._n]]
        return np.concatenate(parts) if parts else np.empty((0, len(self.signals) + 1))

    @property
    def columns(self) -> list[str]:
        return ["time"] + [s.label for s in self.signals]


# ---- master -------------------------------------------------------------------------------
class Master:
    """Instantiates a System, initialises it to a consistent start and steps it."""

    def __init__(self, system: System, fmu_paths: dict[str, Path], algorithm: str = "gauss-seidel"):
        if algorithm not in ALGORITHMS:
            raise InputError(f"unknown algorithm '{algorithm}' (use {' or '.join(ALGORITHMS)})")
        self.system = system
        self.algorithm = ALGORITHMS[algorithm]()
        self.instances: list[FmuInstance] = []
        self.by_name: dict[str, FmuInstance] = {}
        try:
            for el in system.elements.values():
                if el.source not in fmu_paths:
                    raise InputError(f"component '{el.name}': no FMU '{el.source}' available")
                inst = FmuInstance(el.name, fmu_paths[el.source])
                self.instances.append(inst)
                self.by_name[el.name] = inst
        except Exception:
            self.free()
            raise
        self.extra_outputs: dict[str, list[str]] = {}

    def request(self, label: str) -> None:
        """Make `Instance.variable` available in the output buffers (for observers)."""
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
            ins[dst.name].append(c.end_connector)
            if c.start_connector not in outs[src.name]:
                outs[src.name].append(c.start_connector)
        for name, extra in self.extra_outputs.items():
            outs[name] += [v for v in extra if v not in outs[name]]
        for inst in self.instances:
            inst.configure(ins[inst.name], outs[inst.name])
        for inst in self.instances:
            groups: dict[str, tuple] = {}
            for c in self.system.connections:
                if c.end_element != inst.name:
                    continue
                src = self.by_name[c.start_element]
                g = groups.setdefault(src.name, (src, [], [], []))
                g[1].append(src.out_index[c.start_connector])
                g[2].append(inst.in_index[c.end_connector])
                g[3].append(c.factor)
            inst.pulls = [(s, np.array(a), np.array(b), np.array(f)) for s, a, b, f in groups.values()]
        self._order()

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
            ready = [i for i in pending if all(s.name in done for s, *_ in i.pulls)]
            if not ready:
                names = ", ".join(i.name for i in pending)
                raise InputError(f"algebraic loop between direct-feedthrough components: {names}")
            for i in ready:
                ordered.append(i)
                done.add(i.name)
                pending.remove(i)
        self.feedthrough = ordered

    def initialize(self, start: float, stop: float, h: float, parameters: dict[str, dict]) -> None:
        if not (h > 0 and math.isfinite(h)):
            raise InputError(f"step must be a positive number of seconds, got {h}")
        self.start_time, self.stop_time, self.h = float(start), float(stop), float(h)
        self._wire()
        for inst in self.instances:
            inst.enter_initialization(start, stop)
            inst.set_parameters(parameters.get(inst.name, {}))
        # Propagate values so that every input is consistent with its source at t = start.
        for _ in range(len(self.instances) + 1):
            for inst in self.sources + self.feedthrough:
                inst.pull()
                inst.set_inputs(start)
                inst.get_outputs(start)
        for inst in self.instances:
            inst.exit_initialization()
        for inst in self.sources:
            inst.get_outputs(start)
        for inst in self.feedthrough:
            inst.pull()
            inst.set_inputs(start)
            inst.get_outputs(start)

    def run(self, observers: list[Observer] = (), progress=None) -> None:
        n_steps = int(round((self.stop_time - self.start_time) / self.h))
        if n_steps < 1:
            raise InputError(f"duration {self.stop_time - self.start_time:g} s is shorter than one step {self.h:g} s")
        for obs in observers:
            obs.start(self)
        step = self.algorithm.step
        t0, h = self.start_time, self.h
        report = max(1, n_steps // 100)
        for k in range(n_steps):
            t = t0 + k * h
            step(self, t, h)
            t1 = t0 + (k + 1) * h
            for obs in observers:
                obs.sample(k + 1, t1, self)
            if progress is not None and (k + 1) % report == 0:
                progress(k + 1, n_steps)
        for obs in observers:
            obs.finish(self)

    def reset(self) -> None:
        for inst in self.instances:
            inst.reset()

    def free(self) -> None:
        for inst in self.instances:
            inst.free()
        self.instances = []
