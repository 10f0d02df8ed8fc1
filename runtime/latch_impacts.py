"""The latch impacts of a run: each stop contact of each hinge with the angular impulse the stop
gave the child over it.

The core integrates every hinge's latch torque as the quadrature ``latch_impulse[k]`` (N m s,
modeling/results.py QUADRATURES) and locates each stop contact (the events ``latch_stop_begins``
... ``stowed_stop_ends``, codegen/sim_tables.py EVENTS). The latch torque is zero outside a stop
(BISTOP is zero between x3 and x4, and the stowed stop acts only below its angle), so the
quadrature is constant between contacts and its change from the last sample before a contact to
the first sample after it is that contact's impulse, whatever the output step (up to the dense
output's interpolation error, of the order of the quadratures' atol, where a sample falls in the
step that holds the contact's end). Contacts of one hinge that no sample separates are one impact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.results import quadrature_columns
from solardeploy.runtime.integrate import Trajectory

#: the stop a contact event names -> the stop's name in an impact
STOPS = {"latch_stop": "latch", "overtravel_stop": "overtravel", "stowed_stop": "stowed"}


@dataclass(frozen=True)
class LatchImpact:
    """One stop contact of one hinge (or several no sample separates)."""

    hinge: int  #: counted from 0
    stop: str  #: "latch" (the restoring stop below x3), "overtravel" (above x4) or "stowed"
    begins: float  #: s, the located start of its first contact
    ends: float  #: s, the located end of its last contact (the run's end if it is still in contact)
    impulse: float  #: N m s, the integral of the latch torque on the child over it


def _contacts(events: list[tuple[float, int, str]], t_end: float) -> list[tuple[int, str, float, float]]:
    """(hinge, stop, begins, ends) of every contact in time order of its start."""
    open_at: dict[tuple[int, str], float] = {}
    contacts = []
    for t, hinge, kind in events:
        for prefix, stop in STOPS.items():
            if kind == f"{prefix}_begins":
                open_at[(hinge, stop)] = t
            elif kind == f"{prefix}_ends" and (hinge, stop) in open_at:
                contacts.append((hinge, stop, open_at.pop((hinge, stop)), t))
    contacts += [(hinge, stop, t0, t_end) for (hinge, stop), t0 in open_at.items()]
    return sorted(contacts, key=lambda c: (c[2], c[0]))


def latch_impacts(tr: Trajectory, n_hinges: int) -> list[LatchImpact]:
    """Every stop contact of the run ``tr`` with its angular impulse, in time order of its start."""
    names = [name for name, _ in quadrature_columns(n_hinges)]
    first = names.index("latch_impulse[0]")
    impulse = tr.quadratures[:, first:first + n_hinges]
    impacts: list[LatchImpact] = []
    # hinge -> (its latest impact's place in ``impacts``, its samples before and after)
    latest: dict[int, tuple[int, int, int]] = {}
    for hinge, stop, begins, ends in _contacts(tr.events, float(tr.t[-1])):
        before = max(int(np.searchsorted(tr.t, begins, side="right")) - 1, 0)  # last sample <= begins
        after = min(int(np.searchsorted(tr.t, ends, side="left")), len(tr.t) - 1)  # first sample >= ends
        merged = hinge in latest and before < latest[hinge][2]
        if merged:  # no sample between this contact and the hinge's previous one: one impact
            j, before, previous_after = latest[hinge]
            after = max(after, previous_after)
            stop, begins, ends = impacts[j].stop, impacts[j].begins, max(ends, impacts[j].ends)
        impact = LatchImpact(hinge, stop, begins, ends, float(impulse[after, hinge] - impulse[before, hinge]))
        if merged:
            impacts[j] = impact
        else:
            j = len(impacts)
            impacts.append(impact)
        latest[hinge] = (j, before, after)
    return impacts
