"""``report.html``: one self-contained file (figures embedded, no network) a reviewer can open.

Built from a finished output folder alone (run.json, summary.json or statistics.json,
config.toml and the PNG figures), so ``solardeploy report DIR`` rebuilds the same bytes: what
was run (command, the configuration in full, version, model and structure hash, generated
tree, date, machine), the requirements table (per scenario and hinge, each limit with its
source), the summary tables, the failures, and the figures; for a Monte Carlo sweep, the
statistics with their confidence intervals and the failures by reason.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from solardeploy.modeling.config import Config, config_from_text
from solardeploy.modeling.name_tables import CONFIG_COPY_FILE, REPORT_FILE
from solardeploy.modeling.results import RunSummary
from solardeploy.modeling.structure import NUMBERING
from solardeploy.runtime.report.record_schemas import STATISTICS, SUMMARY, parse_json
from solardeploy.runtime.report.requirements import (
    STANDARD,
    YOURS,
    RequirementRow,
    requirement_rows,
    unset_requirements,
    verdict_line,
    verdict_passed,
)
from solardeploy.runtime.run_folder import RecordedRun, open_run

#: captions of the figures, by file name (others are shown under their file name)
CAPTIONS = {
    "hinge_angles.png": "Hinge angles; right: the latch window of each hinge",
    "bus_attitude.png": "Bus attitude error (rotation vector)",
    "control_torque.png": "Control torque on the bus",
    "friction_torque.png": "Hinge friction torque",
    "hinge_radial_load.png": "Hinge radial load, peak held per output interval, peaks marked",
    "hinge_axial_load.png": "Hinge axial load, peak held per output interval, peaks marked",
    "hinge_bending_moment.png": "Hinge bending moment, peak held per output interval, peaks marked",
    "panel_deflection.png": "Flexible panels: out-of-plane tip deflection; right: the latch window of each "
                            "panel's hinge",
    "panel_root_bending_moment.png": "Flexible panels: root bending moment about a_k, peak held per output "
                                     "interval",
    "energy_momentum.png": "Energy and momentum",
    "motorization_margin.png": "Motorization ratio along the travel against the required ratio",
    "distributions.png": "Distributions of the outcomes over the runs",
    "margin_envelope.png": "Motorization ratio envelope over the runs",
    "sensitivity.png": "Spearman rank sensitivity of the outcomes to the dispersed parameters",
}

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 0 auto; padding: 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.4em 0; max-width: 100%; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top;
         overflow-wrap: break-word; font-size: 0.9em; }
th { hyphens: none; overflow-wrap: normal; }
.verdict { font-size: 1.1em; padding: 0.5em; border: 2px solid; }
.verdict.pass { border-color: #06600a; } .verdict.fail { border-color: #b00000; }
.verdict.none { border-color: #999; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.tag { white-space: nowrap; }
.pass { color: #06600a; } .fail { color: #b00000; font-weight: bold; }
td.fail { background: #fde4e4; } td.na { color: #999; }
pre { white-space: pre-wrap; overflow-wrap: anywhere; background: #f6f6f6; padding: 0.5em;
      font-size: 0.8em; }
#deployment-view { width: 100%; max-width: 960px; height: auto; border: 1px solid #ccc; cursor: grab; }
#deployment-timeline { width: 100%; max-width: 960px; height: 18px; display: block; }
#dv-time { width: 100%; max-width: 960px; display: block; margin: 0; } .note { font-size: 0.85em; color: #555; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
"""


def _e(value: object) -> str:
    return html.escape(str(value), quote=True)


def _num(value: object, digits: int = 5) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    if isinstance(value, list):
        return " ".join(_num(v, digits) for v in value)
    return _e(value)


def _table(head: Sequence[str], rows: Iterable[Sequence[str]], cls: str = "") -> str:
    opening = f'<table class="{cls}">' if cls else "<table>"
    if any(head):  # a key-value table has no head row
        opening += "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"
    out = [opening]
    out += ["<tr>" + "".join(rows_cell for rows_cell in row) + "</tr>" for row in rows]
    return "\n".join(out) + "</table>"


def _td(text: str, cls: str = "", raw: bool = False, data: str = "") -> str:
    attributes = (f' class="{cls}"' if cls else "") + data
    return f"<td{attributes}>{text if raw else _e(text)}</td>"


def _config_text(run: RecordedRun) -> str | None:
    if CONFIG_COPY_FILE not in run.record.get("files", {}):
        return None
    return run.read(CONFIG_COPY_FILE).decode("utf-8", errors="replace")


def _provenance(record: Mapping) -> str:
    origin = record.get("provenance", {})
    machine = origin.get("machine", {})
    rows = [("command", origin.get("command_line", "")), ("solardeploy", origin.get("solardeploy_version", "")),
            ("model", origin.get("model", record.get("model", ""))),
            ("structure hash", origin.get("structure_hash", "")),
            ("generated tree", origin.get("generated_tree", "")),
            ("its manifest SHA-256", origin.get("generated_tree_manifest_sha256", "")),
            ("date (UTC)", origin.get("date_utc", "")),
            ("machine", ", ".join(f"{k} {v}" for k, v in sorted(machine.items()))),
            ("status", record.get("status", ""))]
    table = _table(("", ""), ((_td(k), _td(v)) for k, v in rows))
    return (f"<h2>What was run</h2><details><summary>{_e(origin.get('command_line', ''))} (solardeploy "
            f"{_e(origin.get('solardeploy_version', ''))}, {_e(origin.get('date_utc', ''))}): the model, "
            f"its hashes and the machine</summary>{table}</details>")


def _configuration(config: str | None) -> str:
    """The configuration in full, folded (it is long; the verdict and the results come first)."""
    config = "(no config.toml)" if config is None else config
    return (f"<h2>Configuration</h2><details><summary>The configuration in full ({_e(CONFIG_COPY_FILE)} in "
            f"this folder; <code>solardeploy simulate --config {_e(CONFIG_COPY_FILE)}</code> runs it "
            "again)</summary>"
            f"<pre>{_e(config)}</pre></details>")


def _verdict(rows: Sequence[RequirementRow], failures: Mapping[str, str]) -> str:
    """One line a reviewer reads first: does the design pass (yours and the standard's apart), and
    where is it worst (runtime/report/requirements.py verdict_line)."""
    if not rows and not failures:
        return f'<p class="verdict none" id="verdict">{_e(verdict_line(rows))}</p>'
    cls = "pass" if verdict_passed(rows, failures) else "fail"
    return f'<p class="verdict {cls}" id="verdict">{_e(verdict_line(rows, failures))}</p>'


def _discretisation(check: Mapping | None) -> str:
    """simulate --check-discretisation: its verdict, and each output at M, at 2M and its change."""
    if not check:
        return ""
    head = f"<h2>Discretisation check</h2><p>{_e(check['verdict'])}</p>"
    if not check["rows"]:
        return head
    joints = check.get("joints", 0)

    def change(value: float | None) -> str:
        return "no value in one run" if value is None else f"{100 * value:.3g} %"

    table = _table(("scenario", "output", "unit", f"M = {joints}", f"M = {2 * joints}", "relative change"),
                   ((_td(r["scenario"]), _td(r["output"]), _td(r["unit"], "tag"),
                     _td(_num(r["at_m"], 6), "num"),
                     _td(_num(r["at_2m"], 6), "num"), _td(change(r["relative_change"]), "num"))
                    for r in check["rows"]))
    return head + f"<details><summary>Every output compared ({len(check['rows'])})</summary>{table}</details>"


def _requirements(rows: Sequence[RequirementRow], titles: Mapping[str, str], unset: Sequence[str] = ()) -> str:
    """The requirements matrix: one row per requirement (with its hinge), its limit, and one column
    per scenario whose cell is the value (red, FAIL, where it does not meet the limit; '-' where the
    scenario has no such requirement); the limits' sources folded below it."""
    note = (f"<p>Not set, no requirement (their values are in the summary, with no pass/fail): "
            f"{_e(', '.join(unset))}.</p>" if unset else "")
    if not rows:
        return f"<h2>Requirements</h2><p>None of yours is set ([requirements]).</p>{note}"
    passed = sum(r.passed for r in rows)
    scenarios = list(dict.fromkeys(r.scenario for r in rows))
    items: dict[str, dict[str, RequirementRow]] = {}
    for r in rows:
        items.setdefault(r.item, {})[r.scenario] = r
    body = []
    for item, by_scenario in items.items():
        first = next(iter(by_scenario.values()))
        relation = "<=" if first.kind == "max" else ">="
        whose = "yours" if first.owner == YOURS else STANDARD
        cells = [_td(item), _td(f"{relation} {_num(first.limit)}", "num"), _td(first.unit, "tag"),
                 _td(whose, "tag")]
        for name in scenarios:
            r = by_scenario.get(name)
            if r is None:
                cells.append(_td("-", "num na"))
                continue
            data = (f' data-scenario="{_e(r.scenario)}" data-item="{_e(r.item)}" '
                    f'data-value="{_e(repr(r.value))}" data-limit="{_e(repr(r.limit))}"')
            text = _num(r.value) if r.passed else f"FAIL {_num(r.value)}"
            cells.append(_td(text, "num pass" if r.passed else "num fail", data=data))
        body.append(cells)
    head = ("requirement", "limit", "unit", "whose", *[titles.get(n, n) for n in scenarios])
    table = _table(head, body, "requirements")
    sources = sorted({(r.item.split(": ")[-1], r.source) for r in rows})
    folded = _table(("requirement", "limit from"), ((_td(a), _td(b)) for a, b in sources))
    return (f"<h2>Requirements</h2><p>{passed} of {len(rows)} pass ({len(items)} requirements x "
            f"{len(scenarios)} scenarios; a red cell does not meet its limit; the worst is ranked by the "
            "factor "
            f"beyond its limit: value / limit for an upper limit, limit / value for a lower one). "
            f"{_e(NUMBERING)}.</p>{table}{note}"
            f"<details><summary>Where each limit comes from</summary>{folded}</details>")


def _summary(summaries: Mapping[str, RunSummary], titles: Mapping[str, str]) -> str:
    from solardeploy.runtime.report.run_outputs import rows_for

    parts = ["<h2>Summary</h2>"]
    names = list(summaries)
    head = ["", *[f"{titles.get(n, n)} [{n}]" for n in names]]
    shown = rows_for(summaries[names[0]]) if names else []  # one configuration: one bus, fixed or not
    rows = [(_td(label), *[_td(fn(summaries[n]), "") for n in names]) for label, fn in shown]
    parts.append(_table(head, rows, "summary"))
    return "\n".join(parts)


def _ground_and_flight(record: Mapping | None, summaries: Mapping[str, RunSummary],
                       titles: Mapping[str, str]) -> str:
    """A ground test's flight prediction beside it (runtime/report/ground_flight.py)."""
    if not record:
        return ""
    from solardeploy.runtime.report.ground_flight import ground_flight_section

    return ground_flight_section(record, summaries, titles)


def _failures(failures: Mapping[str, str]) -> str:
    if not failures:
        return ""
    return "<h2>Failures</h2>" + _table(("what", "reason"), ((_td(k), _td(v)) for k, v in failures.items()))


def report_figures(files: Iterable[str]) -> list[str]:
    """The figures a report shows of a folder's files: each SVG, and each PNG that has no SVG of the
    same name (``simulate --png`` writes both: the report shows the SVG), in name order."""
    names = set(files)
    return sorted(n for n in names if n.endswith(".svg")
                  or (n.endswith(".png") and n.removesuffix(".png") + ".svg" not in names))


def _figures(run: RecordedRun, names: Sequence[str]) -> str:
    parts = ["<h2>Figures</h2>"]
    for name in names:
        data = base64.b64encode(run.read(name)).decode()
        kind = "svg+xml" if name.endswith(".svg") else "png"
        caption = CAPTIONS.get(name.removesuffix(".svg") + ".png" if name.endswith(".svg") else name, name)
        parts.append(f'<figure><img alt="{_e(name)}" src="data:image/{kind};base64,{data}">'
                     f"<figcaption>{_e(caption)} ({_e(name)})</figcaption></figure>")
    return "\n".join(parts) if names else ""


def _deployment_view(run: RecordedRun, config: Config, summaries: Mapping[str, RunSummary],
                     titles: Mapping[str, str]) -> str:
    """The interactive 3-D view of every scenario whose trajectory the folder holds (npz)."""
    from solardeploy.runtime.report.deployment_view import scene_of_run, view_html

    return view_html(scene_of_run(run, config, summaries, titles))


def _statistics(stats: Mapping) -> str:
    p = stats["all_latched"]
    lo, hi = p["clopper_pearson"]
    rows = [("runs", stats["runs"]), ("completed runs", stats.get("completed_runs", stats["runs"])),
            ("incomplete runs (wall-clock budget)", stats.get("incomplete_runs", 0)),
            ("all hinges latched", f"{p['count']} (P = {_num(p['probability'], 4)}, "
                                   f"{100 * p['confidence']:.0f}% Clopper-Pearson CI [{lo:.4f}, {hi:.4f}])"),
            ("runs whose simulated motorization ratio falls below the standard's required ratio",
             f"{stats['motorization']['runs_below_required']} "
             f"(required {stats['motorization']['required_ratio']:g})")]
    parts = []
    if "verdict" in stats:
        need = stats.get("latch_requirement")
        failed = (need is not None and not need["shown"]) or any(
            r["passed_runs"] < r["runs"] for r in stats.get("requirements", []))
        cls = "fail" if failed else ("pass" if need is not None or stats.get("requirements") else "none")
        parts.append(f'<p class="verdict {cls}" id="verdict">{_e(stats["verdict"])}</p>')
        if stats.get("requirements"):
            parts.append("<h2>Requirements, run by run</h2>" + _table(
                ("requirement", "runs passing",
                 f"{100 * stats['all_latched']['confidence']:.0f}% Clopper-Pearson interval of the pass rate"),
                ((_td(r["item"]), _td(f"{r['passed_runs']} of {r['runs']}", "num"),
                  _td(f"[{r['clopper_pearson'][0]:.4f}, {r['clopper_pearson'][1]:.4f}]", "num"))
                 for r in stats["requirements"])))
    parts += ["<h2>Statistics</h2>", _table(("", ""), ((_td(k), _td(v)) for k, v in rows))]
    outcome_rows = [(_td(name), *[_td(_num(d.get(key)), "num") for key in ("count", "mean", "std", "p1", "p5",
                                                                            "p50", "p95", "p99")])
                    for name, d in stats["outcomes"].items()]
    parts.append(_table(("outcome", "count", "mean", "std", "P1", "P5", "P50", "P95", "P99"), outcome_rows))
    if stats["failures_by_reason"]:
        parts.append("<h2>Failures by reason</h2>")
        parts.append(_table(("runs", "reason"), ((_td(str(c), "num"), _td(r))
                                                 for r, c in stats["failures_by_reason"].items())))
    return "\n".join(parts)


def build_report(folder: Path) -> Path:
    """Write ``report.html`` of the finished output folder ``folder`` and return it: built from
    the files its run.json records alone, each checked against its hash (RunFolderError when one
    is missing, unrecorded, changed or not a regular file of the folder; RecordShapeError when
    one is not of its shape)."""
    with open_run(folder) as run:
        text = report_text(run)
        return run.files.write_text(REPORT_FILE, text)


def report_text(run: RecordedRun) -> str:
    """The HTML of the report of the finished run ``run``."""
    from solardeploy.runtime.scenarios import scenarios_of

    record, folder = run.record, run.folder
    command = record.get("command")
    figures = report_figures(record.get("files", {}))
    config_text = _config_text(run)
    head = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>solardeploy {_e(command)} "
            f"report: {_e(record.get('model', ''))}</title><style>{_STYLE}</style></head><body>",
            f"<h1>solardeploy {_e(command)}: {_e(record.get('model', ''))}</h1>"]
    if command == "simulate":
        summary = parse_json(folder / "summary.json", run.read("summary.json"), SUMMARY)
        # in the order they were run (run.json's), not summary.json's sorted keys
        order = [n for n in record.get("scenarios", []) if n in summary["scenarios"]]
        order += [n for n in summary["scenarios"] if n not in order]
        summaries = {name: RunSummary.from_json(summary["scenarios"][name]) for name in order}
        if config_text is None:
            raise ValueError(f"{folder}: run.json lists no {CONFIG_COPY_FILE}; the report needs the "
                             "configuration")
        config = config_from_text(config_text, str(folder / CONFIG_COPY_FILE))
        known = scenarios_of(config)  # the built-in scenarios and the configuration's own
        controlled = {n: known[n].control != "none" for n in summaries if n in known}
        titles = {n: known[n].title for n in summaries if n in known}
        frictional = {n: known[n].friction for n in summaries if n in known}
        rows = requirement_rows(summaries, controlled, config, frictional)
        body = [_verdict(rows, record.get("failures", {})), _discretisation(summary.get("discretisation")),
                _requirements(rows, titles, unset_requirements(config)),
                _summary(summaries, titles),
                _ground_and_flight(summary.get("flight_prediction"), summaries, titles),
                _failures(record.get("failures", {})),
                _deployment_view(run, config, summaries, titles)]
    elif command == "montecarlo":
        stats = parse_json(folder / "statistics.json", run.read("statistics.json"), STATISTICS)
        body = [_statistics(stats)]
    else:
        raise ValueError(f"{folder}: a report is made of a simulate or montecarlo folder; run.json says "
                         f"{command!r}")
    return "\n".join([*head, *body, _figures(run, figures), _provenance(record), _configuration(config_text),
                      "</body></html>\n"])
