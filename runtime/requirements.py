"""The requirements table of a report: each scenario's (and hinge's) result against its limit.

Limits come from ``[requirements]`` (the hinge allowables, the deployment time, the bus attitude)
and ``margins.required_ratio`` (the motorization ratio); each row says which, and whether the
value is the configuration's own or the project's placeholder default. The values are those of
``summary.json``, taken as they are (a test holds the two equal).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from solardeploy.modeling.config import Config, default_config_text, parse_toml
from solardeploy.modeling.results import RunSummary, summary_value
from solardeploy.modeling.structure import Structure


@dataclass(frozen=True)
class RequirementRow:
    scenario: str
    item: str  #: what is judged, with the hinge where it is per hinge
    value: float | None  #: None where the run gives none (a hinge that never latched)
    limit: float
    unit: str
    kind: str  #: "max" (value <= limit) or "min" (value >= limit)
    source: str  #: where the limit comes from

    @property
    def passed(self) -> bool:
        if self.value is None or math.isnan(self.value):
            return False  # no value (a hinge that never latched) meets no limit; an infinite ratio passes
        return self.value <= self.limit if self.kind == "max" else self.value >= self.limit

    def as_dict(self) -> dict:
        return {**asdict(self), "passed": self.passed}


#: the per-hinge load rows: the RunSummary field (and [requirements] key of the same name), label
LOAD_ROWS = (("peak_radial_load", "peak radial load"), ("peak_axial_load", "peak axial load"),
             ("peak_bending_moment", "peak bending moment"))


def _unit(field: str) -> str:
    """A summary field's unit as the report writes it ('N m')."""
    return summary_value(field).unit.replace("*", " ")


def _source(config: Config, key: str) -> str:
    default = parse_toml(default_config_text())["requirements"][key]
    own = getattr(config.requirements, key)
    if own == default:
        return f"requirements.{key} (solardeploy's placeholder default: set your own)"
    return f"requirements.{key} (this configuration)"


def requirement_rows(summaries: Mapping[str, RunSummary], controlled: Mapping[str, bool],
                     config: Config) -> list[RequirementRow]:
    """Every row, scenario by scenario: motorization ratio and the three peak loads per hinge,
    the deployment time, and (for the scenarios with control) the peak and final attitude."""
    rq = config.requirements
    rows: list[RequirementRow] = []
    ratio_source = ("margins.required_ratio (ECSS-E-ST-33-01C 4.7.4 factors in [margins]; this "
                    "configuration's value)")
    for name, d in summaries.items():
        for k in range(int(d.hinges)):
            hinge = Structure.from_summary(d).label(k)
            if d.min_motorization_ratio:
                rows.append(RequirementRow(name, f"{hinge}: min motorization ratio along the travel",
                                           d.min_motorization_ratio[k], config.margins.required_ratio, "1",
                                           "min", ratio_source))
            if d.static_motorization_ratio and math.isfinite(d.static_motorization_ratio[k]):
                rows.append(RequirementRow(name, f"{hinge}: static (ECSS) motorization ratio",
                                           d.static_motorization_ratio[k], config.margins.required_ratio,
                                           "1", "min", ratio_source))
            for field, label in LOAD_ROWS:  # the requirement of the same name as the summary field
                rows.append(RequirementRow(name, f"{hinge}: {label}", getattr(d, field)[k], getattr(rq, field),
                                           _unit(field), "max", _source(config, field)))
        if d.peak_panel_root_bending_moment is not None:  # flexible panels
            structure = Structure.from_summary(d)
            for i, k in enumerate(structure.panel_hinges):
                rows.append(RequirementRow(
                    name, f"{structure.panel_label(k)}: peak root bending moment (about a_k)",
                    d.peak_panel_root_bending_moment[i], rq.peak_panel_root_bending_moment,
                    _unit("peak_panel_root_bending_moment"), "max",
                    _source(config, "peak_panel_root_bending_moment")))
        rows.append(RequirementRow(name, "deployment time (every hinge latched)", d.deployment_time,
                                   rq.deployment_time, _unit("deployment_time"), "max",
                                   _source(config, "deployment_time")))
        if controlled.get(name):
            peak = max(d.peak_attitude)
            final = math.sqrt(sum(v * v for v in d.final_attitude))
            rows.append(RequirementRow(name, "peak bus attitude error (largest axis)", peak, rq.peak_attitude,
                                       "deg", "max", _source(config, "peak_attitude")))
            rows.append(RequirementRow(name, "final bus attitude error (norm)", final, rq.final_attitude, "deg",
                                       "max", _source(config, "final_attitude")))
    return rows
