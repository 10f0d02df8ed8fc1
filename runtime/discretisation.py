"""The discretisation check of flexible panels (``simulate --check-discretisation``): every
flexible scenario run again with twice the flexible joints per panel (2M), and each output a
mechanism engineer reads compared between the two: the peak radial and axial loads and bending
moment per hinge, the peak root bending moment and tip deflection per panel, the first latch time
per hinge. Each row gives the value at M, at 2M and the relative change |v(2M) - v(M)| / |v(M)|;
the verdict names the largest change against the tolerance you accept.

The check costs one extra run per scenario (and, on first use, the 2M model's generation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from solardeploy.modeling.checks import MAX_FLEX_JOINTS
from solardeploy.modeling.results import RunSummary
from solardeploy.modeling.structure import Structure

#: (RunSummary field, label, unit, per): the outputs compared
COMPARED = (
    ("peak_radial_load", "peak radial load", "N", "hinges"),
    ("peak_axial_load", "peak axial load", "N", "hinges"),
    ("peak_bending_moment", "peak bending moment", "N m", "hinges"),
    ("peak_panel_root_bending_moment", "peak root bending moment", "N m", "panels"),
    ("peak_panel_tip_deflection", "peak tip deflection", "m", "panels"),
    ("first_latch_time", "first latch time", "s", "hinges"),
)


@dataclass(frozen=True)
class DiscretisationRow:
    scenario: str
    output: str  #: what is compared, with its hinge or panel
    unit: str
    at_m: float | None
    at_2m: float | None
    relative_change: float  #: |v(2M) - v(M)| / |v(M)| (inf where one run has no value, e.g. no latch)

    def as_dict(self) -> dict:
        return asdict(self)


def refined_joints(joints: int) -> int:
    """2M, refused by name beyond what a panel takes."""
    if 2 * joints > MAX_FLEX_JOINTS:
        raise ValueError(f"--check-discretisation: panel.flex.joints = {joints}; the check runs 2M = "
                         f"{2 * joints}, "
                         f"more than the {MAX_FLEX_JOINTS} a panel takes: check at M <= {MAX_FLEX_JOINTS // 2}")
    return 2 * joints


def _change(a: float | None, b: float | None) -> float:
    """|b - a| / |a|; 0 where neither has a value (a hinge that latched in neither run), inf where
    one has none."""
    finite = [v is not None and math.isfinite(v) for v in (a, b)]
    if not all(finite):
        return math.inf if any(finite) else 0.0
    if a == b:
        return 0.0
    return abs(b - a) / abs(a) if a != 0 else math.inf


def discretisation_rows(at_m: Mapping[str, RunSummary], at_2m: Mapping[str, RunSummary]
                        ) -> list[DiscretisationRow]:
    """Each compared output of each scenario run at M and at 2M."""
    rows = []
    for name, s in at_m.items():
        if name not in at_2m:
            continue
        refined = at_2m[name]
        structure = Structure.from_summary(s)
        for field, label, unit, per in COMPARED:
            values, values_2m = getattr(s, field), getattr(refined, field)
            if values is None or values_2m is None:
                continue
            where = ([structure.label(k) for k in range(structure.n_hinges)] if per == "hinges"
                     else [structure.panel_label(k) for k in structure.panel_hinges])
            for i, (a, b) in enumerate(zip(values, values_2m, strict=True)):
                rows.append(DiscretisationRow(name, f"{label}, {where[i]}", unit, a, b, _change(a, b)))
    return rows


def discretisation_verdict(rows: Sequence[DiscretisationRow], tolerance: float, joints: int,
                           failed: Mapping[str, str] | None = None) -> str:
    """'converged within 3.1 % (M = 4 -> 8; ...)' or 'not converged: <output> in <scenario> changes by
    45 % (M = 4 -> 8; your tolerance 5 %)'; ``tolerance`` in percent. A scenario whose 2M run failed
    (``failed``: name -> reason) makes the check incomplete, whatever the others show."""
    if failed:
        return (f"not checked: the run at M = {2 * joints} failed in "
                + "; ".join(f"{name} ({reason})" for name, reason in failed.items()))
    if not rows:
        return "nothing to compare (no scenario ran at both M and 2M)"
    worst = max(rows, key=lambda r: r.relative_change)
    change = 100 * worst.relative_change
    where = f"{worst.output} in {worst.scenario}"
    refined = f"M = {joints} -> {2 * joints}"
    if change <= tolerance:
        return (f"converged within {change:.3g} % ({refined}; your tolerance {tolerance:g} %; largest: "
                f"{where}, "
                f"{worst.at_m:.6g} -> {worst.at_2m:.6g} {worst.unit})")
    shown = "no value in one of the runs" if math.isinf(change) else f"changes by {change:.3g} %"
    values = "" if math.isinf(change) else f", {worst.at_m:.6g} -> {worst.at_2m:.6g} {worst.unit}"
    return f"not converged: {where} {shown} ({refined}{values}; your tolerance {tolerance:g} %)"


def discretisation_record(rows: Sequence[DiscretisationRow], tolerance: float, joints: int,
                          failed: Mapping[str, str] | None = None) -> dict[str, Any]:
    """summary.json's ``discretisation`` (``failed``: the scenarios whose 2M run failed, and why)."""
    worst = max((r.relative_change for r in rows), default=0.0)
    return {"joints": joints, "refined_joints": 2 * joints, "tolerance_percent": tolerance,
            "converged": bool(rows) and not failed and 100 * worst <= tolerance,
            "verdict": discretisation_verdict(rows, tolerance, joints, failed), "failed": dict(failed or {}),
            "rows": [r.as_dict() for r in rows]}


NOTHING_TO_CHECK = "rigid panels (panel.flex.joints = 0): there is no discretisation to check"
