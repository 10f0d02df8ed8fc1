"""Gradient-based tuning of the attitude controller through the closed-loop deployment.

The closed loop is a CasADi graph: one step of the simulation core's fixed-step method (RK4, from
the tableau the manifest carries, :func:`fixed_step`) of [x; cost quadratures] with the fuzzy
controller evaluated at each stage (continuous control), built from the model's saved
forward_dynamics, controller and attitude_error, then ``mapaccum``-ed over the horizon: the
states are those ``<model>_sim_step_fixed`` gives (tests/runtime/test_tuning.py). The step
``tuning_step(y, p, quat_ref, h)`` and its reverse-mode derivative are compiled to C with the
whole parameter vector, the start attitude and the step as inputs (:func:`general_step`: one
library per model, law and objective, cached by its content, so compiled once per machine) and
loaded with ``casadi.external``; the tuned selection is a sparse map from the gains into p in the
graph around it, so a new selection compiles nothing. The gradient is the discrete adjoint
swept by hand, in one CasADi graph: a forward mapaccum that stores every state, the states
gathered latest first, and a backward fold of the step's reverse over them, accumulating
lambda_k = (dy_k+1/dy_k)^T lambda_k+1 and the parameter gradient. (CasADi's own reverse mode of
the mapaccum measured twice as slow.) Both L-BFGS-B and IPOPT (through :class:`AdjointCost`) use
it; both sweeps run in compiled code, and the gradient costs a fixed multiple (measured 3.3-3.9)
of one simulation whatever the number of parameters.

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

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np

from solardeploy.modeling.config import Config, ConfigError, MarginsConfig
from solardeploy.modeling.motorization import motorization_resistance
from solardeploy.modeling.wrench_split import split_wrench, squared_norm
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.native.library_cache import host_library
from solardeploy.runtime.scenarios import SCENARIOS
from solardeploy.runtime.tuning.contact_step_limit import contact_step_limit
from solardeploy.runtime.tuning.spec import LAW_SCENARIO, TuningSpec

#: the radial load the mechanism terms are scaled by, N (their powers stay in range)
LOAD_SCALE = 1000.0
#: the p of the smooth load peak (int |F_r / LOAD_SCALE|^p dt / T)^(1/p): the latch impacts last
#: milliseconds, so p must be large for the norm to follow the largest peak (with p = 8, as for
#: the attitude, the norm fell while the peaks that simulate reports rose: measured)
LOAD_NORM = 32
#: optimisation of the compiled tuning step and adjoint
TUNING_OPTIMISATION = "-O2"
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


def quadratures_of(mechanism: bool) -> int:
    """The cost quadratures in y after x: int |e|^2, int |tau|^2, int |e|^8, and with the mechanism
    objective the load, travel and margin integrals."""
    return 6 if mechanism else 3


def general_step(model: GeneratedModel, law_name: str, mechanism: bool, margins: MarginsConfig) -> ca.Function:
    """tuning_step(y, p, quat_ref, h) -> y_next: one fixed step of [x; cost quadratures; the
    pawls' states] under the law ``law_name``, for any parameter vector p, start attitude quat_ref
    and step h [s]: nothing of the configuration's values in it but the margins' (the mechanism
    objective's motorization terms)."""
    m = model
    quat, omega = m.state_slice("quat"), m.state_slice("omega")
    law = m.control_modes[law_name]["function"]
    fd, ctrl, att = (m.function(k) for k in ("forward_dynamics", law, "attitude_error"))
    n_h, n_y = m.n_hinges, m.n_x + quadratures_of(mechanism)
    engaged_at = [m.parameter_position(f"latch.engaged[{k}]") for k in range(n_h)]
    y = ca.SX.sym("y", n_y + n_h)
    p_in = ca.SX.sym("p", len(m.parameter_names))
    quat_ref = ca.SX.sym("quat_ref", quat.stop - quat.start)
    h = ca.SX.sym("h")
    # the pawl (latch.model pawl, p's index 0): each hinge's latch.engaged is the graph's state
    # y[n_y + k], set at the first step end at or past x2 and kept; the law is continuous there
    # (STEP = 1 at x2), so this equals the core's located engagement unless a hinge crosses x2
    # and falls back inside one step. The paper law (latch.model 1) keeps them as they are. No
    # overload: hold_torque is not in the graph (a tuned result is re-simulated with the exact
    # law, which has it).
    pawl = p_in[m.parameter_position("latch.model")] == 0.0
    x2 = [p_in[m.parameter_position(f"hinges.deployed_angle[{k}]")] + p_in[m.parameter_position(
        "latch.x2_offset")] for k in range(n_h)]
    theta = m.state_slice("theta")
    p = ca.SX(p_in)
    for k, i in enumerate(engaged_at):
        p[i] = y[n_y + k]
    mechanism_terms = mechanism_rates(m, margins, p) if mechanism else None

    def rate(z: ca.SX) -> ca.SX:
        x = z[:m.n_x]
        e = att(x[quat], quat_ref)
        tau = ctrl(e, x[omega], p)
        e2 = ca.sumsqr(e)
        x_dot, wrench, tau_friction = fd(x, tau, p)[:3]
        rates = [x_dot, e2, ca.sumsqr(tau), (e2 * e2) * (e2 * e2)]
        if mechanism_terms is not None:
            rates.append(mechanism_terms(x, wrench, tau_friction))
        return ca.vertcat(*rates, ca.SX.zeros(n_h))  # the pawls' states change at step ends only
    y_next = fixed_step(m.simulation["fixed_step"], rate, y, h, quat)
    engaged = [ca.if_else(pawl, ca.fmax(y[n_y + k], ca.if_else(y_next[theta][k] >= x2[k], 1.0, 0.0)),
                          y[n_y + k]) for k in range(n_h)]
    y_next = ca.vertcat(y_next[:n_y], *engaged)
    return ca.Function("tuning_step", [y, p_in, quat_ref, h], [y_next], ["y", "p", "quat_ref", "h"],
                       ["y_next"])

def mechanism_rates(model: GeneratedModel, margins: MarginsConfig, p: ca.SX
                    ) -> Callable[[ca.SX, ca.SX, ca.SX], ca.SX]:
    """The integrands of the mechanism terms (docs/model.md "Tuning the mechanism"): the 8th
    power of each hinge's radial load over LOAD_SCALE (its smooth peak), the squared travel
    still to go (a smooth stand-in for the deployment time), and the squared motorization
    shortfall softplus(required * resistance - drive) while the hinge travels (a smooth gate
    closes it at the latch release angle); summed over the hinges."""
    m = model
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


#: steps a mapaccum of the tuning graph spans at most; longer horizons nest blocks of it. CasADi's
#: mapaccum of N steps takes long to build: at 40000 steps 1.7 s (its fold 2.3 s); as 50 blocks of
#: 800, 0.20 s (0.27 s); blocks of 50, 200 or 2000 took 0.5-0.7 s (measured on the default step)
BLOCK = 800


def _accumulated(f: ca.Function, n: int, name: str) -> ca.Function:
    """``f(y, p) -> (y_next, *mapped)`` run ``n`` times from y, p the same each time, as
    ``f.mapaccum(n, [0], [0])`` gives it (every y_next as a column, each mapped output stacked), in
    nested blocks of at most :data:`BLOCK` steps (the same operations in the same order)."""
    if n <= BLOCK:
        return f.mapaccum(name, n, [0], [0])
    y, p = ca.MX.sym("y", f.sparsity_in(0)), ca.MX.sym("p", f.sparsity_in(1))
    b, r = divmod(n, BLOCK)
    inner = _accumulated(f, BLOCK, f"{name}_in")(y, p)
    inner = inner if isinstance(inner, (list, tuple)) else [inner]
    block = ca.Function(f"{name}_block", [y, p], [inner[0][:, -1], *inner])
    outer = _accumulated(block, b, f"{name}_out")(y, p)
    outs = list(outer[1:])  # the blocks' last states (outer[0]) are in outer[1] already
    if r:
        last = outer[0][:, -1]
        tail = _accumulated(f, r, f"{name}_tail")(last, p)
        tail = tail if isinstance(tail, (list, tuple)) else [tail]
        outs = [ca.horzcat(a, t) for a, t in zip(outs, tail, strict=True)]
    return ca.Function(name, [y, p], outs)


def blocked_mapaccum(step: ca.Function, n: int) -> ca.Function:
    """``step(y, p) -> y_next`` accumulated over ``n`` steps, every y_next as a column: what
    ``step.mapaccum(n)`` gives, in nested blocks (:data:`BLOCK`)."""
    return _accumulated(step, n, f"{step.name()}_horizon")


def _folded(step: ca.Function, n: int, name: str) -> ca.Function:
    """``step(acc, y_k, p) -> acc`` over the ``n`` columns y_k of its second input (p the same each
    time), the last accumulator: what ``step.fold(n)`` gives, in nested blocks (CasADi's fold of a
    fold took 4.6 s to build, measured; a mapaccum of a wrapped mapaccum a fraction of it)."""
    acc = ca.MX.sym("acc", step.sparsity_in(0))
    rows, width = step.sparsity_in(1).size()  # a step's columns of y (a block's: BLOCK of them)
    ys, p = ca.MX.sym("ys", rows, n * width), ca.MX.sym("p", step.sparsity_in(2))
    if n <= BLOCK:
        return ca.Function(name, [acc, ys, p], [step.mapaccum(f"{name}_acc", n, [0], [0])(acc, ys, p)[:, -1]])
    b, r = divmod(n, BLOCK)
    block = _folded(step, BLOCK, f"{name}_in")
    out = _folded(block, b, f"{name}_out")(acc, ys[:, :b * BLOCK * width], p)
    if r:
        out = _folded(step, r, f"{name}_tail")(out, ys[:, b * BLOCK * width:], p)
    return ca.Function(name, [acc, ys, p], [out])


def blocked_fold(step: ca.Function, n: int) -> ca.Function:
    """``step(acc, y_k, p) -> acc`` folded over the ``n`` columns of y, the final accumulator: what
    ``step.fold(n)`` gives, in nested blocks (:data:`BLOCK`)."""
    return _folded(step, n, f"{step.name()}_folded")


def compiled_step(step: ca.Function) -> ca.Function:
    """``step`` and its reverse as C, compiled once per machine (the cache key is the code)."""
    gen = ca.CodeGenerator("tuning_step.c")
    gen.add(step)
    gen.add(step.reverse(1))
    lib = host_library("tuning_step", {"tuning_step.c": gen.dump()}, optimisation=TUNING_OPTIMISATION)
    return ca.external(step.name(), str(lib))


def prepare_compiled_steps(config: Config, specs: Sequence[TuningSpec]) -> None:
    """The compiled steps of ``specs`` (``tune --compare``: both laws), built side by side: the
    graphs one after the other, the compiles in parallel (each at most once per machine)."""
    model = find_model(config)
    steps = {}
    for spec in specs:
        key = (spec.law, spec.objective == "mechanism")
        if key not in steps:
            steps[key] = general_step(model, spec.law, key[1], config.margins)
    with ThreadPoolExecutor(max_workers=max(1, min(len(steps), os.cpu_count() or 1))) as pool:
        list(pool.map(compiled_step, steps.values()))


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
        self.n_quad = quadratures_of(self.mechanism)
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
        # one compiled step per model, law and objective, whatever the tuned selection, the
        # configuration's values, the start attitude or the step: p, quat_ref and h are its inputs
        # (keyed by its content, so compiled once per machine); the selection is the sparse map
        # gains -> p below, outside the compiled code
        general = general_step(self.model, spec.law, self.mechanism, config.margins)
        if compiled:
            general = compiled_step(general)
        n_gains = len(spec.params)
        self.y0 = np.concatenate([self.x0, np.zeros(self.n_quad), self.p0[self.engaged_at]])
        quat = self.model.state_slice("quat")
        y_sym, p_sym = ca.MX.sym("y", self.y0.size), ca.MX.sym("p", self.p0.size)
        step = ca.Function("step", [y_sym, p_sym],
                           [general(y_sym, p_sym, ca.DM(self.x0[quat]), spec.step)], ["y", "p"], ["y_next"])
        selection = np.zeros((self.p0.size, n_gains))
        fixed = self.p0.copy()
        for k, group in enumerate(self.groups):
            selection[group, k] = 1.0
            fixed[group] = 0.0
        self._selection = ca.sparsify(ca.DM(selection))  #: S: p = fixed + S gains
        gains = ca.MX.sym("gains", n_gains)
        p_of_gains = ca.DM(fixed) + ca.mtimes(self._selection, gains)
        horizon = blocked_mapaccum(step, self.n_steps)  # p is the same at every step
        #: the states over the horizon for given gains (every step's y_next, as columns)
        y0_sym = ca.MX.sym("y0", self.y0.size)
        self._horizon = ca.Function("horizon_of_gains", [y0_sym, gains], [horizon(y0_sym, p_of_gains)])
        final = self._horizon(self.y0, gains)[:, -1]
        cost = self._cost(final)
        #: cost alone (and through CasADi's own AD of the mapaccum: IPOPT's path)
        self.cost = ca.Function("tuning_cost", [gains], [cost])
        y_final = ca.MX.sym("y_final", self.y0.size)
        j_final = self._cost(y_final)
        self._terminal = ca.Function("terminal", [y_final], [j_final, ca.gradient(j_final, y_final)])
        # the discrete adjoint, swept backwards by hand: lambda_k = (d y_k+1 / d y_k)^T lambda_k+1 and
        # g += S^T (d y_k+1 / d p)^T lambda_k+1 (S the selection), one adj1 step per step over the
        # stored states
        reverse = step.reverse(1)  # adj1_step(y, p, y_next, adj_y_next): y_next is not read (0 nnz)
        acc, y_k = ca.MX.sym("acc", self.y0.size + n_gains), ca.MX.sym("y_k", self.y0.size)
        p_in = ca.MX.sym("p", self.p0.size)
        unused_output = ca.MX(reverse.sparsity_in(2))
        adj_y, adj_p = reverse(y_k, p_in, unused_output, acc[:self.y0.size])
        adj_gains = acc[self.y0.size:] + ca.mtimes(self._selection.T, adj_p)
        adjoint_step = ca.Function("adjoint_step", [acc, y_k, p_in], [ca.vertcat(adj_y, adj_gains)])
        adjoint = blocked_fold(adjoint_step, self.n_steps)  # only the final accumulator is returned
        # one graph: forward sweep storing every state, terminal seed, backward sweep over the
        # states latest first (a gather inside CasADi: no copies through Python)
        states = horizon(self.y0, p_of_gains)
        j_end, seed = self._terminal(states[:, -1])
        before = ca.horzcat(states[:, self.n_steps - 2::-1], ca.DM(self.y0))
        acc_end = adjoint(ca.vertcat(seed, ca.MX.zeros(n_gains)), before, p_of_gains)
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
