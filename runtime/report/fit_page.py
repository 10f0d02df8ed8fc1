"""The fit's figure (measured against fitted hinge signals, and the residuals) and its report page:
one self-contained HTML file (the figure embedded), with the parameter table (start, fitted, standard
error, bounds), the correlation matrix, the identifiability warning, the residuals per signal and
what was run."""

from __future__ import annotations

import base64
import io
import math

from solardeploy.runtime.report.html import _STYLE, _e, _num, _table, _td

#: degrees per radian (the figure shows angles in degrees)
DEG = 180.0 / math.pi


def fit_figure(outcome, measured) -> bytes:
    """PNG: each measured signal with the start and fitted model over it (deg or deg/s), and below the
    fitted residuals."""
    from solardeploy.runtime.report.figures import new_figure

    fig, axes = new_figure(2, 1, (9.0, 6.5), sharex=True)
    top, bottom = axes[0, 0], axes[1, 0]
    t = measured.t
    start, fitted = outcome.start_predicted.series, outcome.predicted.series
    for j, name in enumerate(measured.names):
        colour = f"C{j % 10}"
        top.plot(t, measured.signals[name] * DEG, ".", ms=1.5, color=colour, alpha=0.5,
                 label=f"{name} measured")
        top.plot(t, start[:, j] * DEG, ":", lw=1.0, color=colour, label=f"{name} start")
        top.plot(t, fitted[:, j] * DEG, "-", lw=1.2, color=colour, label=f"{name} fitted")
        bottom.plot(t, (fitted[:, j] - measured.signals[name]) * DEG, "-", lw=0.6, color=colour,
                    label=name)
    top.set_ylabel("hinge angle [deg] (rates [deg/s])")
    top.set_title("Measured, start model and fitted model")
    top.legend(fontsize=7, ncol=3, loc="lower right")
    bottom.set_ylabel("fitted - measured [deg]")
    bottom.set_xlabel("t [s]")
    bottom.set_title("Residuals of the fitted model")
    bottom.legend(fontsize=7, ncol=4, loc="upper right")
    for ax in (top, bottom):
        ax.grid(True, lw=0.3)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def fit_page(document: dict, origin: dict, figure: bytes) -> str:
    """report.html of a fit folder."""
    params = document["parameters"]
    rows = []
    for p in params:
        error = p["standard_error"]
        relative = "-" if error is None or p["value"] == 0 else f"{100 * error / abs(p['value']):.3g} %"
        rows.append([_td(p["name"]), _td(p["unit"]), _td(_num(p["start"], 8), "num"),
                     _td(_num(p["value"], 8), "num"),
                     _td("unbounded" if error is None else _num(error, 3), "num"),
                     _td(relative, "num"), _td(f"[{_num(p['lower'])}, {_num(p['upper'])}]")])
    table = _table(["parameter", "unit", "start", "fitted", "standard error", "relative", "bounds"], rows)
    names = [p["name"] for p in params]
    corr = _table(["", *names], [[_td(n), *(_td(_num(v, 3), "num") for v in row)]
                                 for n, row in zip(names, document["correlation"], strict=True)])
    weak = document["identifiability"]["weak_directions"]
    if weak:
        warning = "".join(
            f'<p class="fail">Not identifiable from these data: a combination of '
            f'{_e(", ".join(w["parameters"]))} '
            f"(its singular value is {w['ratio']:.2g} of the largest, below "
            f"{document['identifiability']['threshold_ratio']:g}); their standard errors and correlations "
            "are not to be trusted. Fix all but one of them, or measure what separates them.</p>"
            for w in weak)
    else:
        warning = ('<p class="pass">Every fitted parameter is identifiable from these data (no scaled singular '
                   f"value below {document['identifiability']['threshold_ratio']:g} of the largest).</p>")
    res_rows = [[_td(name), _td(_num(r["rms_start"] * DEG, 4), "num"), _td(_num(r["rms"] * DEG, 4), "num"),
                 _td(_num(r["max_abs"] * DEG, 4), "num")] for name, r in document["residuals"].items()]
    residual_table = _table(["signal", "RMS at start [deg]", "RMS fitted [deg]", "largest fitted [deg]"],
                            res_rows)
    scalars = document.get("events_and_peaks", {})
    scalar_table = ("<h2>Latch times and peak loads</h2>" + _table(
        ["measured", "unit", "measured value", "start model", "fitted model", "fitted - measured", "sigma"],
        [[_td(name), _td(r["unit"], "tag"), _td(_num(r["measured"], 6), "num"), _td(_num(r["start"], 6), "num"),
          _td(_num(r["fitted"], 6), "num"), _td(_num(r["residual"], 3), "num"), _td(_num(r["sigma"], 3), "num")]
         for name, r in scalars.items()])) if scalars else ""
    run_rows = [[_td(k), _td(str(v))] for k, v in (
        ("command", origin["command_line"]), ("data", document["data"]),
        ("samples", f"{document['samples']} ({document['dropped_rows']} rows with a missing value dropped)"),
        ("model, scenario", f"{document['model']}, {document['scenario']}"),
        ("method", document["method"]), ("status", document["status"]),
        ("evaluations", f"{document['runs']} model runs ({document['jacobian_runs']} for "
                        f"{document['jacobians']} Jacobians), {document['function_evaluations']} cost "
                        f"evaluations, {document['wall_time_s']:.1f} s"),
        ("cost (1/2 |r|^2)", f"{document['cost_start']:.6g} at the start, {document['cost']:.6g} fitted"),
        ("solardeploy", origin["solardeploy_version"]), ("date (UTC)", origin["date_utc"]))]
    image = base64.b64encode(figure).decode()
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Fit: {_e(', '.join(names))}</title><style>{_STYLE}</style></head><body>",
        f"<h1>Fit of {_e(', '.join(names))} to {_e(document['data'])}</h1>", warning,
        "<h2>Fitted parameters</h2>", table,
        "<p class=\"note\">Standard errors from the Jacobian at the optimum, s<sup>2</sup> (J<sup>T</sup>J)"
        "<sup>-1</sup> with s<sup>2</sup> = |r|<sup>2</sup> / (m - n): the usual nonlinear regression "
        "estimate, valid where the residuals are independent noise.</p>",
        "<h2>Correlation of the fitted parameters</h2>", corr,
        "<h2>Residuals per signal</h2>", residual_table, scalar_table,
        f'<figure><img alt="fit.png" src="data:image/png;base64,{image}"><figcaption>Measured against fitted '
        "(top) and the residuals (bottom) (fit.png)</figcaption></figure>",
        "<h2>What was run</h2>", _table(["", ""], run_rows), "</body></html>", ""])
