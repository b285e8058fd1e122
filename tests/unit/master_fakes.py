"""In-memory slaves with the FMUSlave interface, for the master's unit tests.

:class:`Recorder` logs every ``do_step``: the time, the step, the state before it and the
inputs it was given, and the outputs it produced, so that a test can check the data flow an
algorithm promises exactly (no tolerance: every value is a float computed the same way).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.errors import ConfigurationError


@dataclass
class Var:
    name: str
    causality: str
    type: str = "Real"
    unit: str | None = None
    variability: str = "continuous"
    declaredType: object = None


@dataclass
class Call:
    t: float
    h: float
    state: float
    inputs: dict
    outputs: dict = field(default_factory=dict)


class Block:
    def __init__(self, slave, names):
        self.slave, self.names, self.n = slave, list(names), len(names)

    def get(self):
        return np.array([self.slave.output(n) for n in self.names])

    def set(self, values):
        for n, v in zip(self.names, values):
            self.slave.u[n] = float(v)


class Recorder:
    """``s' = -rate s + sum(gain_i u_i)`` advanced exactly over each step; outputs
    ``y = s + feed * sum(u)`` (direct feedthrough when ``feed`` != 0).

    Parameters
    ----------
    name : str
    inputs, outputs : list of str
    units : dict, optional
        Variable name -> unit string (None: no unit declared).
    """

    can_get_set_state = True

    def __init__(self, name, inputs, outputs, s0=1.0, rate=3.0, feed=0.0, units=None, md=None):
        self.name, self.inputs, self.outputs = name, list(inputs), list(outputs)
        self.s, self.rate, self.feed = float(s0), rate, feed
        self.gains = {n: 1.0 + 0.5 * i for i, n in enumerate(self.inputs)}
        units = units or {}
        self.variables = {n: Var(n, "input", unit=units.get(n)) for n in self.inputs}
        self.variables.update({n: Var(n, "output", unit=units.get(n)) for n in self.outputs})
        self.u = {n: 0.0 for n in self.inputs}
        self.md = md
        self.calls: list[Call] = []
        self.time = 0.0
        self.freed = False

    # ---- FMUSlave interface ------------------------------------------------------------
    def variable(self, name):
        if name not in self.variables:
            raise ConfigurationError(f"component '{self.name}' has no variable '{name}'")
        return self.variables[name]

    def has_feedthrough(self, name):
        return self.feed != 0.0 and name in self.inputs

    def block(self, names):
        return Block(self, names)

    def output(self, name):
        k = self.outputs.index(name)
        return self.s * (1.0 + k) + self.feed * sum(self.u.values())

    def do_step(self, t, h):
        call = Call(t, h, self.s, dict(self.u))
        drive = sum(self.gains[n] * v for n, v in self.u.items())
        decay = np.exp(-self.rate * h)
        self.s = self.s * decay + drive * (1 - decay) / self.rate
        self.time = t + h
        call.outputs = {n: self.output(n) for n in self.outputs}
        self.calls.append(call)

    def get_state(self):
        return (self.s, dict(self.u), self.time)

    def set_state(self, state, t):
        self.s, self.u, self.time = state[0], dict(state[1]), t

    def free_state(self, state):
        pass

    def instantiate(self, t0):
        self.time = t0

    def set_start(self, name, value):
        self.u[name] = float(value)

    def enter_initialization(self):
        pass

    def exit_initialization(self):
        pass

    def free(self):
        self.freed = True
