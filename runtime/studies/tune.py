"""A tuning study: the attitude controller's gains (or, with ``objective = "mechanism"``, entries of
p that size the mechanism) by gradients through the deployment, the result re-simulated and
written as TOML that ``solardeploy simulate --config`` reads; or, with ``compare``, the plain PD
and the fuzzy adaptive PD tuned under one cost and compared.

The use-case behind ``solardeploy tune`` and the Python API alike: a typed :class:`TuningRequest`
in, a typed :class:`TuningResult` out; the progress of the optimiser goes to ``progress``.
"""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.runtime.model_store import GeneratedModel, find_model
from solardeploy.runtime.request_fields import check_fields


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


@dataclass(frozen=True)
class TuningRequest:
    """What to tune, how, and where to write the result."""

    config: Config
    out: Path
    tuning: Path | None = None  #: TOML with a [tuning] section (params, bounds, weights, step, ...)
    params: tuple[str, ...] | None = None  #: entries of p to tune (default: the spec's)
    objective: str | None = None  #: control or mechanism (default: the spec's)
    method: str = "lbfgs"
    max_iter: int = 15
    ftol: float = 1e-4
    compare: bool = False
    progress: Callable[[str], None] = _stderr
    model_provider: Callable[[Config], GeneratedModel] = find_model

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types


@dataclass(frozen=True)
class ScenarioChange:
    """A scenario's figures before and after (full simulations with the exact laws)."""

    scenario: str
    #: peak, final [deg], settling [s], int tau^2, int |tau.omega|
    before: tuple[float, float, str, float, float]
    after: tuple[float, float, str, float, float]


@dataclass(frozen=True)
class TuningResult:
    """What a tuning study found and wrote."""

    kind: str  #: "control", "mechanism" or "compare"
    out: Path
    params: tuple[str, ...]
    gains0: tuple[float, ...] = ()
    gains: tuple[float, ...] = ()
    flags: dict[str, str] = field(default_factory=dict)  #: a tuned value at its bound, by name
    cost0: float = 0.0
    cost: float = 0.0
    evaluations: int = 0
    wall_s: float = 0.0
    terms_where: str = ""  #: where the cost terms below were evaluated
    terms0: dict[str, float] = field(default_factory=dict)
    terms: dict[str, float] = field(default_factory=dict)
    simulated_cost: float | None = None  #: control: the cost re-simulated on simulate's path
    scenarios: tuple[ScenarioChange, ...] = ()  #: control: full simulations before -> after
    mechanism_metrics: tuple[dict[str, Any], dict[str, Any]] | None = None  #: mechanism: before, after
    comparison: str = ""  #: compare: the table of both laws


def tune_study(request: TuningRequest) -> TuningResult:
    """Tune as the request says and write ``request.out`` (refused before the work when it cannot
    be written)."""
    from solardeploy.runtime.folder_files import Folder
    from solardeploy.runtime.run_folder import check_output_file
    from solardeploy.runtime.tuning.spec import load_tuning_spec

    # before the work: a tuning is never lost to an unwritable --out, nor replaces a file of the user's
    check_output_file(request.out, written_by="solardeploy tune")
    with Folder.open(request.out.parent if str(request.out.parent) else Path(".")) as folder:
        folder.require_regular_or_absent(request.out.name, "the tuned TOML")  # a link is not written through
    request.model_provider(request.config)
    spec = load_tuning_spec(str(request.tuning) if request.tuning else None,
                            list(request.params) if request.params else None, request.objective)
    if request.compare:
        return _compare(request, spec)
    if spec.objective == "mechanism":
        return _mechanism(request, spec)
    return _control(request, spec)


def write_tuned(out: Path, text: str) -> Path:
    """The tuned TOML written atomically through its folder's handle (never through a link); when
    it cannot be, printed, then ValueError (exit 2)."""
    from solardeploy.runtime.folder_files import FileWriteError, Folder

    try:
        with Folder.open(out.parent if str(out.parent) else Path(".")) as folder:
            return folder.write_text(out.name, text)
    except (OSError, FileWriteError) as exc:
        print(text, end="")
        raise ValueError(f"--out = {str(out)!r}: cannot be written ({exc}); the tuned values are printed "
                         "above") from None


def _tune(request: TuningRequest, spec) -> tuple[dict, Any, np.ndarray]:
    from solardeploy.runtime.tuning.optimiser import tune

    result = tune(request.config, spec, request.method, request.max_iter, progress=request.progress,
                  ftol=request.ftol)
    loop = result.pop("loop")
    request.progress(f"returned: {result['returned_from']}")
    return result, loop, np.array(result["gains"])


def _control(request: TuningRequest, spec) -> TuningResult:
    from solardeploy.modeling.config import config_from_dict
    from solardeploy.runtime.integrate import IntegratorOptions
    from solardeploy.runtime.scenarios import evaluate_scenario, scenario
    from solardeploy.runtime.tuning.optimiser import bound_flags
    from solardeploy.runtime.tuning.toml_output import controller_toml

    cfg = request.config
    request.progress(f"tuning {', '.join(spec.params)} by {request.method} on {cfg.scenario.duration:g} s "
                     f"(RK4 step {spec.step:g} s, smooth fuzzy law)")
    result, loop, theta = _tune(request, spec)
    text = controller_toml(cfg, spec.params, theta)
    terms0, terms = loop.simulated_cost_terms(np.array(result["gains0"])), loop.simulated_cost_terms(theta)
    write_tuned(request.out, text)
    data = cfg.to_dict()
    data["control"].update(tomllib.loads(text)["control"])
    tuned = config_from_dict(data)
    changes = []
    for sc_name in ("friction_fuzzy_smooth", "friction_fuzzy"):
        rows = []
        for c in (cfg, tuned):
            request.model_provider(c)
            d = evaluate_scenario(c, scenario(sc_name), IntegratorOptions(), with_margins=False).summary
            settle = "never" if d.settling_time is None else f"{d.settling_time:.2f}"
            rows.append((max(d.peak_attitude), max(abs(v) for v in d.final_attitude), settle,
                         d.control_square_integral, d.control_abs_power_integral))
        changes.append(ScenarioChange(sc_name, rows[0], rows[1]))
    return TuningResult("control", request.out, tuple(spec.params), tuple(result["gains0"]), tuple(theta),
                        bound_flags(spec, theta), result["cost0"], result["cost"], result["evaluations"],
                        result["wall_s"], "re-simulated", terms0, terms, sum(terms.values()), tuple(changes))


def _mechanism(request: TuningRequest, spec) -> TuningResult:
    """The mechanism's entries of p sized; the whole configuration written."""
    from solardeploy.modeling.config import apply_sets, config_from_dict, config_toml
    from solardeploy.runtime.tuning.compare import mechanism_metrics
    from solardeploy.runtime.tuning.optimiser import bound_flags

    cfg = request.config
    request.progress(f"tuning the mechanism: {', '.join(spec.params)} by {request.method} on "
                     f"{spec.duration or cfg.scenario.duration:g} s (RK4 step {spec.step:g} s, smooth fuzzy "
                     "law)")
    result, loop, theta = _tune(request, spec)
    before, after = loop.graph_terms(np.array(result["gains0"])), loop.graph_terms(theta)
    sets = [f"{n}={float(v)!r}" for n, v in zip(spec.params, theta, strict=True)]
    tuned = config_from_dict(apply_sets(cfg.to_dict(), sets))
    write_tuned(request.out, config_toml(tuned, "sized by solardeploy tune --objective mechanism "
                                                f"({', '.join(spec.params)})"))
    return TuningResult("mechanism", request.out, tuple(spec.params), tuple(result["gains0"]), tuple(theta),
                        bound_flags(spec, theta), result["cost0"], result["cost"], result["evaluations"],
                        result["wall_s"], "on the tuning graph", before, after,
                        mechanism_metrics=(mechanism_metrics(cfg), mechanism_metrics(tuned)))


def _compare(request: TuningRequest, spec) -> TuningResult:
    from solardeploy.runtime.tuning.compare import compare, comparison_table
    from solardeploy.runtime.tuning.toml_output import controller_toml

    named: Sequence[str] | None = (list(request.params) if request.params else
                                   (spec.params if spec.params != type(spec)().params else None))
    request.progress(f"tune --compare: the plain PD law and the fuzzy adaptive PD under one cost, by "
                     f"{request.method}, at most {request.max_iter} iterations each")
    results = compare(request.config, spec, request.method, request.max_iter, named, progress=request.progress,
                      ftol=request.ftol)
    names = [n for r in results.values() for n in r["params"]]
    values = np.concatenate([np.array(r["gains"]) for r in results.values()])
    write_tuned(request.out, controller_toml(request.config, names, values))
    return TuningResult("compare", request.out, tuple(names), comparison=comparison_table(results))
