"""Statistics and figures of a Monte Carlo sweep: runs.csv, statistics.json, PNG figures.

Percentiles by numpy (linear interpolation), the probability that every hinge latches with its
Clopper-Pearson interval (scipy's beta distribution), failures counted by reason, and the
sensitivity of each outcome to each dispersed parameter as Spearman rank correlations (scipy).
"""

from __future__ import annotations

import csv
import io
from array import array
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats as scipy_stats

from solardeploy.modeling.name_tables import RUNS_TABLE_FILE, STATISTICS_FILE
from solardeploy.modeling.structure import Structure
from solardeploy.runtime import strict_json
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.montecarlo.dispersions import Dispersion
from solardeploy.runtime.montecarlo.runs import (
    CURVE_FRACTIONS,
    HINGE_OUTCOMES,
    INCOMPLETE,
    SCALAR_OUTCOMES,
    csv_columns,
    csv_row,
)

if TYPE_CHECKING:  # annotations only: matplotlib is loaded when figures are drawn
    from matplotlib.figure import Figure

PERCENTILES = (1, 5, 50, 95, 99)
CONFIDENCE = 0.95


def clopper_pearson(successes: int, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided interval of a binomial proportion."""
    alpha = 1.0 - confidence
    low = 0.0 if successes == 0 else float(scipy_stats.beta.ppf(alpha / 2, successes, trials - successes + 1))
    high = 1.0 if successes == trials else float(scipy_stats.beta.ppf(1 - alpha / 2, successes + 1,
                                                                     trials - successes))
    return low, high


#: margin curves kept for the median curve of the envelope figure (every run up to this many;
#: beyond, every k-th run so that about this many are kept): bounded memory for any run count
MEDIAN_CURVES = 5_000


class SweepColumns:
    """One pass over the records of a sweep: every outcome and sample as a column, the statuses and
    reasons counted, the margin envelope (min, max, and the curves of up to MEDIAN_CURVES runs for
    the median). Memory: about :func:`..sweep.memory_per_run` bytes a run."""

    def __init__(self, records: Iterable[Mapping[str, Any]], dispersions: Sequence[Dispersion],
                 n_hinges: int, expected_runs: int | None = None) -> None:
        names = [key for key, _ in SCALAR_OUTCOMES]
        names += [f"{key}[{k}]" for key, _ in HINGE_OUTCOMES for k in range(n_hinges)]
        columns = {n: array("d") for n in names}  # 8 bytes a value (a list of floats takes 32)
        samples = {d.name: array("d") for d in dispersions}
        self.status: Counter[str] = Counter()
        self.reasons: Counter[str] = Counter()
        self.runs = self.latched = 0
        self.min_ratio = array("d")
        stride = max(1, -(-(expected_runs or 0) // MEDIAN_CURVES))
        kept_curves: list[np.ndarray] = []
        self.curve_min = self.curve_max = None
        for r in records:
            self.runs += 1
            self.status[r["status"]] += 1
            if r["status"] != "ok":
                self.reasons[r["reason"]] += 1
            out = r.get("outcomes")
            if out is None:
                continue
            self.latched += out.get("all_latched") == 1.0
            for key, _ in SCALAR_OUTCOMES:  # a record written before an outcome existed: nan
                columns[key].append(float(out.get(key, float("nan"))))
            for key, _ in HINGE_OUTCOMES:
                for k in range(n_hinges):
                    columns[f"{key}[{k}]"].append(float(out[key][k]))
            for d in dispersions:
                samples[d.name].append(float(r["samples"][d.name]))
            self.min_ratio.append(min(out["min_motorization_ratio"]))
            if "margin_curves" in r:
                c = np.asarray(r["margin_curves"], dtype=float)
                c = np.where(np.isfinite(c), c, np.nan)
                self.curve_min = c if self.curve_min is None else np.fmin(self.curve_min, c)
                self.curve_max = c if self.curve_max is None else np.fmax(self.curve_max, c)
                if (self.runs - 1) % stride == 0 and len(kept_curves) < MEDIAN_CURVES:
                    kept_curves.append(c.astype(np.float32))
        self.columns = {n: np.frombuffer(v, dtype=float) for n, v in columns.items()}
        self.samples = {n: np.frombuffer(v, dtype=float) for n, v in samples.items()}
        self.curves = np.array(kept_curves, dtype=float)  # (kept runs, hinges, points)
        self.incomplete = self.status.get(INCOMPLETE, 0)


def describe(values: np.ndarray) -> dict[str, float | int | None]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"count": 0, "mean": None, "std": None, **{f"p{q}": None for q in PERCENTILES}}
    pct = np.percentile(finite, PERCENTILES)
    return {"count": int(finite.size), "mean": float(finite.mean()),
            "std": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
            **{f"p{q}": float(v) for q, v in zip(PERCENTILES, pct, strict=True)}}


def sensitivity(samples: Mapping[str, np.ndarray], columns: Mapping[str, np.ndarray]
                ) -> dict[str, dict[str, float | None]]:
    """Spearman rank correlation of each dispersed parameter (rows) with each outcome (columns)."""
    out: dict[str, dict[str, float | None]] = {}
    for name, x in samples.items():
        row: dict[str, float | None] = {}
        for outcome, y in columns.items():
            ok = np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                row[outcome] = None
                continue
            row[outcome] = float(scipy_stats.spearmanr(x[ok], y[ok]).statistic)
        out[name] = row
    return out


def statistics(records: Iterable[Mapping[str, Any]] | SweepColumns, dispersions: Sequence[Dispersion],
               n_hinges: int, required_ratio: float) -> dict[str, Any]:
    """statistics.json of the sweep. Runs stopped by their wall-clock budget (``incomplete``) have
    no outcome: they are counted apart and left out of the probability that every hinge latches."""
    cols = records if isinstance(records, SweepColumns) else SweepColumns(records, dispersions, n_hinges)
    completed = cols.runs - cols.incomplete
    low, high = clopper_pearson(cols.latched, completed) if completed else (0.0, 1.0)
    margins = np.array(cols.min_ratio)
    return {
        "runs": cols.runs,
        "completed_runs": completed,
        "incomplete_runs": cols.incomplete,
        "status": dict(sorted(cols.status.items())),
        "failures_by_reason": dict(sorted(cols.reasons.items())),
        "all_latched": {"count": cols.latched, "of_completed_runs": completed,
                        "probability": cols.latched / completed if completed else None,
                        "confidence": CONFIDENCE, "clopper_pearson": [low, high]},
        "motorization": {"required_ratio": required_ratio,
                         "runs_below_required": int(np.sum(margins < required_ratio)),
                         "min_ratio_over_runs": float(margins.min()) if margins.size else None},
        "outcomes": {name: describe(v) for name, v in cols.columns.items()},
        "sensitivity_spearman": sensitivity(cols.samples, cols.columns),
    }




def write_runs_csv(folder: Folder, records: Iterable[Mapping[str, Any]], dispersions: Sequence[Dispersion],
                   n_hinges: int, units: Mapping[str, str] | None = None) -> Path:
    """runs.csv in ``folder``, one row a run, streamed (give the records in run order:
    SweepRecords.in_order()); ``units``: the parameters' units by dotted name, for the sampled
    columns' headers."""
    def fill(fh) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        writer = csv.writer(text)
        writer.writerow(csv_columns(n_hinges, dispersions, units))
        for r in records:
            writer.writerow(csv_row(r, n_hinges, dispersions))
        text.flush()
        text.detach()

    return folder.write(RUNS_TABLE_FILE, fill)


def write_statistics(folder: Folder, stats: Mapping[str, Any]) -> Path:
    """statistics.json in ``folder``, strict JSON (non-finite values, e.g. an infinite margin where
    nothing resists, as null, listed under ``non_finite``)."""
    return folder.write_text(STATISTICS_FILE, strict_json.dumps(dict(stats), indent=1, sort_keys=True) + "\n")


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    from solardeploy.runtime.report.figures import new_figure  # matplotlib only when figures are drawn

    return new_figure(rows, cols, size)


def _save(fig: Figure, folder: Folder, name: str) -> Path:
    return folder.write(name, lambda fh: fig.savefig(fh, format="png", dpi=90))


def figures(folder: Folder, columns: SweepColumns, dispersions: Sequence[Dispersion],
            structure: Structure, required_ratio: float, stats: Mapping[str, Any]) -> list[Path]:
    """Histograms and CDFs, the margin envelope along the travel, the sensitivity chart."""
    n_hinges = structure.n_hinges
    cols = columns.columns
    written = []
    shown = [("deployment_time", "deployment time [s]"), ("peak_attitude", "peak bus attitude [deg]")]
    shown += [(f"peak_radial_load[{k}]", f"{structure.label(k)} peak radial load [N]") for k in range(n_hinges)]
    fig, axes = _figure(len(shown), 2, (10, 2.6 * len(shown) + 0.5))
    fig.suptitle(f"Distributions over {columns.runs} runs ({columns.runs - columns.incomplete} completed)")
    for (name, label), (hist, cdf) in zip(shown, axes, strict=True):
        v = np.sort(cols[name][np.isfinite(cols[name])])
        if v.size:
            hist.hist(v, bins=min(40, max(5, v.size // 5)), label=f"{v.size} runs")
            cdf.plot(v, np.arange(1, v.size + 1) / v.size, lw=1, label="empirical CDF")
            hist.legend(fontsize=7)
            cdf.legend(fontsize=7)
        hist.set_xlabel(label)
        hist.set_ylabel("runs")
        cdf.set_xlabel(label)
        cdf.set_ylabel("CDF")
        for ax in (hist, cdf):
            ax.grid(True, alpha=0.3)
    written.append(_save(fig, folder, "distributions.png"))

    fig, axes = _figure(1, n_hinges, (3.2 * n_hinges, 3.2))
    curves = columns.curves  # (kept runs, hinges, points)
    for k, ax in enumerate(axes[0]):
        if curves.size:
            c = np.where(np.isfinite(curves[:, k, :]), curves[:, k, :], np.nan)
            ax.fill_between(CURVE_FRACTIONS, columns.curve_min[k], columns.curve_max[k], alpha=0.3,
                            label="min-max")
            ax.plot(CURVE_FRACTIONS, np.nanmedian(c, axis=0), lw=1, label="median")
        ax.axhline(required_ratio, color="k", ls="--", lw=1, label="required")
        ax.set_yscale("log")
        ax.set_title(structure.label(k), fontsize=9)
        ax.set_xlabel("travel fraction (start -> latch)")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("motorization ratio")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Motorization ratio along the travel over {columns.runs} runs")
    written.append(_save(fig, folder, "margin_envelope.png"))

    sens = stats["sensitivity_spearman"]
    outcomes = ["deployment_time", "peak_attitude"] + [f"peak_radial_load[{k}]" for k in range(n_hinges)]
    outcomes += ["min_motorization_ratio[0]"]
    names = [d.name for d in dispersions]
    matrix = np.array([[np.nan if sens[n].get(o) is None else sens[n][o] for o in outcomes] for n in names])
    fig, axes = _figure(1, 1, (1.2 * len(outcomes) + 3, 0.45 * len(names) + 2))
    ax = axes[0][0]
    image = ax.imshow(matrix if matrix.size else np.zeros((1, 1)), cmap="coolwarm", vmin=-1, vmax=1,
                      aspect="auto")
    ax.set_xticks(range(len(outcomes)), outcomes, rotation=45, ha="right", fontsize=7)
    ax.set_yticks(range(len(names)), names, fontsize=7)
    fig.colorbar(image, ax=ax, label="Spearman rank correlation")
    ax.set_title(f"Sensitivity of the outcomes to the dispersed parameters ({columns.runs} runs)", fontsize=9)
    written.append(_save(fig, folder, "sensitivity.png"))
    return written
