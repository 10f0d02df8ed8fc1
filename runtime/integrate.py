"""Integrating a deployment: x0, p and options in, a :class:`Trajectory` out (the C loop does the work).

The methods (``IntegratorOptions.method``, chosen by measurement, ``solardeploy bench``), all with
error control in C (the simulation core of every generated tree, ``sim_api.c``):

- ``dopri5``: Dormand-Prince 5(4). Outside the latch impacts and the latched, stick-dominated
  phase it is the cheapest; in them its step is held at the explicit stability limit (real
  eigenvalues of -2000 to -4000 1/s at the impacts, -340 to -480 1/s latched), whatever the tolerance.
- ``ros34pw2``: the L-stable Rosenbrock-W method of Rang and Angermann (order 3), linearly
  implicit with a forward-difference Jacobian W reused over many steps: its step follows the
  accuracy, not the stiffness.
- ``auto`` (the default): DOPRI5 until Hairer's stiffness test fires, ROS34PW2 while the stiffness
  lasts, DOPRI5 again when its step would be stable.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from solardeploy.modeling.config import MIN_DURATION
from solardeploy.modeling.name_tables import ERROR_CONTROLS
from solardeploy.modeling.results import core_outputs, time_series
from solardeploy.runtime.integrator_options import IntegratorOptions
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.native.simulation_library import (
    SimulationLibrary,
    double_pointer,
    simulation_library,
)

#: the largest sample arrays one run may allocate [bytes]
MAX_OUTPUT_BYTES = 4 * 2**30


class IntegrationError(RuntimeError):
    """The integration failed: time, state and reason are attributes and in the message;
    ``diagnosis`` says in engineering words where the deployment stood (which hinges had not
    latched by then, at what angles)."""

    def __init__(self, reason: str, t: float, state: np.ndarray, state_names: list[str],
                 diagnosis: str = "") -> None:
        shown = ", ".join(f"{n}={v:.6g}" for n, v in zip(state_names, state, strict=True))
        lead = f"integration failed at t = {t:.6f} s: {reason}"
        super().__init__(f"{lead}; {diagnosis}; state: {shown}" if diagnosis else f"{lead}; state: {shown}")
        self.reason, self.t, self.state, self.diagnosis = reason, t, state, diagnosis


class IntegrationCancelledError(IntegrationError):
    """The run was stopped from outside (Ctrl-C, a wall-clock budget) through its :class:`RunMonitor`."""


class RunMonitor:
    """A live view of one C integration, shared with the integrator while it runs (thread-safe to
    read): ``t`` is the time of the last accepted step [s]; :meth:`cancel` stops the run at its
    next step (within microseconds, through ``<model>_sim_cancel``), which then raises
    :class:`IntegrationCancelledError` with the given reason."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._handle: tuple[SimulationLibrary, ctypes.c_void_p] | None = None
        self._cancelled = False
        self._t = 0.0
        self.reason = ""

    @property
    def t(self) -> float:
        with self._lock:
            if self._handle is not None:
                library, handle = self._handle
                self._t = max(self._t, float(library.symbol("progress")(handle)))
            return self._t

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    def cancel(self, reason: str) -> None:
        with self._lock:
            if self._cancelled:
                return
            self.reason, self._cancelled = reason, True
            if self._handle is not None:
                library, handle = self._handle
                library.symbol("cancel")(handle)

    def _attach(self, library: SimulationLibrary, handle: ctypes.c_void_p) -> None:
        with self._lock:
            self._handle = (library, handle)
            if self._cancelled:
                library.symbol("cancel")(handle)

    def _detach(self) -> None:
        with self._lock:
            if self._handle is not None:
                library, handle = self._handle
                self._t = max(self._t, float(library.symbol("progress")(handle)))
            self._handle = None


def _latch_diagnosis(model: GeneratedModel, state: np.ndarray, latch_time: np.ndarray,
                     latch_on: np.ndarray, t: float) -> str:
    """'hinges 1 (yoke-panel 1), 2 (panel 1-panel 2) had not latched by t = ... s (theta = ... deg;
    latch engages at ... deg)'."""
    open_hinges = [k for k in range(model.n_hinges) if not latch_time[k] >= 0.0]
    if not open_hinges:
        return f"all {model.n_hinges} hinges had latched"
    theta = state[model.state_slice("theta")]
    angles = ", ".join(f"{np.degrees(theta[k]):.1f}" for k in open_hinges)
    engage = ", ".join(f"{np.degrees(latch_on[k]):.1f}" for k in open_hinges)
    return (f"{model.structure.hinge_list(open_hinges)} had not latched by t = {t:.3f} s (theta = {angles} "
            f"deg; latch engages at {engage} deg)")


@dataclass
class Trajectory:
    """Samples of one run, a solution object with named variables: ``tr["radial_load"]`` is the
    time series of that name of the results table (modeling/results.py TIME_SERIES: the core's
    output slots, (n_samples, size), ``wrench`` as (n, 6, n_hinges)), ``tr["theta"]`` a block of
    the state (the manifest's layout); ``tr.unit(name)`` its unit. The run's statistics (latch
    times, peaks over every step, counts) are attributes."""

    t: np.ndarray  #: s, (n,)
    x: np.ndarray  #: (n, n_x), the manifest's state layout
    outputs: dict[str, np.ndarray]  #: the core's time series by name
    state_blocks: dict[str, slice]  #: state block name -> columns of x
    latch_time: np.ndarray  #: s, first latch per hinge (nan if never)
    latch_min_margin: np.ndarray  #: rad, min of theta - release angle after latching
    #: time series name -> its largest |value| per entry over every accepted step, as the core
    #: tracks it (the results table's step_peak: e, radial_load (refined on the dense output),
    #: axial_load, bending_moment)
    step_peaks: dict[str, np.ndarray]
    #: the located latch events in time order: (t [s], hinge, kind), kind a name of the manifest's
    #: simulation.events (engaged, fell_back, relatched, overloaded, *_stop_begins/ends)
    events: list[tuple[float, int, str]]
    overload_time: np.ndarray  #: s, per hinge: when its pawl failed (nan: never)
    peak_friction_residual: float
    steps: int
    rejected: int
    evaluations: int  #: right-hand sides, the W matrices' differences included
    wall_time: float
    steps_stiff: int = 0  #: accepted steps taken by ROS34PW2
    jacobians: int = 0  #: W matrices formed
    switches: int = 0  #: method changes of the auto mode
    extra: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.outputs:
            return self.outputs[name]
        if name in self.state_blocks:
            return self.x[:, self.state_blocks[name]]
        raise KeyError(f"no variable {name!r} in the trajectory: known {', '.join(self.variables())}")

    def variables(self) -> list[str]:
        """Every variable's name: the state blocks, then the time series."""
        return [*self.state_blocks, *self.outputs]

    def unit(self, name: str) -> str:
        """The unit of a time series (the results table's) or 'state' for a state block (see the
        manifest's state entries)."""
        return time_series(name).unit if name in self.outputs else "state"

    @property
    def quadratures(self) -> np.ndarray:
        """(n, n_quadratures): the core's integrals, columns as modeling/results.py QUADRATURES."""
        return self.outputs["quadratures"]


def handle_events(library: SimulationLibrary, handle: ctypes.c_void_p,
            kinds: dict[str, int]) -> list[tuple[float, int, str]]:
    """The handle's event log: (t, hinge, kind name) in time order."""
    n = library.symbol("events")(handle, 0, 0, None, None, None)
    if n <= 0:
        return []
    t, hinge, kind = (ctypes.c_double * n)(), (ctypes.c_int * n)(), (ctypes.c_int * n)()
    library.symbol("events")(handle, 0, n, t, hinge, kind)
    name = {v: k for k, v in kinds.items()}
    return [(float(t[j]), int(hinge[j]), name[int(kind[j])]) for j in range(n)]


def check_run_inputs(model: GeneratedModel, p: np.ndarray, x0: np.ndarray, control: str, sample_time: float,
                     options: IntegratorOptions) -> None:
    """ValueError naming the input, its value and what is allowed, for a run of ``model`` from x0
    with parameters p under the control mode ``control`` (none, pd, fuzzy, fuzzy_smooth)."""
    options.check()
    if control not in model.control_modes:
        why = " (the bus of this model is clamped: bus.fixed, a ground test)" if model.fixed_base else ""
        raise ValueError(f"control = {control!r}: allowed {', '.join(model.control_modes)}{why}")
    if not (np.isfinite(sample_time) and sample_time >= 0):
        raise ValueError(f"control.sample_time = {sample_time!r}: must be >= 0")
    n_p, n_x = len(model.parameter_names), model.n_x
    p, x0 = np.asarray(p, dtype=float), np.asarray(x0, dtype=float)
    if p.shape != (n_p,) or x0.shape != (n_x,):
        raise ValueError(f"p has shape {p.shape} and x0 {x0.shape}; the model needs ({n_p},) "
                         f"and ({n_x},)")
    bad_p = [(name, float(v)) for name, v in zip(model.parameter_names, p, strict=True) if not np.isfinite(v)]
    if bad_p:
        raise ValueError(f"parameter {bad_p[0][0]} = {bad_p[0][1]!r}: every parameter must be finite "
                         f"({len(bad_p)} are not: {', '.join(n for n, _ in bad_p[:5])})")
    problem = model.parameter_problem(p.tolist())  # the physical checks of the configuration (the core's too)
    if problem:
        raise ValueError(problem)
    bad_x = [(name, float(v)) for name, v in zip(model.state_names, x0, strict=True) if not np.isfinite(v)]
    if bad_x:
        raise ValueError(f"initial state {bad_x[0][0]} = {bad_x[0][1]!r}: every state must be finite "
                         f"({len(bad_x)} are not)")


def core_options(model: GeneratedModel, library: SimulationLibrary, options: IntegratorOptions, t_stop: float,
                 control: str, sample_time: float) -> ctypes.Structure:
    """The core's options struct for a run to ``t_stop`` [s] (steps never pass it)."""
    opts = library.options_type()
    library.symbol("options_default")(ctypes.byref(opts))
    opts.rtol, opts.atol, opts.h_init, opts.h_max, opts.h_min = (options.rtol, options.atol, options.h_init,
                                                                  options.h_max, options.h_min)
    opts.t_stop, opts.sample_time, opts.max_steps = t_stop, sample_time, options.max_steps
    opts.control_mode = model.control_modes[control]["number"]
    opts.method = model.simulation["methods"][options.method]
    opts.fixed_step = options.step
    opts.error_control = ERROR_CONTROLS.get(options.error_control, "integrator.error_control").number
    return opts


def simulate(model: GeneratedModel, p: np.ndarray, x0: np.ndarray, duration: float,
             control: str = "none", sample_time: float = 0.0,
             options: IntegratorOptions | None = None, monitor: RunMonitor | None = None,
             schedule: Sequence[tuple[float, np.ndarray]] = (),
             sample_times: np.ndarray | None = None) -> Trajectory:
    """Integrate from x0 over [0, duration] with the given control mode (one of the model's
    ``control_modes``: none, pd, fuzzy, fuzzy_smooth). ``schedule``: (t_k, p_k) in time order, p_k
    acting before t_k and ``p`` after the last (the core restarts at each change; samples at t_k are
    taken before it). ``sample_times``: the times of the samples [s], increasing within [0,
    duration] (measured data's; the core's dense output), instead of every ``options.output_step``."""
    options = options or IntegratorOptions()
    check_run_inputs(model, p, x0, control, sample_time, options)
    if not (np.isfinite(duration) and duration >= MIN_DURATION):
        raise ValueError(f"scenario.duration = {duration!r}: must be a finite number of seconds "
                         f">= {MIN_DURATION:g}")
    n_x, n_h = model.n_x, model.n_hinges
    n_p = len(model.parameter_names)
    times = [float(t) for t, _ in schedule]
    if any(not (0.0 < t < duration) for t in times) or times != sorted(times):
        raise ValueError(f"schedule times {times}: must increase within (0, duration = {duration!r}) s")
    stages = [np.ascontiguousarray(q, dtype=float) for _, q in schedule]
    if any(q.shape != (n_p,) or not np.all(np.isfinite(q)) for q in stages):
        raise ValueError(f"every p of the schedule must have shape ({n_p},) and be finite")
    for q in stages:  # the physical checks of the configuration, on p itself (the C core's too)
        problem = model.parameter_problem(q.tolist())
        if problem:
            raise ValueError(problem)
    p = np.ascontiguousarray(p, dtype=float)
    x0 = np.ascontiguousarray(x0, dtype=float)

    library = simulation_library(model)
    tables = model.simulation
    n_out_core = tables["n_outputs"]
    latch_on = np.array([p[model.parameter_position(f"hinges.deployed_angle[{k}]")] for k in range(n_h)]) + \
        p[model.parameter_position("latch.x2_offset")]
    n_samples = duration / options.output_step + 2
    sample_bytes = 8 * (1 + n_x + n_out_core)
    if n_samples * sample_bytes > MAX_OUTPUT_BYTES:
        raise ValueError(
            f"scenario.duration = {duration!r} s at an output step of {options.output_step!r} s needs "
            f"{n_samples:.3g} samples ({n_samples * sample_bytes / 2**30:.3g} GiB); allowed up to "
            f"{MAX_OUTPUT_BYTES / 2**30:.0f} GiB of samples: shorten the duration or lengthen the output step")
    if sample_times is not None:
        t_out = np.ascontiguousarray(sample_times, dtype=float)
        if t_out.ndim != 1 or not len(t_out) or not np.all(np.isfinite(t_out)) or t_out[0] < 0.0 \
                or t_out[-1] > duration or np.any(np.diff(t_out) <= 0.0):
            raise ValueError(f"sample_times: must increase within [0, duration = {duration!r}] s")
        n_out = len(t_out)
    else:
        n_out = int(np.floor(duration / options.output_step + 1e-9)) + 1
        t_out = np.ascontiguousarray(np.minimum(np.arange(n_out) * options.output_step, duration))
        if t_out[-1] < duration:
            t_out = np.append(t_out, duration)
            n_out += 1
    x_out = np.zeros((n_out, n_x))
    out = np.zeros((n_out, n_out_core))
    opts = core_options(model, library, options, duration, control, sample_time)
    handle = ctypes.c_void_p()
    msg = ctypes.create_string_buffer(512)
    ptr = double_pointer
    t0 = time.perf_counter()
    p_start = stages[0] if stages else p
    status = library.symbol("create")(ptr(p_start), ptr(x0), ctypes.byref(opts), ctypes.byref(handle), msg,
                                      len(msg))
    if status != 0:
        raise IntegrationError(f"{library.status_name(status)}: {msg.value.decode()}", 0.0, x0,
                               model.state_names)
    summary = library.summary_type()
    state = np.zeros(n_x)
    t_fail = ctypes.c_double()
    try:
        if monitor is not None:
            monitor._attach(library, handle)
        status, done = 0, 0
        for k, t_change in enumerate(times):  # each p until its time, then the next
            upto = int(np.searchsorted(t_out, t_change, side="right"))
            status = library.symbol("run")(handle, upto - done, ptr(t_out[done:]), ptr(x_out[done:]),
                                           ptr(out[done:]))
            done = upto
            if status == 0:
                status = library.symbol("advance")(handle, ctypes.c_double(t_change))
            if status == 0:
                after = stages[k + 1] if k + 1 < len(stages) else p
                status = library.symbol("set_parameters")(handle, ptr(after))
            if status != 0:
                break
        if status == 0:
            status = library.symbol("run")(handle, n_out - done, ptr(t_out[done:]), ptr(x_out[done:]),
                                           ptr(out[done:]))
        if monitor is not None:
            monitor._detach()
        library.symbol("get_summary")(handle, ctypes.byref(summary))
        events = handle_events(library, handle, tables["events"])
        reason = library.symbol("message")(handle).decode()
        library.symbol("state")(handle, ctypes.byref(t_fail), ptr(state))
    finally:
        if monitor is not None:
            monitor._detach()
        library.symbol("free")(handle)
    wall = time.perf_counter() - t0
    if status != 0:
        latch_time = np.array(summary.latch_time[:n_h])
        diagnosis = _latch_diagnosis(model, state, latch_time, latch_on, t_fail.value)
        if status == tables["status"]["cancelled"]:
            raise IntegrationCancelledError(monitor.reason if monitor else "cancelled", t_fail.value,
                                            state, model.state_names, diagnosis)
        raise IntegrationError(reason, t_fail.value, state, model.state_names, diagnosis)
    if not np.all(np.isfinite(x_out)):
        raise IntegrationError("non-finite sample in the output", float("nan"), x_out[-1],
                               model.state_names)
    latch_time = np.array(summary.latch_time[:n_h])
    latch_time[latch_time < 0] = np.nan

    outputs = {name: out[:, model.output_slice(name)] for name in model.output_names}
    if "wrench" in outputs:  # (n, 6 n_h) hinge by hinge -> (n, 6, n_h)
        outputs["wrench"] = outputs["wrench"].reshape(n_out, n_h, 6).transpose(0, 2, 1)
    return Trajectory(
        t=t_out, x=x_out, outputs=outputs, state_blocks=model.state_blocks, latch_time=latch_time,
        latch_min_margin=np.array(summary.min_margin[:n_h]), events=events,
        overload_time=np.where(np.array(summary.overload_time[:n_h]) < 0, np.nan, summary.overload_time[:n_h]),
        step_peaks={s.name: np.array(getattr(summary, s.step_peak)[:s.size(n_h)]) for s in core_outputs()
                    if s.step_peak and s.name in outputs},
        peak_friction_residual=float(summary.peak_friction_residual), steps=int(summary.steps),
        rejected=int(summary.rejected), evaluations=int(summary.evaluations), wall_time=wall,
        steps_stiff=int(summary.steps_stiff), jacobians=int(summary.jacobians), switches=int(summary.switches))
