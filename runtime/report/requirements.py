"""The requirements of a report and its verdict: each scenario's (and hinge's) result against a
limit that has an owner.

A limit is either the user's (``[requirements]`` of the configuration or ``--set``: the hinge
allowables of a hinge specification, the deployment time, the bus attitude, a simulated
motorization ratio) or the standard's: the quasi-static motorization ratio of ECSS-E-ST-33-01C
with the factors and the required ratio of ``[margins]`` (docs/model.md, "Margins"). A
``[requirements]`` key left unset (``[]``, the default) is no requirement: its values are in the
summary with no pass/fail. The values are those of ``summary.json``, taken as they are (a test
holds the two equal).

The worst row is ranked by one rule for both directions, the factor by which a value is beyond
(> 1) or inside (< 1) its limit: value / limit for an upper limit, limit / value for a lower one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from solardeploy.modeling.config import Config
from solardeploy.modeling.results import RunSummary, summary_value
from solardeploy.modeling.structure import Structure

#: the standard whose motorization margin every design is judged against
STANDARD = "ECSS-E-ST-33-01C"
#: the owners of a limit
YOURS, STANDARDS = "yours", "standard"


@dataclass(frozen=True)
class RequirementRow:
    scenario: str
    item: str  #: what is judged, with the hinge where it is per hinge
    value: float | None  #: None where the run gives none (a hinge that never latched)
    limit: float
    unit: str
    kind: str  #: "max" (value <= limit) or "min" (value >= limit)
    source: str  #: where the limit comes from
    owner: str = YOURS  #: YOURS (the configuration's [requirements]) or STANDARDS (ECSS, [margins])
    hinge: int | None = None  #: the hinge a per-hinge row judges (from 0)

    @property
    def passed(self) -> bool:
        if self.value is None or math.isnan(self.value):
            return False  # no value (a hinge that never latched) meets no limit; an infinite ratio passes
        return self.value <= self.limit if self.kind == "max" else self.value >= self.limit

    @property
    def factor(self) -> float:
        """How far the value is from its limit, as a factor: > 1 beyond it (fails), <= 1 inside it;
        value / limit for an upper limit, limit / value for a lower limit; inf without a value (or
        a lower limit met by a value <= 0)."""
        if self.value is None or math.isnan(self.value):
            return math.inf
        if self.kind == "max":
            return self.value / self.limit if self.limit > 0 else math.inf
        if math.isinf(self.value):
            return 0.0  # nothing resists: infinitely inside a lower limit
        return self.limit / self.value if self.value > 0 else math.inf

    def as_dict(self) -> dict:
        return {**asdict(self), "passed": self.passed, "factor": self.factor}


#: the per-hinge load rows: the RunSummary field (and [requirements] key of the same name), label
LOAD_ROWS = (("peak_radial_load", "peak radial load"), ("peak_axial_load", "peak axial load"),
             ("peak_bending_moment", "peak bending moment"))


def _unit(field: str) -> str:
    """A summary field's unit as the report writes it ('N m')."""
    return summary_value(field).unit.replace("*", " ")


def limit_at(value: Any, index: int) -> float | None:
    """A requirement's limit for one hinge or panel: None where unset (``()``), the number for
    every entry, or the list's entry ``index``."""
    if isinstance(value, tuple | list):
        return float(value[index]) if value else None
    return float(value)


def _source(config: Config, key: str) -> str:
    value = getattr(config.requirements, key)
    shown = (", ".join(f"{v:g}" for v in value) if isinstance(value, tuple | list) else f"{value:g}")
    return f"requirements.{key} = {shown} (this configuration)"


def unset_requirements(config: Config) -> list[str]:
    """The ``[requirements]`` keys the configuration leaves unset (no requirement)."""
    from dataclasses import fields

    return [f"requirements.{f.name}" for f in fields(config.requirements)
            if getattr(config.requirements, f.name) == ()]


def requirement_rows(summaries: Mapping[str, RunSummary], controlled: Mapping[str, bool],
                     config: Config, frictional: Mapping[str, bool] | None = None) -> list[RequirementRow]:
    """Every row, scenario by scenario: the standard's static motorization ratio (in the scenarios
    with friction: ``frictional``, every scenario where not given), and each limit the
    configuration sets: the simulated motorization ratio and the three peak loads per hinge, the
    panels' root bending moments, the deployment time, and (for the scenarios with control:
    ``controlled``) the peak and final attitude."""
    rq = config.requirements
    rows: list[RequirementRow] = []
    ratio_source = (f"margins.required_ratio = {config.margins.required_ratio:g} ({STANDARD} motorization "
                    f"margin, the factors of [margins]; docs/model.md \"Margins\")")
    for name, d in summaries.items():
        structure = Structure.from_summary(d)
        for k in range(int(d.hinges)):
            hinge = structure.label(k)
            static = d.static_motorization_ratio
            if static and (frictional is None or frictional.get(name, True)):
                rows.append(RequirementRow(name, f"{hinge}: static ({STANDARD}) motorization ratio", static[k],
                                           config.margins.required_ratio, "1", "min", ratio_source, STANDARDS,
                                           k))
            own_ratio = limit_at(rq.min_motorization_ratio, k)
            if d.min_motorization_ratio and own_ratio is not None:
                rows.append(RequirementRow(name, f"{hinge}: min motorization ratio along the travel",
                                           d.min_motorization_ratio[k], own_ratio, "1", "min",
                                           _source(config, "min_motorization_ratio"), YOURS, k))
            for field, label in LOAD_ROWS:  # the requirement of the same name as the summary field
                limit = limit_at(getattr(rq, field), k)
                if limit is not None:
                    rows.append(RequirementRow(name, f"{hinge}: {label}", getattr(d, field)[k], limit,
                                               _unit(field), "max", _source(config, field), YOURS, k))
        if d.peak_panel_root_bending_moment is not None:  # flexible panels
            for i, k in enumerate(structure.panel_hinges):
                limit = limit_at(rq.peak_panel_root_bending_moment, i)
                if limit is not None:
                    rows.append(RequirementRow(
                        name, f"{structure.panel_label(k)}: peak root bending moment (about a_k)",
                        d.peak_panel_root_bending_moment[i], limit, _unit("peak_panel_root_bending_moment"),
                        "max", _source(config, "peak_panel_root_bending_moment"), YOURS, k))
        if rq.deployment_time != ():
            rows.append(RequirementRow(name, "deployment time (every hinge latched)", d.deployment_time,
                                       rq.deployment_time, _unit("deployment_time"), "max",
                                       _source(config, "deployment_time")))
        if controlled.get(name):
            if rq.peak_attitude != ():
                rows.append(RequirementRow(name, "peak bus attitude error (largest axis)", max(d.peak_attitude),
                                           rq.peak_attitude, "deg", "max", _source(config, "peak_attitude")))
            if rq.final_attitude != ():
                final = math.sqrt(sum(v * v for v in d.final_attitude))
                rows.append(RequirementRow(name, "final bus attitude error (norm)", final, rq.final_attitude,
                                           "deg", "max", _source(config, "final_attitude")))
    return rows


def _number(value: float | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "no value"
    if math.isinf(value):
        return "no resistance" if value > 0 else "-inf"
    return f"{value:.5g}"


def _hinge_ranges(hinges: Sequence[int]) -> str:
    """'hinges 1-3', 'hinge 0', 'hinges 0, 2-3'."""
    ks = sorted(set(hinges))
    runs: list[list[int]] = []
    for k in ks:
        if runs and k == runs[-1][-1] + 1:
            runs[-1].append(k)
        else:
            runs.append([k])
    parts = [f"{r[0]}" if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in runs]
    return ("hinge " if len(ks) == 1 else "hinges ") + ", ".join(parts)


def describe_factor(row: RequirementRow) -> str:
    """'5.15x the limit, over it', '616x short of the limit', 'at 0.62 of the limit' (the ranking's factor)."""
    f = row.factor
    if math.isinf(f):
        return "no value"
    if row.kind == "max":
        return f"{f:.3g}x the limit, over it" if f > 1.0 else f"at {f:.3g} of the limit"
    if f == 0.0:
        return "nothing resists"
    return f"{f:.3g}x short of the limit" if f > 1.0 else f"{1 / f:.4g}x the limit"


def worst_row(rows: Sequence[RequirementRow]) -> RequirementRow | None:
    """The row furthest beyond (or, all passing, closest to) its limit by :attr:`RequirementRow.factor`."""
    return max(rows, key=lambda r: r.factor) if rows else None


def verdict_line(rows: Sequence[RequirementRow], failures: Mapping[str, str] | None = None) -> str:
    """The one line a reviewer reads first (the report's and the console's): your requirements and
    the standard's counted apart, and the worst row by its factor, e.g. ``PASS: 12 of 12 of yours;
    FAIL: motorization margin (ECSS-E-ST-33-01C) at hinges 0-3; worst: ...``."""
    failures = failures or {}
    parts: list[str] = []
    if failures:
        parts.append(f"INCOMPLETE: {len(failures)} scenario(s) failed to run ({', '.join(failures)})")
    yours = [r for r in rows if r.owner == YOURS]
    standard = [r for r in rows if r.owner == STANDARDS]
    if yours:
        failed = [r for r in yours if not r.passed]
        parts.append(f"FAIL: {len(failed)} of {len(yours)} of yours fail" if failed
                     else f"PASS: {len(yours)} of {len(yours)} of yours")
    else:
        parts.append("none of yours set ([requirements])")
    if standard:
        failed = [r for r in standard if not r.passed]
        if failed:
            parts.append(f"FAIL: motorization margin ({STANDARD}) at "
                         f"{_hinge_ranges([r.hinge for r in failed if r.hinge is not None])}")
        else:
            parts.append(f"PASS: motorization margin ({STANDARD}) at every hinge")
    else:
        parts.append(f"motorization margin ({STANDARD}) not judged: no scenario with friction")
    worst = worst_row(rows)
    if worst is not None:
        relation = "<=" if worst.kind == "max" else ">="
        unit = "" if worst.unit in ("1", "-") else f" {worst.unit}"
        word = "worst" if not worst.passed else "closest"
        parts.append(f"{word}: {worst.item} in {worst.scenario}, {_number(worst.value)}{unit} against "
                     f"{relation} {_number(worst.limit)}{unit} ({describe_factor(worst)})")
    return "; ".join(parts)


def verdict_passed(rows: Sequence[RequirementRow], failures: Mapping[str, str] | None = None) -> bool:
    """Every row passes and every scenario ran."""
    return not failures and all(r.passed for r in rows)
