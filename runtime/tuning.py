"""Gradient-based tuning of the attitude controller through the closed-loop deployment.

The closed loop is a CasADi graph: one step of the simulation core's fixed-step method (RK4, from
the tableau the manifest carries, :func:`fixed_step`) of [x; cost quadratures] with the fuzzy
controller evaluated at each stage (continuous control), built from the model's saved
forward_dynamics, controller and attitude_error, then ``mapaccum``-ed over the horizon: the
states are those ``<model>_sim_step_fixed`` gives (tests/runtime/test_tuning.py). The step
and its reverse-mode derivative ``adj1_step`` are compiled to C (cached) and loaded with
``casadi.external``. The gradient is the discrete adjoint swept by hand, in one CasADi graph: a
forward mapaccum that stores every state, the states gathered latest first, and a backward fold
of adj1_step over them, accumulating lambda_k = (dy_k+1/dy_k)^T lambda_k+1 and the parameter
gradient. (CasADi's own reverse mode of the mapaccum measured twice as slow.) Both L-BFGS-B and
IPOPT (through :class:`AdjointCost`) use it; both sweeps run in compiled code, and the gradient
costs a fixed multiple (measured 3.3-3.9) of one simulation whatever the number of parameters.

Cost (weights from TOML, see :class:`TuningSpec`):
J = w_error int |e|^2 dt + w_torque int |tau|^2 dt + w_peak (int |e|^8 dt / T)^(1/8) + w_final |e(T)|^2,
with e in rad, tau in N m, t in s. The (.)^(1/8) mean is a smooth stand-in for the peak error.

Non-smooth parts: the exact fuzzy law (min/max inference, centroid with its case split, clipped
inputs, saturation, gain floor) is piecewise smooth with thousands of kinks crossed along a
deployment; central differences of the cost then disagree with the AD gradient by 1e-4..3e-2
(measured). Tuning therefore uses the smooth variant ``controller_smooth`` (docs/model.md: product rule
strength, centre-of-sets defuzzification, tanh input and torque limits, softplus gain floor);
only the triangular memberships' kinks remain (crossed at isolated instants). The tuned gains are
then reported for both the smooth law (which ``solardeploy simulate --scenario
friction_fuzzy_smooth`` runs and which reproduces the optimiser's cost) and the exact law.
The latch keeps its exact form (its Max guard is C1 at contact for e = 1.5).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from solardeploy.modeling.config import Config, ConfigError, read_toml_file, shown
from solardeploy.modeling.loads import split_wrench, squared_norm
from solardeploy.modeling.motorization import motorization_resistance
from solardeploy.modeling.schema import FIELDS, base_name, parse_name
from solardeploy.runtime.contact_step_limit import contact_step_limit
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.native.library_cache import host_library
from solardeploy.runtime.scenarios import SCENARIOS

#: the radial load the mechanism terms are scaled by, N (their powers stay in range)
LOAD_SCALE = 1000.0
#: the p of the smooth load peak (int |F_r / LOAD_SCALE|^p dt / T)^(1/p): the latch impacts last
#: milliseconds, so p must be large for the norm to follow the largest peak (with p = 8, as for
#: the attitude, the norm fell while the peaks that simulate reports rose: measured)
LOAD_NORM = 32
#: optimisation of the compiled tuning step and adjoint
TUNING_OPTIMISATION = "-O2"
#: the parameters each tunable law reads (the smooth fuzzy law: base gains and scales; the plain PD
#: law: its own gains), and the control mode and scenario of each
def _law_parameters() -> dict[str, tuple[str, ...]]:
    """Each tunable law's parameters, entry by entry, in the schema's order (its fields' ``tuning``)."""
    out: dict[str, list[str]] = {}
    for f in FIELDS:
        if f.tuning:
            entries = [f"{f.name}[{i}]" for i in range(3)] if f.shape == "vector3" else [f.name]
            out.setdefault(f.tuning[0], []).extend(entries)
    return {law: tuple(names) for law, names in out.items()}


#: each law's tunable parameters and their default bounds: the schema's (modeling/schema.py, a
#: field's ``tuning``)
LAW_PARAMETERS = _law_parameters()
LAW_SCENARIO = {"fuzzy_smooth": "friction_fuzzy", "pd": "friction_pd"}
TUNABLE = LAW_PARAMETERS["fuzzy_smooth"]  #: the default law's parameters
DEFAULT_BOUNDS = {f.name: (f.tuning[1], f.tuning[2]) for f in FIELDS if f.tuning}


OBJECTIVES = ("control", "mechanism")
#: the weights of --objective mechanism (each term about 1 at the reference array): the latch loads,
#: the deployment time and the motorization shortfall, with the attitude kick (w_peak); no control
#: effort or final-error terms, so what is sized is the mechanism under the configured controller
#: (measured on the reference array, 40 s from stowed, RK4 at 1e-3 s: smooth load peak 1671 N,
#: travel integral 217 rad^2 s, shortfall 1945 N^2 m^2 s, attitude 8-norm peak 0.0085 rad)
MECHANISM_WEIGHTS = {"w_error": 0.0, "w_torque": 0.0, "w_peak": 100.0, "w_final": 0.0, "w_load": 6e-4,
                     "w_deploy": 5e-3, "w_margin": 5e-4}
#: entries of p that are not tunable, by prefix, and why
REFUSED_PARAMETERS = {
    "hinges.axes": "structural: the hinge lines are unit vectors, not tunable entry by entry",
    "bus.inertia": "structural: an inertia matrix must stay symmetric positive definite",
    "yoke.inertia": "structural: an inertia matrix must stay symmetric positive definite",
    "panel.inertia": "structural: an inertia matrix must stay symmetric positive definite",
    "hinges.deployed_angle": "not differentiable: a switching angle (where a latch contact starts)",
    "hinges.stowed_angle": "not differentiable: a switching angle (where the stowed stop acts)",
    "latch.x1_offset": "not differentiable: a switching angle of the latch",
    "latch.x2_offset": "not differentiable: a switching angle of the latch",
    "latch.x3_offset": "not differentiable: a switching angle of the latch",
    "latch.x4_offset": "not differentiable: a switching angle of the latch",
    "stowed_stop.offset": "not differentiable: the switching angle of the stowed stop",
    "friction.norm_epsilon": "a numerical regularisation of the friction law, not a design value",
}


def refused_parameter(name: str) -> str | None:
    """Why the p entry ``name`` cannot be tuned (None when it can)."""
    return REFUSED_PARAMETERS.get(base_name(name))


def mechanism_spec(**fields) -> TuningSpec:
    """A TuningSpec of --objective mechanism: MECHANISM_WEIGHTS unless ``fields`` give others."""
    return TuningSpec(**{"objective": "mechanism", **MECHANISM_WEIGHTS, **fields})


class TuningError(RuntimeError):
    """Tuning cannot go on (a non-finite cost or gradient): the message names the evaluation and point."""


@dataclass(frozen=True)
class TuningSpec:
    """What to tune and the cost (SI units)."""

    params: tuple[str, ...] = ("control.kp[0]", "control.kp[1]", "control.kp[2]", "control.kd[0]",
                               "control.kd[1]", "control.kd[2]")
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    # the default weights, chosen by measurement (README "Tuning"): of four sets tried with a default
    # tune run on the reference array, these improve four of its five printed figures of the exact
    # fuzzy law (peak 0.485 -> 0.456 deg, final 0.055 -> 0.029 deg, settling never -> 32 s,
    # int |tau.omega| -3 %) at the price of int tau^2 (9.9 -> 15.2); the former (1e4, 1e-2, 10, 1e5)
    # raised the peak (0.485 -> 0.524 deg) and tripled int tau^2
    w_error: float = 1e4  #: per rad^2 s
    w_torque: float = 1.0  #: per N^2 m^2 s
    w_peak: float = 100.0  #: per rad
    w_final: float = 1e6  #: per rad^2
    step: float = 1e-3  #: s, RK4 step of the tuning horizon
    duration: float | None = None  #: s, default: scenario.duration
    law: str = "fuzzy_smooth"  #: the control law tuned: fuzzy_smooth or pd (LAW_PARAMETERS)
    #: "control" (the law's parameters) or "mechanism" (any differentiable entry of p, and the
    #: mechanism terms below; MECHANISM_WEIGHTS are its defaults)
    objective: str = "control"
    w_load: float = 0.0  #: per N, of the 8-norm peak of the hinge radial loads
    w_deploy: float = 0.0  #: per rad^2 s, of int sum_k (deployed_k - theta_k)^2 dt (deployment time)
    w_margin: float = 0.0  #: per N^2 m^2 s, of the motorization shortfall along the travel

    def check(self) -> None:
        if self.law not in LAW_PARAMETERS:
            raise ConfigError(f"tuning.law = {self.law!r}: allowed {', '.join(LAW_PARAMETERS)}")
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"tuning.objective = {self.objective!r}: allowed {', '.join(OBJECTIVES)}")
        allowed = LAW_PARAMETERS[self.law]
        for name in self.params:
            refused = refused_parameter(name)
            if refused:
                raise ConfigError(f"tuning.params = {name!r}: {refused}")
        unknown = [p for p in self.params if p not in allowed and (self.objective == "control"
                                                                    or p.startswith("control."))]
        if unknown:
            other = [law for law, names in LAW_PARAMETERS.items() if unknown[0] in names]
            hint = f" (a parameter of the {other[0]} law)" if other else ""
            extra = "" if self.objective == "mechanism" else " (--objective mechanism tunes other entries of p)"
            raise ConfigError(f"tuning.params = {unknown[0]!r}{hint}: the {self.law} law reads "
                              f"{', '.join(allowed)}{extra}")
        if not self.params:
            raise ConfigError("tuning.params = []: name at least one parameter")
        weights = ("w_error", "w_torque", "w_peak", "w_final", "w_load", "w_deploy", "w_margin")
        for name in weights:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"tuning.{name} = {v!r}: must be a finite number >= 0")
        if not any(getattr(self, name) > 0 for name in weights):
            raise ConfigError("tuning: every cost weight is 0; give at least one a positive weight")
        if self.objective == "control" and any(getattr(self, n) for n in ("w_load", "w_deploy", "w_margin")):
            raise ConfigError("tuning.w_load, w_deploy and w_margin weigh the mechanism terms: use "
                              "objective = \"mechanism\" (--objective mechanism)")
        if not (np.isfinite(self.step) and 0 < self.step <= 0.01):
            raise ConfigError(f"tuning.step = {self.step!r}: must be in (0, 0.01] s")
        every = [n for names in LAW_PARAMETERS.values() for n in names]
        for name, (lo, hi) in self.bounds.items():
            if name not in every and name not in self.params:
                raise ConfigError(f"tuning.bounds.{name}: not a tuned parameter (allowed: the parameters "
                                  f"tuned, {', '.join(self.params)}, and {', '.join(every)})")
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ConfigError(f"tuning.bounds.{name} = [{lo!r}, {hi!r}]: need finite lower <= upper")

    def bound(self, name: str) -> tuple[float, float]:
        if name in self.bounds:
            return self.bounds[name]
        if base_name(name) not in DEFAULT_BOUNDS:
            raise ConfigError(f"tuning.bounds.{name} is missing: a mechanism parameter has no default "
                              f"bounds; give them in the tuning file (bounds = {{ \"{name}\" = [lo, hi] }})")
        return DEFAULT_BOUNDS[base_name(name)]


def load_tuning_spec(path: str | None, params: list[str] | None = None,
                     objective: str | None = None) -> TuningSpec:
    """[tuning] of a TOML file (keys as the TuningSpec fields; bounds a table name -> [lo, hi])."""
    data: dict = {}
    if path:
        whole = read_toml_file(path, "--tuning")
        unknown = sorted(set(whole) - {"tuning"})
        if unknown:
            raise ConfigError(f"{path}: [{unknown[0]}]: unknown section of a tuning file (allowed: tuning)")
        data = whole.get("tuning", {})
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: tuning = {shown(data)}: must be a [tuning] table")
    allowed = {"params", "bounds", "w_error", "w_torque", "w_peak", "w_final", "step", "duration", "law",
               "objective", "w_load", "w_deploy", "w_margin"}
    for key in data:
        if key not in allowed:
            raise ConfigError(f"tuning.{key}: unknown key; allowed {', '.join(sorted(allowed))}")
    kwargs = dict(data)
    if "params" in kwargs:
        given = kwargs["params"]
        if not isinstance(given, list) or not all(isinstance(n, str) for n in given):
            raise ConfigError(f"tuning.params = {shown(given)}: must be a list of parameter names, e.g. "
                              '["control.kp[0]", "control.kd[0]"]')
        kwargs["params"] = tuple(given)
    if params:
        kwargs["params"] = tuple(params)
    if "bounds" in kwargs:
        table = kwargs["bounds"]
        if not isinstance(table, dict):
            raise ConfigError(f"tuning.bounds = {shown(table)}: must be a table of name = [lower, upper]")
        for k, v in table.items():
            if (not isinstance(v, list) or len(v) != 2
                    or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in v)):
                raise ConfigError(f"tuning.bounds.{k} = {shown(v)}: must be [lower, upper], two numbers")
        kwargs["bounds"] = {k: (float(v[0]), float(v[1])) for k, v in table.items()}
    for key in ("w_error", "w_torque", "w_peak", "w_final", "step", "duration", "w_load", "w_deploy",
                "w_margin"):
        v = kwargs.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            raise ConfigError(f"tuning.{key} = {shown(v)}: must be a number")
    if objective is not None:
        kwargs["objective"] = objective
    if kwargs.get("objective") == "mechanism":
        kwargs = {**MECHANISM_WEIGHTS, **kwargs}
        if "params" not in kwargs:
            raise ConfigError("--objective mechanism: name the mechanism parameters to size (--params or "
                              "tuning.params), e.g. springs.k_drive,ccl.cable_stiffness, with their bounds")
    spec = TuningSpec(**kwargs)
    spec.check()
    return spec


def fixed_step(tableau: dict, rate: Callable[[ca.SX], ca.SX], y: ca.SX, h: float, quat: slice) -> ca.SX:
    """One step of the simulation core's fixed-step method (``tableau``: the manifest's
    ``simulation.fixed_step``, FIXED_STEP_TABLEAU of codegen/sim_tables.py) as a CasADi graph,
    formed as sim_steppers.c forms it (stage sums in the same order, the quaternion projected back
    to unit length after the step): what the optimiser sees is what ``<model>_sim_step_fixed`` runs."""
    a, b = tableau["a"], tableau["b"]
    stages: list[ca.SX] = []
    for s, row in enumerate(a):
        acc = 0.0
        for j in range(s):
            acc = acc + row[j] * stages[j]
        stages.append(rate(y + h * acc) if s else rate(y))
    acc = 0.0
    for s in range(len(b)):
        acc = acc + b[s] * stages[s]
    y_next = y + h * acc
    q = y_next[quat]
    return ca.vertcat(y_next[:quat.start], q / ca.norm_2(q), y_next[quat.stop:])


class ClosedLoop:
    """Cost and gradient of the deployment under the tuned law (``spec.law``: the smooth fuzzy law
    or the plain PD law) as compiled CasADi functions."""

    def __init__(self, config: Config, spec: TuningSpec, compiled: bool = True) -> None:
        spec.check()
        self.config, self.spec = config, spec
        self.model: GeneratedModel = find_model(config)
        setup = SCENARIOS[LAW_SCENARIO[spec.law]].setup(config, self.model)
        if setup.schedule:  # the tuning graph has one p over the whole horizon
            raise ValueError("wings.release_delay: tuning simulates one parameter set over its horizon and "
                             "cannot hold a root hinge until a time; set the delays to 0 to tune")
        self.p0, self.x0 = setup.p, setup.x0
        #: the p positions each tuned parameter sets: its entry, or every entry of an array named
        #: without index (springs.k_drive: one value for every hinge, tied)
        self.groups = [self._positions(n) for n in spec.params]
        self.index = [g[0] for g in self.groups]
        for n, group in zip(spec.params, self.groups, strict=True):
            # a mechanism parameter without bounds is named before any work, and so is a bound the
            # physical checks of p refuse (modeling/physical_checks.py): every p the optimiser may
            # try lies between the two corners
            for which, value in zip(("lower", "upper"), spec.bound(n), strict=True):
                corner = self.p0.copy()
                corner[group] = value
                problem = self.model.parameter_problem(corner.tolist())
                if problem:
                    raise ConfigError(f"tuning.bounds.{n} = {list(spec.bound(n))}: the {which} bound is not "
                                      f"physical ({problem})")
        self.mechanism = spec.objective == "mechanism"
        self.n_quad = 6 if self.mechanism else 3
        self.duration = spec.duration or config.scenario.duration
        self.n_steps = round(self.duration / spec.step)
        if abs(self.n_steps * spec.step - self.duration) > 1e-9 * self.duration:
            raise ConfigError(f"tuning.step = {spec.step!r}: must divide the duration {self.duration!r}")
        limit = contact_step_limit(self.model, self.p0)
        if spec.step > limit.step:
            raise ConfigError(
                f"tuning.step = {spec.step!r}: above the RK4 stability limit {limit.step:.3g} s of the "
                f"stiffest stop contact (hinge {limit.hinge} in its {limit.stop}: eigenvalue "
                f"{limit.eigenvalue.real:.4g}{limit.eigenvalue.imag:+.4g}j 1/s): RK4 is unstable there, the "
                "horizon may diverge in that contact and its gradient mean nothing; set "
                f"tuning.step <= {limit.rounded_down():.2g} s (flexible panels' light root pieces lower the "
                "limit, docs/tuning.md)")
        # the pawls' states after the quadratures (docs/model.md "Tuning": the engagement sampled at
        # the fixed step's ends)
        self.engaged_at = [self.model.parameter_position(f"latch.engaged[{k}]")
                           for k in range(self.model.n_hinges)]
        step = self._step_function()
        if compiled:
            step = self._compiled(step)
        n_gains = len(spec.params)
        gains = ca.MX.sym("gains", n_gains)
        self.y0 = np.concatenate([self.x0, np.zeros(self.n_quad), self.p0[self.engaged_at]])
        self._horizon = step.mapaccum("horizon", self.n_steps)
        final = self._horizon(self.y0, gains)[:, -1]
        cost = self._cost(final)
        #: cost alone (and through CasADi's own AD of the mapaccum: IPOPT's path)
        self.cost = ca.Function("tuning_cost", [gains], [cost])
        y_final = ca.MX.sym("y_final", self.y0.size)
        j_final = self._cost(y_final)
        self._terminal = ca.Function("terminal", [y_final], [j_final, ca.gradient(j_final, y_final)])
        # the discrete adjoint, swept backwards by hand: lambda_k = (d y_k+1 / d y_k)^T lambda_k+1 and
        # g += (d y_k+1 / d gains)^T lambda_k+1, one adj1_step per step over the stored states
        reverse = step.reverse(1)  # adj1_step(y, gains, y_next, adj_y_next): y_next is not read (0 nnz)
        acc, y_k = ca.MX.sym("acc", self.y0.size + n_gains), ca.MX.sym("y_k", self.y0.size)
        unused_output = ca.MX(reverse.sparsity_in(2))
        adj_y, adj_gains = reverse(y_k, gains, unused_output, acc[:self.y0.size])
        adjoint_step = ca.Function("adjoint_step", [acc, y_k, gains],
                                   [ca.vertcat(adj_y, acc[self.y0.size:] + adj_gains)])
        adjoint = adjoint_step.fold(self.n_steps)  # only the final accumulator is returned
        # one graph: forward sweep storing every state, terminal seed, backward sweep over the
        # states latest first (a gather inside CasADi: no copies through Python)
        states = self._horizon(self.y0, gains)
        j_end, seed = self._terminal(states[:, -1])
        before = ca.horzcat(states[:, self.n_steps - 2::-1], ca.DM(self.y0))
        acc_end = adjoint(ca.vertcat(seed, ca.MX.zeros(n_gains)), before, gains)
        self._cost_and_gradient = ca.Function("tuning_cost_gradient", [gains],
                                              [j_end, acc_end[self.y0.size:]])

    def _positions(self, name: str) -> list[int]:
        m = self.model
        if name in m.parameter_index:
            return [m.parameter_position(name)]
        entries = [i for i, n in enumerate(m.parameter_names) if n.startswith(f"{name}[")]
        if not entries:
            try:
                m.parameter_position(name)
            except KeyError as exc:
                raise ConfigError(f"tuning.params: {exc.args[0]}") from None
        values = {float(self.p0[i]) for i in entries}
        if len(values) > 1:
            raise ConfigError(f"tuning.params = {name!r}: its entries differ ({sorted(values)}); a name "
                              "without index tunes one value for every entry: name the entries ([0], [1], "
                              "...) instead")
        return entries

    def p_with(self, gains: np.ndarray) -> np.ndarray:
        """p0 with the tuned values (each group of positions set to its value)."""
        p = self.p0.copy()
        for k, group in enumerate(self.groups):
            p[group] = gains[k]
        return p

    def _step_function(self) -> ca.Function:
        m = self.model
        quat, omega = m.state_slice("quat"), m.state_slice("omega")
        law = m.control_modes[self.spec.law]["function"]
        fd, ctrl, att = (m.function(k) for k in ("forward_dynamics", law, "attitude_error"))
        n_h, n_y = m.n_hinges, m.n_x + self.n_quad
        y = ca.SX.sym("y", n_y + n_h)
        gains = ca.SX.sym("gains", len(self.index))
        p_fixed = ca.SX(ca.DM(self.p0))
        for k, group in enumerate(self.groups):
            for i in group:
                p_fixed[i] = gains[k]
        # the pawl (latch.model pawl, p's index 0): each hinge's latch.engaged is the graph's state
        # y[n_y + k], set at the first step end at or past x2 and kept; the law is continuous there
        # (STEP = 1 at x2), so this equals the core's located engagement unless a hinge crosses x2
        # and falls back inside one step. The paper law keeps them 0. No overload: hold_torque is not
        # in the graph (a tuned result is re-simulated with the exact law, which has it).
        pawl = float(self.p0[m.parameter_position("latch.model")]) == 0.0
        x2 = [p_fixed[m.parameter_position(f"hinges.deployed_angle[{k}]")] + p_fixed[m.parameter_position(
            "latch.x2_offset")] for k in range(n_h)]
        theta = m.state_slice("theta")
        quat_ref = ca.DM(self.x0[quat])
        p = ca.SX(p_fixed)
        for k, i in enumerate(self.engaged_at):
            p[i] = y[n_y + k]
        mechanism = self._mechanism_rates(p) if self.mechanism else None

        def rate(z: ca.SX) -> ca.SX:
            x = z[:m.n_x]
            e = att(x[quat], quat_ref)
            tau = ctrl(e, x[omega], p)
            e2 = ca.sumsqr(e)
            x_dot, wrench, tau_friction = fd(x, tau, p)[:3]
            rates = [x_dot, e2, ca.sumsqr(tau), (e2 * e2) * (e2 * e2)]
            if mechanism is not None:
                rates.append(mechanism(x, wrench, tau_friction))
            return ca.vertcat(*rates, ca.SX.zeros(n_h))  # the pawls' states change at step ends only
        y_next = fixed_step(m.simulation["fixed_step"], rate, y, self.spec.step, quat)
        if pawl:
            reached = [ca.if_else(y_next[theta][k] >= x2[k], 1.0, 0.0) for k in range(n_h)]
            y_next = ca.vertcat(y_next[:n_y], *(ca.fmax(y[n_y + k], reached[k]) for k in range(n_h)))
        return ca.Function("step", [y, gains], [y_next], ["y", "gains"], ["y_next"])

    def _mechanism_rates(self, p: ca.SX) -> Callable[[ca.SX, ca.SX, ca.SX], ca.SX]:
        """The integrands of the mechanism terms (docs/model.md "Tuning the mechanism"): the 8th
        power of each hinge's radial load over LOAD_SCALE (its smooth peak), the squared travel
        still to go (a smooth stand-in for the deployment time), and the squared motorization
        shortfall softplus(required * resistance - drive) while the hinge travels (a smooth gate
        closes it at the latch release angle); summed over the hinges."""
        m, margins = self.model, self.config.margins
        theta = m.state_slice("theta")
        torques = m.function("hinge_torques")
        value = {n: p[m.parameter_position(n)] for n in m.parameter_names}
        n_h = m.n_hinges
        axes = [ca.vertcat(*(value[f"hinges.axes[{k},{i}]"] for i in range(3))) for k in range(n_h)]
        deployed = [value[f"hinges.deployed_angle[{k}]"] for k in range(n_h)]
        release = [d + value["latch.x1_offset"] for d in deployed]

        def soft_positive(x: ca.SX, width: float) -> ca.SX:
            return ca.fmax(x, 0.0) + width * ca.log1p(ca.exp(-ca.fabs(x) / width))

        def rates(x: ca.SX, wrench: ca.SX, tau_friction: ca.SX) -> ca.SX:
            drive, cable_loop, latch = torques(x, p)
            load = travel = shortfall = 0.0
            for k in range(n_h):
                radial, _, _ = split_wrench(wrench[:, k], axes[k])  # the one split (modeling/loads.py)
                f_r = ca.sqrt(squared_norm(radial) + 1.0) / LOAD_SCALE  # N, smooth at 0
                load += f_r ** LOAD_NORM
                travel += (deployed[k] - x[theta][k]) ** 2
                resist = motorization_resistance(  # the one law (modeling/motorization.py), smoothed
                    tau_friction[k], cable_loop[k], latch[k], margins,
                    magnitude=lambda v: ca.sqrt(v ** 2 + 1e-8), positive=lambda v: soft_positive(v, 1e-3))
                gate = 0.5 * (1.0 - ca.tanh((x[theta][k] - release[k]) / 0.01))
                short = soft_positive(margins.required_ratio * resist - drive[k], 1e-3)
                shortfall += gate * short * short
            return ca.vertcat(load, travel, shortfall)
        return rates

    def _compiled(self, step: ca.Function) -> ca.Function:
        gen = ca.CodeGenerator("tuning_step.c")
        gen.add(step)
        gen.add(step.reverse(1))
        lib = host_library("tuning_step", {"tuning_step.c": gen.dump()},
                           optimisation=TUNING_OPTIMISATION)
        return ca.external("step", str(lib))

    def _terms(self, final: ca.MX) -> dict[str, ca.MX]:
        """Each weighted term of the cost from the final augmented state."""
        s, n_x = self.spec, self.model.n_x
        int_e2, int_tau2, int_e8 = final[n_x], final[n_x + 1], final[n_x + 2]
        quat = self.model.state_slice("quat")
        e_final = self.model.function("attitude_error")(final[quat], ca.DM(self.x0[quat]))
        peak = (int_e8 / self.duration + 1e-300) ** (1.0 / 8.0)
        terms = {"error": s.w_error * int_e2, "torque": s.w_torque * int_tau2, "peak": s.w_peak * peak,
                 "final": s.w_final * ca.sumsqr(e_final)}
        if self.mechanism:
            load_peak = LOAD_SCALE * (final[n_x + 3] / self.duration + 1e-300) ** (1.0 / LOAD_NORM)  # N
            terms |= {"load": s.w_load * load_peak, "deploy": s.w_deploy * final[n_x + 4],
                      "margin": s.w_margin * final[n_x + 5]}
        return terms

    def _cost(self, final: ca.MX) -> ca.MX:
        return sum(self._terms(final).values())

    def graph_terms(self, gains: np.ndarray) -> dict[str, float]:
        """Each weighted cost term on the tuning graph (the fixed-step path the optimiser sees);
        with the mechanism objective, also the unweighted smooth load peak [N]."""
        if not hasattr(self, "_terms_function"):
            g = ca.MX.sym("g", len(self.index))
            final = self._horizon(self.y0, g)[:, -1]
            terms = self._terms(final)
            outputs = list(terms.values())
            names = list(terms)
            if self.mechanism:
                outputs.append(LOAD_SCALE * (final[self.model.n_x + 3] / self.duration + 1e-300)
                               ** (1.0 / LOAD_NORM))
                names.append("smooth_load_peak_N")
            self._terms_function = (names, ca.Function("terms", [g], outputs))
        names, fn = self._terms_function
        return {n: float(v) for n, v in zip(names, fn(gains), strict=True)}

    def gains0(self) -> np.ndarray:
        return self.p0[self.index].copy()

    def evaluate(self, gains: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and its exact gradient: one forward sweep storing the states, one adjoint sweep."""
        cost, gradient = self._cost_and_gradient(gains)
        return float(cost), np.asarray(gradient).ravel()

    def simulated_cost_terms(self, gains: np.ndarray, rtol: float = 1e-10) -> dict[str, float]:
        """Each weighted term of the cost from ``solardeploy simulate``'s path (adaptive DOPRI5 in
        C): ``w_error int |e|^2``, ``w_torque int |tau|^2``, ``w_peak`` times the 8-norm peak of |e|,
        ``w_final |e(T)|^2``."""
        p = self.p_with(gains)
        tr = simulate(self.model, p, self.x0, self.duration, self.spec.law, 0.0,
                      IntegratorOptions(rtol=rtol, atol=rtol * 1e-2))
        q = dict(zip(self.model.quadrature_names, tr.quadratures[-1], strict=True))
        quat = self.model.state_slice("quat")
        e_final = np.asarray(self.model.function("attitude_error")(tr.x[-1, quat], self.x0[quat])).ravel()
        s = self.spec
        return {"error": float(s.w_error * q["error_square_integral"]),
                "torque": float(s.w_torque * q["control_square_integral"]),
                "peak": float(s.w_peak * (q["error_eighth_power_integral"] / self.duration) ** 0.125),
                "final": float(s.w_final * float(e_final @ e_final))}

    def simulated_cost(self, gains: np.ndarray, rtol: float = 1e-10) -> float:
        """The same cost from ``solardeploy simulate``'s path (adaptive DOPRI5 in C)."""
        terms = self.simulated_cost_terms(gains, rtol)
        return terms["error"] + terms["torque"] + terms["peak"] + terms["final"]


#: relative cost change per iteration below which the optimiser stops: the fixed-step cost has kinks
#: (triangular memberships, latch contacts) that make changes below ~1e-4 line-search noise (measured)
DEFAULT_FTOL = 1e-4


class AdjointCost(ca.Callback):
    """The closed-loop cost as a CasADi Function whose Jacobian (the gradient, as a row) is the
    hand-swept discrete adjoint of :class:`ClosedLoop`, not CasADi's AD of the horizon graph."""

    def __init__(self, loop: ClosedLoop) -> None:
        ca.Callback.__init__(self)
        self.loop = loop
        self.n = len(loop.index)
        self._jacobian: ca.Function | None = None
        self.construct("tuning_cost_adjoint", {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        return [self.loop.cost(arg[0])]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name, inames, onames, opts):
        gains, nominal = ca.MX.sym("gains", self.n), ca.MX.sym("cost", 1)
        _, gradient = self.loop._cost_and_gradient(gains)
        self._jacobian = ca.Function(name, [gains, nominal], [gradient.T], inames, onames, opts)
        return self._jacobian


def tune(config: Config, spec: TuningSpec, method: str = "lbfgs", max_iter: int = 30,
         progress=print, compiled: bool = True, ftol: float = DEFAULT_FTOL) -> dict:
    """Minimise the cost from the configuration's gains; returns a result dict. Stops after
    ``max_iter`` iterations or when an iteration lowers the cost by less than ``ftol`` relative."""
    if method not in ("lbfgs", "ipopt"):
        raise ConfigError(f"--method = {method!r}: allowed lbfgs, ipopt")
    if not (np.isfinite(ftol) and 0 < ftol < 1):
        raise ConfigError(f"--ftol = {ftol!r}: must be in (0, 1)")
    if max_iter < 1:
        raise ConfigError(f"--max-iter = {max_iter!r}: must be >= 1")
    t0 = time.perf_counter()
    loop = ClosedLoop(config, spec, compiled)
    t_build = time.perf_counter() - t0
    gains0 = loop.gains0()
    bounds = [spec.bound(n) for n in spec.params]
    for name, v, (lo, hi) in zip(spec.params, gains0, bounds, strict=True):
        if not lo <= v <= hi:
            raise ConfigError(f"{name} = {v!r}: starting value outside its bounds [{lo}, {hi}]")
    scale = np.maximum(np.abs(gains0), 1e-6)  # optimise in units of the starting values
    history: list[dict] = []
    last = {"gains": gains0}

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        gains = z * scale
        if history and np.array_equal(gains, last["gains"]):  # the optimiser's first call repeats ours
            return last["cost"], last["gradient"] * scale
        c, g = loop.evaluate(gains)
        if not (np.isfinite(c) and np.all(np.isfinite(g))):
            shown = ", ".join(f"{n} = {v:.6g}" for n, v in zip(spec.params, gains, strict=True))
            raise TuningError(f"evaluation {len(history) + 1}: the cost ({c!r}) or its gradient is not "
                              f"finite at {shown}; the optimiser would go on with it, so tuning stops "
                              "here (narrow the bounds of these parameters or tune fewer of them)")
        last["cost"], last["gradient"] = c, g
        if "best_cost" not in last or c < last["best_cost"]:  # every evaluation is within the bounds
            last["best_cost"], last["best_gains"], last["best_eval"] = c, gains.copy(), len(history) + 1
        step = float(np.linalg.norm(gains - last["gains"]))
        last["gains"] = gains
        history.append({"cost": c, "grad_norm": float(np.linalg.norm(g * scale)), "step": step})
        progress(f"  eval {len(history):3d}: cost {c:.6e}  |grad| {np.linalg.norm(g * scale):.3e}  "
                 f"|step| {step:.3e}")
        return c, g * scale

    cost0, _ = fun(gains0 / scale)
    if method == "lbfgs":
        import scipy.optimize

        scaled_bounds = [(lo / s, hi / s) for (lo, hi), s in zip(bounds, scale, strict=True)]
        res = scipy.optimize.minimize(fun, gains0 / scale, jac=True, method="L-BFGS-B",
                                      bounds=scaled_bounds, options={"maxiter": max_iter, "ftol": ftol})
        z_best = res.x
    else:
        z = ca.MX.sym("z", len(gains0))
        cost_fn = AdjointCost(loop)  # IPOPT's gradient then comes from the hand-swept adjoint
        solver = ca.nlpsol("tune", "ipopt", {"x": z, "f": cost_fn(z * scale)},
                           {"ipopt.max_iter": max_iter, "ipopt.hessian_approximation": "limited-memory",
                            "ipopt.acceptable_obj_change_tol": ftol, "ipopt.acceptable_iter": 3,
                            "ipopt.print_level": 5, "print_time": False})
        sol = solver(x0=gains0 / scale, lbx=[lo / s for (lo, _), s in zip(bounds, scale, strict=True)],
                     ubx=[hi / s for (_, hi), s in zip(bounds, scale, strict=True)])
        z_best = np.asarray(sol["x"]).ravel()
    gains = z_best * scale
    cost_final, _ = loop.evaluate(gains)
    # the optimiser's last point is not always the best it evaluated (a line search that ended on a
    # kink of the fixed-step cost): the best evaluated point is returned, and the result says so
    returned_from = "the optimiser's final point"
    if last["best_cost"] < cost_final:
        returned_from = (f"evaluation {last['best_eval']} (cost {last['best_cost']:.6e}), the best evaluated: "
                         f"the optimiser ended at cost {cost_final:.6e}")
        gains, cost_final = last["best_gains"], last["best_cost"]
    return {"params": list(spec.params), "gains0": gains0.tolist(), "gains": gains.tolist(),
            "cost0": cost0, "cost": cost_final, "evaluations": len(history), "history": history,
            "returned_from": returned_from,
            "build_s": t_build, "wall_s": time.perf_counter() - t0, "loop": loop}


#: a tuned value this close to a bound (as a fraction of the bound range) is flagged
BOUND_FLAG_FRACTION = 0.01


def bound_flags(spec: TuningSpec, values: Sequence[float]) -> dict[str, str]:
    """Each tuned parameter whose value (as written to the tuned file) ended within 1 % of its
    range from a bound, with the advice: the optimum may lie beyond it. A range of positive values
    spanning two decades or more is measured in log10 (1e-5 to 0.05: 4.68e-4 is 45 % of the way up,
    not within 1 % of the lower bound)."""
    flags = {}
    for name, v in zip(spec.params, values, strict=True):
        lo, hi = spec.bound(name)
        logarithmic = lo > 0.0 and hi / lo >= 100.0 and v > 0.0
        scale = (lambda x: float(np.log10(x))) if logarithmic else float
        margin = BOUND_FLAG_FRACTION * (scale(hi) - scale(lo))
        for side, bound in (("lower", lo), ("upper", hi)):
            if abs(scale(v) - scale(bound)) <= margin:
                flags[name] = (f"= {float(v):.6g} AT ITS {side.upper()} BOUND {bound:g} (within 1 % of the "
                               f"range [{lo:g}, {hi:g}]{' in log10' if logarithmic else ''}): the optimum may "
                               f"lie beyond it; widen tuning.bounds.{name} if that is allowed")
    return flags


def controller_toml(config: Config, params: list[str], gains: np.ndarray) -> str:
    """The [control] section with the tuned values, as ``solardeploy simulate --config`` reads it."""
    # every key of [control] (the schema's, in its order), the tuned entries replaced
    values = {key: list(v) if isinstance(v, list | tuple) else v
              for key, v in config.to_dict()["control"].items()}
    for name, v in zip(params, gains, strict=True):
        parsed = parse_name(name)
        if parsed is None or parsed[0] != "control" or parsed[1] not in values:
            raise ValueError(f"{name!r}: not an entry of [control]")
        _, key, index = parsed
        if index:
            values[key][index[0]] = float(v)
        else:
            values[key] = float(v)
    lines = ["# tuned by `solardeploy tune`", "[control]"]
    for key, v in values.items():
        lines.append(f"{key} = [{', '.join(repr(float(x)) for x in v)}]" if isinstance(v, list)
                     else f"{key} = {float(v)!r}")
    return "\n".join(lines) + "\n"


def gradient_cost_ratio(config: Config, repeats: int = 3, counts: tuple[int, ...] = (2, 6, 10)) -> dict:
    """Wall time of cost+gradient over cost alone, for ``counts`` tuned parameters (bench)."""
    out = {}
    for params in (TUNABLE[:n] for n in counts):
        loop = ClosedLoop(config, TuningSpec(params=params))
        gains = loop.gains0()
        t_cost = min(_timed(loop.cost, gains) for _ in range(repeats))
        t_grad = min(_timed(loop.evaluate, gains) for _ in range(repeats))
        out[f"tuning_cost_s_{len(params)}p"] = t_cost
        out[f"tuning_gradient_over_cost_{len(params)}p"] = t_grad / t_cost
    # the mechanism objective: drive spring and cable loop stiffness, its extra quadratures included
    loop = ClosedLoop(config, mechanism_spec(params=("springs.k_drive", "ccl.cable_stiffness"),
                                             bounds={"springs.k_drive": (0.1, 1.0),
                                                     "ccl.cable_stiffness": (1000.0, 20000.0)}))
    gains = loop.gains0()
    t_cost = min(_timed(loop.cost, gains) for _ in range(repeats))
    t_grad = min(_timed(loop.evaluate, gains) for _ in range(repeats))
    out["tuning_cost_s_mechanism_2p"] = t_cost
    out["tuning_gradient_over_cost_mechanism_2p"] = t_grad / t_cost
    return out


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


