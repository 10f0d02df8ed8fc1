"""A live handle on a generated model's simulation core: advanced step by step by a caller that
owns the clock (a co-simulation master, Basilisk's task scheduler), with an external bus torque
that may change between calls.

The handle is the C core's (``<model>_sim_create``): the same methods, error control, latch events
and held peaks as ``solardeploy simulate``. ``advance(t)`` ends on t from the last step's dense
output, so the trajectory does not depend on where the calls fall; a torque change restarts the
integration at the current time (an unchanged torque does not).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence

import numpy as np

from solardeploy.runtime.integrate import (
    IntegrationCancelledError,
    IntegrationError,
    check_run_inputs,
    core_options,
    handle_events,
)
from solardeploy.runtime.integrator_options import IntegratorOptions
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.native.simulation_library import double_pointer, simulation_library


class CoreHandle:
    """The core of ``model`` from x0 at t = 0 with parameters p, to at most ``t_stop`` [s]; the
    bus torque (N m, bus axes) is the control mode's plus :meth:`set_torque`'s (zero at first)."""

    def __init__(self, model: GeneratedModel, p: Sequence[float], x0: Sequence[float], t_stop: float,
                 control: str = "none", sample_time: float = 0.0, options: IntegratorOptions | None = None
                 ) -> None:
        options = options or IntegratorOptions()
        p_arr = np.ascontiguousarray(p, dtype=float)
        x_arr = np.ascontiguousarray(x0, dtype=float)
        check_run_inputs(model, p_arr, x_arr, control, sample_time, options)
        if not (math.isfinite(t_stop) and t_stop > 0.0):
            raise ValueError(f"t_stop = {t_stop!r}: must be a finite time > 0 s")
        self.model, self.t_stop = model, float(t_stop)
        self._library = simulation_library(model)
        self._handle = ctypes.c_void_p()
        opts = core_options(model, self._library, options, self.t_stop, control, sample_time)
        msg = ctypes.create_string_buffer(512)
        status = self._library.symbol("create")(double_pointer(p_arr), double_pointer(x_arr),
                                                ctypes.byref(opts), ctypes.byref(self._handle), msg, len(msg))
        if status != 0:
            self._handle = ctypes.c_void_p()
            raise IntegrationError(f"{self._library.status_name(status)}: {msg.value.decode()}", 0.0, x_arr,
                                   model.state_names)
        self._out = np.zeros(int(model.simulation["n_outputs"]))
        self._out_pointer = double_pointer(self._out)
        self._slices = {name: model.output_slice(name) for name in model.output_names}
        self._x = np.zeros(model.n_x)
        self._x_pointer = double_pointer(self._x)
        self._tau = np.zeros(3)

    # -- stepping --------------------------------------------------------------------------------
    def advance(self, t: float) -> None:
        """Integrate to t [s] (>= the current time, <= t_stop); IntegrationError with the time and
        state where the core stopped."""
        if not (math.isfinite(t) and self.t - 1e-12 <= t <= self.t_stop * (1.0 + 1e-12)):
            raise ValueError(f"advance to t = {t!r} s: allowed from the current time {self.t!r} s to "
                             f"t_stop = {self.t_stop!r} s")
        status = self._library.symbol("advance")(self._live(), ctypes.c_double(min(t, self.t_stop)))
        if status != 0:
            self._raise(status)

    def set_torque(self, tau: Sequence[float]) -> None:
        """The external bus torque [N m, bus axes] from now on (added to the control mode's)."""
        arr = np.ascontiguousarray(tau, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"torque {list(arr.ravel())!r}: must be 3 finite numbers (N m, bus axes)")
        if np.array_equal(arr, self._tau):
            return  # unchanged: the core would not restart either
        status = self._library.symbol("set_torque")(self._live(), double_pointer(arr))
        if status != 0:
            self._raise(status)
        self._tau[:] = arr

    def set_parameters(self, p: Sequence[float]) -> None:
        """New parameters from now on (the integration restarts at the current time); ValueError
        naming the parameter when the physical checks refuse them."""
        arr = np.ascontiguousarray(p, dtype=float)
        if arr.shape != (len(self.model.parameter_names),) or not np.all(np.isfinite(arr)):
            raise ValueError(f"p: must be {len(self.model.parameter_names)} finite numbers")
        problem = self.model.parameter_problem(arr.tolist())
        if problem:
            raise ValueError(problem)
        status = self._library.symbol("set_parameters")(self._live(), double_pointer(arr))
        if status != 0:
            self._raise(status)

    # -- reading ---------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """The current time [s]."""
        t = ctypes.c_double()
        self._library.symbol("state")(self._live(), ctypes.byref(t), None)
        return float(t.value)

    def state(self) -> np.ndarray:
        """The state x at the current time (the model's layout, manifest ``state``)."""
        self._library.symbol("state")(self._live(), None, self._x_pointer)
        return self._x.copy()

    def outputs(self, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """The core's outputs at the current time by slot name (modeling/results.py TIME_SERIES;
        the held peaks: since the previous call of advance that moved the time); ``names``: only
        those slots (default all)."""
        self._library.symbol("outputs")(self._live(), self._out_pointer)
        wanted = self.model.output_names if names is None else names
        return {name: self._out[self._slices[name]].copy() for name in wanted}

    def latch_times(self) -> np.ndarray:
        """Each hinge's first engagement [s] (nan until it engaged)."""
        summary = self._library.summary_type()
        self._library.symbol("get_summary")(self._live(), ctypes.byref(summary))
        times = np.array(summary.latch_time[:self.model.n_hinges], dtype=float)
        return np.where(times < 0.0, np.nan, times)

    def events(self) -> list[tuple[float, int, str]]:
        """The event log so far: (t [s], hinge, kind) in time order."""
        return handle_events(self._library, self._live(), self.model.simulation["events"])

    # -- lifetime --------------------------------------------------------------------------------
    def close(self) -> None:
        if self._handle:
            self._library.symbol("free")(self._handle)
            self._handle = ctypes.c_void_p()

    def __enter__(self) -> CoreHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_handle", None):
            self.close()

    def _live(self) -> ctypes.c_void_p:
        if not self._handle:
            raise RuntimeError("the core handle is closed")
        return self._handle

    def _raise(self, status: int) -> None:
        reason = self._library.symbol("message")(self._handle).decode()
        t = ctypes.c_double()
        x = np.zeros(self.model.n_x)
        self._library.symbol("state")(self._handle, ctypes.byref(t), double_pointer(x))
        if status == self.model.simulation["status"].get("cancelled"):
            raise IntegrationCancelledError(reason, float(t.value), x, self.model.state_names)
        raise IntegrationError(f"{self._library.status_name(status)}: {reason}", float(t.value), x,
                               self.model.state_names)
