"""Array-backed pythonfmu slave: ports in one numpy array, complete FMU state, checked parameters.

Why not pythonfmu's defaults: its accessors loop over variables in Python and go through one
getter/setter closure per variable, and its FMU state only holds registered variables. Here
every Real lives in ``self.values`` (Integers in ``self.ints``), ``get_real``/``set_real`` are
one cached slice or index operation each (about 1-2 us for 30 values against 8-10 us for
pythonfmu's loop), and the FMU state holds the arrays plus every attribute the subclass names
in ``state_attrs``.

How pythonfmu 0.7.0's C layer talks to this class (``PySlaveInstance.cpp``):

- ``fmi2GetReal``/``fmi2SetReal`` call ``get_real(vrs)``/``set_real(vrs, values)`` with Python
  lists; ``get_real`` must return a list (the C side uses ``PyList_GetItem``).
- ``fmi2DoStep`` calls ``do_step(t, h)``: a true result is fmi2OK, a false one fmi2Discard.
- Any Python exception, in any call, becomes **fmi2Fatal** (there is no path to fmi2Error) and
  the C side drops its reference to the instance: the FMU cannot be used afterwards, except
  to be freed. Its own fatal message carries no detail (measured: "unknown error"), so
  failures are logged here first.
- Return values of ``exit_initialization_mode`` and the other life-cycle calls are ignored.
- ``fmi2GetFMUstate`` keeps the object ``_get_fmu_state()`` returns; ``fmi2SetFMUstate`` passes
  it back to ``_set_fmu_state``; (de)serialisation calls the static ``_fmu_state_to_bytes``
  and ``_fmu_state_from_bytes`` on the class.
- ``self.log(msg, status)`` queues a message that is flushed to the fmi2 logger callback after
  the call, and before the exception is reported when a call fails. The C logger drops every
  message unless the FMU was instantiated with ``loggingOn=fmi2True`` (FMPy:
  ``debug_logging=True``).
"""
from __future__ import annotations

import copy
import pickle
import traceback
from typing import Any, ClassVar, Iterable, Sequence

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from ..errors import CosimError, ParameterError
from .ports import Port, PortError, check_ports


class SlaveError(CosimError):
    """A slave was used against the FMI rules (e.g. an output was set)."""


class ArraySlave(Fmi2Slave):
    """Base class of our FMUs.

    Subclass API
    ------------
    PORTS : list of Port (class attribute)
        The variables, in value-reference order. Override :meth:`build_ports` instead to
        build them (e.g. with :func:`cosim.fmi.ports.jacobian_ports`).
    PARAM_RANGES : dict name -> (lo, hi, text)
        Inclusive bounds checked at exit of initialisation; ``text`` says the allowed range
        to the user (``"m > 0 kg"``). Use ``math.inf`` for an open side.
    setup(self)
        Called once at exit of initialisation mode, after the parameters are final and
        checked: derive matrices, set initial states, raise ParameterError on invalid
        combinations.
    step(self, t, h)
        (Needed unless pure feedthrough.) Advance from ``t`` to ``t + h``: read inputs, write outputs through ``self.values``.
        Return None/True on success, False to reject the step (fmi2Discard; leave the state
        as it was). Raise (ParameterError, CosimError...) for a hard failure (fmi2Fatal).
    compute_outputs(self)
        Optional: refresh direct-feedthrough outputs from the current state and inputs. It
        runs lazily before an output is read, whenever inputs were set or a step was taken
        since the last refresh. It must not change the state.
    tune(self)
        Optional: called before the next step after tunable parameters were set.
    state_attrs : list of str (instance attribute)
        Names of the attributes, besides the port arrays, that make up the state
        (integrator arrays, history, random generators). Deep-copied by get/set FMU state.

    A subclass ``__init__`` takes ``**kwargs``, calls ``super().__init__(**kwargs)`` first,
    then sets ``state_attrs`` and precomputes index arrays. Base-class internals are named
    ``_fmi_*``: do not use that prefix.

    Attributes
    ----------
    ports : list of Port
        The checked port list; a port's value reference is its position here.
    values : ndarray of float
        Every Real port, in port order; ``self.index[name]`` is a port's position.
    ints : ndarray of int64
        Every Integer port; ``self.index[name]`` is its position in this array.
    index : dict
        Port name -> position in ``values`` (Real) or ``ints`` (Integer).
    time : float
        End time of the last step (start time before the first one).
    initialized : bool
        True once initialisation mode has been left.
    """

    PORTS: ClassVar[Sequence[Port]] = ()
    PARAM_RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ports = check_ports(self.build_ports())
        self.state_attrs: list[str] = []
        self.time = 0.0
        self.initialized = False
        self._fmi_dirty = True
        self._fmi_layout()
        self._fmi_register()
        self._fmi_check_ranges_declared()

    # ------------------------------------------------------------------ subclass hooks
    def build_ports(self) -> list[Port]:
        """Return the port list; default: the class attribute ``PORTS``."""
        return list(self.PORTS)

    def setup(self) -> None:
        """Prepare the model once the parameters are known (override)."""

    def step(self, t: float, h: float):
        """Advance the model from ``t`` to ``t + h``.

        Override unless the model is pure feedthrough (no state): the default does nothing.
        """

    def compute_outputs(self) -> None:
        """Refresh direct-feedthrough outputs (override if there are any)."""

    def tune(self) -> None:
        """React to tunable parameters set after initialisation, before the next step.

        The ranges have been checked again; the default does nothing.
        """

    # ------------------------------------------------------------------ named access
    def indices(self, names: Iterable[str]) -> np.ndarray:
        """Positions of Real ports in ``self.values``, for ``self.values[idx]`` reads/writes.

        Compute them once (in ``__init__`` or ``setup``) and reuse them in ``step``.
        """
        names = list(names)
        bad = [n for n in names if self._fmi_kind.get(n) != "Real"]
        if bad:
            raise PortError(f"{type(self).__name__}: not Real ports: {bad}")
        return np.array([self.index[n] for n in names], dtype=np.intp)

    def span(self, names: Iterable[str]):
        """Like :meth:`indices`, but a slice when the ports are contiguous and in order (then
        ``self.values[span]`` is a view, and reads and writes cost less)."""
        return as_index(self.indices(names))

    def indices_with_prefix(self, prefix: str) -> np.ndarray:
        """Positions of the Real ports whose names start with ``prefix``, in port order."""
        return self.indices(p.name for p in self.ports if p.is_real and p.name.startswith(prefix))

    def get(self, name: str) -> float | int | bool | str:
        """Current value of one port (any type), e.g. a parameter in ``setup``.

        Unlike ``get_real`` it does not refresh feedthrough outputs first.
        """
        kind = self._fmi_kind[name]
        return _CAST[kind](self._fmi_store(kind)[self.index[name]])

    def set(self, name: str, value: float | int | bool | str) -> None:
        """Write one port from inside the model (no FMI causality check)."""
        kind = self._fmi_kind[name]
        self._fmi_store(kind)[self.index[name]] = _CAST[kind](value)

    def _fmi_store(self, kind: str):
        """The array (Real, Integer, Boolean) or list (String) holding ports of ``kind``."""
        return {"Real": self.values, "Integer": self.ints, "Boolean": self.bools, "String": self.strings}[kind]

    # ------------------------------------------------------------------ layout
    def _fmi_layout(self) -> None:
        """Build the typed arrays and the value-reference maps."""
        n = len(self.ports)
        self.index: dict[str, int] = {}
        self._fmi_kind: dict[str, str] = {}
        real_pos = np.full(n, -1, dtype=np.intp)
        int_pos = np.full(n, -1, dtype=np.intp)
        reals, ints = [], []
        other = {"Boolean": [], "String": []}   # served by pythonfmu's own accessors
        for vr, p in enumerate(self.ports):
            self._fmi_kind[p.name] = p.type
            if p.type in other:
                self.index[p.name] = len(other[p.type])
                other[p.type].append(p)
                continue
            target, pos_map = (reals, real_pos) if p.is_real else (ints, int_pos)
            self.index[p.name] = pos_map[vr] = len(target)
            target.append(p)
        self.values = np.array([_start(p) for p in reals], dtype=float)
        self.ints = np.array([_start(p) for p in ints], dtype=np.int64)
        self.bools = np.array([bool(p.start) for p in other["Boolean"]], dtype=bool)
        self.strings = [p.start if p.start is not None else "" for p in other["String"]]
        self._fmi_real_pos, self._fmi_int_pos = real_pos, int_pos
        self._fmi_real_ports, self._fmi_int_ports = reals, ints
        self._fmi_retune = False
        self._fmi_reset_access_caches()

    def _fmi_register(self) -> None:
        """Register one pythonfmu variable per port so that its modelDescription lists them."""
        for p in self.ports:
            pos = self.index[p.name]
            array = self._fmi_store(p.type)
            cls, cast = {"Real": (Real, float), "Integer": (Integer, int), "Boolean": (Boolean, bool),
                         "String": (String, str)}[p.type]
            var = cls(p.name,
                      causality=Fmi2Causality[p.causality],
                      variability=Fmi2Variability[p.variability],
                      initial=Fmi2Initial[p.initial] if p.initial else None,
                      description=p.description or None,
                      getter=lambda a=array, i=pos, c=cast: c(a[i]),
                      setter=lambda v, a=array, i=pos: a.__setitem__(i, v))
            self.register_variable(var, nested=False)

    def _fmi_check_ranges_declared(self) -> None:
        unknown = [n for n in self.PARAM_RANGES if n not in self.index]
        if unknown:
            raise PortError(f"{type(self).__name__}.PARAM_RANGES names unknown ports {unknown}")

    # ------------------------------------------------------------------ FMI accessors
    # Masters call with the same value-reference lists at every step: each list is resolved
    # and checked once, then served from a cache as a slice (contiguous) or an index array.
    # The Real accessors first compare with the list of their previous call (a master reads
    # and writes each FMU with one list per step): cheaper than building and hashing a tuple.
    def get_real(self, vrs: list[int]) -> list[float]:
        last, idx = self._fmi_last_get_real
        if vrs != last:
            idx = self._fmi_get_real_cache.get(key := tuple(vrs))
            if idx is None:
                idx = _remember(self._fmi_get_real_cache, key, self._fmi_resolve(vrs, "Real", None))
            self._fmi_last_get_real = (list(vrs), idx)
        if self._fmi_dirty:
            self._fmi_refresh() if self.initialized else self._fmi_preview()
        return self.values[idx].tolist()

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        last, entry = self._fmi_last_set_real
        if vrs != last:
            entry = self._fmi_set_real_cache.get(key := tuple(vrs))
            if entry is None:
                entry = _remember(self._fmi_set_real_cache, key, self._fmi_resolve(vrs, "Real", True))
            self._fmi_last_set_real = (list(vrs), entry)
        idx, touches_parameter = entry
        self.values[idx] = values
        self._fmi_dirty = True
        if touches_parameter and self.initialized:
            self._fmi_retune = True

    def get_integer(self, vrs: list[int]) -> list[int]:
        idx = self._fmi_get_int_cache.get(key := tuple(vrs))
        if idx is None:
            idx = _remember(self._fmi_get_int_cache, key, self._fmi_resolve(vrs, "Integer", None))
        return self.ints[idx].tolist()

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        entry = self._fmi_set_int_cache.get(key := tuple(vrs))
        if entry is None:
            entry = _remember(self._fmi_set_int_cache, key, self._fmi_resolve(vrs, "Integer", True))
        idx, touches_parameter = entry
        self.ints[idx] = values
        self._fmi_dirty = True
        if touches_parameter and self.initialized:
            self._fmi_retune = True

    # Booleans and Strings are few: pythonfmu's accessors serve them; only the feedthrough
    # refresh is added, as for Reals and Integers.
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        if self._fmi_dirty and self.initialized:
            self._fmi_refresh()
        return super().get_boolean(vrs)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        super().set_boolean(vrs, [bool(v) for v in values])
        self._fmi_dirty = True

    def get_string(self, vrs: list[int]) -> list[str]:
        if self._fmi_dirty and self.initialized:
            self._fmi_refresh()
        return super().get_string(vrs)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        super().set_string(vrs, values)
        self._fmi_dirty = True

    def _fmi_reset_access_caches(self) -> None:
        self._fmi_get_real_cache, self._fmi_set_real_cache = {}, {}
        self._fmi_get_int_cache, self._fmi_set_int_cache = {}, {}
        self._fmi_last_get_real = self._fmi_last_set_real = (None, None)

    def _fmi_resolve(self, vrs: list[int], kind: str, write: bool | None):
        """Positions of ``vrs`` in the typed array, checked against type and FMI settability.

        Returns an index (slice if contiguous) for reads, ``(index, touches_parameter)`` for
        writes.
        """
        pos_map, typed_ports = ((self._fmi_real_pos, self._fmi_real_ports) if kind == "Real"
                                else (self._fmi_int_pos, self._fmi_int_ports))
        if any(not 0 <= v < len(pos_map) for v in vrs):
            raise SlaveError(f"{self.instance_name}: unknown value references in {list(vrs)}")
        pos = pos_map[np.asarray(vrs, dtype=np.intp)]
        if (pos < 0).any():
            raise SlaveError(f"{self.instance_name}: value references "
                             f"{[v for v, p in zip(vrs, pos) if p < 0]} are not {kind}")
        idx = as_index(pos)
        if not write:
            return idx
        ports = [typed_ports[p] for p in pos]
        bad = [p.name for p in ports if not _settable(p, self.initialized)]
        if bad:
            phase = "after initialisation" if self.initialized else "before initialisation"
            raise SlaveError(f"{self.instance_name}: variables {bad} cannot be set {phase}")
        return idx, any(p.causality == "parameter" for p in ports)

    def _fmi_preview(self) -> None:
        """Outputs in initialisation mode, as FMI 2.0 allows a master to read them there.

        A master that exchanges values only in initialisation mode (FMPy's container FMU copies
        its connections once, before fmi2ExitInitializationMode) would otherwise start from the
        start values, one step behind a master that reads after it. The model is set up
        provisionally from the current parameters; exit_initialization_mode sets it up again
        from the final ones. Parameters out of range, or a failing setup, leave the start
        values (the error is raised, and logged, at exit_initialization_mode).
        """
        self._fmi_dirty = False
        if any(not lo <= self.get(name) <= hi for name, (lo, hi, _) in self.PARAM_RANGES.items()):
            return
        try:
            self.setup()
            self.compute_outputs()
        except Exception:
            return

    def _fmi_refresh(self) -> None:
        # Cleared first so that a get_real inside compute_outputs does not recurse.
        self._fmi_dirty = False
        try:
            self.compute_outputs()
        except Exception:
            self._fmi_dirty = True
            raise

    # ------------------------------------------------------------------ FMI life cycle
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self.time = float(start_time)

    def exit_initialization_mode(self):
        self._fmi_guarded("exit_initialization_mode", self._fmi_initialize)

    def _fmi_initialize(self) -> None:
        self.validate_parameters()
        self.setup()
        self.initialized = True
        self._fmi_dirty = True
        self._fmi_reset_access_caches()  # what may be set changes with the phase

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._fmi_retune:
            self._fmi_guarded("tune", self._fmi_tune)
        try:   # _fmi_guarded inlined: this runs at every step of every FMU
            ok = self.step(current_time, step_size)
        except Exception as exc:
            self._fmi_log_failure("do_step", exc)
            raise
        if ok is False:
            return False
        self.time = current_time + step_size
        # The state moved: feedthrough outputs must be recomputed before they are read.
        self._fmi_dirty = True
        return True

    def _fmi_guarded(self, what: str, func, *args):
        """Run ``func``; on an exception log a readable message, then let it propagate.

        pythonfmu turns the exception into fmi2Fatal with no detail; the logged message (a
        traceback for unexpected errors) reaches the master's logger first.
        """
        try:
            return func(*args)
        except Exception as exc:
            self._fmi_log_failure(what, exc)
            raise

    def _fmi_log_failure(self, what: str, exc: Exception) -> None:
        """Log a failed call (inside its ``except``): the message of our own errors once, a
        traceback for unexpected ones."""
        if isinstance(exc, CosimError):
            if not getattr(exc, "logged", False):
                self.log(f"{self.instance_name}: {what} failed: {exc}", Fmi2Status.error)
        else:
            self.log(f"{self.instance_name}: {what} failed:\n{traceback.format_exc()}", Fmi2Status.error)

    def _fmi_tune(self) -> None:
        self._fmi_retune = False
        self.validate_parameters()
        self.tune()

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self) -> None:
        """Check every ``PARAM_RANGES`` entry; log each violation, raise on the first.

        Raises
        ------
        ParameterError
            Names the parameter, its value and the allowed range.
        """
        errors = []
        for name, (lo, hi, text) in self.PARAM_RANGES.items():
            value = self.get(name)
            if not lo <= value <= hi:  # also false for NaN
                errors.append(ParameterError(self.instance_name, name, value, text))
        for err in errors:
            self.log(str(err), Fmi2Status.error)
            err.logged = True  # so that _guarded does not log it twice
        if errors:
            raise errors[0]

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        """Snapshot of the complete state: port arrays, clock, flags and ``state_attrs``."""
        return {
            "values": self.values.copy(),
            "ints": self.ints.copy(),
            "bools": self.bools.copy(),
            "strings": list(self.strings),
            "time": self.time,
            "initialized": self.initialized,
            "dirty": self._fmi_dirty,
            "retune": self._fmi_retune,
            "attrs": {name: copy.deepcopy(getattr(self, name)) for name in self.state_attrs},
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore a snapshot; arrays are copied in place so views held by the model stay valid."""
        np.copyto(self.values, state["values"])
        np.copyto(self.ints, state["ints"])
        np.copyto(self.bools, state["bools"])
        self.strings[:] = state["strings"]
        self.time = state["time"]
        self.initialized = state["initialized"]
        self._fmi_dirty = state["dirty"]
        self._fmi_retune = state["retune"]
        self._fmi_reset_access_caches()
        for name, saved in state["attrs"].items():
            current = getattr(self, name, None)
            if (isinstance(current, np.ndarray) and isinstance(saved, np.ndarray)
                    and current.shape == saved.shape and current.dtype == saved.dtype):
                np.copyto(current, saved)
            else:
                # A copy again: the same snapshot may be restored more than once.
                setattr(self, name, copy.deepcopy(saved))

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        # pickle, not pythonfmu's JSON: the state holds numpy arrays and arbitrary objects.
        # Only deserialise bytes you produced yourself.
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)


_CAST = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


def _remember(cache: dict, key: tuple, entry):
    if len(cache) > 4096:  # a master probing ever new lists: keep memory bounded
        cache.clear()
    cache[key] = entry
    return entry


def _settable(port: Port, initialized: bool) -> bool:
    """May fmi2Set* write ``port`` (FMI 2.0 section 3.2.3)?"""
    if initialized:
        return port.causality == "input" or (port.causality == "parameter"
                                              and port.variability == "tunable")
    return port.causality in ("input", "parameter") or port.initial in ("exact", "approx")


def as_index(pos: np.ndarray):
    """A slice when the positions are contiguous and increasing (cheaper), else the array."""
    if len(pos) and np.array_equal(pos, np.arange(pos[0], pos[0] + len(pos))):
        return slice(int(pos[0]), int(pos[0]) + len(pos))
    return pos


def _start(port: Port) -> float | int:
    """Initial array value of a port: its start, else zero."""
    return port.start if port.start is not None else 0


def pythonfmu_guard(n: int = 100_000) -> None:
    """Keep the calling slave module's dict alive for ``n`` instantiations (pythonfmu 0.7.0 bug).

    No longer needed in slave sources built with :func:`cosim.fmi.build.build_fmu`: the
    generated bootstrap that pythonfmu imports guards its own dict (:mod:`cosim.fmi.isolate`).
    Kept so that sources which still call it build unchanged.

    pythonfmu 0.7.0's ``findClass`` calls ``Py_DECREF`` on the borrowed result of
    ``PyModule_GetDict`` once per instantiation. The references taken here are never released,
    so neither many instances in one process nor interpreter shutdown free the dict early.
    """
    import ctypes
    import inspect
    module_globals = inspect.currentframe().f_back.f_globals
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    obj = ctypes.py_object(module_globals)
    for _ in range(n):
        incref(obj)
