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


#: the per-hinge load rows: summary key, label, unit, [requirements] key
LOAD_ROWS = (("peak_radial_load_N", "peak radial load", "N", "peak_radial_load"),
             ("peak_axial_load_N", "peak axial load", "N", "peak_axial_load"),
             ("peak_bending_moment_Nm", "peak bending moment", "N m", "peak_bending_moment"))


def _source(config: Config, key: str) -> str:
    default = parse_toml(default_config_text())["requirements"][key]
    own = getattr(config.requirements, key)
    if own == default:
        return f"requirements.{key} (solardeploy's placeholder default: set your own)"
    return f"requirements.{key} (this configuration)"


def requirement_rows(summaries: Mapping[str, Mapping], controlled: Mapping[str, bool],
                     config: Config) -> list[RequirementRow]:
    """Every row, scenario by scenario: motorization ratio and the three peak loads per hinge,
    the deployment time, and (for the scenarios with control) the peak and final attitude."""
    rq = config.requirements
    rows: list[RequirementRow] = []
    ratio_source = ("margins.required_ratio (ECSS-E-ST-33-01C 4.7.4 factors in [margins]; this "
                    "configuration's value)")
    for name, d in summaries.items():
        n_h = int(d["hinges"])
        for k in range(n_h):
            hinge = Structure.from_summary(d).label(k)
            if d.get("min_motorization_ratio"):
                rows.append(RequirementRow(name, f"{hinge}: min motorization ratio along the travel",
                                           d["min_motorization_ratio"][k], config.margins.required_ratio, "1",
                                           "min", ratio_source))
            if d.get("static_motorization_ratio") and math.isfinite(d["static_motorization_ratio"][k]):
                rows.append(RequirementRow(name, f"{hinge}: static (ECSS) motorization ratio",
                                           d["static_motorization_ratio"][k], config.margins.required_ratio,
                                           "1", "min", ratio_source))
            for key, label, unit, field in LOAD_ROWS:
                rows.append(RequirementRow(name, f"{hinge}: {label}", d[key][k], getattr(rq, field), unit,
                                           "max", _source(config, field)))
        rows.append(RequirementRow(name, "deployment time (every hinge latched)", d["deployment_time_s"],
                                   rq.deployment_time, "s", "max", _source(config, "deployment_time")))
        if controlled.get(name):
            peak = max(d["peak_attitude_deg"])
            final = math.sqrt(sum(v * v for v in d["final_attitude_deg"]))
            rows.append(RequirementRow(name, "peak bus attitude error (largest axis)", peak, rq.peak_attitude,
                                       "deg", "max", _source(config, "peak_attitude")))
            rows.append(RequirementRow(name, "final bus attitude error (norm)", final, rq.final_attitude, "deg",
                                       "max", _source(config, "final_attitude")))
    return rows
