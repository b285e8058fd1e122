"""The execution: clock, initialisation, observers, failure handling.

Time is always ``t0 + n * h`` with an integer tick count ``n`` (never ``t += h``). A failure
mid-run frees every FMU (``finally``), writes the results recorded so far, and re-raises
the :class:`~cosim.errors.SimulationError` naming the instance, the time and the call.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import ConfigurationError, DivergenceError, SimulationError
from cosim.master.algorithms import Algorithm, Jacobi, ticks
from cosim.results import Table


class Observer:
    """Records ``time`` and the system's output vector at every output point.

    Numeric outputs (Real, Integer, Boolean as 0/1) go to :meth:`table`; String outputs,
    if any, to :attr:`strings` (column name -> one value per row).
    """

    def __init__(self, names=None):
        self.names = names
        self.rows: list[np.ndarray] = []
        self.columns = ["time"] + list(names or [])
        self.strings: dict[str, list] = {}

    def start(self, system) -> None:
        self.columns = ["time"] + system.y_names
        self.select = None
        s_names = list(getattr(system, "s_names", []))
        self._text = list(range(len(s_names)))
        if self.names is not None:
            idx = {n: i for i, n in enumerate(system.y_names)}
            sidx = {n: i for i, n in enumerate(s_names)}
            missing = [n for n in self.names if n not in idx and n not in sidx]
            if missing:
                raise ConfigurationError(f"cannot record {', '.join(missing)}: not an output of the system")
            self.select = np.array([idx[n] for n in self.names if n in idx], dtype=int)
            self.columns = ["time"] + [n for n in self.names if n in idx]
            self._text = [sidx[n] for n in self.names if n in sidx]
        self.strings = {s_names[i]: [] for i in self._text}
        self._text_lists = list(self.strings.values())

    def observe(self, t: float, system) -> None:
        y = system.Y if self.select is None else system.Y[self.select]
        self.rows.append(np.concatenate([[t], y]))
        for i, column in zip(self._text, self._text_lists):
            column.append(system.S[i])

    def table(self, meta=None) -> Table:
        data = np.array(self.rows) if self.rows else np.zeros((0, len(self.columns)))
        return Table(self.columns, data, meta)


@dataclass
class RunResult:
    table: Table
    steps: int
    final_time: float
    info: dict = field(default_factory=dict)
    #: String outputs: column name -> values at the rows of ``table``
    strings: dict = field(default_factory=dict)


class Execution:
    """Run a :class:`~cosim.master.system.CoSystem` with an algorithm and an observer.

    Parameters
    ----------
    system : CoSystem
    algorithm : Algorithm, optional
        Default :class:`~cosim.master.algorithms.Jacobi`.
    step : float
        Macro step h (s); for adaptive algorithms the smallest step unit.
    output_interval : float, optional
        A whole multiple of ``step``; default ``step``.
    divergence_bound : float
        An output beyond ``divergence_bound * max(1, |initial value|)`` stops the run as
        diverged (NaN and inf always do).
    """

    def __init__(self, system, algorithm: Algorithm | None = None, step: float = 1e-3,
                 output_interval: float | None = None, observer: Observer | None = None,
                 divergence_bound: float = 1e10, init_iterations: int = 20):
        if not step > 0:
            raise ConfigurationError(f"step {step!r} s is invalid; allowed: > 0")
        self.system, self.algorithm = system, algorithm or Jacobi()
        self.h = float(step)
        self.every = ticks(output_interval or step, step)
        self.observer = observer or Observer()
        self.bound = divergence_bound
        self.init_iterations = init_iterations

    # ---- phases ----------------------------------------------------------------------------
    def _instantiate(self, t0: float) -> None:
        for inst in self.system.names:
            self.system.slaves[inst].instantiate(t0)
            for name, value in self.system.parameters.get(inst, {}).items():
                self.system.slaves[inst].set_start(name, value)

    def _initialize(self) -> None:
        """Propagate start values along the connections until consistent, in init mode."""
        sys = self.system
        for inst in sys.names:
            sys.slaves[inst].enter_initialization()
        sys.read_all()
        for _ in range(self.init_iterations):
            before = sys.Y.copy()
            for inst in self.algorithm_order():
                sys.write_inputs(inst)
                sys.read_outputs(inst)
            if np.array_equal(before, sys.Y):
                break
        for inst in sys.names:
            sys.slaves[inst].exit_initialization()
        sys.read_all()

    def algorithm_order(self):
        try:
            return self.system.evaluation_order()
        except ConfigurationError:
            return self.system.names

    def _check(self, t: float) -> None:
        Y = self.system.Y
        # fast path (finite limits): |Y| <= limit everywhere means finite and within bounds
        if self._fast_check and (np.abs(Y, out=self._absY) <= self._limits).all():
            return
        bad = ~np.isfinite(Y) | (np.abs(Y) > self._limits)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            name = self.system.y_names[i]
            inst = name.split(".", 1)[0]
            raise DivergenceError(inst, t, "output check",
                                  f"output '{name}' = {float(Y[i])!r} (bound {self._limits[i]:g}): the coupled system diverged; "
                                  "reduce the macro step (--step), try --algorithm adaptive, or check the parameters")

    # ---- run ---------------------------------------------------------------------------------
    def run(self, stop: float, start: float = 0.0, partial_csv: Path | None = None, progress=None) -> RunResult:
        """Simulate from ``start`` to ``stop`` (s); returns the recorded table.

        On failure, every FMU is freed, the rows recorded so far are written to
        ``partial_csv`` (if given) and the error is re-raised.
        """
        n_total = ticks(stop - start, self.h) if stop > start else 0
        sys = self.system
        n = 0
        try:
            self._instantiate(start)
            sys.prepare()
            self.observer.start(sys)
            self._initialize()
            self.algorithm.setup(sys)
            self._limits = self.bound * np.maximum(1.0, np.abs(sys.Y))
            self._absY = np.empty_like(sys.Y)
            self._fast_check = bool(np.isfinite(self._limits).all())
            self.observer.observe(start, sys)
            while n < n_total:
                t = start + n * self.h
                to_output = self.every - (n % self.every)
                if self.algorithm.adaptive:
                    taken = self.algorithm.step(sys, t, self.h, limit=min(to_output, n_total - n))
                    k = ticks(taken, self.h)
                else:
                    self.algorithm.step(sys, t, self.h)
                    k = 1
                n += k
                self._check(start + n * self.h)
                if n % self.every == 0 or n == n_total:
                    self.observer.observe(start + n * self.h, sys)
                if progress is not None:
                    progress(k)
        except SimulationError:
            if partial_csv is not None:
                self.observer.table({"status": "failed", "failed_at_s": start + n * self.h}).to_csv(partial_csv)
            raise
        finally:
            for inst in sys.names:
                sys.slaves[inst].free()
        info = {"algorithm": self.algorithm.name, "step_s": self.h}
        if self.algorithm.adaptive:
            info.update(self.algorithm.stats())
        return RunResult(self.observer.table({"algorithm": self.algorithm.name, "step_s": self.h}),
                         n, start + n * self.h, info, dict(self.observer.strings))
