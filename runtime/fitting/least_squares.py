"""The model fitted to measured data: weighted least squares over entries of p.

Residuals: for each measured signal s (a hinge angle or rate) and sample time t_i,
r = (y_model(t_i; p) - y_measured(t_i)) / sigma_s, y_model sampled by the C core's dense output at
the measured times (no interpolation of the data), sigma_s the signal's standard deviation (rad or
rad/s; 1 unless given); then for each measured event or peak (a hinge's latch time, its peak radial
or axial load or bending moment) one residual (model - measured) / sigma, the model's latch time the
core's located engagement and its peak the largest over every accepted step (the core's step peak)
and the samples. Where events or peaks are fitted, every signal's sigma must be given (they weigh
quantities of different units against each other). The run is the configuration's scenario (a
ground test: clamped bus, friction, no attitude control) from its initial state, as ``simulate``
runs it, to the last sample or :data:`LATCH_TIME_MARGIN` past the latest measured latch time.

Method: scipy.optimize.least_squares, trust-region reflective ("trf") within the bounds, in scaled
variables x / s (s: the start value's magnitude), so parameters of any unit weigh alike.

Jacobian: central finite differences of the C core, run in parallel threads (the core's ctypes calls
release the GIL; each run has its own handle). Why not the project's other sensitivities: the exact
friction laws stick and slip through a friction loop and a latch event, where the adjoint graph
(runtime/tuning) is built on the smooth tuning law, and the core has no forward sensitivities. The
step is 1e-4 of the scaled variable; the runs use rtol 1e-10 so that the difference quotients carry
about 6 digits (the step-size sequence of an adaptive run changes the result at the tolerance's
level only).

Statistics at the optimum (the usual nonlinear regression ones, as scipy's curve_fit): with m
residuals, n parameters and J the Jacobian there, s^2 = |r|^2 / (m - n) and the covariance
s^2 (J^T J)^-1; standard errors are its diagonal's roots, the correlation matrix its normalised form.
Identifiability: the singular values of J with columns scaled by the parameters' magnitudes; a
singular value below :data:`IDENTIFIABLE_RATIO` of the largest is a combination of parameters the
data cannot separate, named by the parameters that carry its right singular vector.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from solardeploy.modeling.checks import (
    check_factor,
    check_nonnegative,
    check_positive,
    check_probability,
)
from solardeploy.modeling.schema import base_name
from solardeploy.modeling.schema import field as schema_field
from solardeploy.runtime.fitting.measured import MeasuredData
from solardeploy.runtime.integrate import IntegrationError, IntegratorOptions, RunMonitor, simulate
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.scenarios import RunSetup
from solardeploy.runtime.tuning.spec import refused_parameter

#: a scaled singular value below this fraction of the largest: a combination the data cannot separate
IDENTIFIABLE_RATIO = 1e-3
#: the finite-difference step in the scaled variables (x / s)
DIFFERENCE_STEP = 1e-4
#: the integrator tolerance of the fit's runs (module docstring: the difference quotients' accuracy)
FIT_RTOL = 1e-10
#: a trial point outside the model's domain (a physical check of p fails, or its run fails) gets a
#: residual vector this many times the start's norm: least_squares rejects the step and shrinks its
#: trust region (the usual treatment of an infeasible trial in a trust-region method)
REJECTED_RESIDUAL_FACTOR = 10.0
#: a component of a weak direction's unit singular vector at or above this names its parameter
NAMED_COMPONENT = 0.3
#: s, how far past the latest measured latch time the runs go (a trial whose hinge latches later than
#: the test's still gives its latch time)
LATCH_TIME_MARGIN = 2.0
#: each measured event's or peak's source in a run: the latch time, or the time series whose peak it is
SCALAR_SOURCES = {"latch_time": None, "peak_radial_load": "radial_load", "peak_axial_load": "axial_load",
                  "peak_bending_moment": "bending_moment"}
#: the bounds of the schema's checks (an entry of p is in p as its key's check allows it)
CHECK_BOUNDS: dict[Callable, tuple[float, float]] = {
    check_positive: (0.0, math.inf),
    check_nonnegative: (0.0, math.inf),
    check_probability: (0.0, 1.0),
    check_factor: (1.0, math.inf),
}


class FitError(RuntimeError):
    """The fit could not go on (a run failed at every trial, a non-finite residual): the message
    names the parameters' values."""


class NotLatchedError(FitError):
    """A run in which a hinge whose latch time is measured never latched."""


@dataclass(frozen=True)
class Prediction:
    """The model's side of the residuals: the signals at the measured times (n_times, n_signals) and
    the events and peaks (n_scalars,), SI units."""

    series: np.ndarray
    scalars: np.ndarray


@dataclass(frozen=True)
class FitParameter:
    """One fitted entry of p: its dotted name, position in p, start value and bounds (its unit's)."""

    name: str
    position: int
    start: float
    lower: float
    upper: float
    unit: str

    @property
    def scale(self) -> float:
        """The magnitude the fit's scaled variable divides by (the start value, 1 at 0)."""
        return abs(self.start) if self.start != 0.0 else 1.0


def fit_parameters(model: GeneratedModel, p: np.ndarray, names: Sequence[str],
                   bounds: Mapping[str, tuple[float, float]] | None = None) -> list[FitParameter]:
    """The parameters to fit, checked: each an entry of the model's p, not structural, listed once,
    with bounds (``bounds`` or the schema's check) that hold its start value. ValueError naming the
    entry and what is allowed."""
    bounds = dict(bounds or {})
    if not names:
        raise ValueError("--params: give at least one entry of p to fit, e.g. friction.mu_static")
    unknown = sorted(set(bounds) - set(names))
    if unknown:
        raise ValueError(f"--bounds {unknown[0]}: not one of the fitted --params ({', '.join(names)})")
    index = model.parameter_index
    out = []
    for name in names:
        if name not in index:
            near = [n for n in model.parameter_names if n.startswith(base_name(name))][:6]
            raise ValueError(f"--params {name}: not an entry of the model's p" +
                             (f" (entries of {base_name(name)}: {', '.join(near)})" if near else
                              "; `solardeploy config --describe` lists the keys"))
        if name in (f.name for f in out):
            raise ValueError(f"--params {name}: listed twice")
        why = refused_parameter(name)
        if why:
            raise ValueError(f"--params {name}: cannot be fitted ({why})")
        spec = schema_field(base_name(name))
        lower, upper = bounds.get(name, CHECK_BOUNDS.get(spec.check, (-math.inf, math.inf)))
        start = float(p[index[name]])
        if not (lower < upper) or not (lower <= start <= upper):
            raise ValueError(f"--bounds {name}={lower!r}:{upper!r}: must hold the start value {start!r} "
                             f"{spec.unit} (lower < upper)")
        out.append(FitParameter(name, index[name], start, float(lower), float(upper), spec.unit))
    return out


@dataclass
class Evaluations:
    """What the fit ran: model runs, of them for the Jacobian, wall time [s]."""

    runs: int = 0
    jacobian_runs: int = 0
    jacobians: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def add(self, runs: int, jacobian: bool) -> None:
        with self._lock:
            self.runs += runs
            if jacobian:
                self.jacobian_runs += runs
                self.jacobians += 1


def run_scalar(tr, name: str) -> float:
    """A run's measured event or peak ``name`` (module docstring), SI; nan: the hinge never latched."""
    signal, k = MeasuredData.kind(name)
    source = SCALAR_SOURCES[signal]
    if source is None:
        return float(tr.latch_time[k])
    peak = float(np.max(np.abs(tr[source][:, k])))
    return max(peak, float(tr.step_peaks[source][k])) if source in tr.step_peaks else peak


def check_sigma(measured: MeasuredData, sigma: Mapping[str, float]) -> None:
    """Every signal weighted where events or peaks are fitted (module docstring): ValueError naming
    the signals without a sigma."""
    unweighted = [n for n in (*measured.names, *measured.scalars) if n not in sigma]
    if measured.scalars and unweighted:
        raise ValueError(f"--sigma: give the standard deviation of every measured signal when latch times or "
                         f"peaks are fitted (they weigh quantities of different units); missing: "
                         f"{', '.join(unweighted)} (e.g. --sigma {unweighted[0]}=..., in its column's unit)")


class DeploymentResiduals:
    """The residual vector r(values) of the fit (module docstring) and its Jacobian, by parallel runs
    of the C core; ``values`` are the fitted entries of p in their own units."""

    def __init__(self, model: GeneratedModel, setup: RunSetup, measured: MeasuredData,
                 parameters: Sequence[FitParameter], sigma: Mapping[str, float] | None = None,
                 options: IntegratorOptions | None = None, workers: int | None = None) -> None:
        self.model, self.setup, self.measured = model, setup, measured
        self.parameters = list(parameters)
        self.options = options or IntegratorOptions(rtol=FIT_RTOL, atol=FIT_RTOL * 1e-2)
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.evaluations = Evaluations()
        kinds = [MeasuredData.kind(name) for name in measured.names]
        self._columns = [(name, model.state_slice(signal).start + k)
                         for name, (signal, k) in zip(measured.names, kinds, strict=True)]
        sigma = dict(sigma or {})
        check_sigma(measured, sigma)
        self._sigma = np.array([float(sigma.get(name, 1.0)) for name in measured.names])
        self._scalar_names = list(measured.scalars)
        self._scalar_sigma = np.array([float(sigma[n]) for n in self._scalar_names])
        self._scalar_data = np.array([measured.scalars[n] for n in self._scalar_names])
        self._data = np.column_stack([measured.signals[name] for name in measured.names])
        latch = [v for n, v in measured.scalars.items() if n.startswith("latch_time[")]
        self._duration = max(float(measured.t[-1]), max(latch, default=0.0) + LATCH_TIME_MARGIN)
        self._monitors: set[RunMonitor] = set()
        self._lock = threading.Lock()

    @property
    def size(self) -> int:
        return self._data.size + self._scalar_data.size

    def p_of(self, values: Sequence[float]) -> np.ndarray:
        """The run's p with the fitted entries at ``values``."""
        return self._p(values, self.setup.p)

    def _p(self, values: Sequence[float], base: np.ndarray) -> np.ndarray:
        p = base.copy()
        for par, v in zip(self.parameters, values, strict=True):
            p[par.position] = v
        return p

    def predicted(self, values: Sequence[float]) -> Prediction:
        """The model's signals at the measured times and its events and peaks, SI units."""
        setup = self.setup
        schedule = tuple((t, self._p(values, q)) for t, q in setup.schedule)
        monitor = RunMonitor()
        with self._lock:
            self._monitors.add(monitor)
        try:
            tr = simulate(self.model, self._p(values, setup.p), setup.x0, self._duration, setup.control,
                          setup.sample_time, self.options, monitor, schedule, sample_times=self.measured.t)
        finally:
            with self._lock:
                self._monitors.discard(monitor)
        scalars = np.array([self._scalar(tr, name, values) for name in self._scalar_names])
        return Prediction(tr.x[:, [column for _, column in self._columns]], scalars)

    def _scalar(self, tr, name: str, values: Sequence[float]) -> float:
        value = run_scalar(tr, name)
        if not math.isfinite(value):
            hinge = MeasuredData.kind(name)[1]
            raise NotLatchedError(f"hinge {hinge} does not latch by t = {self._duration:g} s "
                                  f"at {_shown(self.parameters, np.asarray(values))}")
        return value

    def residuals_of(self, predicted: Prediction) -> np.ndarray:
        """r, signal by signal over the times (column-major: every sample of the first signal first),
        then the events and peaks."""
        series = ((predicted.series - self._data) / self._sigma).ravel(order="F")
        return np.concatenate([series, (predicted.scalars - self._scalar_data) / self._scalar_sigma])

    def cancel(self, reason: str) -> None:
        """Stop every run under way (Ctrl-C)."""
        with self._lock:
            for monitor in self._monitors:
                monitor.cancel(reason)

    def _runs(self, points: Sequence[np.ndarray], jacobian: bool) -> list[Prediction]:
        if len(points) == 1 or self.workers == 1:
            out = [self.predicted(x) for x in points]
        else:
            with ThreadPoolExecutor(min(self.workers, len(points))) as pool:
                futures = [pool.submit(self.predicted, x) for x in points]
                try:
                    out = [f.result() for f in futures]
                except BaseException:
                    for f in futures:
                        f.cancel()
                    self.cancel("interrupted")
                    raise
        self.evaluations.add(len(points), jacobian)
        return out

    def residuals(self, values: Sequence[float]) -> np.ndarray:
        return self.residuals_of(self._runs([np.asarray(values, float)], False)[0])

    def jacobian(self, values: Sequence[float]) -> np.ndarray:
        """dr/d(values), (m, n): central differences where both sides are within the bounds, else
        one-sided into them; all 2n runs side by side."""
        x = np.asarray(values, float)
        points, steps = [], []
        for j, par in enumerate(self.parameters):
            h = DIFFERENCE_STEP * par.scale
            up, down = min(x[j] + h, par.upper), max(x[j] - h, par.lower)
            for v in (up, down):
                point = x.copy()
                point[j] = v
                points.append(point)
            steps.append(up - down)
        runs = self._runs(points, True)
        columns = [(self.residuals_of(runs[2 * j]) - self.residuals_of(runs[2 * j + 1])) / steps[j]
                   for j in range(len(self.parameters))]
        return np.column_stack(columns)


@dataclass(frozen=True)
class FitStatistics:
    """The fitted values' uncertainty from the Jacobian at the optimum (module docstring)."""

    standard_errors: np.ndarray  #: one per parameter, its unit (inf where not identifiable)
    correlation: np.ndarray  #: (n, n)
    singular_values: np.ndarray  #: of the column-scaled Jacobian, largest first
    weak_directions: list[dict]  #: {"ratio": s_j / s_max, "parameters": [names], "vector": [...]}
    residual_rms: float  #: sqrt(|r|^2 / (m - n)) (the weights' unit: rad for angles)
    degrees_of_freedom: int


def fit_statistics(parameters: Sequence[FitParameter], values: np.ndarray, r: np.ndarray,
                   jac: np.ndarray) -> FitStatistics:
    """Standard errors, correlations and the identifiability of the fit at ``values``."""
    m, n = jac.shape
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    scale = np.array([abs(v) if v != 0.0 else par.scale for par, v in zip(parameters, values, strict=True)])
    scaled = jac * scale
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    weak = []
    for j in range(n):
        ratio = float(sv[j] / sv[0]) if sv[0] > 0 else 0.0
        if ratio < IDENTIFIABLE_RATIO:
            vector = vt[j] / np.linalg.norm(vt[j])
            weak.append({"ratio": ratio, "vector": vector.tolist(),
                         "parameters": [parameters[i].name for i in np.argsort(-np.abs(vector))
                                        if abs(vector[i]) >= NAMED_COMPONENT]})
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_sv2 = np.where(sv > 0, 1.0 / sv**2, np.inf)
        cov_scaled = (vt.T * inv_sv2) @ vt if np.all(np.isfinite(inv_sv2)) else None
    if cov_scaled is None:
        errors = np.full(n, np.inf)
        corr = np.full((n, n), np.nan)
    else:
        cov = s2 * cov_scaled * np.outer(scale, scale)
        errors = np.sqrt(np.diag(cov))
        corr = cov / np.outer(errors, errors)
    return FitStatistics(errors, corr, sv, weak, math.sqrt(s2), dof)


@dataclass(frozen=True)
class FitOutcome:
    """A finished fit."""

    parameters: list[FitParameter]
    values: np.ndarray  #: the fitted values, each its unit
    statistics: FitStatistics
    predicted: Prediction  #: the fitted model at the measured times and its events and peaks, SI
    start_predicted: Prediction  #: the same with the start values
    cost_start: float  #: 1/2 |r|^2 at the start
    cost: float  #: at the optimum
    iterations: int  #: least_squares' function evaluations (nfev)
    status: str  #: least_squares' message
    evaluations: Evaluations
    wall_time: float  #: s
    rejected: tuple[str, ...] = ()  #: trial points outside the model's domain (values: why)


def fit(residuals: DeploymentResiduals, progress: Callable[[str], None] | None = None,
        max_iterations: int = 50) -> FitOutcome:
    """Fit the parameters (module docstring); ``progress`` gets a line per evaluation."""
    from scipy.optimize import least_squares

    pars = residuals.parameters
    scale = np.array([p.scale for p in pars])
    start = np.array([p.start for p in pars])
    lower = np.array([p.lower for p in pars]) / scale
    upper = np.array([p.upper for p in pars]) / scale
    t0 = time.perf_counter()
    rejected: list[str] = []

    def values_of(z: np.ndarray) -> np.ndarray:
        return np.clip(z, lower, upper) * scale

    def fun(z: np.ndarray) -> np.ndarray:
        x = values_of(z)
        problem = residuals.model.parameter_problem(residuals.p_of(x).tolist())
        if problem is None:
            try:
                r = residuals.residuals(x)
            except IntegrationError as exc:
                problem = f"the run failed at t = {exc.t:.6g} s ({exc.reason})"
            except NotLatchedError as exc:
                problem = str(exc)
        if problem is not None:  # outside the model's domain: a rejected trial, the trust region shrinks
            rejected.append(f"{_shown(pars, x)}: {problem}")
            if progress:
                progress(f"trial rejected: {rejected[-1]}")
            return np.full_like(r0, REJECTED_RESIDUAL_FACTOR * max(float(np.linalg.norm(r0)), 1.0)
                                / math.sqrt(r0.size))
        if not np.all(np.isfinite(r)):
            raise FitError(f"non-finite residual at {_shown(pars, x)}")
        if progress:
            progress(f"cost {0.5 * float(r @ r):.6g} at {_shown(pars, x)} ({residuals.evaluations.runs} runs, "
                     f"{time.perf_counter() - t0:.1f} s)")
        return r

    def jac(z: np.ndarray) -> np.ndarray:
        return residuals.jacobian(values_of(z)) * scale

    problem = residuals.model.parameter_problem(residuals.p_of(start).tolist())
    if problem:
        raise ValueError(f"the start values: {problem}")
    start_predicted = residuals.predicted(start)
    residuals.evaluations.add(1, False)
    r0 = residuals.residuals_of(start_predicted)
    result = least_squares(fun, start / scale, jac=jac, bounds=(lower, upper), method="trf", x_scale=1.0,
                           xtol=1e-6, ftol=1e-8, gtol=1e-8, max_nfev=max_iterations)
    values = values_of(result.x)
    predicted = residuals.predicted(values)
    residuals.evaluations.add(1, False)
    r = residuals.residuals_of(predicted)
    stats = fit_statistics(pars, values, r, residuals.jacobian(values))
    return FitOutcome(pars, values, stats, predicted, start_predicted, 0.5 * float(r0 @ r0), 0.5 * float(r @ r),
                      int(result.nfev), str(result.message), replace(residuals.evaluations),
                      time.perf_counter() - t0, tuple(rejected))


def _shown(pars: Sequence[FitParameter], x: np.ndarray) -> str:
    return ", ".join(f"{p.name} = {v:.8g}" for p, v in zip(pars, x, strict=True))
