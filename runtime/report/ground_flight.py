"""The report's "Ground test and flight prediction" section: each ground scenario and each flight
scenario of summary.json's ``flight_prediction`` (runtime/flight_prediction.py) as a column, the rows
a test engineer correlates: deployment time, latch times, latch-up rates, hinge loads, the bus
attitude (a clamped bus has none), the friction work."""

from __future__ import annotations

from collections.abc import Mapping

from solardeploy.modeling.results import RunSummary
from solardeploy.modeling.structure import NUMBERING
from solardeploy.runtime.flight_prediction import prediction_summaries
from solardeploy.runtime.report.html import _e, _table, _td

#: the summary rows compared, by the first field each shows (runtime/report/run_outputs.py)
COMPARED = ("deployment_time", "first_latch_time", "latch_up_rate", "all_latched_and_stay_latched",
            "peak_radial_load", "peak_axial_load", "peak_bending_moment", "peak_attitude", "final_attitude",
            "friction_work")


def ground_flight_section(record: Mapping | None, ground: Mapping[str, RunSummary],
                          titles: Mapping[str, str]) -> str:
    """The section's HTML; empty where the run made no flight prediction."""
    if not record:
        return ""
    from solardeploy.runtime.report.run_outputs import summary_rows

    flight = prediction_summaries(record)
    columns = [(f"ground: {titles.get(n, n)} [{n}]", s) for n, s in ground.items()]
    columns += [(f"flight: {record['titles'].get(n, n)} [{n}]", s) for n, s in flight.items()]
    rows = [r for r in summary_rows() if r.fields[0] in COMPARED]
    body = []
    for row in rows:
        cells = [_td(row.title())]
        for _, s in columns:
            if row.applies(s):
                cells.append(_td(row.show(s), "num"))
            else:
                cells.append(_td("clamped" if s.bus_fixed else "-", "num na"))
        body.append(cells)
    failed = record.get("failed", {})
    failures = ("".join(f"<p class=\"fail\">flight scenario {_e(n)} failed at t = {f['t_s']:.3f} s: "
                        f"{_e(f['reason'])}</p>" for n, f in failed.items()))
    return (f"<h2 id=\"ground-and-flight\">Ground test and flight prediction</h2>"
            f"<p>The flight prediction is the same array with {_e(record['changes'])} (model "
            f"{_e(record['model'])}; <code>solardeploy simulate --config config.toml --flight</code> writes "
            f"its trajectories and figures). {_e(NUMBERING)}.</p>"
            + _table(("", *[c for c, _ in columns]), body, "ground-flight") + failures)
