"""What to tune and the cost: the tuning file's [tuning] table, the tunable laws' parameters and
bounds (the schema's), the mechanism objective's weights. Light (no CasADi): the command line reads
its defaults from here.

Cost (weights from TOML, see :class:`TuningSpec`):
J = w_error int |e|^2 dt + w_torque int |tau|^2 dt + w_peak (int |e|^8 dt / T)^(1/8) + w_final |e(T)|^2,
with e in rad, tau in N m, t in s. The (.)^(1/8) mean is a smooth stand-in for the peak error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solardeploy.modeling.config import ConfigError, read_toml_file, shown
from solardeploy.modeling.schema import FIELDS, base_name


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




#: relative cost change per iteration below which the optimiser stops: the fixed-step cost has kinks
#: (triangular memberships, latch contacts) that make changes below ~1e-4 line-search noise (measured)
DEFAULT_FTOL = 1e-4
