"""The optimiser of ``solardeploy tune``: L-BFGS-B (scipy) or IPOPT (casadi.nlpsol) over the
closed-loop cost and its adjoint gradient (:mod:`.graph`), returning the best point it evaluated;
and the flags of tuned values that ended at a bound."""

from __future__ import annotations

import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from solardeploy.modeling.config import Config, ConfigError
from solardeploy.runtime.tuning.graph import ClosedLoop
from solardeploy.runtime.tuning.spec import DEFAULT_FTOL, TuningError, TuningSpec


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
