"""A Monte Carlo sweep's verdict: the probability that every hinge latches and stays latched against
``requirements.latch_probability``, and each requirement the configuration sets judged run by run,
its pass rate with its Clopper-Pearson interval (statistics.json ``requirements`` and ``verdict``,
first in the report and on the console).

A run passes a per-hinge limit when every hinge meets it. The sweep's outcome columns hold the
largest panel root bending moment of a run, so a per-panel list of allowables is judged by its
smallest entry there (conservative; said in the row). The latch probability is shown when the
lower end of its interval reaches the requirement: the confidence is statistics.json's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.runtime.montecarlo.statistics import CONFIDENCE, SweepColumns, clopper_pearson
from solardeploy.runtime.report.requirements import limit_at

#: [requirements] keys judged per run: (key, outcome column, "max"/"min", per hinge, label, unit)
_JUDGED = (
    ("peak_radial_load", "peak_radial_load", "max", True, "peak radial load", "N"),
    ("peak_axial_load", "peak_axial_load", "max", True, "peak axial load", "N"),
    ("peak_bending_moment", "peak_bending_moment", "max", True, "peak bending moment", "N m"),
    ("min_motorization_ratio", "min_motorization_ratio", "min", True, "min motorization ratio along the "
     "travel", "1"),
    ("deployment_time", "deployment_time", "max", False, "deployment time", "s"),
    ("peak_panel_root_bending_moment", "peak_panel_root_bending_moment", "max", False,
     "peak panel root bending moment", "N m"),
    ("peak_attitude", "peak_attitude", "max", False, "peak bus attitude error", "deg"),
    ("final_attitude", "final_attitude", "max", False, "final bus attitude error", "deg"),
)
_CONTROL_ONLY = ("peak_attitude", "final_attitude")


def _limit_text(value: Any) -> str:
    return ", ".join(f"{v:g}" for v in value) if isinstance(value, tuple | list) else f"{value:g}"


def requirement_rates(cols: SweepColumns, config: Config, n_hinges: int, controlled: bool) -> list[dict]:
    """Each set requirement's pass rate over the completed runs, with its interval."""
    rq = config.requirements
    out = []
    for key, column, kind, per_hinge, label, unit in _JUDGED:
        value = getattr(rq, key)
        if value == () or (key in _CONTROL_ONLY and not controlled):
            continue
        if per_hinge:
            values = np.column_stack([cols.columns[f"{column}[{k}]"] for k in range(n_hinges)])
            limits = np.array([limit_at(value, k) for k in range(n_hinges)])
        else:
            values = cols.columns[column][:, None]
            limits = np.array([min(value) if isinstance(value, tuple) else float(value)])
        with np.errstate(invalid="ignore"):
            ok = values <= limits if kind == "max" else values >= limits
        passed = int(np.sum(np.all(ok, axis=1)))  # nan (no value) meets no limit
        runs = int(values.shape[0])
        low, high = clopper_pearson(passed, runs) if runs else (0.0, 1.0)
        relation = "<=" if kind == "max" else ">="
        note = " (every panel's largest against the smallest allowable)" if (
            key == "peak_panel_root_bending_moment" and isinstance(value, tuple)) else ""
        out.append({"requirement": f"requirements.{key}", "item": f"{label} {relation} {_limit_text(value)}"
                    f"{'' if unit == '1' else ' ' + unit}{' at every hinge' if per_hinge else ''}{note}",
                    "passed_runs": passed, "runs": runs, "rate": passed / runs if runs else None,
                    "confidence": CONFIDENCE, "clopper_pearson": [low, high]})
    return out


def latch_requirement(stats: Mapping[str, Any], config: Config) -> dict | None:
    """requirements.latch_probability against the sweep's probability: shown when the interval's
    lower end reaches it."""
    required = config.requirements.latch_probability
    if required == ():
        return None
    low, high = stats["all_latched"]["clopper_pearson"]
    return {"required": float(required), "shown": bool(stats["completed_runs"] and low >= required),
            "clopper_pearson": [low, high]}


def verdict_line(stats: Mapping[str, Any]) -> str:
    """The sweep's one line: the latch probability against its requirement (or as it is), then
    every requirement's pass rate with its interval."""
    p = stats["all_latched"]
    lo, hi = p["clopper_pearson"]
    conf = f"{100 * p['confidence']:.0f}% CI"
    completed = stats.get("completed_runs", stats["runs"])
    latched = f"every hinge latched in {p['count']} of {completed} runs ({conf} [{lo:.4f}, {hi:.4f}])"
    need = stats.get("latch_requirement")
    parts = []
    if need is not None:
        parts.append(("PASS" if need["shown"] else "FAIL") + f": latch probability >= {need['required']:g} "
                     + ("shown" if need["shown"] else "not shown") + f", {latched}")
    else:
        parts.append(f"{latched}; no latch probability required (requirements.latch_probability)")
    rates = stats.get("requirements", [])
    for r in rates:
        low, high = r["clopper_pearson"]
        parts.append(f"{r['item']}: {r['passed_runs']} of {r['runs']} runs pass "
                     f"({conf} [{low:.4f}, {high:.4f}])")
    if not rates:
        parts.append("no requirement of yours set to judge run by run ([requirements])")
    return "; ".join(parts)
