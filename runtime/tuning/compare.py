"""``solardeploy tune --compare``: the plain PD law and the fuzzy adaptive PD tuned under one cost.

Both laws are tuned from the configuration's gains with the same cost weights, bounds, scenario,
RK4 step, optimiser and iteration budget (the PD law its six gains, the fuzzy law its base gains
and scales or the set the user names), then re-simulated with the exact laws (the fuzzy law
without its smoothing) on ``simulate``'s path: so a user sees whether the fuzzy adaptation pays
for itself on their array.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable, Sequence

import numpy as np

from solardeploy.modeling.config import Config, config_from_dict
from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario
from solardeploy.runtime.tuning.graph import prepare_compiled_steps
from solardeploy.runtime.tuning.optimiser import bound_flags, tune
from solardeploy.runtime.tuning.spec import LAW_PARAMETERS, LAW_SCENARIO, TuningSpec
from solardeploy.runtime.tuning.toml_output import controller_toml

#: the column heads of the laws
LABELS = {"pd": "PD", "fuzzy_smooth": "fuzzy"}
#: the metrics of the comparison table: key, label (with unit)
METRICS = (("peak_attitude_deg", "peak attitude error [deg]"), ("final_attitude_deg", "final error [deg]"),
           ("settling_time_s", "settling time (0.05 deg) [s]"),
           ("control_abs_integral_Nms", "int |tau| dt [N m s]"),
           ("control_square_integral_N2m2s", "int tau^2 dt [N^2 m^2 s]"))


def with_tuned(config: Config, params: Sequence[str], values: Sequence[float]) -> Config:
    """The configuration with the tuned values in its [control] section."""
    data = config.to_dict()
    data["control"].update(tomllib.loads(controller_toml(config, list(params), np.asarray(values)))["control"])
    return config_from_dict(data)


def exact_metrics(config: Config, law: str) -> dict[str, float | None]:
    """The table's metrics of the law's scenario with its exact law (simulate's default path)."""
    name = LAW_SCENARIO[law]
    d = evaluate_scenario(config, SCENARIOS[name], with_margins=False).summary
    return {"peak_attitude_deg": max(d.peak_attitude),
            "final_attitude_deg": float(np.linalg.norm(d.final_attitude)),
            "settling_time_s": d.settling_time, "control_abs_integral_Nms": d.control_abs_integral,
            "control_square_integral_N2m2s": d.control_square_integral}


def mechanism_metrics(config: Config) -> dict[str, object]:
    """What a mechanism sizing is judged by, from a full simulation of the friction scenario with the
    fuzzy law (simulate's default path): peak radial load per hinge, deployment time, minimum
    motorization ratio per hinge, peak attitude error."""
    d = evaluate_scenario(config, SCENARIOS["friction_fuzzy"]).summary
    return {"peak radial load per hinge [N]": d.peak_radial_load,
            "deployment time [s]": d.deployment_time,
            "min motorization ratio per hinge": d.min_motorization_ratio,
            "peak attitude error [deg]": max(d.peak_attitude)}


def compare(config: Config, spec: TuningSpec, method: str, max_iter: int, fuzzy_params: Sequence[str] | None,
            progress: Callable[[str], None] = print, **options) -> dict[str, dict]:
    """Tune both laws under ``spec``'s cost; per law: the tuned values, cost before/after, each
    cost term re-simulated, evaluations used, parameters at a bound, and the exact-law metrics
    before and after."""
    specs = {"pd": dataclasses.replace(spec, law="pd", params=LAW_PARAMETERS["pd"]),
             "fuzzy_smooth": dataclasses.replace(spec, law="fuzzy_smooth",
                                                 params=tuple(fuzzy_params or LAW_PARAMETERS["fuzzy_smooth"]))}
    duration = spec.duration or config.scenario.duration
    base = config_from_dict({**config.to_dict(), "scenario": {**config.to_dict()["scenario"],
                                                              "duration": duration}})
    out: dict[str, dict] = {}
    prepare_compiled_steps(config, list(specs.values()))  # both compiles at once, before the first law
    for law, law_spec in specs.items():
        progress(f"tune --compare: the {law} law, {len(law_spec.params)} parameters")
        result = tune(config, law_spec, method, max_iter, progress=progress, **options)
        loop = result.pop("loop")
        gains = np.array(result["gains"])
        terms0 = loop.simulated_cost_terms(np.array(result["gains0"]))
        terms = loop.simulated_cost_terms(gains)
        out[law] = {"params": list(law_spec.params), "gains0": result["gains0"], "gains": gains.tolist(),
                    "cost0": result["cost0"], "cost": result["cost"], "simulated_cost": sum(terms.values()),
                    "terms0": terms0, "terms": terms, "evaluations": result["evaluations"],
                    "at_bound": bound_flags(law_spec, gains),
                    "before": exact_metrics(base, law),
                    "after": exact_metrics(with_tuned(base, law_spec.params, gains), law)}
    return out


def verdict(results: dict[str, dict]) -> str:
    """The line that concludes: which law has the lower cost J after tuning (each re-simulated
    with its tuning law on the tuning path), by how much of the other's J, and on which terms."""
    laws = list(results)
    if len(laws) != 2:
        return ""
    costs = {law: results[law]["simulated_cost"] for law in laws}
    win, lose = sorted(laws, key=lambda law: costs[law])
    if costs[win] == costs[lose]:
        return f"VERDICT: a tie: both laws tune to J = {costs[win]:.5g}"
    share = (costs[lose] - costs[win]) / abs(costs[lose]) if costs[lose] else float("inf")
    gains = sorted(((results[lose]["terms"][t] - results[win]["terms"][t], t) for t in results[win]["terms"]),
                   reverse=True)
    where = ", ".join(f"{t} {d:+.3g}" for d, t in gains if d != 0.0)
    return (f"VERDICT: the {LABELS.get(win, win)} law wins: J = {costs[win]:.5g} against {costs[lose]:.5g} for "
            f"{LABELS.get(lose, lose)} ({100 * share:.1f} % lower); the terms by which it is lower "
            f"({LABELS.get(lose, lose)} minus {LABELS.get(win, win)}): {where}")


def comparison_table(results: dict[str, dict]) -> str:
    """:func:`compare`'s results: the verdict, then two labelled tables kept apart (the exact laws'
    metrics from simulate's path; the tuning laws' cost terms on the tuning path), the evaluations
    used and the bound flags of the values written."""
    laws = list(results)

    def cell(v) -> str:
        return f"{'never':>18s}" if v is None else f"{v:18.5g}"

    def head(title: str) -> str:
        return f"  {title:<34s}" + "".join(f"{LABELS.get(law, law) + ' before':>18s}"
                                           f"{LABELS.get(law, law) + ' after':>18s}" for law in laws)

    lines = [verdict(results), "",
             "exact laws, re-simulated on simulate's path (the fuzzy law without its smoothing):",
             head("metric")]
    for key, label in METRICS:
        lines.append(f"  {label:<34s}" + "".join(
            cell(results[law]["before"][key]) + cell(results[law]["after"][key]) for law in laws))
    lines += ["", "tuning laws (smooth fuzzy), re-simulated on the tuning path: the cost J and its terms",
              head("cost")]
    lines.append(f"  {'J':<34s}" + "".join(
        cell(sum(results[law]["terms0"].values())) + cell(results[law]["simulated_cost"]) for law in laws))
    for term in results[laws[0]]["terms"]:
        lines.append(f"  {'  term ' + term:<34s}" + "".join(
            cell(results[law]["terms0"][term]) + cell(results[law]["terms"][term]) for law in laws))
    lines.append(f"  {'evaluations used':<34s}" + "".join(f"{'':>18s}{results[law]['evaluations']:>18d}"
                                                          for law in laws))
    lines.append("")
    for law in laws:
        for name, flag in results[law]["at_bound"].items():
            lines.append(f"  {law}: {name} {flag}")
        if not results[law]["at_bound"]:
            lines.append(f"  {law}: no parameter ended at a bound")
    return "\n".join(lines)
