"""The master's algorithms, strategies over the instances: Gauss–Seidel (FMUs whose
connected outputs depend directly on their inputs are evaluated after their sources at each
communication point) and Jacobi (every FMU reads the values of the last communication
point, as libcosim does), and the data exchange between instances they share."""
from __future__ import annotations

from .instance import FMI2_WARNING, FmuInstance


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

    def prepare(self, m) -> None:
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

    def step(self, m, t: float, h: float) -> None:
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

    def prepare(self, m) -> None:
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

    def step(self, m, t: float, h: float) -> None:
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
